"""Replay a measured run through the statics and the MuJoCo twin (``twin replay-measured``).

Every sample's commanded activation (and payload) is played through

* the model the calibration fits (:class:`twin.control.calibrate.MeasurementModel`: the loaded
  statics, docs/physics.md Sec. 8, or the intrinsic shape for an unloaded run), and
* the digital twin (:class:`twin.sim.Twin`, settled by :func:`twin.sim.settle` under the run's
  gravity and payload), its marker positions interpolated linearly between the chain's nodes
  (node ``k`` is the material point ``Z = k L / N``);

both placed in the measurement frame by the base pose, and compared with the measured markers:
the distance per sample and marker. On data the statics made, the statics error is zero to
round-off and the twin's is its discretisation error (measured: about ``1/N^2``, 4x smaller
per doubling of the segments).
With ``record`` the run is written to MCAP: the measurements on ``/measured/sample``
(``twin.MeasuredSample``, so the file is itself a measured run), and one
``foxglove.SceneUpdate`` per sample on
``/measured/scene`` (measured markers green, the twin's centreline and markers blue, the
statics' orange) so Foxglove shows them together.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from twin.control.calibrate import MeasurementModel, parameters
from twin.lie import exp_so3
from twin.record import foxglove
from twin.record.measured import write_measured_mcap
from twin.record.writer import Recorder
from twin.sim import Twin, settle
from twin.sim.params import TwinParams
from twin.spec.arm import Arm
from twin.spec.loads import Loads
from twin.spec.measured import Measurements, check_against

SCENE_TOPIC = "/measured/scene"


@dataclass(frozen=True)
class MeasuredReplay:
    """Errors ``(S, K)`` (distances, the arm's length unit; NaN where not measured) of the
    statics (or intrinsic) model and of the twin against the measurements."""

    samples: tuple[int, ...]
    markers: tuple[str, ...]
    statics_error: np.ndarray
    twin_error: np.ndarray
    settled: tuple[bool, ...]
    model: str
    segments: int
    recording: str | None
    time_s: float

    def _rms(self, e, axis):
        with np.errstate(invalid="ignore"):
            return np.sqrt(np.nanmean(e**2, axis=axis))

    def to_dict(self) -> dict:
        out = {"model": self.model, "segments": self.segments, "settled": all(self.settled),
               "samples": list(self.samples), "markers": list(self.markers),
               "recording": self.recording, "time_s": self.time_s}
        for name, e in (("statics", self.statics_error), ("twin", self.twin_error)):
            out[f"{name}_error"] = np.where(np.isfinite(e), e, None).tolist()
            out[f"{name}_error_max"] = float(np.nanmax(e))
            out[f"{name}_error_rms"] = float(self._rms(e, None))
            out[f"{name}_error_per_sample"] = self._rms(e, 1).tolist()
            out[f"{name}_error_per_marker"] = dict(zip(self.markers, self._rms(e, 0).tolist(),
                                                       strict=True))
        out["settled_per_sample"] = list(self.settled)
        return out


def _interp_nodes(nodes: np.ndarray, length: float, Z: np.ndarray,
                  measured: np.ndarray) -> np.ndarray:
    """The chain's points at the markers' ``Z`` (linear between nodes); for a centreline
    point (``Z`` NaN) the point of the chain's polyline nearest to its ``measured`` one."""
    Zn = np.linspace(0.0, length, len(nodes))
    out = np.stack([np.interp(Z, Zn, nodes[:, c]) for c in range(3)], axis=-1)
    for k in np.flatnonzero(np.isnan(Z) & np.all(np.isfinite(measured), axis=-1)):
        a, e = nodes[:-1], np.diff(nodes, axis=0)
        s = np.clip(np.sum((measured[k] - a) * e, -1) / np.sum(e * e, -1), 0.0, 1.0)
        near = a + s[:, None] * e
        out[k] = near[np.argmin(np.linalg.norm(near - measured[k], axis=-1))]
    return out


def replay_measured(arm: Arm, data: Measurements, *, segments: int = 40,
                    base_rotation=(0.0, 0.0, 0.0), base_translation=(0.0, 0.0, 0.0),
                    record: str | None = None, progress=None) -> MeasuredReplay:
    """Play ``data``'s commands through the statics and the twin (module docstring);
    ``progress(done, total)`` after each sample."""
    t0 = time.perf_counter()
    check_against(data, arm)
    pose = parameters(arm, data, ["base_pose"])
    statics = MeasurementModel(arm, data, pose).predict([*base_rotation, *base_translation])
    R, t = exp_so3(np.asarray(base_rotation, dtype=float)), np.asarray(base_translation, float)
    twins: dict[tuple, Twin] = {}  # one twin per load: payload and gravity
    twin_pos, twin_lines, settled = [], [], []
    for i in range(data.n_samples):
        m = 0.0 if data.payload is None else float(data.payload[i])
        key = (m, data.gravity_of(i))
        if key not in twins:
            loads = Loads(gravity=key[1], density=arm.density or data.density,
                          tip_mass=m, fluid_density=data.fluid_density)
            twins[key] = Twin(arm, TwinParams(n_segments=segments, loads=loads),
                              data.gamma[i])
        res = settle(twins[key], data.gamma[i])
        nodes = res.centerline @ R.T + t
        twin_lines.append(nodes)
        twin_pos.append(_interp_nodes(nodes, arm.length, data.Z, data.positions[i]))
        settled.append(bool(res.settled))
        if progress is not None:
            progress(i + 1, data.n_samples)
    twin_pos = np.array(twin_pos)

    def err(p):
        return np.linalg.norm(p - data.positions, axis=-1)

    path = None
    if record is not None:
        path = _record(record, arm, data, statics, twin_pos, twin_lines,
                       [*base_rotation, *base_translation])
    return MeasuredReplay(samples=data.samples, markers=data.markers,
                          statics_error=err(statics), twin_error=err(twin_pos),
                          settled=tuple(settled), model="statics" if data.loaded else "intrinsic",
                          segments=int(segments), recording=path,
                          time_s=time.perf_counter() - t0)


def _record(path, arm, data, statics, twin_pos, twin_lines, pose_values) -> str:
    """One SceneUpdate per sample on :data:`SCENE_TOPIC` (times: the samples' ``t``, else one
    second apart)."""
    Zc = np.linspace(0.0, arm.length, 41)
    dense = dataclasses.replace(data, Z=Zc, markers=tuple(map(str, range(len(Zc)))),
                                positions=np.zeros((data.n_samples, len(Zc), 3)))
    curves = MeasurementModel(arm, dense, parameters(arm, dense, ["base_pose"])).predict(
        pose_values)
    d = 2 * arm.outer_radius
    with Recorder(path) as rec:
        write_measured_mcap(data, recorder=rec)  # the measurements themselves, readable back
        rec.channel(SCENE_TOPIC, "foxglove.SceneUpdate")
        for i in range(data.n_samples):
            ns = int(round((data.t[i] - data.t[0]) * 1e9)) if data.t is not None else i * 10**9
            ok = data.observed[i]
            meas = [foxglove.sphere(p, d, (0.1, 0.8, 0.2, 1.0)) for p in data.positions[i, ok]]
            fin = np.all(np.isfinite(statics[i]), axis=-1)  # not: an unseen centreline point
            tw = [foxglove.sphere(p, 0.6 * d, (0.2, 0.4, 1.0, 1.0)) for p in twin_pos[i][fin]]
            st = [foxglove.sphere(p, 0.6 * d, (1.0, 0.5, 0.1, 1.0)) for p in statics[i][fin]]
            lines = [foxglove.line_strip(twin_lines[i], (0.2, 0.4, 1.0, 1.0), thickness=d / 4),
                     foxglove.line_strip(curves[i], (1.0, 0.5, 0.1, 1.0), thickness=d / 4)]
            ent = foxglove.scene_entity("measured", "world", ns, spheres=meas + tw + st,
                                        lines=lines, metadata={"sample": data.samples[i]})
            rec.write(SCENE_TOPIC, foxglove.scene_update([ent]), ns)
    return str(path)


__all__ = ["SCENE_TOPIC", "MeasuredReplay", "replay_measured"]

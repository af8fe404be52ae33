"""Record a twin run to MCAP: metadata, the MJCF model, and the channels of every step.

:class:`RunLogger` owns a :class:`~twin.record.writer.Recorder` and is driven by the sim loop
through its :meth:`RunLogger.on_step` hook (``settle(..., on_step=log.on_step)``, which
:func:`twin.sim.play_path` forwards). The layout (topics, metadata names, time base) is
documented in ``docs/formats.md``; in short:

* every step: ``/twin/activation`` (``gamma`` = ``data.ctrl``, the commanded activation, and
  the path parameter ``s``): the replay input;
* every ``record_every`` steps, and always at the start of each waypoint and at the end of the
  run: ``/twin/state`` (qpos, qvel, act, ctrl, time), ``/twin/segments``, ``/twin/centerline``,
  ``/twin/contacts``, ``/twin/scene`` (foxglove.SceneUpdate) and ``/tf``;
* at the start of each waypoint: ``/model/centerline`` (the intrinsic shape of its activation)
  and a ``/log`` line; at its end ``/twin/settle``; ``/statics/centerline`` when computed.

Log times are integer nanoseconds of simulated time, continuous across resets (a reset adds
the time reached so far as an offset), so topics never go back in time.
"""

from __future__ import annotations

import datetime as _dt
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import mujoco
import numpy as np

from twin.lie import frame_with_z, quat_to_matrix
from twin.model.kinematics import intrinsic_shape
from twin.record import foxglove as fg
from twin.record.layout import DEFAULT_DIRECTORY, DEFAULT_RECORD_EVERY
from twin.record.live import LiveRecorder
from twin.record.metadata import (
    FORMAT_VERSION,
    MODEL_ATTACHMENT,
    arm_to_dict,
    encode_metadata,
    params_to_dict,
    time_ns,
    time_unit,
    versions,
)
from twin.record.writer import DEFAULT_CHUNK_SIZE, Recorder
from twin.sim import Twin, active_contacts, summarize, to_mjcf
from twin.spec.obstacles import Obstacle, by_kind

PROFILE = "twin"
WORLD = "world"
_ARM_RGBA = (0.20, 0.55, 0.90, 1.0)
_GHOST_RGBA = (0.60, 0.60, 0.60, 0.45)
_TARGET_RGBA = (0.90, 0.15, 0.15, 1.0)
_OBJECT_RGBA = (0.35, 0.60, 0.35, 1.0)
_OBSTACLE_RGBA = (0.55, 0.50, 0.45, 0.6)


def default_recording_path(command: str, name: str, directory: str | Path = DEFAULT_DIRECTORY,
                           *, now: _dt.datetime | None = None) -> Path:
    """``recordings/<command>_<name>_<YYYYmmdd-HHMMSS>.mcap`` (local time; unique: a counter
    is appended when the name is taken). The name is taken by creating the file (``O_EXCL``),
    so two runs started in the same second never pick the same one; the recorder opened next
    writes its header into it at once."""
    stamp = (now or _dt.datetime.now()).strftime("%Y%m%d-%H%M%S")
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in name) or "run"
    base = Path(directory) / f"{command}_{safe}_{stamp}"
    base.parent.mkdir(parents=True, exist_ok=True)
    path, i = base.with_suffix(".mcap"), 1
    while True:
        try:
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return path
        except FileExistsError:
            path, i = Path(f"{base}_{i}.mcap"), i + 1


# ------------------------------------------------------------------------------------------
# message builders (plain dicts in the twin.* and foxglove.* schemas)


def _points(x: np.ndarray) -> list[dict[str, float]]:
    return [{"x": a, "y": b, "z": c} for a, b, c in np.asarray(x, dtype=float).tolist()]


def centerline_message(points: np.ndarray) -> dict[str, Any]:
    """twin.Centerline of ``points (n, 3)``, base to tip, in the world frame."""
    return {"frame_id": WORLD, "points": _points(points)}


def _halfspace_slab(ob, reach: float) -> dict[str, list]:
    """A half-space drawn as a thin slab just inside its surface, ``2 reach`` across."""
    n = np.asarray(ob.normal, dtype=float)
    n = n / np.linalg.norm(n)
    thick = 0.01 * reach
    centre = np.asarray(ob.point, dtype=float) - 0.5 * thick * n
    return {"cubes": [fg.cube(centre, (2 * reach, 2 * reach, thick), _OBSTACLE_RGBA,
                              _quat_z_to(n))]}


def _capsule_primitives(ob, position, quat, rgba) -> dict[str, list]:
    """A capsule as foxglove draws one (:func:`twin.record.foxglove.capsule`: a cylinder and
    two end spheres), centred at ``position`` with its axis along ``quat``'s ``z``."""
    c = fg.capsule(position, quat, ob.radius, ob.length / 2, rgba)
    return {"cylinders": [c.cylinder], "spheres": list(c.spheres)}


def _mat_quat(R) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


#: Each obstacle kind's scene primitives (:func:`twin.spec.obstacles.by_kind`); infinite
#: cylinders and half-spaces are drawn finite (``reach``: a length beyond the arm's reach).
_OBSTACLE_PRIMITIVES = {
    "sphere": lambda ob, reach: {"spheres": [fg.sphere(ob.center, 2 * ob.radius,
                                                       _OBSTACLE_RGBA)]},
    "cylinder": lambda ob, reach: {"cylinders": [fg.cylinder(
        ob.center, _quat_z_to(ob.axis), 2 * ob.radius,
        ob.length if ob.length is not None else 2 * reach, _OBSTACLE_RGBA)]},
    "box": lambda ob, reach: {"cubes": [fg.cube(ob.center, [2 * h for h in ob.half_sizes],
                                                _OBSTACLE_RGBA, _mat_quat(ob.rotation))]},
    "halfspace": _halfspace_slab,
    "capsule": lambda ob, reach: _capsule_primitives(ob, ob.center, _quat_z_to(ob.axis),
                                                     _OBSTACLE_RGBA),
}


def _obstacle_primitives(ob: Obstacle, reach: float) -> dict[str, list]:
    """Scene primitives of one obstacle (:data:`_OBSTACLE_PRIMITIVES`)."""
    return by_kind(_OBSTACLE_PRIMITIVES, ob, "twin.record.run_log")(ob, reach)


def _axis_quat(q, axis) -> list:
    """The geom frame of a free object whose body has orientation ``q``: the body's rotation
    times the frame taking ``z`` onto the shape's ``axis``."""
    return _mat_quat(quat_to_matrix(np.asarray(q)) @ frame_with_z(np.asarray(axis))).tolist()


#: Each free object kind's scene primitives at the body's position ``x`` and orientation ``q``.
_OBJECT_PRIMITIVES = {
    "sphere": lambda sh, x, q: {"spheres": [fg.sphere(x, 2 * sh.radius, _OBJECT_RGBA)]},
    "box": lambda sh, x, q: {"cubes": [fg.cube(x, [2 * h for h in sh.half_sizes],
                                               _OBJECT_RGBA, q)]},
    "cylinder": lambda sh, x, q: {"cylinders": [fg.cylinder(
        x, _axis_quat(q, sh.axis), 2 * sh.radius, float(sh.length), _OBJECT_RGBA)]},
    "capsule": lambda sh, x, q: _capsule_primitives(sh, x, _axis_quat(q, sh.axis),
                                                    _OBJECT_RGBA),
}


def _quat_z_to(axis: Sequence[float]) -> np.ndarray:
    """(w, x, y, z) of the smallest rotation taking +z onto ``axis``."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    q = np.zeros(4)
    mujoco.mju_quatZ2Vec(q, a)
    return q


def _arm_primitives(nodes: np.ndarray, centres: np.ndarray, quats: np.ndarray,
                    halves: np.ndarray, radius: float) -> dict[str, list]:
    """The arm as a capsule chain: one cylinder per segment (``foxglove.capsule`` without its
    end spheres) and one sphere per node, shared by neighbouring segments (a capsule chain
    drawn with ``N + 1`` spheres instead of ``2 N``). Built from arrays directly: this runs at
    the recording rate."""
    color = dict(zip("rgba", _ARM_RGBA, strict=True))
    d = 2.0 * float(radius)
    one = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    cylinders = [
        {"pose": {"position": {"x": c[0], "y": c[1], "z": c[2]},
                  "orientation": {"x": q[1], "y": q[2], "z": q[3], "w": q[0]}},
         "size": {"x": d, "y": d, "z": 2.0 * h}, "bottom_scale": 1.0, "top_scale": 1.0,
         "color": color}
        for c, q, h in zip(centres.tolist(), quats.tolist(), halves.tolist(), strict=True)]
    spheres = [{"pose": {"position": {"x": p[0], "y": p[1], "z": p[2]}, "orientation": one},
                "size": {"x": d, "y": d, "z": d}, "color": color} for p in nodes.tolist()]
    return {"cylinders": cylinders, "spheres": spheres}


# ------------------------------------------------------------------------------------------
# the logger


class RunLogger:
    """Record one run of a :class:`~twin.sim.Twin` to an MCAP file.

    Use as a context manager around the run; pass :meth:`on_step` to ``settle``/``play_path``.
    Leaving the block normally or by an exception (``TwinUnstable``, ``KeyboardInterrupt``,
    ...) writes a ``twin.outcome`` metadata record and finishes the file; an exception is also
    logged on ``/log`` (by the Recorder) and still propagates.

    Args:
        target: file path or binary stream.
        twin: the twin that will run (its model is attached as MJCF).
        record_every: full state and visualisation every this many steps (>= 1).
        command: the ``twin`` subcommand (for the ``twin.run`` metadata).
        target_point: ``(3,)`` goal drawn in the scene (or None).
        compression: "zstd", "lz4", "none" or None (best available).
        chunk_size: bytes per MCAP chunk (a killed run loses at most the chunk in progress).
        live: a :class:`~twin.record.live.LiveServer`: every message is also streamed to it.
    """

    def __init__(self, target: str | Path | IO[bytes], twin: Twin, *,
                 record_every: int = DEFAULT_RECORD_EVERY, command: str = "",
                 target_point: Sequence[float] | None = None,
                 compression: str | None = None,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, live=None) -> None:
        if not (isinstance(record_every, int | np.integer) and record_every >= 1):
            raise ValueError(f"record_every must be an integer >= 1, got {record_every!r}")
        if isinstance(target, str | Path):
            Path(target).parent.mkdir(parents=True, exist_ok=True)
        kw = dict(compression=compression, profile=PROFILE, chunk_size=chunk_size)
        # live: a twin.record.live.LiveServer that also gets every message (watch it run)
        self.recorder = Recorder(target, **kw) if live is None else LiveRecorder(target, live,
                                                                                 **kw)
        self.path = self.recorder.path
        self.twin = twin
        self.record_every = int(record_every)
        self.command = command
        self._target_point = None if target_point is None else np.asarray(target_point, float)
        self._s_values: list[float] | None = None
        self._waypoint = -1
        self._s = 1.0
        self._offset = 0.0  # simulated time before the last reset (s)
        self._last_time = 0.0
        self._global_step = 0
        self._last_sample_step = -1
        self._resets: list[dict[str, Any]] = []
        self._warm = False  # the resets ask for the static warm start (expect_warm_start)
        self._corrected = False  # the resets are defect-corrected (expect_defect_correction)
        self._ends: list[dict[str, Any]] = []  # per waypoint: end time, step, max |qvel|
        self._end: dict[str, Any] | None = None
        self._failure: str | None = None
        self._obstacle_prims: dict[str, list] | None = None
        self._ghost: dict[str, Any] | None = None
        n = twin.n_segments
        self._Z = np.linspace(0.0, twin.arm.length, n + 1)
        self._reach = 3.0 * twin.arm.length
        self.recorder.add_metadata("twin.run", {"command": command, "format": FORMAT_VERSION,
                                                "record_every": str(self.record_every)})
        self.recorder.add_metadata("twin.versions", versions())

    # lifecycle -----------------------------------------------------------------------------

    def __enter__(self) -> RunLogger:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if not self.recorder.finished:
            try:
                self._finish_waypoint()
                failed = exc is not None or self._failure is not None
                # Ctrl-C or SIGTERM (the CLI raises a KeyboardInterrupt for both): the run was
                # stopped, not broken, and what was logged up to then is valid
                stopped = isinstance(exc, KeyboardInterrupt)
                outcome = {"status": "interrupted" if stopped else "failed" if failed
                           else "completed",
                           "steps": str(self._global_step),
                           "end_time_ns": str(self._end["time_ns"] if self._end else 0)}
                if exc is not None:
                    outcome["reason"] = f"{type(exc).__name__}: {exc}" if str(exc) else \
                        type(exc).__name__
                elif self._failure is not None:
                    outcome["reason"] = self._failure
                self.recorder.add_metadata("twin.outcome", outcome)
            except Exception as e:  # never hide the run's own exception
                if exc is None:
                    raise
                exc.add_note(f"twin.record: could not write the outcome: {e}")
        self.recorder.__exit__(exc_type, exc, tb)

    # description ---------------------------------------------------------------------------

    def describe(self, *, build_gamma, scenario: Any = None, solver: Mapping | None = None,
                 settle_options: Mapping | None = None) -> None:
        """Metadata records (arm, scenario, solver, twin parameters, settle options) and the
        MJCF model as an attachment. ``build_gamma``: the activation the twin was built at."""
        tw, rec = self.twin, self.recorder
        rec.add_metadata("twin.arm", {"name": tw.arm.name,
                                      "json": encode_metadata(arm_to_dict(tw.arm))})
        rec.add_metadata("twin.time", time_unit(tw.arm, tw.params))
        if scenario is not None:
            rec.add_metadata("twin.scenario", {
                "name": scenario.name, "source": str(scenario.path or ""),
                "json": encode_metadata(scenario.raw)})
        if solver is not None:
            rec.add_metadata("twin.solver", {
                "seed": str(solver.get("seed", "")), "method": str(solver.get("method", "")),
                "json": encode_metadata(solver)})
        rec.add_metadata("twin.params", {
            "json": encode_metadata(params_to_dict(tw.params)),
            "build_gamma": encode_metadata(np.asarray(build_gamma, dtype=float)),
            "representation": tw.representation, "n_segments": str(tw.n_segments),
            "timestep": repr(tw.timestep),
            "settle_json": encode_metadata(dict(settle_options or {}))})
        if getattr(tw, "host_options", ()):  # the host's values and the twin's, both kept
            rec.add_metadata("twin.host_options", {
                o.name: encode_metadata({"host": o.host, "twin": o.twin, "why": o.why})
                for o in tw.host_options})
        rec.add_attachment(MODEL_ATTACHMENT, to_mjcf(tw.spec).encode(), "application/xml")

    def fail(self, reason: str) -> None:
        """Mark the run failed (an error the caller handled, e.g. ``TwinUnstable``): logs
        ``reason`` as an ERROR and records it in ``twin.outcome``."""
        self._failure = reason
        t = self._end["time_ns"] if self._end else 0
        self.recorder.log("error", f"run stopped: {reason}", t)

    def expect_path(self, s_values: Sequence[float]) -> None:
        """Path parameters of the waypoints to come (one per ``settle``)."""
        self._s_values = [float(s) for s in s_values]

    def expect_warm_start(self, warm: bool = True) -> None:
        """The resets to come ask ``settle`` for the static warm start
        (``settle(warm_start=True)``, :func:`twin.sim.run.reset_twin`): recorded as ``"warm":
        true`` in their ``twin.resets`` record, so that the replay repeats it."""
        self._warm = bool(warm)

    def expect_defect_correction(self, on: bool = True) -> None:
        """The resets to come are :func:`twin.sim.defect.corrected_reset` (``twin simulate``
        with ``[twin] defect_correction``): recorded as ``"defect_correction": true`` in their
        ``twin.resets`` record, so that the replay rebuilds the corrected rest."""
        self._corrected = bool(on)

    # time ----------------------------------------------------------------------------------

    def time_ns(self) -> int:
        """Log time of the twin's current state (ns, continuous across resets)."""
        return time_ns(self._offset + self.twin.time)

    # hook ----------------------------------------------------------------------------------

    def on_step(self, twin: Twin, k: int) -> None:
        """``settle``'s hook: ``k = 0`` when a waypoint's activation is applied, else the step."""
        d = twin.data
        if k == 0:
            self._start_waypoint(twin)
        else:
            self._global_step += 1
        self._last_time = twin.time
        t = self.time_ns()
        self._end = {"time_ns": t, "step": self._global_step,
                     "max_velocity": float(np.max(np.abs(d.qvel), initial=0.0)),
                     "kinetic_energy": float(d.energy[1])}
        self.recorder.write_plain("/twin/activation", {"gamma": twin.ctrl.tolist(), "s": self._s},
                                  t)
        if k == 0:  # settle has just reset or applied a control: the kinematics are current
            self.sample(forward=False)
        elif self._global_step % self.record_every == 0:
            self.sample()

    def _start_waypoint(self, twin: Twin) -> None:
        self._finish_waypoint()
        if twin.steps == 0:  # reset (or a fresh twin): data.time restarted; replay resets here
            self._offset += self._last_time
            self._last_time = 0.0
            reset = {"log_time_ns": self.time_ns(), "gamma": twin.ctrl.tolist()}
            if self._warm:  # additive: a record without it is a cold reset (older recordings)
                reset["warm"] = True
            if self._corrected:  # additive, like "warm"
                reset["defect_correction"] = True
            self._resets.append(reset)
            self.recorder.add_metadata("twin.resets",
                                       {str(len(self._resets) - 1): encode_metadata(reset)})
        self._waypoint += 1
        if self._s_values is not None and self._waypoint < len(self._s_values):
            self._s = self._s_values[self._waypoint]
        t = self.time_ns()
        gamma = twin.ctrl.copy()
        shape = intrinsic_shape(twin.arm, gamma, self._Z)
        self.recorder.write_plain("/model/centerline", centerline_message(shape.r), t)
        self._ghost = fg.line_strip(shape.r.tolist(), _GHOST_RGBA,
                                    thickness=0.25 * twin.arm.outer_radius)
        self.log("info", f"waypoint {self._waypoint}: s = {self._s:.6g}, gamma = "
                 f"{np.array2string(gamma, precision=6, separator=', ')}")

    def _finish_waypoint(self) -> None:
        """Remember where the current waypoint ended (the last state the hook saw)."""
        if 0 <= self._waypoint and len(self._ends) <= self._waypoint and self._end is not None:
            self._ends.append(self._end)

    # content -------------------------------------------------------------------------------

    def log(self, level: str | int, text: str) -> None:
        self.recorder.log(level, text, self.time_ns())

    def sample(self, *, forward: bool = True) -> None:
        """Write the full state and the visual channels of the current step.

        ``forward``: recompute the kinematics and contacts first (``mj_forward``): after
        ``mj_step`` they are those of the state before the step. This does not change the
        state, so a recorded run equals an unrecorded one (tested)."""
        self._last_sample_step = self._global_step
        tw, d, rec = self.twin, self.twin.data, self.recorder
        if forward:
            tw.forward()
        t = self.time_ns()
        rec.write("/twin/state", {"time": float(d.time), "qpos": d.qpos.tolist(),
                                        "qvel": d.qvel.tolist(), "act": d.act.tolist(),
                                        "ctrl": d.ctrl.tolist()}, t)
        pos, quat = tw.segment_poses()
        rec.write("/twin/segments", {"frame_id": WORLD, "segments": [
            {"name": f"seg{i}", "position": {"x": p[0], "y": p[1], "z": p[2]},
             "quaternion": {"w": q[0], "x": q[1], "y": q[2], "z": q[3]}}
            for i, (p, q) in enumerate(zip(pos.tolist(), quat.tolist(), strict=True))]}, t)
        nodes = tw.node_positions()
        rec.write("/twin/centerline", centerline_message(nodes), t)
        rec.write("/twin/contacts", contacts_message(tw), t)
        self._scene(t, pos, quat, nodes)

    def _scene(self, t: int, pos: np.ndarray, quat: np.ndarray, nodes: np.ndarray) -> None:
        tw = self.twin
        halves = tw.rest.lengths / 2
        # capsule centre: the body origin plus half a chord along the body's z axis
        ez = quat_to_matrix(quat.T)[:, :, 2]
        centres = pos + halves[:, None] * ez
        if not (np.all(np.isfinite(centres)) and np.all(np.isfinite(quat))):
            return  # Foxglove cannot draw it; /twin/state still holds the numbers
        entities = [fg.scene_entity("arm", WORLD, t, **_arm_primitives(
            nodes, centres, quat, halves, tw.arm.outer_radius))]
        # every update carries the whole scene, so a player that seeks shows all of it
        if self._ghost is not None:
            entities.append(fg.scene_entity("intrinsic", WORLD, t, lines=[self._ghost]))
        if self._target_point is not None:
            entities.append(fg.scene_entity("target", WORLD, t, spheres=[fg.sphere(
                self._target_point, 0.5 * tw.arm.outer_radius, _TARGET_RGBA)]))
        if self._obstacle_prims is None:
            self._obstacle_prims = {}
            for ob in tw.params.obstacles:
                for key, items in _obstacle_primitives(ob, self._reach).items():
                    self._obstacle_prims.setdefault(key, []).extend(items)
        if self._obstacle_prims:
            entities.append(fg.scene_entity("obstacles", WORLD, t, **self._obstacle_prims))
        if tw.params.objects:
            entities.append(fg.scene_entity("objects", WORLD, t, **_object_primitives(tw)))
        self.recorder.write_plain("/twin/scene", fg.scene_update(entities), t)
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, tw.tip_frame().ravel())
        self.recorder.write_plain("/tf", fg.frame_transforms([
            fg.frame_transform(t, WORLD, "base", (0.0, 0.0, 0.0), fg.IDENTITY_WXYZ),
            fg.frame_transform(t, WORLD, "tip", nodes[-1], q)]), t)

    def settle_results(self, results: Sequence[Any]) -> None:
        """``/twin/settle`` and a ``/log`` line per waypoint from the ``SettleResult``s of the
        run (written at each waypoint's end time), and the final state if not yet sampled."""
        self.sample_final()
        self._finish_waypoint()
        for i, res in enumerate(results):
            end = self._ends[i] if i < len(self._ends) else self._ends[-1]
            msg = {"step": end["step"], "kinetic_energy": res.kinetic_energy,
                   "max_velocity": end["max_velocity"], "settled": bool(res.settled)}
            self.recorder.write_plain("/twin/settle", msg, end["time_ns"])
            state = "settled" if res.settled else "NOT settled"
            level = "info" if res.settled else "warning"
            self.recorder.log(level, f"waypoint {i}: {state} after {res.steps} steps, tip "
                              f"{np.array2string(res.tip, precision=6, separator=', ')}",
                              end["time_ns"])

    def sample_final(self) -> None:
        """Sample the current state unless this step was already sampled."""
        if self._last_sample_step != self._global_step:
            self.sample()

    def statics(self, centerline: np.ndarray) -> None:
        """``/statics/centerline``: the loaded Kirchhoff rod's centerline ``(n, 3)``."""
        self.recorder.write_plain("/statics/centerline", centerline_message(centerline),
                            self.time_ns())

    def summary(self, name: str, values: Mapping[str, Any]) -> None:
        """A metadata record of results (values JSON-encoded unless already strings)."""
        self.recorder.add_metadata(name, {k: v if isinstance(v, str) else encode_metadata(v)
                                          for k, v in values.items()})


def _object_primitives(twin: Twin) -> dict[str, list]:
    """The free objects at their current poses (world): cubes, spheres, cylinders."""
    from twin.sim.objects import object_state

    st = object_state(twin)
    out: dict[str, list] = {}
    for ob, x, q in zip(twin.params.objects, st.position.tolist(), st.quat.tolist(),
                        strict=True):
        prims = by_kind(_OBJECT_PRIMITIVES, ob.shape, "twin.record.run_log (objects)")
        for key, items in prims(ob.shape, x, q).items():
            out.setdefault(key, []).extend(items)
    return out


def contacts_message(twin: Twin) -> dict[str, Any]:
    """twin.Contacts of the twin's current ``data``: the arm/obstacle contacts of
    :func:`twin.sim.active_contacts` with position, normal, penetration, force."""
    contacts = active_contacts(twin.model, twin.data)
    summary = summarize(contacts)

    def vec(v):
        return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}

    return {"count": summary.count, "max_penetration": summary.max_penetration,
            "max_normal_force": summary.max_normal_force,
            "contacts": [{"position": vec(c.position), "normal": vec(c.normal),
                          "penetration": c.penetration, "normal_force": c.normal_force,
                          "geom1": c.geom1, "geom2": c.geom2} for c in contacts]}


__all__ = ["RunLogger", "centerline_message", "contacts_message",
           "default_recording_path"]

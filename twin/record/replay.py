"""Read twin run recordings back and verify them by re-running
(:mod:`twin.record.inspect` summarises them, :mod:`twin.record.export` writes CSV).

:func:`load_run` opens a recording written by :class:`twin.record.run_log.RunLogger` and
rebuilds the arm and the twin parameters from its metadata. :func:`replay` rebuilds the twin,
re-runs it from the logged inputs (the ``/twin/activation`` written after every step: the
control of the next step) and compares every logged ``/twin/state`` with the re-run.

Verification: with the same versions of twin, MuJoCo and numpy as the recording (metadata
``twin.versions``), MuJoCo's stepping is deterministic and the re-run must reproduce every
logged ``qpos``, ``qvel`` and ``act`` bit for bit (the recorder writes floats with ``repr``,
which round-trips exactly). With other versions the states must agree to
:data:`CROSS_VERSION_TOLERANCE` relative to ``max(1, |state|)``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from twin.errors import SimError, SpecError
from twin.record.errors import CorruptRecording, EmptyRecording, RecordingError
from twin.record.metadata import MODEL_ATTACHMENT, params_from_dict, time_ns, versions
from twin.record.reader import Recording, Source, open_recording
from twin.sim import Twin, TwinParams, to_mjcf
from twin.sim.defect import corrected_reset
from twin.sim.run import reset_twin
from twin.spec.arm import Arm, arm_from_dict

#: Relative state tolerance of a replay under other versions of twin, MuJoCo or numpy.
CROSS_VERSION_TOLERANCE = 1e-6
_VERSION_KEYS = ("twin", "mujoco", "numpy")


class NotARunRecording(RecordingError):
    """An MCAP file without the metadata of a twin run (``twin.arm``, ``twin.params``)."""


@dataclass(frozen=True)
class RunRecording:
    """A twin run recording: the file, and the specs rebuilt from its metadata."""

    recording: Recording
    arm: Arm
    params: TwinParams
    build_gamma: np.ndarray  # (n_gamma,) activation the twin was built at
    versions: dict[str, str]
    record_every: int
    command: str
    resets: tuple[tuple[int, np.ndarray], ...]  # (log_time_ns, gamma)
    outcome: dict[str, str] = field(default_factory=dict)
    #: per reset: whether it asked for the static warm start (``"warm"`` in ``twin.resets``;
    #: absent in older recordings: cold)
    warm: tuple[bool, ...] = ()
    #: per reset: whether it was defect-corrected (``"defect_correction"`` in ``twin.resets``;
    #: :func:`twin.sim.defect.corrected_reset`)
    corrected: tuple[bool, ...] = ()

    @property
    def path(self) -> str:
        return self.recording.path

    @property
    def complete(self) -> bool:
        return self.recording.complete

    def same_versions(self) -> bool:
        now = versions()
        # a recording without "kernels" predates the numpy backend: it ran the native kernels
        return (all(self.versions.get(k) == now[k] for k in _VERSION_KEYS)
                and self.versions.get("kernels", "native") == now["kernels"])

    def build_twin(self) -> Twin:
        return Twin(self.arm, self.params, self.build_gamma)


def load_run(source: Source | Recording) -> RunRecording:
    """Open a run recording (path, bytes, stream or an opened :class:`Recording`).

    Raises:
        RecordingError: not an MCAP file, corrupt, or (`NotARunRecording`) lacking the run's
            metadata. A truncated file warns (`RecordingWarning`) and loads what was saved.
    """
    rec = source if isinstance(source, Recording) else open_recording(source)
    md = rec.metadata
    missing = [n for n in ("twin.arm", "twin.params") if n not in md]
    if missing and not rec.complete:  # cut before describe(): say so, not "not a twin run"
        cut = (rec.problem or "truncated").removeprefix(f"{rec.path}: ")
        raise EmptyRecording(f"{rec.path}: nothing recoverable: the file was cut before the "
                             f"run's metadata ({', '.join(missing)}) was saved ({cut})")
    if missing:
        raise NotARunRecording(f"{rec.path}: not a twin run recording (no {', '.join(missing)} "
                               "metadata)")
    try:
        arm = arm_from_dict(json.loads(md["twin.arm"]["json"]))
        p = md["twin.params"]
        params = params_from_dict(json.loads(p["json"]))
        build_gamma = np.asarray(json.loads(p["build_gamma"]), dtype=float)
        records = sorted((json.loads(v) for v in md.get("twin.resets", {}).values()),
                         key=lambda r: r["log_time_ns"])
        resets = tuple((int(r["log_time_ns"]), np.asarray(r["gamma"], dtype=float))
                       for r in records)
        warm = tuple(bool(r.get("warm", False)) for r in records)
        corrected = tuple(bool(r.get("defect_correction", False)) for r in records)
        record_every = int(md.get("twin.run", {}).get("record_every", "1"))
    except (KeyError, ValueError, TypeError, SpecError, SimError) as e:
        raise CorruptRecording(f"{rec.path}: cannot rebuild the run from its metadata: "
                               f"{type(e).__name__}: {e}") from None
    return RunRecording(recording=rec, arm=arm, params=params, build_gamma=build_gamma,
                        versions=dict(md.get("twin.versions", {})), record_every=record_every,
                        command=md.get("twin.run", {}).get("command", ""), resets=resets,
                        outcome=dict(md.get("twin.outcome", {})), warm=warm,
                        corrected=corrected)


def check_recoverable(run: RunRecording) -> None:
    """Raise :class:`~twin.record.errors.EmptyRecording` if the recording holds no messages
    (e.g. a run killed before its first chunk was written): there is nothing to inspect,
    replay or export, and reporting success on it would be a lie."""
    if run.recording.message_count == 0:
        what = "no messages were saved before the cut" if not run.complete else \
            "the recording holds no messages"
        raise EmptyRecording(f"{run.path}: nothing recoverable: {what}")


def topic_messages(rec: Recording, topic: str) -> list[tuple[int, Any]]:
    """(log_time_ns, message) of one topic, sorted by time (stable: file order within a time)."""
    if topic not in rec.channels:
        return []
    msgs = [(m.log_time_ns, m.data) for m in rec.messages([topic])]
    msgs.sort(key=lambda m: m[0])
    return msgs


# ------------------------------------------------------------------------------------------
# replay


@dataclass(frozen=True)
class ReplayResult:
    """Outcome of :func:`replay`.

    Attributes:
        verified: every compared state matched (bitwise, or within ``tolerance``).
        max_state_error: largest ``|replayed - logged|`` over ``qpos``, ``qvel``, ``act``.
        max_relative_error: the same divided by ``max(1, |logged state|)``.
        bitwise: whether a bitwise match was required (same versions).
        tolerance: the relative tolerance applied (0 when bitwise).
        states_compared, steps: logged states compared, steps re-run.
        model_matches_attachment: the rebuilt model's MJCF equals the attached one.
        complete: the recording was complete (not truncated).
        message: why it is not verified (empty when verified).
    """

    verified: bool
    max_state_error: float
    max_relative_error: float
    bitwise: bool
    tolerance: float
    states_compared: int
    steps: int
    model_matches_attachment: bool | None
    complete: bool
    message: str = ""

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def restore_state(twin: Twin, st: dict) -> None:
    """Set ``twin`` to a logged ``/twin/state`` message ``st`` (docs/formats.md): its controls
    (and activations), the rest configuration they drive, then ``qpos``, ``qvel`` and the
    derived quantities (``mj_forward``)."""
    twin.data.ctrl[:] = st["ctrl"]
    if twin.model.na:
        twin.data.act[:] = st["act"]
    twin.sync()
    twin.data.qpos[:] = st["qpos"]
    twin.data.qvel[:] = st["qvel"]
    twin.forward()


def _state_error(twin: Twin, st: dict) -> tuple[float, float, bool]:
    d = twin.data
    err, scale, exact = 0.0, 1.0, True
    for name, now in (("qpos", d.qpos), ("qvel", d.qvel), ("act", d.act)):
        logged = st.get(name)
        if logged is None or any(v is None for v in logged):
            return np.inf, np.inf, False
        a = np.asarray(logged, dtype=float)
        if a.shape != now.shape:
            return np.inf, np.inf, False
        if a.size:
            exact = exact and a.tobytes() == np.ascontiguousarray(now).tobytes()
            err = max(err, float(np.max(np.abs(now - a))))
            scale = max(scale, float(np.max(np.abs(a))))
    return err, err / scale, exact


def replay(run: RunRecording | Source, *, tolerance: float | None = None) -> ReplayResult:
    """Re-run a recorded run from its logged inputs and compare it with its logged states.

    ``tolerance`` (relative) overrides the default: bitwise under the recording's versions,
    :data:`CROSS_VERSION_TOLERANCE` otherwise.
    """
    run = run if isinstance(run, RunRecording) else load_run(run)
    bitwise = tolerance is None and run.same_versions()
    tol = 0.0 if bitwise else (CROSS_VERSION_TOLERANCE if tolerance is None else float(tolerance))
    check_recoverable(run)
    rec = run.recording
    acts = topic_messages(rec, "/twin/activation")
    states = topic_messages(rec, "/twin/state")
    if not states:
        raise CorruptRecording(f"{rec.path}: no /twin/state messages to compare")
    twin = run.build_twin()
    attached = next((a for a in rec.attachments if a.name == MODEL_ATTACHMENT), None)
    matches = None if attached is None else attached.data.decode() == to_mjcf(twin.spec)
    n = len(run.resets)
    resets = [(t, g, w, c) for (t, g), w, c in zip(run.resets, run.warm or (False,) * n,
                                                   run.corrected or (False,) * n, strict=True)]
    resets = resets or [(states[0][0],
                         np.asarray(states[0][1]["ctrl"], float)[twin.ctrl_index], False, False)]
    offset, p, steps, compared = 0.0, 0, 0, 0
    max_err = max_rel = 0.0
    ok, message = True, ""

    def now_ns() -> int:
        return time_ns(offset + twin.time)

    def advance_to(t: int) -> None:
        nonlocal p, steps
        while now_ns() < t:
            while p + 1 < len(acts) and acts[p + 1][0] <= now_ns():
                p += 1
            if not acts or acts[p][0] > now_ns():
                raise CorruptRecording(f"{rec.path}: no /twin/activation at or before "
                                       f"{now_ns()} ns")
            twin.ctrl[:] = acts[p][1]["gamma"]
            twin.step()
            steps += 1
            if steps > len(acts):
                raise CorruptRecording(f"{rec.path}: the states need more steps than the "
                                       f"{len(acts)} logged inputs")

    try:
        for t, st in states:
            while resets and resets[0][0] <= t:
                advance_to(resets[0][0])
                offset += twin.time
                _, gamma, warm, corrected = resets.pop(0)
                if corrected:  # as simulate did: the same correction from the same statics
                    try:
                        corrected_reset(twin, gamma)
                    except ValueError as e:
                        raise SimError(f"the defect correction: {e}") from None
                else:
                    reset_twin(twin, gamma, warm_start=warm)  # as settle did (deterministic)
            advance_to(t)
            if now_ns() != t:
                ok = False
                message = f"replayed time {now_ns()} ns does not reach the logged state at {t} ns"
                break
            err, rel, exact = _state_error(twin, st)
            compared += 1
            max_err, max_rel = max(max_err, err), max(max_rel, rel)
            good = exact if bitwise else rel <= tol
            if not good and ok:
                ok = False
                message = (f"state at {t} ns differs from the replay by {err:.3g} "
                           f"({'not bitwise' if bitwise else f'relative {rel:.3g} > {tol:g}'})")
    except SimError as e:
        ok, message = False, f"replay stopped: {e}"
    return ReplayResult(verified=bool(ok and compared > 0), max_state_error=max_err,
                        max_relative_error=max_rel, bitwise=bitwise, tolerance=tol,
                        states_compared=compared, steps=steps, model_matches_attachment=matches,
                        complete=run.complete, message=message)


__all__ = ["CROSS_VERSION_TOLERANCE", "NotARunRecording", "ReplayResult", "RunRecording",
           "check_recoverable", "load_run", "replay", "restore_state", "topic_messages"]

"""Fixed-activation segments of many runs through MuJoCo's own batch machinery (issue 16 item 6).

:func:`rollout_segments` advances ``B`` twins (one per activation, each its own model: the rest
configuration differs) by ``nstep`` steps at constant activation with ``mujoco.rollout``: the
steps run in MuJoCo's thread pool with the GIL released and no Python between them. The result
is bitwise the serial loop's (``twin.reset(g)``, then ``twin.step()`` ``nstep`` times; tested),
because the inputs are the same: the full physics state after the reset, the controls and the
applied forces (tip loads, buoyancy) as constant per-step inputs, and the solver's warm start.

Only for segments over which the twin's rest does not change: without activation dynamics
(``Twin.step`` writes a new rest configuration whenever the effective activation changes,
which a rollout cannot). The per-step instability checks of ``Twin.step`` are replaced by a
check of the returned states (finite, time advancing by one timestep per step: MuJoCo resets
a state it cannot integrate); a run that fails it raises as the serial loop would, on re-run.

Measured (docs/benchmarks.md "Twin rows, second pass"): at ``N = 40`` the steps themselves are
~95% of a serial settle, so the rollout gains only the Python work between steps; a settle
through it would also re-evaluate each step's kinematics and energy for the settle test and
overshoot the settle step by its chunk, so :func:`twin.sim.run.settle_batch` keeps its
threaded serial loop.
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import rollout

from twin.sim.errors import TwinUnstable
from twin.sim.twin import Twin

#: The rollout's state (qpos, qvel, act, time, ...) and its constant per-step inputs.
STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
CONTROL_SPEC = (mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED
                | mujoco.mjtState.mjSTATE_XFRC_APPLIED)


def _get(model, data, spec) -> np.ndarray:
    out = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, out, spec)
    return out


def rollout_segments(twin: Twin, gammas, nstep: int, *, nthread: int = 2,
                     set_const: bool = True) -> np.ndarray:
    """States ``(B, nstep, nstate)`` (``mjSTATE_FULLPHYSICS``, :func:`state_parts` splits
    them) of ``B = len(gammas)`` runs, each from rest in the intrinsic shape of its activation
    (``Twin.reset``, ``set_const`` as there) and stepped ``nstep`` times at it, on ``nthread``
    threads of ``mujoco.rollout``. ``twin`` itself is not stepped.

    Raises:
        ValueError: a twin with activation dynamics (its rest changes during a segment).
        TwinUnstable: a run whose state stopped being finite or was reset by MuJoCo.
    """
    G = np.asarray(gammas, dtype=float)
    if G.ndim != 2 or G.shape[1] != twin.n_gamma:
        raise ValueError(f"gammas must have shape (B, {twin.n_gamma}), got {G.shape}")
    if not (isinstance(nstep, (int, np.integer)) and nstep >= 1):
        raise ValueError(f"nstep must be an integer >= 1, got {nstep!r}")
    if not (isinstance(nthread, (int, np.integer)) and nthread >= 1):
        raise ValueError(f"nthread must be an integer >= 1, got {nthread!r}")
    if twin.has_activation_dynamics:
        raise ValueError("rollout_segments needs a twin without activation dynamics (its rest "
                         "configuration would change during the segment)")
    clones, models = [], []
    for g in G:
        c = twin.clone()
        c.reset(g, set_const=set_const)
        clones.append(c)
        models.append(c.model)
    init = np.stack([_get(c.model, c.data, STATE_SPEC) for c in clones])
    ctrl = np.stack([_get(c.model, c.data, CONTROL_SPEC) for c in clones])[:, None, :]
    warm = np.stack([c.data.qacc_warmstart.copy() for c in clones])
    datas = [mujoco.MjData(models[0]) for _ in range(min(int(nthread), len(G)))]
    state, _ = rollout.rollout(models, datas, init, ctrl, control_spec=int(CONTROL_SPEC),
                               nstep=int(nstep), initial_warmstart=warm)
    _check(twin, state, init)
    return state


def state_parts(twin: Twin, state: np.ndarray) -> dict[str, np.ndarray]:
    """``time``, ``qpos``, ``qvel``, ``act`` of states ``(..., nstate)`` of
    :func:`rollout_segments`."""
    m = twin.model
    sizes = {"time": 1, "qpos": m.nq, "qvel": m.nv, "act": m.na}
    out, i = {}, 0
    for key, n in sizes.items():
        out[key] = state[..., i:i + n]
        i += n
    out["time"] = out["time"][..., 0]
    return out


def _check(twin: Twin, state: np.ndarray, init: np.ndarray) -> None:
    """The rollout's states are finite and each step advanced the time by one timestep (MuJoCo
    resets a state it cannot integrate, restarting its time): else :class:`TwinUnstable`."""
    parts = state_parts(twin, state)
    h = float(twin.model.opt.timestep)
    n = state.shape[1]
    t0 = init[:, 0]
    expect = t0[:, None] + h * np.arange(1, n + 1)[None, :]
    finite = np.all(np.isfinite(parts["qpos"]), axis=-1) & np.all(np.isfinite(parts["qvel"]),
                                                                   axis=-1)
    good = finite & (np.abs(parts["time"] - expect) <= 0.5 * h)
    if not np.all(good):
        b, k = np.argwhere(~good)[0]
        raise TwinUnstable(step=int(k) + 1, time=float(expect[b, k]),
                           reason=f"run {int(b)} of the rollout: non-finite or reset state",
                           hint="re-run it serially (twin.sim.settle) for MuJoCo's diagnosis")


__all__ = ["CONTROL_SPEC", "STATE_SPEC", "rollout_segments", "state_parts"]

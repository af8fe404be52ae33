"""The activation-driven twin: a MuJoCo model whose rest configuration follows the activations.

:class:`Twin` owns the compiled ``mjModel`` and its ``mjData``. Before every step it reads the
effective activations (``data.act`` when the actuators have activation dynamics, else the
clamped ``data.ctrl``), and when they changed it recomputes the rest configuration of the chain
with :func:`twin.sim.rest.rest_configuration` and writes it into the running model (no
recompilation):

=========================  =====================================================================
model field                what is written
=========================  =====================================================================
``body_quat``              rest rotation of every segment relative to its parent, tip frame
``body_pos``               rest chord length of the parent segment
``jnt_axis``               slide and twist (and bend) axes of the joint's mid-frame
``jnt_stiffness``          ``K_i / (zeta_hat dZ)`` (half cells at the clamp and the tip)
``dof_damping``            ``tau_d`` times the stiffness (Kelvin-Voigt)
``body_ipos``,             centre of mass along the chord, principal inertia (depend on the
``body_inertia``           chord length)
``geom_size``,             capsule half-length, its centre, bounding sphere and box
``geom_pos``,
``geom_rbound``,
``geom_aabb``
=========================  =====================================================================

All addresses are resolved once at construction, so a rest update is a few vectorised array
writes. MuJoCo's warnings while the twin steps, resets or runs ``mj_forward`` are routed to the
twin (:func:`twin.sim.errors.capture_mujoco_warnings`, :meth:`Twin.mujoco_warnings`) instead of
the console and ``MUJOCO_LOG.TXT``. A user's controller drives the twin through
``twin.data.ctrl`` (one entry per fiber sector, actuator ``gamma{ring}_{sector}``); the actuators
themselves produce no force.
"""

from __future__ import annotations

import copy
import math
import re

import mujoco
import numpy as np

from twin.model.activation import check_activation, check_bounds
from twin.model.section import section
from twin.sim.build import segment_inertials
from twin.sim.constants import constants_matter
from twin.sim.errors import TwinBuildError, TwinUnstable, capture_mujoco_warnings
from twin.sim.host import HostOption, host_option_changes, twin_spec
from twin.sim.layout import Layout
from twin.sim.loads import TwinLoads
from twin.sim.params import TwinParams, mass_section, resolved
from twin.sim.rest import RestConfig, choose_representation, joint_springs, rest_configuration
from twin.sim.springs import SpringDrive
from twin.spec.arm import Arm

_BAD_WARNINGS = {
    mujoco.mjtWarning.mjWARN_BADQACC: "MuJoCo detected a bad acceleration (mjWARN_BADQACC) and "
    "reset the state",
    mujoco.mjtWarning.mjWARN_BADQPOS: "MuJoCo detected a bad position (mjWARN_BADQPOS)",
    mujoco.mjtWarning.mjWARN_BADQVEL: "MuJoCo detected a bad velocity (mjWARN_BADQVEL)",
    mujoco.mjtWarning.mjWARN_BADCTRL: "MuJoCo detected a bad control (mjWARN_BADCTRL)",
    mujoco.mjtWarning.mjWARN_CONTACTFULL: "the contact buffer is full (mjWARN_CONTACTFULL)",
    mujoco.mjtWarning.mjWARN_CNSTRFULL: "the constraint buffer is full (mjWARN_CNSTRFULL)",
}
_BAD_INDEX = np.array([int(w) for w in _BAD_WARNINGS])
_WARNING_NAMES = {int(w): name for name, w in mujoco.mjtWarning.__members__.items()
                  if name != "mjNWARNING"}
_digits = re.compile(r"\d+")
_EXPLODE_FACTOR = 1e3  # kinetic energy above this many energy scales is an instability
_RUNAWAY_FACTOR = 3.0  # a node farther than this many arm lengths from the clamp


class Twin:
    """The digital twin of an arm: a MuJoCo chain whose rest shape follows the activations.

    Args:
        arm: the arm spec.
        params: :class:`~twin.sim.params.TwinParams` (default: 40 segments, no loads).
        gamma: activation ``(n_gamma,)`` the model is compiled and reset at (default zeros).

    Attributes:
        arm, params: as given.
        spec: the :class:`mujoco.MjSpec` it was compiled from (see :func:`~twin.sim.build.to_mjcf`).
        model, data: the running ``mjModel`` / ``mjData``. Write activations to ``data.ctrl``.
        steps: steps taken since the last :meth:`reset`.
    """

    def __init__(self, arm: Arm, params: TwinParams | None = None, gamma=None):
        self.arm = arm
        self.params = params or TwinParams()
        g0 = np.zeros(arm.n_gamma) if gamma is None else check_activation(arm, gamma)
        self.spec = twin_spec(arm, self.params, g0)
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        self._init_constants()
        self._mj_messages: list[str] = []
        # the compiler ran mj_setConst at this rest (the model is compiled at g0); where no
        # stepping reads the constants the reset skips repeating it (half the build at N = 160:
        # O(nv^3) in the chain's dense mass matrix; tests/sim/test_build_speed.py)
        self.reset(g0, set_const=constants_matter(self.model))

    def _init_constants(self) -> None:
        arm, p, m = self.arm, self.params, self.model
        self.n_segments = int(p.n_segments)
        self.representation = choose_representation(section(arm).K, p.representation)
        self.layout = Layout(m, self.n_segments, self.representation,
                             p.prefix if p.host is not None else "")
        self.springs: SpringDrive | None = None
        self._resolved = resolved(arm, p)
        self._mass = mass_section(arm, p)
        self._dZ = arm.length / self.n_segments
        self._R0 = arm.outer_radius
        self._has_act = m.na > 0
        self._act_adr = m.actuator_actadr.copy() if self._has_act else None
        self._ctrl_lo = np.where(m.actuator_ctrllimited > 0, m.actuator_ctrlrange[:, 0], -np.inf)
        self._ctrl_hi = np.where(m.actuator_ctrllimited > 0, m.actuator_ctrlrange[:, 1], np.inf)
        self.loads = TwinLoads(p.loads)
        K1 = float(section(arm).K[1])
        L = arm.length
        total_mass = float(np.sum(m.body_mass))
        g = float(np.linalg.norm(p.loads.gravity))
        self._energy_scale = (K1 / L * (2 * math.pi) ** 2 + total_mass * g * L
                              + float(np.linalg.norm(self.loads.tip_force)) * L
                              + float(np.linalg.norm(self.loads.tip_moment)))
        self.total_mass = total_mass
        self._init_host()

    def _init_host(self) -> None:
        """In a host model (:mod:`twin.sim.host`): only the twin's own actuators, and the tip
        loads rotated from the arm's frame into the host's world by the mount's pose at
        ``qpos0`` (as the host's gravity is)."""
        m, lay = self.model, self.layout
        self._ctrl = lay.ctrl
        self.hosted = self.params.host is not None
        #: the host's options the twin changed (twin.sim.host.host_option_changes)
        self.host_options: tuple[HostOption, ...] = ()
        chain = slice(lay.chain.start, lay.chain.stop)
        self.arm_mass = float(np.sum(m.body_mass[chain]))
        if not self.hosted:
            return
        self.host_options = host_option_changes(self.params, m)
        own = np.zeros(m.nv, bool)
        own[lay.qvel] = True
        self._arm_dofs = own
        a = lay.ctrl
        self._has_act = bool(np.any(m.actuator_actadr[a] >= 0))
        self._act_adr = m.actuator_actadr[a].copy() if self._has_act else None
        self._ctrl_lo = self._ctrl_lo[a]
        self._ctrl_hi = self._ctrl_hi[a]
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        R = d.xmat[lay.parent].reshape(3, 3)  # the mount's frame is the arm's
        self.mount_rotation = R.copy()
        self.loads = TwinLoads(self.params.loads, R.copy())

    @property
    def ctrl_index(self) -> slice:
        """Where the twin's entries are in ``data.ctrl`` (all of it without a host)."""
        return self._ctrl

    @property
    def ctrl(self) -> np.ndarray:
        """The twin's own entries of ``data.ctrl`` (a writable view; all of it without a
        host): one activation per fiber sector."""
        return self.data.ctrl[self._ctrl]

    # -- activation and rest configuration ------------------------------------------------

    @property
    def n_gamma(self) -> int:
        return self.arm.n_gamma

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def tau1(self) -> float:
        """Time scale ``1 / omega1`` of the first bending mode (the arm's time unit), see
        :func:`~twin.sim.params.time_scale`."""
        return self._resolved["tau1"]

    @property
    def damping_time(self) -> float:
        """Kelvin-Voigt damping time ``tau_d`` (the arm's time unit)."""
        return self._resolved["damping"]

    @property
    def rest(self) -> RestConfig:
        """The rest configuration currently written into the model."""
        return self._rest

    @property
    def rest_gamma(self) -> np.ndarray:
        """The activation the current rest configuration was computed from."""
        return self._rest_gamma.copy()

    @property
    def has_activation_dynamics(self) -> bool:
        """Whether the actuators filter ``ctrl`` into ``act`` (``activation_timeconst > 0``)."""
        return self._has_act

    def clip_to_bounds(self, gamma) -> np.ndarray:
        """``gamma`` clamped to the actuators' ``ctrlrange`` (unchanged if unbounded)."""
        return np.clip(np.asarray(gamma, dtype=float), self._ctrl_lo, self._ctrl_hi)

    def check_bounds(self, gamma) -> np.ndarray:
        """``gamma (n_gamma,)`` if within the actuators' ``ctrlrange``, else
        :class:`~twin.model.activation.ActivationOutOfBounds`: MuJoCo would clamp it silently,
        and the model and statics would not (one policy: refuse)."""
        return check_bounds(check_activation(self.arm, gamma), self._ctrl_lo, self._ctrl_hi,
                            source="the twin's ctrlrange, TwinParams.gamma_range")

    def set_ctrl(self, gamma) -> None:
        """Write activations ``(n_gamma,)`` to ``data.ctrl`` (what a controller does); outside
        the ``ctrlrange`` they are refused (:meth:`check_bounds`)."""
        self.data.ctrl[self._ctrl] = self.check_bounds(gamma)

    def activation(self) -> np.ndarray:
        """The effective activation ``(n_gamma,)``: ``data.act`` with activation dynamics, else
        ``data.ctrl`` clamped to ``ctrlrange`` (as MuJoCo clamps it)."""
        if self._has_act:
            return self.data.act[self._act_adr].copy()
        ctrl = self.data.ctrl[self._ctrl]
        if not np.all(np.isfinite(ctrl)):
            raise ValueError(f"data.ctrl must be finite, got {ctrl}")
        return np.clip(ctrl, self._ctrl_lo, self._ctrl_hi)

    def sync(self) -> bool:
        """Write the rest configuration of the effective activation into the model if it changed
        since the last write. Returns whether it wrote."""
        g = self.activation()
        if np.array_equal(g, self._rest_gamma):
            return False
        rest = rest_configuration(self.arm, g, self.n_segments)
        if self.springs is not None:  # physical actuation (11.5)
            self.write_spring_state(self.springs.state(rest), g, rest)
        else:
            self.apply_rest(rest, g)
        return True

    def apply_rest(self, rest: RestConfig, gamma) -> None:
        """Write a rest configuration (computed for activation ``gamma``) into the model."""
        m, lay = self.model, self.layout
        if rest.n_segments != self.n_segments:
            raise ValueError(f"rest configuration has {rest.n_segments} segments, the twin "
                             f"{self.n_segments}")
        m.body_quat[lay.chain] = rest.body_quat
        m.body_pos[lay.chain][1:] = rest.body_pos[1:]
        springs = joint_springs(rest.stiffness, self.representation)
        tau_d = self._resolved["damping"]
        for kind, jid in lay.joints.items():
            lay.write_damping(m, kind, springs[kind], tau_d)
            if kind == "slide":
                m.jnt_axis[jid] = rest.slide_axes
            elif kind != "ball":
                m.jnt_axis[jid] = rest.hinge_axes[:, lay.axis_field[kind]]
        _, com, inertia = segment_inertials(self._mass, rest, self._dZ)
        m.body_ipos[lay.seg, 2] = com
        m.body_inertia[lay.seg] = inertia
        half = rest.lengths / 2
        m.geom_size[lay.geom, 1] = half
        m.geom_pos[lay.geom, 2] = half
        m.geom_rbound[lay.geom] = half + self._R0
        m.geom_aabb[lay.geom, 5] = half + self._R0
        # the body's bounding volume (one geom per segment), in its inertial frame
        m.bvh_aabb[lay.bvh, 2] = half - com
        m.bvh_aabb[lay.bvh, 5] = half + self._R0
        self._rest = rest
        self._rest_gamma = np.array(gamma, dtype=float)

    # -- physical actuation: the spring drive (docs/physics.md (11.5)) ---------------------

    def drive_by_springs(self, on: bool = True) -> None:
        """Actuate through the springs' rest positions instead of the bodies' rest poses
        (docs/physics.md (11.5)). By default a new activation rewrites ``body_quat`` and
        ``body_pos`` (the arm is moved to its new rest at once: right for statics, kinematic in
        time). Driven by springs (:attr:`springs`, a :class:`~twin.sim.springs.SpringDrive`),
        the bodies' rest poses stay those of the last :meth:`reset` and the activation writes
        the joints' spring references ``qpos_spring`` (and the stiffness and damping of the new
        rest), so the arm follows its activation through its elastic forces, with inertia and
        damping: the physical dynamics of a played path. ``drive_by_springs(False)`` restores
        the model of the pose rest; :meth:`reset` the state after it (and only after it)."""
        if on and self.representation == "hinges":
            raise TwinBuildError("drive_by_springs: the 'hinges' representation (nu < 0) has no "
                                 "ball joint to take the rest rotation; not supported")
        if on and self.springs is None:
            self.springs = SpringDrive(self.model, self.layout, self.representation, self._mass,
                                       self._dZ, self._resolved["damping"], self._rest,
                                       self._rest_gamma)
        elif not on and self.springs is not None:
            drive, self.springs = self.springs, None
            drive.release(self.model)
            self.apply_rest(drive.base, drive.base_gamma)

    def spring_state(self, rest: RestConfig) -> dict[str, np.ndarray]:
        """The model arrays that make ``rest`` the springs' rest
        (:meth:`twin.sim.springs.SpringDrive.state`); needs :meth:`drive_by_springs`."""
        if self.springs is None:
            raise RuntimeError("spring_state needs drive_by_springs(True)")
        return self.springs.state(rest)

    def write_spring_state(self, state: dict[str, np.ndarray], gamma,
                           rest: RestConfig | None = None) -> None:
        """Write a :meth:`spring_state` (or an interpolation of two) into the model, as the
        rest of activation ``gamma`` (so that :meth:`sync` leaves it while ``ctrl`` is
        ``gamma``); ``rest``: the configuration it came from, if one (else the last stays)."""
        if self.springs is None:
            raise RuntimeError("write_spring_state needs drive_by_springs(True)")
        self.springs.write(self.model, state)
        if rest is not None:
            self._rest = rest
        self._rest_gamma = np.array(gamma, dtype=float)

    # -- stepping ---------------------------------------------------------------------------

    def reset(self, gamma=None, *, set_const: bool = True, forward: bool = True) -> None:
        """Reset to rest in the intrinsic shape of ``gamma`` (default: the current rest
        activation): zero velocity, ``ctrl`` (and ``act``) ``= gamma``, tip loads applied.

        After writing the rest configuration it runs ``mj_setConst``, so the model's derived
        constants (``body_invweight0``, ``dof_invweight0``, ``dof_M0``, ...; they scale the
        softness of contacts) are those of a model compiled at ``gamma``: a reset twin and a
        freshly built one simulate identically. (Rest changes *during* a run keep the constants
        of the last reset.) ``set_const=False`` skips it: only for a model whose stepping
        cannot read those constants (:func:`twin.sim.constants.constants_matter`).
        ``forward=False`` skips the closing ``mj_forward`` (positions, forces and the mass
        matrix's factorisations, ~23 ms at ``N = 160``): only for a caller that moves ``qpos``
        next and steps or runs ``mj_forward`` itself, as :func:`twin.sim.run.reset_twin` does
        before a warm start; until then the derived data are stale.
        """
        g = self._rest_gamma if gamma is None and hasattr(self, "_rest_gamma") else gamma
        g = np.zeros(self.n_gamma) if g is None else check_activation(self.arm, g)
        self._mj_messages.clear()  # MuJoCo's counters restart too
        with capture_mujoco_warnings(self._mj_messages):
            self._reset_data(g, set_const, forward)
        self.steps = 0

    def _reset_data(self, g: np.ndarray, set_const: bool = True, forward: bool = True) -> None:
        m, d = self.model, self.data
        host = self._host_state() if self.hosted else None
        mujoco.mj_resetData(m, d)
        d.ctrl[self._ctrl] = g
        if self._has_act:
            d.act[self._act_adr] = g
        g_eff = self.activation()
        self.apply_rest(rest_configuration(self.arm, g_eff, self.n_segments), g_eff)
        if set_const:
            mujoco.mj_setConst(m, d)
        mujoco.mj_resetData(m, d)
        if host is not None:
            self._restore_host_state(host)
        d.ctrl[self._ctrl] = g
        if self._has_act:
            d.act[self._act_adr] = g
        d.xfrc_applied[self.layout.chain] = self.loads.wrenches(
            self.arm, m.body_mass[self.layout.chain], m.opt.gravity)
        if self.params.objects and self.params.loads.fluid_density:
            d.xfrc_applied[self._object_ids()] = self.loads.object_buoyancy(
                [ob.volume for ob in self.params.objects], m.opt.gravity)
        if forward:
            mujoco.mj_forward(m, d)

    def _object_ids(self) -> np.ndarray:
        """Body ids of the free objects (``object{i}``, prefixed in a host)."""
        prefix = self.params.prefix if self.hosted else ""
        return np.array([self.model.body(f"{prefix}object{i}").id
                         for i in range(len(self.params.objects))], dtype=int)

    def _host_state(self) -> dict[str, np.ndarray]:
        d = self.data
        return {"time": np.array(d.time), "qpos": d.qpos.copy(), "qvel": d.qvel.copy(),
                "act": d.act.copy(), "ctrl": d.ctrl.copy()}

    def _restore_host_state(self, saved: dict[str, np.ndarray]) -> None:
        """After ``mj_resetData``: the host's own state as it was (the twin resets only its
        ``qpos``/``qvel`` slices, ``ctrl`` and ``act`` entries)."""
        d, lay = self.data, self.layout
        keep_q = np.ones(self.model.nq, bool)
        keep_q[lay.qpos] = False
        keep_v = np.ones(self.model.nv, bool)
        keep_v[lay.qvel] = False
        d.qpos[keep_q] = saved["qpos"][keep_q]
        d.qvel[keep_v] = saved["qvel"][keep_v]
        d.ctrl[:] = saved["ctrl"]
        keep_a = np.ones(self.model.na, bool)
        if self._has_act:
            keep_a[self._act_adr] = False
        d.act[keep_a] = saved["act"][keep_a]

    def step(self, n: int = 1) -> None:
        """Advance ``n`` steps, updating the rest configuration from the activations before each
        step and checking for instability after it.

        Raises:
            TwinUnstable: non-finite state, a MuJoCo warning, exploding energy or a runaway node.
            NonPhysicalActivation: the activation gives ``zeta_hat <= 0``.
        """
        m, d = self.model, self.data
        # MuJoCo's warnings of these steps go to this twin (errors.capture_mujoco_warnings).
        with capture_mujoco_warnings(self._mj_messages):
            for _ in range(int(n)):
                self.sync()
                t = float(d.time)
                mujoco.mj_step(m, d)
                self.steps += 1
                self.check(t + float(m.opt.timestep))

    def check(self, time: float | None = None) -> None:
        """Raise :class:`TwinUnstable` if the state is not finite, MuJoCo raised a warning, the
        kinetic energy exploded or a node ran away. ``time``: the simulated time to report
        (MuJoCo resets ``data.time`` when it detects a bad acceleration)."""
        d = self.data
        reason = None
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            reason = "non-finite qpos/qvel"
            said = self.mujoco_warnings()
            if said:  # e.g. a near-singular inertia before the state blew up
                reason += f" (MuJoCo warned: {said[0].rstrip('.')})"
        elif d.warning.number[_BAD_INDEX].any():  # one numpy view, not a struct per type
            for w, text in _BAD_WARNINGS.items():
                if d.warning[w].number > 0:
                    reason = f"{text} (info {d.warning[w].lastinfo})"
                    said = self.mujoco_warnings()
                    if said:
                        reason += f": MuJoCo: {said[0].rstrip('.')}"
                    break
        if reason is None:
            ke = self.kinetic_energy()
            if not ke <= _EXPLODE_FACTOR * self._energy_scale:
                reason = (f"kinetic energy {ke:.3g} exceeds {_EXPLODE_FACTOR:g} x the energy "
                          f"scale {self._energy_scale:.3g} of the arm and its loads")
            else:
                x = d.xpos[self.layout.chain]
                reach = float(np.max(np.linalg.norm(
                    x - self.clamp_position() if self.hosted else x, axis=-1)))
                limit = _RUNAWAY_FACTOR * self.arm.length * max(1.0, self._rest.zeta_hat)
                if reach > limit:
                    reason = f"a node is {reach:.3g} from the clamp (> {limit:.3g})"
        if reason is not None:
            raise TwinUnstable(step=self.steps, time=float(d.time) if time is None else time,
                               reason=reason, hint=self._hint(),
                               warnings=self.mujoco_warnings())

    def kinetic_energy(self) -> float:
        """The arm's own kinetic energy: MuJoCo's (``energy[1]``) for the standalone twin; in a
        host that of the arm's own joint velocities, ``v_a^T M v_a / 2`` (the host's mechanisms
        and the mount's motion are the host's, judged apart: :meth:`host_motion`)."""
        if not self.hosted:
            return float(self.data.energy[1])
        v = np.where(self._arm_dofs, self.data.qvel, 0.0)
        Mv = np.zeros(self.model.nv)
        mujoco.mj_mulM(self.model, self.data, Mv, v)
        return 0.5 * float(v @ Mv)

    def host_motion(self, speed: float, rate: float) -> tuple[str, ...]:
        """The host's joints moving faster than ``speed`` (slides, length per time) or
        ``rate`` (hinges, balls and free joints' rotations, radians per time): the names of the
        host's mechanisms that have not settled (empty for the standalone twin)."""
        if not self.hosted:
            return ()
        m, d = self.model, self.data
        out = []
        for j in range(m.njnt):
            adr = int(m.jnt_dofadr[j])
            if self._arm_dofs[adr]:
                continue
            kind = int(m.jnt_type[j])
            n = {0: 6, 1: 3, 2: 1, 3: 1}[kind]
            v = d.qvel[adr:adr + n]
            if kind == 0:  # free: translation, then rotation
                moving = np.linalg.norm(v[:3]) > speed or np.linalg.norm(v[3:]) > rate
            elif kind == 2:  # slide
                moving = abs(float(v[0])) > speed
            else:
                moving = float(np.linalg.norm(v)) > rate
            if moving:
                out.append(m.joint(j).name or f"joint {j}")
        return tuple(out)

    def capture_warnings(self):
        """Context manager: MuJoCo's warnings raised on this thread go to this twin
        (:meth:`mujoco_warnings`) instead of the console and ``MUJOCO_LOG.TXT``
        (:func:`twin.sim.errors.capture_mujoco_warnings`); :meth:`step` uses it already."""
        return capture_mujoco_warnings(self._mj_messages)

    def warning_mark(self) -> tuple[int, np.ndarray]:
        """Where the warnings stand now, for :meth:`mujoco_warnings` ``(since=...)``."""
        return len(self._mj_messages), self.warning_counts()

    def warning_counts(self) -> np.ndarray:
        """``(mjNWARNING,)`` MuJoCo's warning counters (``data.warning[i].number``) since the
        last reset."""
        # one numpy view of the counters, as check() reads them: a struct per type was
        # ~0.17 ms a call, twice per settle
        return np.array(self.data.warning.number, dtype=np.int64)

    def mujoco_warnings(self, since: tuple[int, np.ndarray] | None = None) -> tuple[str, ...]:
        """MuJoCo's warnings since the last reset (or since ``since = (len(messages), counts)``
        taken earlier, see :func:`twin.sim.run.settle`): the messages twin's handler received,
        then one line for every warning type counted again without a new message (MuJoCo prints
        a warning type only the first time after a reset)."""
        n0, c0 = since if since is not None else (0, np.zeros(len(self.data.warning), np.int64))
        out = list(dict.fromkeys(self._mj_messages[n0:]))
        for w, k in enumerate(self.warning_counts() - c0):
            if k <= 0:
                continue
            text = mujoco.mju_warningText(w, int(self.data.warning[w].lastinfo))
            # the message names another DOF or time than lastinfo: compare without numbers
            if not any(_digits.sub("#", x).startswith(_digits.sub("#", text)) for x in out):
                out.append(f"{text} ({_WARNING_NAMES.get(w, w)}, {int(k)} times)")
        return tuple(out)

    def load_timestep_limit(self) -> float:
        """``2 / omega_load``: the timestep above which the loads alone make a step unstable
        (``inf`` without loads). MuJoCo's ``discrete`` integrator is implicit only in the joint
        springs and damping; gravity and the tip loads enter explicitly, so the arm swinging
        about its clamp under them, ``omega_load^2 = (|g| (M L / 2 + m_t L) + |F| L) /
        (M L^2 / 3 + m_t L^2)`` (``M = rho A L``), limits the step like an explicit pendulum.
        Measured (fig2b, default damping ``tau_d = tau1``, gravity numbers 50-200): the threshold
        between settling and thrashing lies between 0.74 and 1.85 x this limit; with less
        damping it is lower (docs/twin.md Sec. 4)."""
        L = self.arm.length
        M = self._mass.mass_per_length * L
        mt = float(self.params.loads.tip_mass)
        g = float(np.linalg.norm(self.params.loads.gravity))
        torque = g * (M * L / 2 + mt * L) + float(np.linalg.norm(self.loads.tip_force)) * L
        inertia = M * L**2 / 3 + mt * L**2
        if not (torque > 0 and inertia > 0):
            return math.inf
        return 2.0 / math.sqrt(torque / inertia)

    def _hint(self) -> str:
        h = self.timestep
        integ = self.params.integrator
        if integ != "discrete":
            # fastest modes: the tip body's axial spring on a quarter segment, and the internal
            # twist/ball motion held by the twist hinge's armature
            m = self.model
            jid = self.layout.joints["slide"][-1]
            w = math.sqrt(m.jnt_stiffness[jid] / m.body_mass[self.layout.tip])
            if "twist" in self.layout.joints and "ball" in self.layout.joints:
                t = self.layout.joints["twist"]
                b = self.layout.joints["ball"]
                arm_t = m.dof_armature[m.jnt_dofadr[t]]
                w = max(w, float(np.max(np.sqrt((m.jnt_stiffness[t] + m.jnt_stiffness[b])
                                                / arm_t))))
            return (f"reduce the timestep (now {h:.3g} arm time units; the explicit '{integ}' "
                    f"integrator is stable below about {2 / w:.3g} for this arm) or use "
                    "integrator='discrete'")
        limit = self.load_timestep_limit()
        below = (f"; gravity and tip loads are explicit in the 'discrete' integrator, stable "
                 f"below about {limit:.3g} (2 / omega_load), less with little damping"
                 if math.isfinite(limit) else "")
        return (f"reduce the timestep (now {h:.3g} arm time units{below}) or increase the "
                f"damping (now {self.damping_time:.3g}); check that the loads are not beyond "
                "buckling")

    # -- readouts ---------------------------------------------------------------------------

    def forward(self) -> None:
        """``mj_forward``: positions, contacts and forces consistent with the current state."""
        with capture_mujoco_warnings(self._mj_messages):
            mujoco.mj_forward(self.model, self.data)

    def node_positions(self) -> np.ndarray:
        """Centerline ``(N+1, 3)`` from the last kinematics: the clamp, the origins of segments
        ``1..N-1`` (joints) and the tip."""
        x = self.data.xpos[self.layout.chain].copy()
        x[0] = self.clamp_position()
        return x

    def arm_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """The arm's frame now: the clamp position ``(3,)`` and rotation ``(3, 3)`` (columns: the
        frame's axes in the world). The world for the standalone twin; the mount in a host."""
        if not self.hosted:
            return np.zeros(3), np.eye(3)
        par = self.layout.parent
        return self.clamp_position(), self.data.xmat[par].reshape(3, 3).copy()

    def to_arm_frame(self, x: np.ndarray) -> np.ndarray:
        """World points ``(..., 3)`` in the arm's frame (:meth:`arm_frame`), where the
        intrinsic model, the statics and the scenario's targets live."""
        c, R = self.arm_frame()
        return (np.asarray(x, dtype=float) - c) @ R

    def scene_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """Origin ``(3,)`` and rotation ``(3, 3)`` of the frame the twin's obstacles and free
        objects were given in: the world (``0, I``), or in a host the scene frame the twin
        placed them in (:mod:`twin.sim.host`)."""
        if self.hosted:
            sid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY,
                                    self.params.prefix + "scene")
            if sid >= 0:
                return self.data.xpos[sid].copy(), self.data.xmat[sid].reshape(3, 3).copy()
        return np.zeros(3), np.eye(3)

    def scene_nodes(self) -> np.ndarray:
        """:meth:`node_positions` in :meth:`scene_frame`, where the obstacles' signed
        distances are defined (the world's positions for the standalone twin)."""
        if not self.hosted:
            return self.node_positions()
        c, R = self.scene_frame()
        return (self.node_positions() - c) @ R

    def clamp_position(self) -> np.ndarray:
        """The clamp (the base of the arm) in the world: the origin of the standalone twin,
        the mount's current position in a host."""
        p = self.model.body_pos[self.layout.seg.start]
        if not self.hosted:
            return p.copy()
        par = self.layout.parent
        return self.data.xpos[par] + self.data.xmat[par].reshape(3, 3) @ p

    def tip_position(self) -> np.ndarray:
        return self.data.xpos[self.layout.tip].copy()

    def tip_frame(self) -> np.ndarray:
        """Tip frame ``(3, 3)`` (columns ``d1 d2 d3``; ``D(L)`` when unloaded)."""
        return self.data.xmat[self.layout.tip].reshape(3, 3).copy()

    def arm_nodes(self) -> np.ndarray:
        """:meth:`node_positions` in the arm's frame (:meth:`arm_frame`: the world's for the
        standalone twin, the mount's in a host), where the model's centreline is: what a
        settle reports and watches and a plant measures."""
        x = self.node_positions()
        return self.to_arm_frame(x) if self.hosted else x

    def arm_tip_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The tip's position ``(3,)`` and frame ``(3, 3)`` in the arm's frame
        (:meth:`arm_frame`; the world's for the standalone twin, the mount's in a host), where
        the model's tips and the scenario's targets are: what a settle reports and a plant
        measures."""
        tip, frame = self.tip_position(), self.tip_frame()
        if not self.hosted:
            return tip, frame
        c, R = self.arm_frame()
        return (tip - c) @ R, R.T @ frame

    def segment_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """Segment origins ``(N, 3)`` and orientations ``(N, 4)`` (``w, x, y, z``), world."""
        s = self.layout.seg
        return self.data.xpos[s].copy(), self.data.xquat[s].copy()

    def clone(self) -> Twin:
        """An independent twin with a copy of this model (same rest configuration, same fields
        set at compile time) and fresh data reset like this one; for threads."""
        other = object.__new__(Twin)
        other.arm, other.params, other.spec = self.arm, self.params, self.spec
        other.model = copy.copy(self.model)
        other.data = mujoco.MjData(other.model)
        other._init_constants()  # a fresh layout, no spring drive
        other._mj_messages = []
        other._rest, other._rest_gamma = self._rest, self._rest_gamma.copy()
        other.reset(self._rest_gamma)
        return other

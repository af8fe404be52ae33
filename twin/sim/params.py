"""The twin's parameters: loads, discretisation and numerics, and what follows from them
(mass per length, the time scale ``tau1`` of docs/physics.md Sec. 9 (9.8), the defaults
filled in).

Nothing here needs a scenario file: :class:`TwinParams` takes plain numbers and a
:class:`~twin.spec.loads.Loads`; :func:`params_from_scenario` adapts a
:class:`~twin.spec.scenario.Scenario`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from twin.errors import SpecError
from twin.model.rod import loads_for_gravity_number
from twin.model.section import section
from twin.sim.errors import TwinBuildError
from twin.sim.rest import REPRESENTATIONS
from twin.spec.arm import Arm
from twin.spec.loads import Loads, density_of
from twin.spec.obstacles import free_object_from_dict, obstacle_from_dict
from twin.spec.scenario import Scenario, TwinSettings

#: Integrator names accepted by :class:`TwinParams` -> MuJoCo enum.
INTEGRATORS = {
    "discrete": mujoco.mjtIntegrator.mjINT_DISCRETE,
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


def _parsed(items, from_dict, name: str) -> tuple:
    """``TwinParams.<name>`` as spec objects (dicts parsed by ``from_dict``, objects checked),
    a :class:`TwinBuildError` naming the entry otherwise."""
    out = []
    for i, o in enumerate(items):
        try:
            out.append(from_dict(o, f"TwinParams.{name}[{i}]"))
        except SpecError as e:
            raise TwinBuildError(str(e)) from None
    return tuple(out)


@dataclass(frozen=True)
class TwinParams:
    """Physical and numerical parameters of the twin (units: the arm's, plus seconds).

    Attributes:
        n_segments: number of rod segments ``N``.
        loads: the arm's :class:`~twin.spec.loads.Loads` (gravity, density, tip mass, force and
            moment; world frame, the clamp's ``d3`` is +z), the same the statics take.
        timestep: step ``h`` (default ``tau1 / 2``, :func:`time_scale`: a statics setting, the
            implicit integrator then settles in a few tens of steps; use ``<= tau1 / 20`` for
            dynamics).
        damping: stiffness-proportional (Kelvin-Voigt) damping time ``tau_d`` (s): every joint's
            damping is ``tau_d`` times its stiffness, so a mode of frequency ``omega`` has
            damping ratio ``omega tau_d / 2``. Default ``tau1`` (heavy: for settling statics);
            give the material's retardation time for dynamics. 0: undamped.
        integrator: ``"discrete"`` (default; implicit in the joint springs: stable at any
            timestep), ``"euler"`` or ``"rk4"`` (explicit in the springs: need a small timestep).
        activation_timeconst: first-order activation dynamics ``tau_a`` (s) through MuJoCo's
            ``act`` state (``dyntype="filterexact"``, exact for any timestep); 0 applies
            ``ctrl`` directly.
        gamma_range: ``(lo, hi)`` activation bounds, each a number or one per sector: the
            actuators' ``ctrlrange`` (and ``actrange``). ``None``: unbounded.
        obstacles: static obstacles: :mod:`twin.spec.obstacles` objects, or dicts with their
            TOML keys (:func:`~twin.spec.obstacles.obstacle_from_dict`).
        contact_timeconst: contact ``solref`` time constant (s) (default ``2 * timestep``).
        contact_solimp: contact ``solimp`` ``(d0, dwidth, width)``; ``width`` as a fraction of
            ``R0``.
        friction: sliding friction coefficient arm/obstacle.
        representation: the springs at each node: ``"auto"`` (``"ball_twist"`` for ``nu > 0``),
            ``"ball_twist"``, ``"ball"`` or ``"hinges"`` (:func:`twin.sim.rest.joint_springs`).
    """

    n_segments: int = TwinSettings.segments
    loads: Loads = field(default_factory=Loads)
    timestep: float | None = TwinSettings.timestep
    damping: float | None = TwinSettings.damping
    integrator: str = "discrete"
    activation_timeconst: float = 0.0
    gamma_range: tuple[Any, Any] | None = None
    obstacles: tuple[Any, ...] = field(default_factory=tuple)
    contact_timeconst: float | None = None
    contact_solimp: tuple[float, float, float] = (0.99, 0.999, 0.01)
    friction: float = 0.5
    representation: str = "auto"
    #: movable rigid bodies (:class:`~twin.spec.obstacles.FreeObject`, or dicts with their TOML
    #: keys): body, geom and free joint ``object{i}`` in the model
    objects: tuple[Any, ...] = field(default_factory=tuple)
    #: a host model to build the arm into: an MJCF path or a :class:`mujoco.MjSpec` (copied);
    #: ``None``: the twin's own model (:mod:`twin.sim.host`)
    host: Any = None
    #: the host's site the clamp is mounted at (required with ``host``)
    mount: str | None = None
    #: name prefix of every twin element in a host model
    prefix: str = "twin/"
    #: ``twin simulate`` corrects the rest from the exact statics before the settle
    #: (:mod:`twin.sim.defect`; the standalone twin only)
    defect_correction: bool = False

    def __post_init__(self):
        def bad(name, msg):
            raise TwinBuildError(f"TwinParams.{name}: got {getattr(self, name)!r}, {msg}")

        if not (isinstance(self.n_segments, (int, np.integer)) and self.n_segments >= 2):
            bad("n_segments", "expected an integer >= 2")
        object.__setattr__(self, "n_segments", int(self.n_segments))
        for name in ("timestep", "contact_timeconst"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                bad(name, "expected a finite number > 0 (or None for the default)")
        if self.damping is not None and not (math.isfinite(self.damping) and self.damping >= 0):
            bad("damping", "expected a damping time >= 0 in seconds (or None for the default)")
        if not isinstance(self.loads, Loads):
            bad("loads", "expected a twin.spec.loads.Loads")
        if not (math.isfinite(self.activation_timeconst) and self.activation_timeconst >= 0):
            bad("activation_timeconst", "expected >= 0 (0: no activation dynamics)")
        if str(self.integrator).lower() not in INTEGRATORS:
            bad("integrator", f"expected one of {sorted(INTEGRATORS)}")
        object.__setattr__(self, "integrator", str(self.integrator).lower())
        if self.gamma_range is not None:
            try:
                lo, hi = (np.asarray(x, dtype=float) for x in self.gamma_range)
            except (TypeError, ValueError):
                bad("gamma_range", "expected (lo, hi), each a number or one per sector")
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
                bad("gamma_range", "expected finite (lo, hi) with lo < hi")
            object.__setattr__(self, "gamma_range", (_scalar_or_tuple(lo), _scalar_or_tuple(hi)))
        try:
            d0, dw, w = (float(x) for x in self.contact_solimp)
        except (TypeError, ValueError):
            bad("contact_solimp", "expected three numbers (d0, dwidth, width)")
        if not (0 < d0 < 1 and 0 < dw < 1 and w > 0):
            bad("contact_solimp", "expected (d0, dwidth, width) with 0 < d0, dwidth < 1, width > 0")
        if not (math.isfinite(self.friction) and self.friction >= 0):
            bad("friction", "expected >= 0")
        if not isinstance(self.defect_correction, bool | np.bool_):
            bad("defect_correction", "expected true or false")
        object.__setattr__(self, "defect_correction", bool(self.defect_correction))
        if self.defect_correction and self.host is not None:
            bad("defect_correction", "not with a host model (the standalone twin only)")
        if self.defect_correction and self.objects:  # their free joints have no static
            # equilibrium of their own: the correction's steps would settle them (twin.sim.defect)
            bad("defect_correction", "not with free objects ([[objects]])")
        if self.representation != "auto" and self.representation not in REPRESENTATIONS:
            bad("representation", f"expected 'auto' or one of {REPRESENTATIONS}")
        object.__setattr__(self, "obstacles", _parsed(self.obstacles, obstacle_from_dict,
                                                      "obstacles"))
        self._check_objects()

    def _check_objects(self) -> None:
        if (self.host is None) != (self.mount is None):
            raise TwinBuildError("TwinParams.host, mount: give both (a host model and its site) "
                                 "or neither")
        if self.host is not None and not self.prefix:
            raise TwinBuildError("TwinParams.prefix: a twin in a host needs a name prefix")
        object.__setattr__(self, "objects", _parsed(self.objects, free_object_from_dict,
                                                    "objects"))

    def bounds(self, n_gamma: int) -> tuple[np.ndarray, np.ndarray] | None:
        """``gamma_range`` broadcast to ``(n_gamma,)`` arrays (``None`` if unbounded)."""
        if self.gamma_range is None:
            return None
        lo, hi = (np.broadcast_to(np.asarray(x, dtype=float), (n_gamma,)).copy()
                  if np.size(x) in (1, n_gamma) else None for x in self.gamma_range)
        if lo is None or hi is None:
            raise TwinBuildError(f"TwinParams.gamma_range: got {self.gamma_range!r}, expected "
                                 f"numbers or {n_gamma} values (one per sector)")
        return lo, hi


def _scalar_or_tuple(a: np.ndarray):
    return float(a) if a.ndim == 0 else tuple(float(x) for x in a.reshape(-1))


def _scalar_or_tuple(a: np.ndarray):
    return float(a) if a.ndim == 0 else tuple(float(x) for x in a.reshape(-1))


# ------------------------------------------------------------------------------------------
# Derived physical quantities
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MassSection:
    """Mass properties of the load-bearing section per unit reference length."""

    mass_per_length: float  # rho A
    polar: float  # rho J = rho int R^2 dA: rotary inertia per length about d3


def mass_section(arm: Arm, params: TwinParams) -> MassSection:
    """``rho A`` and the rotary inertia per length ``rho J`` of the load-bearing section at the
    clamp (:func:`twin.model.section.section`, the density of ``params.loads``); along a tapered
    arm they scale with the local section (:func:`twin.sim.build.segment_inertials`)."""
    sec = section(arm)
    rho = density_of(arm, params.loads)
    return MassSection(rho * sec.area, rho * sec.polar)


def time_scale(arm: Arm, params: TwinParams) -> float:
    """``tau1 = 1 / omega1`` of the straight cantilever with the tip mass (Rayleigh quotient):
    ``omega1^2 = 3 K1 / (L^3 (0.24267 rho A L + tip_mass))`` (docs/physics.md Sec. 9 (9.8);
    0.24267 = 3 / 1.8751^4 makes it exact for no tip mass)."""
    mu = mass_section(arm, params).mass_per_length
    K1 = float(min(section(arm).K[1:3]))
    L = arm.length
    return math.sqrt(L**3 * (0.24267 * mu * L + params.loads.tip_mass) / (3 * K1))


#: With static obstacles under gravity, one step's free fall from rest ``a h^2`` is at most
#: this many ``R0`` (docs/contact.md, "Heavy arms on thin props"): contacts exist only at the
#: start of a step, so a step that moves the arm by more than its own thickness can carry it
#: through a thin prop, or so deep into it that the soft contact throws it off. Measured on the
#: SI arms at G = 8.5 to 51: through at a h^2 = 1.2 - 3.7 R0, resting at 0.14 - 0.82 R0.
FALL_PER_STEP = 0.25


def load_acceleration(arm: Arm, params: TwinParams) -> float:
    """``a``: the acceleration the loads give the arm from rest, ``|g|`` times the net weight
    over the mass of the arm (``|rho - rho_f| / rho``, buoyancy included) or of a payload,
    whichever is larger (dead tip forces and moments are resisted by the springs at once and
    are not counted)."""
    loads = params.loads
    g = float(np.linalg.norm(loads.gravity))
    if g == 0:
        return 0.0
    rho = density_of(arm, loads)
    frac = abs(rho - loads.fluid_density) / rho
    if loads.tip_mass > 0:
        frac = max(frac, abs(loads.tip_net_mass) / loads.tip_mass)
    return g * frac


def resolved(arm: Arm, params: TwinParams) -> dict[str, float]:
    """The defaults filled in: ``timestep``, ``damping``, ``contact_timeconst``, ``tau1``.

    The default step is ``tau1 / 2`` (a statics setting), ``tau1 / 20`` with free objects (they
    fall, slide and roll: a dynamics step, docs/contact.md), and with static obstacles no
    longer than ``sqrt(FALL_PER_STEP R0 / a)`` (:data:`FALL_PER_STEP`,
    :func:`load_acceleration`), so a heavy arm cannot step through a thin prop."""
    tau1 = time_scale(arm, params)
    h = params.timestep
    if h is None:
        h = tau1 / (20 if params.objects else 2)
        a = load_acceleration(arm, params) if params.obstacles else 0.0
        if a > 0:
            h = min(h, math.sqrt(FALL_PER_STEP * arm.outer_radius / a))
    return {
        "tau1": tau1,
        "timestep": h,
        "damping": params.damping if params.damping is not None else tau1,
        "contact_timeconst": (params.contact_timeconst if params.contact_timeconst is not None
                              else 2 * h),
    }


#: Steps per period of the first bending mode in physical time, at least and at most
#: (docs/physics.md (11.3)).
STEPS_PER_PERIOD = (100, 1000)


def physical_timestep(arm: Arm, params: TwinParams) -> float:
    """The timestep of physical-time runs (docs/physics.md (11.3)): ``h = min(T1 / 100,
    tau / 2)``, no smaller than ``T1 / 1000`` (``T1 = 2 pi tau1``, the first bending period
    (9.8); ``tau`` the arm's retardation time). The implicit integrator damps every resolved mode
    like a Kelvin-Voigt time ``h`` (measured: ``zeta = omega (tau_joint + h) / 2``), which
    :func:`physical_params` takes off the joints' damping; ``h <= tau / 2`` leaves half of
    ``tau`` to them."""
    T1 = 2 * math.pi * time_scale(arm, params)
    lo, hi = STEPS_PER_PERIOD
    tau = getattr(arm, "retardation_time", None) or 0.0
    return max(min(T1 / lo, tau / 2) if tau > 0 else T1 / lo, T1 / hi)


def axial_rate(arm: Arm, params: TwinParams) -> float:
    """``omega_ax = 2 sqrt(K0 / (rho A)) / dZ``: the fastest axial mode of the chain at the
    segment size (docs/physics.md (11.4)); with the retardation time ``tau`` its damping ratio
    is ``omega_ax tau / 2``, far above 1 for the SI arms: over-damped, and integrated implicitly,
    so the timestep need not resolve it."""
    mu = mass_section(arm, params).mass_per_length
    return 2 * math.sqrt(float(section(arm).K[0]) / mu) * params.n_segments / arm.length


def physical_params(arm: Arm, params: TwinParams) -> TwinParams:
    """``params`` for physical time (docs/physics.md Sec. 11): the timestep ``h`` (11.3) and the
    joints' Kelvin-Voigt damping time ``max(tau - h, 0)`` (11.2), so that with the integrator's
    own ``h`` every resolved mode is damped like the material, ``zeta = omega tau / 2`` (a
    retardation time below ``h``, only for ``tau < T1 / 1000``, gives ``omega h / 2``).

    Raises:
        SpecError: the arm has no ``retardation_time``.
    """
    if getattr(arm, "retardation_time", None) is None:
        raise SpecError("arm.retardation_time", "not given: physical time needs the material's "
                        "Kelvin-Voigt retardation time (docs/si_arms.md)")
    h = physical_timestep(arm, params)
    return dataclasses.replace(params, damping=max(float(arm.retardation_time) - h, 0.0),
                               timestep=h)


def params_from_scenario(scenario: Scenario, **overrides) -> TwinParams:
    """:class:`TwinParams` of a :class:`~twin.spec.scenario.Scenario`: its ``[loads]``,
    ``[twin]`` (segments, timestep, damping), obstacles and activation bounds; keyword
    ``overrides`` win."""
    tw = scenario.twin
    kw: dict[str, Any] = dict(
        loads=scenario.loads, n_segments=tw.segments, timestep=tw.timestep, damping=tw.damping,
        obstacles=tuple(scenario.obstacles),
        gamma_range=(tuple(scenario.constraints.gamma_min), tuple(scenario.constraints.gamma_max)))
    kw.update(_citizen_params(scenario))
    if getattr(tw, "defect_correction", False):
        kw["defect_correction"] = True
    kw.update(overrides)
    return TwinParams(**kw)


def _citizen_params(scenario: Scenario) -> dict[str, Any]:
    """The scenario's free objects (``[[objects]]``) and ``[twin] host`` / ``mount``."""
    objects = tuple(getattr(scenario, "objects", ()))
    kw: dict[str, Any] = {"objects": objects} if objects else {}
    host = getattr(scenario.twin, "host", "")
    if host:
        kw.update(host=host, mount=scenario.twin.mount)
    return kw


def params_for_gravity_number(arm: Arm, G: float, direction=(0.0, -1.0, 0.0),
                              **kw) -> TwinParams:
    """:class:`TwinParams` under gravity number ``G`` along ``direction`` (``|g| = 1`` and the
    density that makes it so, :func:`twin.model.rod.loads_for_gravity_number`); ``kw`` are
    further twin parameters."""
    return TwinParams(loads=loads_for_gravity_number(arm, G, direction), **kw)


def settle_options_from_scenario(scenario: Scenario) -> dict[str, Any]:
    """:func:`twin.sim.run.settle` keywords from the scenario's ``[twin]`` table
    (``settle_speed`` -> ``tol``, ``settle_max_steps`` -> ``max_steps``)."""
    return {"tol": float(scenario.twin.settle_speed),
            "max_steps": int(scenario.twin.settle_max_steps)}


__all__ = ["FALL_PER_STEP", "INTEGRATORS", "MassSection", "STEPS_PER_PERIOD", "TwinParams",
           "axial_rate", "load_acceleration",
           "mass_section", "physical_params", "physical_timestep",
           "params_for_gravity_number", "params_from_scenario", "resolved",
           "settle_options_from_scenario", "time_scale"]

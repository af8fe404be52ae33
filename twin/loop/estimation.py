"""The parameters the closed loop's filter estimates (:mod:`twin.loop.closed_loop`,
docs/control.md): Young's moduli, helix angles and sector gains (the arm spec keys
:mod:`twin.control.calibrate` fits, docs/calibration.md), the payload (tip mass) and the tilt
of the mount (gravity rotated about two axes perpendicular to it, as the Monte Carlo draws
it); each with a Gaussian prior from the scenario's ``[monte_carlo]`` spreads."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from twin.errors import LoopError
from twin.lie import exp_so3
from twin.model.section import section
from twin.spec.scenario import Scenario

#: Parameter groups the filter can estimate (``--estimate``).
ESTIMATE_GROUPS = ("young", "helix_angle", "gain", "payload", "tilt")
#: Prior standard deviations where the scenario's [monte_carlo] gives none: relative modulus,
#: helix angle (rad), relative gain, payload (arm masses), gravity tilt (degrees).
PRIOR_SD = {"young": 0.05, "helix_angle": 0.02, "gain": 0.05, "payload": 0.01, "tilt": 5.0}

def tilt_axes(g) -> tuple[np.ndarray, np.ndarray] | None:
    """Two unit axes perpendicular to gravity ``g``: a tilt of the mount is the rotation
    ``exp(t1 e1 + t2 e2)`` of ``g`` (as the Monte Carlo draws it); ``None`` without gravity."""
    g = np.asarray(g, dtype=float)
    norm = float(np.linalg.norm(g))
    if norm == 0:
        return None
    e1 = np.cross(g / norm, [1.0, 0.0, 0.0] if abs(g[0]) < 0.9 * norm else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(g / norm, e1)


@dataclass(frozen=True)
class Estimated:
    """One estimated parameter: ``value = nominal + scale * x`` with ``x ~ N(0, sd^2)`` a
    priori; ``lower`` bounds the value (a modulus, a gain stay positive). Typed like
    :class:`twin.control.calibrate.Parameter`: the ``quantity`` (``young``, ``helix_angle``,
    ``gain``, ``payload``, ``tilt``), where (``ring``, ``sector``; ``index``: a tilt's axis);
    :attr:`name` is its text form (``gain[0][2]``, ``tilt[1]``)."""

    quantity: str
    nominal: float
    scale: float
    sd: float
    lower: float = -math.inf
    ring: int | None = None
    sector: int | None = None
    index: int | None = None

    @property
    def name(self) -> str:
        where = (i for i in (self.ring, self.sector, self.index) if i is not None)
        return self.quantity + "".join(f"[{i}]" for i in where)


def estimate_parameters(sc: Scenario, groups) -> tuple[Estimated, ...]:
    """The parameters of ``groups`` (names of :data:`ESTIMATE_GROUPS`) for ``sc``, priors from
    its ``[monte_carlo]`` spreads (else :data:`PRIOR_SD`); a :class:`LoopError` names an
    unknown group or one without effect (the tilt without gravity)."""
    mc, arm, out = sc.monte_carlo, sc.arm, []
    for gname in groups:
        if gname not in ESTIMATE_GROUPS:
            raise LoopError(f"--estimate: unknown parameter {gname!r} (one or more of "
                            f"{', '.join(ESTIMATE_GROUPS)}, comma separated)")
    for gname in ESTIMATE_GROUPS:  # a fixed order, whatever the order asked
        if gname not in groups:
            continue
        if gname == "young":
            sd = mc.modulus_spread or PRIOR_SD["young"]
            out += [Estimated("young", r.young, r.young, sd, 0.05 * r.young, ring=i)
                    for i, r in enumerate(arm.rings)]
        elif gname == "helix_angle":
            out += [Estimated("helix_angle", r.helix_angle, 1.0, PRIOR_SD["helix_angle"],
                              -1.5, ring=i) for i, r in enumerate(arm.rings)]
        elif gname == "gain":
            sd = mc.gain_spread or PRIOR_SD["gain"]
            out += [Estimated("gain", g, 1.0, sd, 0.05, ring=i, sector=j)
                    for i, r in enumerate(arm.rings) for j, g in enumerate(r.per_sector("gain"))]
        elif gname == "payload":
            rho = sc.loads.density if sc.loads.density is not None else arm.density
            if not rho:
                raise LoopError("--estimate payload: the scenario's [loads] has no density, so "
                                "a payload's scale (the arm's mass) is unknown")
            m_ref = rho * section(arm).area * arm.length
            lo_hi = mc.payload
            sd = ((lo_hi[1] - lo_hi[0]) / math.sqrt(12) / m_ref if lo_hi is not None
                  and lo_hi[1] > lo_hi[0] else PRIOR_SD["payload"])
            nominal = (float(sc.loads.tip_mass) if lo_hi is None else 0.5 * (lo_hi[0] + lo_hi[1]))
            out.append(Estimated("payload", nominal, m_ref, sd, 0.0))
        elif gname == "tilt":
            if tilt_axes(sc.loads.gravity) is None:
                raise LoopError("--estimate tilt: the scenario's [loads] has no gravity to tilt")
            sd = math.radians(mc.gravity_direction_spread or PRIOR_SD["tilt"])
            out += [Estimated("tilt", 0.0, 1.0, sd, index=k) for k in range(2)]
    return tuple(out)


def estimated_system(sc: Scenario, params: tuple[Estimated, ...], values) -> tuple:
    """``(arm, loads)`` of ``sc`` with the estimated ``values`` substituted (arm keys as
    :func:`twin.control.calibrate.apply`; the payload replaces the tip mass; the tilt rotates
    gravity about :func:`tilt_axes`)."""
    from twin.control.calibrate import Parameter, apply

    arm_p = [(Parameter(p.quantity, p.nominal, p.scale, ring=p.ring, sector=p.sector), v)
             for p, v in zip(params, values, strict=True)
             if p.quantity in ("young", "helix_angle", "gain")]
    arm = sc.arm
    if arm_p:
        arm, _ = apply(arm, [p for p, _ in arm_p], [v for _, v in arm_p])
        if arm.core_young is not None and any(p.name == "young[0]" for p, _ in arm_p):
            f = dict((p.name, v) for p, v in arm_p)["young[0]"] / sc.arm.rings[0].young
            arm = dataclasses.replace(arm, core_young=sc.arm.core_young * f)  # as perturbed()
    loads = sc.loads
    named = {p.name: v for p, v in zip(params, values, strict=True)}
    if "payload" in named:
        loads = dataclasses.replace(loads, tip_mass=float(named["payload"]))
    if "tilt[0]" in named:
        e1, e2 = tilt_axes(loads.gravity)
        R = exp_so3(named["tilt[0]"] * e1 + named["tilt[1]"] * e2)
        loads = dataclasses.replace(loads, gravity=tuple(float(x) for x in
                                                         R @ np.asarray(loads.gravity)))
    return arm, loads


__all__ = ["ESTIMATE_GROUPS", "PRIOR_SD", "Estimated", "estimate_parameters",
           "estimated_system", "tilt_axes"]

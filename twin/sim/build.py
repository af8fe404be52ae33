"""Build the digital twin's MuJoCo model from an arm and plain physical parameters.

:func:`build_spec` returns an :class:`mujoco.MjSpec` of a clamped chain of ``N`` capsule
segments whose rest configuration is the intrinsic shape of an activation (:mod:`twin.sim.rest`),
with one zero-force actuator per fiber sector (its control is the sector's activation ``gamma``)
and the obstacles as static geoms (docs/physics.md Sec. 9: joint springs (9.6), damping (9.7)).
:func:`to_mjcf` turns it into MJCF text for MuJoCo's viewer.

Nothing here needs a scenario file: :class:`~twin.sim.params.TwinParams` takes plain numbers,
its obstacles are :mod:`twin.spec.obstacles` objects.

Names in the generated model (stable, used by :mod:`twin.sim.twin`): bodies ``seg{k}``
(``k = 0..N-1``) and ``tip``; joints ``slide{k}``, then ``twist{k}`` and the ball ``bend{k}``
(representation ``ball_twist``) or ``bend1_{k}``, ``bend2_{k}``, ``twist{k}`` (``hinges``), for
``k = 0..N`` (joint ``N`` in the tip body); geoms ``seg{k}`` and ``obstacle{i}``; sites
``base`` and ``tip``; actuators ``gamma{i}_{j}`` (ring ``i`` innermost first, sector ``j``);
keyframe ``rest``.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from twin.lie import frame_with_z
from twin.model.activation import check_activation
from twin.model.section import section
from twin.sim.errors import TwinBuildError
from twin.sim.loads import TwinLoads
from twin.sim.params import INTEGRATORS, MassSection, TwinParams, mass_section, resolved
from twin.sim.rest import RestConfig, choose_representation, joint_springs, rest_configuration
from twin.spec.arm import Arm
from twin.spec.obstacles import FreeObject, Obstacle, by_kind, check_base_clear

# The arm's capsules collide with obstacles only (never with each other: neighbouring capsules
# overlap at every joint by construction): arm contype 1 / conaffinity 2, obstacles 2 / 1.
_ARM_CONTYPE, _ARM_CONAFFINITY = 1, 2
_OBS_CONTYPE, _OBS_CONAFFINITY = 2, 1
# Free objects collide with the arm, the obstacles and each other.
_OBJ_CONTYPE, _OBJ_CONAFFINITY = 3, 3
_TIP_MASS_FRACTION = 0.25  # share of the last segment's mass carried by the tip body
_TWIST_ARMATURE = 0.01  # twist-hinge armature, in units of a segment's polar inertia rho J dZ
#: Drag coefficient of a circular cylinder in cross-flow, C_D ~ 1.2 for 1e3 < Re < 2e5 (White,
#: Fluid Mechanics, Fig. 7.16; Hoerner, Fluid-Dynamic Drag, 1965, Ch. 3): docs/physics.md (10.2).
CYLINDER_DRAG = 1.2


def slender_body_drag(arm: Arm, viscosity: float) -> float:
    """Slender-body (Stokes) normal drag per unit length of the arm, ``c_n = 4 pi beta /
    (ln(L / R0) + 1/2)`` (Cox 1970; docs/physics.md (10.5); ``R0`` at the clamp)."""
    return 4 * math.pi * viscosity / (math.log(arm.length / arm.outer_radius) + 0.5)


def model_viscosity(arm: Arm, params: TwinParams) -> float:
    """``opt.viscosity`` of the twin's model: MuJoCo's ellipsoid model drags every body with
    a sphere's Stokes force ``6 pi beta r_D v`` (``r_D = r + l/6`` for a segment), so with the
    fluid's ``beta`` the chain's linear drag per length, ``6 pi beta (r / l + 1/6)``, grows
    like ``N`` (6x / 11x / 22x slender-body theory at N = 20 / 40 / 80 on si_one_ring,
    docs/physics.md Sec. 10.2). The twin scales ``beta`` so that it is slender-body theory's
    :func:`slender_body_drag` per length at every ``N``; with free objects or a host in the
    scene (their bodies need the true ``beta``: one viscosity for the model) it keeps ``beta``
    and says so
    (:func:`drag_note`)."""
    beta = params.loads.fluid_viscosity
    if beta == 0 or params.objects or params.host is not None:
        return beta
    l = arm.length / params.n_segments
    return slender_body_drag(arm, beta) * l / (6 * math.pi * (arm.outer_radius + l / 6))


def drag_note(arm: Arm, params: TwinParams) -> str:
    """A warning when the twin's linear (viscous) drag is not slender-body theory's (the
    fluid's viscosity kept for free objects, :func:`model_viscosity`), else ``""``."""
    beta = params.loads.fluid_viscosity
    if beta == 0 or not (params.objects or params.host is not None):
        return ""
    l = arm.length / params.n_segments
    ratio = 6 * math.pi * beta * (arm.outer_radius / l + 1 / 6) / slender_body_drag(arm, beta)
    return (f"with free objects or a host the fluid's viscosity is kept for their bodies, so "
            f"the arm's viscous "
            f"drag per length is {ratio:.3g} x slender-body theory at N = {params.n_segments} "
            "(it grows like N; docs/physics.md Sec. 10.2): small-amplitude decay in the fluid "
            "is too fast; quasi-static answers are not affected")


def fluid_coefficients(radius: float, length: float, drag: float = CYLINDER_DRAG) -> list:
    """MuJoCo ``fluidcoef`` ``[blunt, slender, angular, Kutta, Magnus]`` of one capsule segment
    (radius ``r``, chord ``l``) so that the ellipsoid model's cross-flow drag per unit length is a
    cylinder's, ``rho_f C_D r |v| v`` (docs/physics.md (10.2)): MuJoCo's ellipsoid of the capsule
    has semi-axes ``(r, r, l/2 + r)``, so ``C_blunt = C_D l / (pi (l/2 + r))``. The slender,
    angular, Kutta and Magnus terms are off (0): the drag of the chain is that of its segments'
    translation; a circular section has no Kutta lift (docs/physics.md Sec. 10 on what this
    misses)."""
    return [float(drag * length / (math.pi * (length / 2 + radius))), 0.0, 0.0, 0.0, 0.0]


#: Drag coefficients ``C_D`` (on the frontal area) of the free objects' shapes in the ellipsoid
#: model (docs/physics.md Sec. 10.1): a smooth sphere at 1e3 < Re < 2e5 (White, *Fluid
#: Mechanics*, Fig. 7.16), a cube and a short cylinder face-on (Hoerner, *Fluid-Dynamic Drag*):
#: the sphere's ellipsoid is the sphere itself; a box's or a cylinder's is MuJoCo's equivalent
#: inertia ellipsoid, so theirs is an estimate.
OBJECT_DRAG = {"Sphere": 0.47, "Box": 1.05, "Cylinder": 0.82}
#: Angular drag of a free object in the ellipsoid model (MuJoCo's default): a spinning
#: object in a fluid slows down.
OBJECT_ANGULAR_DRAG = 1.5


def object_fluid_coefficients(shape) -> list:
    """MuJoCo ``fluidcoef`` ``[blunt, slender, angular, Kutta, Magnus]`` of a free object: the
    ellipsoid model's quadratic drag ``rho_f C_blunt A |v| v`` is ``(1/2) rho_f C_D A v^2`` with
    ``C_blunt = C_D / 2`` (:data:`OBJECT_DRAG`; ``A`` the ellipsoid's frontal area, ``pi r^2``
    for a sphere), angular drag :data:`OBJECT_ANGULAR_DRAG`, no slender, Kutta or Magnus
    terms; the viscous term is MuJoCo's Stokes drag ``6 pi beta r_D v`` (exact for a sphere)."""
    return [OBJECT_DRAG[type(shape).__name__] / 2, 0.0, OBJECT_ANGULAR_DRAG, 0.0, 0.0]


#: Constraint-solver residual, relative to the arm's moment scale ``K1 / L`` (see
#: :func:`solver_tolerance`): far above round-off (~1e-16), far below any contact force of interest.
SOLVER_RESIDUAL = 1e-10
#: Convex-collision (ccd) tolerance in units of ``R0``: 2.5e-6 R0 is MuJoCo's default 1e-6 at the
#: paper's R0 = 0.4, so those models are unchanged; an SI arm (R0 ~ 1e-2 m) gets the same precision.
CCD_TOLERANCE = 2.5e-6
#: No-slip passes with free objects (docs/contact.md: a box resting on the arm crept 3e-4 L per
#: 1000 steps with friction 0.8 without them, 1e-11 L with 10).
NOSLIP_ITERATIONS = 10
_DOFS_PER_NODE = {"ball_twist": 5, "hinges": 4, "ball": 4}


def _quat_of(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    return q


def inertia_trace(arm: Arm, params: TwinParams) -> float:
    """Estimate of the trace of the twin's inertia matrix ``tr M`` (straight arm at rest): each
    node's two bending DOFs carry the outboard arm, ``rho A (L - Z)^3 / 3 + m_t (L - Z)^2``, its
    slide ``rho A (L - Z) + m_t`` (twist DOFs are negligible). Like MuJoCo's own trace it mixes
    ``mass`` and ``mass length^2`` terms."""
    N = int(params.n_segments)
    L = arm.length
    mu = mass_section(arm, params).mass_per_length
    mt = float(params.loads.tip_mass)
    out = L - np.linspace(0.0, L, N + 1)[:-1]  # outboard length at joints 0..N-1
    return float(np.sum(2 * (mu * out**3 / 3 + mt * out**2) + mu * out + mt))


def solver_tolerance(arm: Arm, params: TwinParams) -> float:
    """``opt.tolerance`` for the twin, so that contact converges at any units (docs/contact.md).

    MuJoCo's Newton solver stops when the cost improvement, the Newton decrement or the gradient
    norm, each divided by the trace of the inertia matrix ``tr M``, falls below one *absolute*
    tolerance (default ``1e-8``). For a residual generalized force ``g`` the improvement is about
    ``g^2 / (tr M / n_v)`` and the gradient ``|g|``; both divided by ``tr M`` are tiny for the
    paper's arms (density 1: accelerations ~1e-10), so the solver stopped after 0-1 iterations
    and contact forces were wrong by up to x1e4. Here the tolerance is chosen so that *both*
    criteria mean ``|g| <= eps K1 / L`` (``eps =`` :data:`SOLVER_RESIDUAL`)::

        tol = min(eps F / tr M, eps^2 F^2 n_v / (tr M)^2),     F = K1 / L

    with ``tr M`` from :func:`inertia_trace`: the same arm in any units stops at the same
    relative residual.
    """
    tr = inertia_trace(arm, params)
    rep = choose_representation(section(arm).K, params.representation)
    nv = _DOFS_PER_NODE[rep] * (int(params.n_segments) + 1)
    F = float(section(arm).K[1]) / arm.length
    eps = SOLVER_RESIDUAL
    return min(eps * F / tr, (eps * F) ** 2 * nv / tr**2)


def segment_inertials(ms: MassSection, rest: RestConfig, dZ: float):
    """Mass ``(N,)``, COM position along the chord ``(N,)`` and principal inertia ``(N, 3)`` of
    the segment bodies for a rest configuration (mass per reference length ``rho A`` does not
    change with stretch; the last segment hands ``1/4`` of its mass to the tip body and moves its
    COM to ``l/3`` so that the first moment of the last segment is unchanged). For a tapered arm
    ``ms`` is the section at ``Z = 0`` and each segment's mass and polar inertia scale with the
    local area and polar moment at its midpoint (``rest.area_scale``, ``rest.polar_scale``)."""
    m_seg = ms.mass_per_length * dZ
    mass = m_seg * rest.area_scale  # tapered arms: the local area at the segment midpoint
    mass[-1] *= 1 - _TIP_MASS_FRACTION
    com = rest.lengths / 2
    com[-1] = rest.lengths[-1] * (0.5 - _TIP_MASS_FRACTION) / (1 - _TIP_MASS_FRACTION)
    share = mass / (m_seg * rest.area_scale)
    Izz = ms.polar * dZ * rest.polar_scale * share
    Ixx = mass * rest.lengths**2 / 12 + 0.5 * Izz
    inertia = np.stack([Ixx, Ixx, Izz], axis=-1)
    return mass, com, inertia


# ------------------------------------------------------------------------------------------
# The model
# ------------------------------------------------------------------------------------------


def build_spec(arm: Arm, params: TwinParams | None = None, gamma=None) -> mujoco.MjSpec:
    """The twin's :class:`mujoco.MjSpec`, at rest in the intrinsic shape of ``gamma``
    (default zero activation, the straight arm).

    Raises:
        TwinBuildError: bad parameters; SpecError: an obstacle that intersects the clamped base.
        NonPhysicalActivation: ``gamma`` gives ``zeta_hat <= 0``.
    """
    params = params or TwinParams()
    if params.host is not None:
        raise TwinBuildError("build_spec builds the standalone twin; a twin in a host model "
                             "is built by twin.sim.host.twin_spec")
    g = np.zeros(arm.n_gamma) if gamma is None else check_activation(arm, gamma)
    R0 = arm.outer_radius
    L = arm.length
    res = resolved(arm, params)
    check_base_clear(params.obstacles, arm.outer_radius)
    rest = rest_configuration(arm, g, int(params.n_segments))

    spec = mujoco.MjSpec()
    spec.modelname = f"twin_{arm.name}"
    spec.compiler.degree = False
    opt = spec.option
    opt.timestep = res["timestep"]
    opt.integrator = INTEGRATORS[params.integrator]
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    TwinLoads(params.loads).set_options(opt)  # gravity and the fluid (twin.sim.loads)
    if params.loads.fluid_viscosity:  # linear drag per length independent of N
        opt.viscosity = model_viscosity(arm, params)
    if params.obstacles or params.objects or params.host is not None:
        # only contacts make constraints: without any the solver never runs, and the model
        # (and the MJCF of recordings made before) stays MuJoCo's default
        opt.tolerance = solver_tolerance(arm, params)
        opt.ccd_tolerance = CCD_TOLERANCE * R0
    if params.objects:  # soft friction lets an undamped free object creep: no-slip pass
        opt.noslip_iterations = NOSLIP_ITERATIONS
        opt.noslip_tolerance = opt.tolerance
    spec.stat.extent = L
    spec.stat.center = [0.0, 0.0, L / 2]
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960

    world = spec.worldbody
    world.add_light(name="key", pos=[0, -2 * L, 3 * L], dir=[0, 2, -3],
                    type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    world.add_site(name="base", pos=[0, 0, 0], size=[0.6 * R0, 0, 0], rgba=[0.3, 0.3, 0.3, 1])

    solref, solimp = contact_parameters(arm, params)
    _add_chain(world, arm, params, rest, solref, solimp)

    for i, ob in enumerate(params.obstacles):
        add_obstacle(world, i, ob, arm, params, solref, solimp)
    for i, ob in enumerate(params.objects):
        _add_free_object(world, i, ob, params, solref, solimp, L)

    _add_actuators(spec, arm, params)
    key = spec.add_key(name="rest")
    key.ctrl = g
    if params.activation_timeconst > 0:
        key.act = g
    return spec


def _condim(params: TwinParams) -> int:
    """Contact dimensionality: 3 (normal and sliding friction), or 1 without friction (with
    ``friction = 0`` the pyramidal cone's four edges coincide, and the solver's zero-iteration
    exit accepted warm-started forces 1e3 x too large: docs/contact.md)."""
    return 3 if params.friction > 0 else 1


def contact_parameters(arm: Arm, params: TwinParams) -> tuple[list, list]:
    """``solref`` (time constant ``contact_timeconst``, critically damped) and ``solimp``
    (``width`` in units of ``R0``) of every contact geom."""
    solimp = [params.contact_solimp[0], params.contact_solimp[1],
              params.contact_solimp[2] * arm.outer_radius, 0.5, 2.0]
    return [resolved(arm, params)["contact_timeconst"], 1.0], solimp


def _add_chain(world, arm: Arm, params: TwinParams, rest: RestConfig, solref, solimp) -> None:
    """The segment bodies ``seg0 .. seg{N-1}`` (capsules, joints at their origins) and the tip
    body, each the child of the one before, at the rest configuration ``rest``."""
    N = int(params.n_segments)
    R0 = arm.outer_radius
    dZ = arm.length / N
    tau_d = resolved(arm, params)["damping"]
    representation = choose_representation(section(arm).K, params.representation)
    springs = joint_springs(rest.stiffness, representation)
    ms = mass_section(arm, params)
    mass, com, inertia = segment_inertials(ms, rest, dZ)
    m_seg = ms.mass_per_length * dZ
    parent = world
    for k in range(N):
        body = parent.add_body(name=f"seg{k}", pos=rest.body_pos[k], quat=rest.body_quat[k])
        body.explicitinertial = True
        body.mass = float(mass[k])
        body.ipos = [0.0, 0.0, float(com[k])]
        body.inertia = inertia[k]
        _add_joints(body, k, rest, springs, representation, tau_d,
                    _TWIST_ARMATURE * ms.polar * dZ)
        l = float(rest.lengths[k])
        geom = body.add_geom(name=f"seg{k}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                      size=[float(rest.radii[k]), l / 2, 0], pos=[0, 0, l / 2],
                      contype=_ARM_CONTYPE, conaffinity=_ARM_CONAFFINITY,
                      friction=[params.friction, 0.005, 1e-4],
                      solref=solref, solimp=solimp, condim=_condim(params),
                      rgba=[0.85, 0.45, 0.3, 1] if k % 2 == 0 else [0.8, 0.4, 0.26, 1],
                      mass=0.0)
        if params.loads.fluid:
            geom.fluid_ellipsoid = 1.0
            geom.fluid_coefs = fluid_coefficients(float(rest.radii[k]), l)
        parent = body
    tip = parent.add_body(name="tip", pos=rest.body_pos[N], quat=rest.body_quat[N])
    tip.explicitinertial = True
    m_tip = _TIP_MASS_FRACTION * m_seg * float(rest.area_scale[-1]) + params.loads.tip_mass
    tip.mass = m_tip
    tip.ipos = [0.0, 0.0, 0.0]
    tip.inertia = np.full(3, 0.4 * m_tip * float(rest.radii[-1]) ** 2)
    _add_joints(tip, N, rest, springs, representation, tau_d, _TWIST_ARMATURE * ms.polar * dZ)
    tip.add_site(name="tip", size=[0.5 * R0, 0, 0], rgba=[0.2, 0.6, 0.9, 1])
    if params.loads.fluid:
        _add_tip_fluid_geom(tip, R0)


def _add_tip_fluid_geom(tip, R0: float) -> None:
    """A tiny massless, non-colliding ellipsoid-model geom with zero coefficients on the tip
    body: without a geom of its own MuJoCo would drag the tip body with its inertia-box model
    (measured: +20% on the drag of the whole si_one_ring arm; docs/physics.md Sec. 10)."""
    g = tip.add_geom(name="tip_fluid", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                     size=[1e-3 * R0, 0, 0], contype=0, conaffinity=0, mass=0.0,
                     rgba=[0, 0, 0, 0], group=4)
    g.fluid_ellipsoid = 1.0
    g.fluid_coefs = [0.0, 0.0, 0.0, 0.0, 0.0]


def _add_actuators(spec: mujoco.MjSpec, arm: Arm, params: TwinParams) -> None:
    """One zero-force actuator per fiber sector, ``gamma{ring}_{sector}``: its control is the
    sector's activation (``ctrlrange`` the bounds, ``filterexact`` activation dynamics)."""
    bounds = params.bounds(arm.n_gamma)
    for i, (ring, sl) in enumerate(zip(arm.rings, arm.ring_slices, strict=True)):
        for j in range(sl.stop - sl.start):
            a = spec.add_actuator(name=f"gamma{i}_{j}")
            a.trntype = mujoco.mjtTrn.mjTRN_JOINT
            a.target = "slide0"
            a.gear = [0.0] * 6  # no transmission: the actuator exerts exactly zero force
            a.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            a.gainprm = [0.0] * 10
            a.biastype = mujoco.mjtBias.mjBIAS_NONE
            a.biasprm = [0.0] * 10
            if bounds is not None:
                rng = [float(bounds[0][sl.start + j]), float(bounds[1][sl.start + j])]
                a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
                a.ctrlrange = rng
            else:
                a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
            if params.activation_timeconst > 0:
                a.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
                a.dynprm = [params.activation_timeconst] + [0.0] * 9
                if bounds is not None:
                    a.actlimited = mujoco.mjtLimited.mjLIMITED_TRUE
                    a.actrange = rng
            a.info = f"{ring.name or f'ring{i}'} sector {j}: activation gamma (no force)"


def _add_joints(body, k: int, rest: RestConfig, springs, representation: str, tau_d: float,
                twist_armature: float):
    """Joint ``k`` at the origin of body ``k``: slide first (along the mid-frame tangent), then
    the rotational springs of the representation (:func:`twin.sim.rest.joint_springs`): three
    hinges, or a twist hinge followed by the ball joint."""

    def add(name, jtype, key, axis=None, armature=0.0):
        kk = float(springs[key][k])
        kw = {} if axis is None else {"axis": axis}
        body.add_joint(name=name, type=jtype, stiffness=[kk, 0, 0], damping=[tau_d * kk, 0, 0],
                       armature=armature, **kw)

    H = mujoco.mjtJoint.mjJNT_HINGE
    add(f"slide{k}", mujoco.mjtJoint.mjJNT_SLIDE, "slide", rest.slide_axes[k])
    if representation == "hinges":
        add(f"bend1_{k}", H, "bend1", rest.hinge_axes[k, 0])
        add(f"bend2_{k}", H, "bend2", rest.hinge_axes[k, 1])
        add(f"twist{k}", H, "twist", rest.hinge_axes[k, 2])
        return
    if representation == "ball_twist":  # MuJoCo allows no rotation after a ball joint
        # The twist hinge and the ball's rotation about the same axis move the same bodies: the
        # difference of the two is a massless internal motion held only by the springs. A small
        # armature gives it inertia so that the mass matrix is regular.
        add(f"twist{k}", H, "twist", rest.hinge_axes[k, 2], armature=twist_armature)
    add(f"bend{k}", mujoco.mjtJoint.mjJNT_BALL, "ball")


def _far(ob, L: float) -> float:
    """Half-length of an infinite cylinder's geom: far longer than anything the arm can
    reach."""
    return 10 * L + np.linalg.norm(ob.center)


#: Each shape kind's MuJoCo geom (``type``, ``size``, ``pos``, ``quat``; :func:`by_kind`):
#: obstacles are placed at ``pos``, free objects' geoms at their body's origin.
_GEOMS = {
    "sphere": lambda ob, L: dict(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[ob.radius, 0, 0],
                                 pos=ob.center),
    "cylinder": lambda ob, L: dict(
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[ob.radius, ob.length / 2 if ob.length is not None else _far(ob, L), 0],
        pos=ob.center, quat=_quat_of(frame_with_z(np.asarray(ob.axis)))),
    "box": lambda ob, L: dict(type=mujoco.mjtGeom.mjGEOM_BOX, size=list(ob.half_sizes),
                              pos=ob.center, quat=_quat_of(np.asarray(ob.rotation))),
    # MuJoCo's plane is solid on the z < 0 side of its frame
    "halfspace": lambda ob, L: dict(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1.0],
                                    pos=ob.point,
                                    quat=_quat_of(frame_with_z(np.asarray(ob.normal)))),
    "capsule": lambda ob, L: dict(type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                                  size=[ob.radius, ob.length / 2, 0], pos=ob.center,
                                  quat=_quat_of(frame_with_z(np.asarray(ob.axis)))),
}


def shape_geom(ob, L: float) -> dict:
    """The MuJoCo geom of a shape (:data:`_GEOMS`); ``L``: the arm's length."""
    return by_kind(_GEOMS, ob, "twin.sim.build")(ob, L)


def add_obstacle(world, i, ob: Obstacle, arm: Arm, params: TwinParams, solref, solimp, *,
                 prefix: str = "") -> None:
    """Obstacle ``i`` as a static geom ``{prefix}obstacle{i}`` of body ``world``."""
    common = dict(name=f"{prefix}obstacle{i}", contype=_OBS_CONTYPE, conaffinity=_OBS_CONAFFINITY,
                  friction=[params.friction, 0.005, 1e-4], solref=solref, solimp=solimp,
                  condim=_condim(params), rgba=[0.55, 0.6, 0.7, 0.6])
    if ob.name:
        common["info"] = ob.name
    world.add_geom(**shape_geom(ob, arm.length), **common)


def _add_free_object(world, i, ob: FreeObject, params: TwinParams, solref, solimp, L: float):
    """Free object ``i``: body and geom ``object{i}`` with a free joint ``object{i}`` at its
    initial pose, its mass from the object (uniform density, inertia of the shape)."""
    sh = ob.shape
    body = world.add_body(name=f"object{i}", pos=list(sh.center))
    if ob.name:
        body.info = ob.name
    body.add_freejoint(name=f"object{i}")
    common = dict(name=f"object{i}", contype=_OBJ_CONTYPE, conaffinity=_OBJ_CONAFFINITY,
                  friction=[params.friction, 0.005, 1e-4], solref=solref, solimp=solimp,
                  condim=_condim(params), rgba=[0.35, 0.6, 0.35, 1], mass=ob.mass)
    geom = shape_geom(sh, L)
    del geom["pos"]  # at the body's origin, the object's centre
    geom = body.add_geom(**geom, **common)
    if params.loads.fluid:  # the drag of the arm's model (buoyancy: Twin's xfrc_applied)
        geom.fluid_ellipsoid = 1.0
        geom.fluid_coefs = object_fluid_coefficients(sh)


def to_mjcf(spec: mujoco.MjSpec) -> str:
    """MJCF text of a built spec, loadable by MuJoCo's viewer (``mujoco.viewer``, ``simulate``).

    Saved as written (``compiler.savecompiled = false``), so every number is exact and the file
    compiles to the same model.
    """
    spec.compiler.savecompiled = False
    return spec.to_xml()


def save_mjcf(spec: mujoco.MjSpec, path) -> str:
    """Write :func:`to_mjcf` to ``path``; returns the path as a string."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(to_mjcf(spec))
    return str(p)


__all__ = ["CCD_TOLERANCE", "NOSLIP_ITERATIONS", "OBJECT_ANGULAR_DRAG", "OBJECT_DRAG",
           "SOLVER_RESIDUAL", "add_obstacle", "build_spec", "drag_note", "model_viscosity",
           "object_fluid_coefficients", "slender_body_drag",
           "contact_parameters",
           "inertia_trace", "save_mjcf", "segment_inertials", "shape_geom", "solver_tolerance",
           "to_mjcf"]

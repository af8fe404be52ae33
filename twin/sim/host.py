"""The twin inside a user's own MuJoCo model: the arm built into a host MJCF or ``MjSpec``.

:func:`hosted_spec` attaches the twin's chain (bodies, joints, capsules, the sector actuators)
at a named *mount* site of the host, every name prefixed (``TwinParams.prefix``, default
``"twin/"``), so nothing clashes: ``twin/seg0 .. twin/tip``, ``twin/gamma0_0``, ... The clamp
is the site's frame: the arm starts along the site's ``z`` axis. The arm is the child of a
massless body ``{prefix}mount`` welded to the site's body at the site's pose, so a mount that
moves (a slide or hinge joint, a free base) carries the arm, and the arm's weight loads it.

Frames: everything the scenario gives in the arm's frame (obstacles, free objects, ``[loads]``
gravity and tip loads; the clamp at the origin, ``d3 = +z``) is placed in the host's world by
the mount's pose at the host's ``qpos0``: obstacles are static geoms of a body
``{prefix}scene``, free objects free bodies ``{prefix}object{i}``, and the host's gravity is
the scenario's rotated into the world. The twin sets the host's simulation options to its own
(timestep, integrator, solver and tolerances: :func:`twin.sim.build.build_spec`); it writes only
its own fields at run time (:class:`twin.sim.twin.Twin`): its ``ctrl``/``act`` entries, its
bodies' and joints' rest fields, and on reset its own ``qpos``/``qvel``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np

from twin.sim.build import (
    CCD_TOLERANCE,
    add_obstacle,
    build_spec,
    contact_parameters,
    solver_tolerance,
)
from twin.sim.errors import TwinBuildError
from twin.sim.loads import TwinLoads


def load_host(host) -> mujoco.MjSpec:
    """A copy of the host: an ``MjSpec`` (copied, the caller's is not changed) or an MJCF path."""
    if isinstance(host, mujoco.MjSpec):
        return host.copy()
    path = Path(host)
    if not path.is_file():
        raise TwinBuildError(f"TwinParams.host: no such file: {path}")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except (ValueError, mujoco.FatalError) as e:
        raise TwinBuildError(f"TwinParams.host: {path} is not a valid MJCF model: "
                             f"{str(e).splitlines()[0]}") from None


def mount_pose(host: mujoco.MjSpec, mount: str):
    """The mount site: its pose in its body (``pos``, ``quat``) and in the world at the host's
    ``qpos0`` (``pos``, ``(3, 3)`` rotation), from a compiled copy of the host."""
    if host.site(mount) is None:
        sites = [s.name for s in host.sites if s.name]
        raise TwinBuildError(f"TwinParams.mount: the host has no site {mount!r} (its named "
                             f"sites: {', '.join(sites) or 'none'})")
    try:
        m = host.copy().compile()
    except ValueError as e:
        raise TwinBuildError(f"TwinParams.host: the host does not compile: "
                             f"{str(e).splitlines()[0]}") from None
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, mount)
    return (m.site_pos[i].copy(), m.site_quat[i].copy(), d.site_xpos[i].copy(),
            d.site_xmat[i].reshape(3, 3).copy())


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    return q


_OPTIONS = ("timestep", "integrator", "solver", "tolerance", "ccd_tolerance",
            "noslip_iterations", "noslip_tolerance")


def twin_spec(arm, params, gamma) -> mujoco.MjSpec:
    """The twin's spec: standalone (:func:`twin.sim.build.build_spec`), or attached to the host
    model of ``params.host`` (:func:`hosted_spec`)."""
    if params.host is None:
        return build_spec(arm, params, gamma)
    return hosted_spec(arm, params, gamma)


def hosted_spec(arm, params, gamma) -> mujoco.MjSpec:
    """The host's spec with the twin attached at ``params.mount`` (module docstring)."""
    prefix = params.prefix
    host = load_host(params.host)
    site_pos, site_quat, p0, R = mount_pose(host, params.mount)
    for kind, items in (("body", host.bodies), ("actuator", host.actuators)):
        clash = [e.name for e in items if e.name.startswith(prefix)]
        if clash:
            raise TwinBuildError(f"TwinParams.prefix: the host already has a {kind} named "
                                 f"{clash[0]!r}; choose another prefix")
    own_params = dataclasses.replace(params, host=None, mount=None, obstacles=())
    own = build_spec(arm, own_params, gamma)
    own.delete(own.key("rest"))  # a keyframe of the twin alone: attaching would copy it
    own.option.tolerance = solver_tolerance(arm, params)  # a host has contacts of its own
    own.option.ccd_tolerance = CCD_TOLERANCE * arm.outer_radius
    # the twin's options, also in its own spec: the attach finds no conflict to warn about
    TwinLoads(params.loads, R).set_options(own.option)  # gravity in the host's world
    if (host.option.density or host.option.viscosity) and not params.loads.fluid:
        raise TwinBuildError(
            f"[twin] host: the host model has a fluid (density {host.option.density:g}, "
            f"viscosity {host.option.viscosity:g}) but [loads] has none: set fluid_density and "
            "fluid_viscosity, so that the arm's buoyancy and drag are the host's fluid's")
    # one fluid for the scene: the scenario's (the arm's buoyancy and drag come from it)
    for name in _OPTIONS + ("gravity", "density", "viscosity"):
        setattr(host.option, name, getattr(own.option, name))
    host.option.enableflags |= own.option.enableflags
    own.option.enableflags = host.option.enableflags
    site = host.site(params.mount)
    mount = site.parent.add_body(name=f"{prefix}mount", pos=site_pos, quat=site_quat)
    mount.add_frame().attach_body(own.body("seg0"), prefix, "")
    if params.obstacles:
        scene = host.worldbody.add_body(name=f"{prefix}scene", pos=p0, quat=_quat(R))
        solref, solimp = contact_parameters(arm, params)
        for i, ob in enumerate(params.obstacles):
            add_obstacle(scene, i, ob, arm, params, solref, solimp, prefix=prefix)
    for i in range(len(params.objects)):
        host.worldbody.add_frame(pos=p0, quat=_quat(R)).attach_body(
            own.body(f"object{i}"), prefix, "")
    return host


__all__ = ["hosted_spec", "load_host", "mount_pose", "twin_spec"]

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
the scenario's rotated into the world. The twin sets the host's simulation options it needs to
its own (:data:`NEEDED_OPTIONS`: timestep, integrator, solver and tolerances,
:func:`twin.sim.build.build_spec`; the no-slip pass only with free objects) and keeps the
host's others; every option it changed is reported (:func:`host_option_changes`: stderr, the
run's result, the recording's ``twin.host_options``). It writes only
its own fields at run time (:class:`twin.sim.twin.Twin`): its ``ctrl``/``act`` entries, its
bodies' and joints' rest fields, and on reset its own ``qpos``/``qvel``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import NamedTuple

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


#: The host's simulation options the twin needs its own values of, and why (everything else
#: of the host's ``<option>`` stays as the host has it). The no-slip pass only with free
#: objects (docs/contact.md).
NEEDED_OPTIONS = {
    "timestep": "the twin's quasi-static step (docs/twin.md): an arm settles in tens of steps",
    "integrator": "implicit in the arm's joint springs, stable at that step",
    "solver": "Newton, for contact forces to the arm's own tolerance (docs/contact.md)",
    "tolerance": "the constraint solver's residual relative to the arm's K1 / L "
                 "(docs/contact.md)",
    "ccd_tolerance": "convex collision to 2.5e-6 R0 (docs/contact.md)",
}
NOSLIP_OPTIONS = {"noslip_iterations": "the no-slip pass free objects need (docs/contact.md)",
                  "noslip_tolerance": "the no-slip pass free objects need (docs/contact.md)"}


class HostOption(NamedTuple):
    """One of the host's simulation options the twin changed: its ``name``, the ``host``'s
    value, the ``twin``'s and ``why`` (recorded and reported once per run)."""

    name: str
    host: float | int | str
    twin: float | int | str
    why: str

    def describe(self) -> str:
        return f"{self.name} {self.host} -> {self.twin} ({self.why})"


def _needed(params) -> dict[str, str]:
    return {**NEEDED_OPTIONS, **(NOSLIP_OPTIONS if params.objects else {})}


def _value(opt, name: str):
    v = getattr(opt, name)
    if name == "integrator":
        return mujoco.mjtIntegrator(int(v)).name
    if name == "solver":
        return mujoco.mjtSolver(int(v)).name
    return float(v) if isinstance(v, float) else int(v)


def host_option_changes(params, model: mujoco.MjModel) -> tuple[HostOption, ...]:
    """The options of ``params.host`` that the twin's model ``model`` runs with other values
    of (:data:`NEEDED_OPTIONS`): what the run reports (stderr, its result, the recording)."""
    host = load_host(params.host)
    out = []
    for name, why in _needed(params).items():
        a, b = _value(host.option, name), _value(model.opt, name)
        if a != b:
            out.append(HostOption(name, a, b, why))
    a, b = (tuple(float(x) for x in o.gravity) for o in (host.option, model.opt))
    if not np.allclose(a, b, rtol=1e-12, atol=0.0):
        out.append(HostOption("gravity", a, b, "the scenario's [loads] gravity, rotated into "
                              "the host's world"))
    return tuple(out)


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
    # one fluid for the scene: the scenario's (the arm's buoyancy and drag come from it); of
    # the rest only what the twin needs (NEEDED_OPTIONS): the host keeps its other options
    needed = _needed(params)
    for name in ("timestep", "integrator", "solver", "tolerance", "ccd_tolerance",
                 "noslip_iterations", "noslip_tolerance"):
        if name in needed:
            setattr(host.option, name, getattr(own.option, name))
        else:
            setattr(own.option, name, getattr(host.option, name))
    for name in ("gravity", "density", "viscosity"):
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


__all__ = ["NEEDED_OPTIONS", "NOSLIP_OPTIONS", "HostOption", "host_option_changes",
           "hosted_spec", "load_host", "mount_pose", "twin_spec"]

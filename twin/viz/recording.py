"""Pictures of a twin run recording: the final state as a matplotlib figure (3-D view and three
projections: centerlines, the twin's settled pose at each waypoint of a path, base, target,
obstacles, the direction of gravity) and MuJoCo's offscreen render of the last logged state
(EGL or OSMesa, headless) with a floor, lights, the target and a framing camera.

Everything drawn comes from the recording: the centerlines from their channels, the target
from the scenario in the ``twin.scenario`` metadata (else the ``target`` entity of
``/twin/scene``), the obstacles and loads from ``twin.params``, the verdict from
``twin.result``, the waypoint ends from ``/twin/settle`` (docs/formats.md). The legend says
only what the run had: "twin (loaded)" only under a load, a gravity arrow only under gravity.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from twin.errors import RecordingError, TwinError
from twin.model.rod import gravity_number
from twin.record.errors import EmptyRecording
from twin.record.metadata import MODEL_ATTACHMENT, arm_to_dict
from twin.record.replay import RunRecording, load_run, restore_state, topic_messages
from twin.sim import to_mjcf
from twin.spec.obstacles import Obstacle, by_kind
from twin.spec.scenario import ConfigurationTerm, DirectionTerm, EndpointTerm, scenario_from_dict
from twin.viz import pyplot, save_figure

CENTERLINE_STYLES = {  # topic: (label, colour, line style); None: it depends on the loads
    "/twin/centerline": (None, "C0", "-"),
    "/model/centerline": ("intrinsic model (no loads)", "0.45", "--"),
    "/statics/centerline": (None, "C3", ":"),
}
_TARGET_COLOR = "crimson"
_OBSTACLE_COLOR = "slategray"
_GRAVITY_COLOR = "darkgreen"


@dataclass(frozen=True)
class Target:
    """What the run aimed at: ``kind`` "endpoint" (``points`` (1, 3)), "curve" (``points``
    (k, 3), the configuration target r_G(S_i)) or "direction" (``points`` (1, 3), unit d_G)."""

    kind: str
    points: np.ndarray
    label: str


def _final(run: RunRecording, topic: str) -> tuple[int, np.ndarray] | None:
    for t, m in topic_messages(run.recording, topic)[-1:]:
        return t, np.array([[p["x"], p["y"], p["z"]] for p in m["points"]], dtype=float)
    return None


def _points_of(m) -> np.ndarray:
    return np.array([[p["x"], p["y"], p["z"]] for p in m["points"]], dtype=float)


def waypoint_poses(run: RunRecording) -> list[np.ndarray]:
    """The twin's settled centerline ``(N+1, 3)`` at the end of each waypoint, in order.

    ``/twin/settle`` is stamped with each waypoint's end time (docs/formats.md). The pose there
    is the first ``/twin/centerline`` sample at that time: the next waypoint's start sample
    (its control applied, the state not yet stepped) or the run's final one. Where none has
    that time exactly (another version of twin), the last sample before it. A waypoint whose
    end is a later reset's time is left out: the samples there are of the reset state (twin
    validate resets only before its first waypoint)."""
    lines = topic_messages(run.recording, "/twin/centerline")
    ends = [t for t, _m in topic_messages(run.recording, "/twin/settle")]
    reset_times = {t for t, _g in run.resets}
    poses = []
    for t in ends:
        if t in reset_times and t != ends[-1]:
            continue
        exact = next((m for tm, m in lines if tm == t), None)
        if exact is None:
            before = [m for tm, m in lines if tm <= t]
            if not before:
                continue
            exact = before[-1]
        poses.append(_points_of(exact))
    return poses


def check_plottable(run: RunRecording) -> None:
    """Raise :class:`~twin.record.errors.EmptyRecording` unless a centerline was recorded (a
    figure of nothing is not an export)."""
    if not any(run.recording.channels.get(t) and run.recording.channels[t].message_count
               for t in CENTERLINE_STYLES):
        raise EmptyRecording(f"{run.path}: nothing to plot: no centerline messages")


def _target(term) -> Target | None:
    if isinstance(term, EndpointTerm):
        return Target("endpoint", np.array([term.target]), "target (endpoint)")
    if isinstance(term, ConfigurationTerm):
        return Target("curve", np.array(term.points), "target curve")
    if isinstance(term, DirectionTerm):
        return Target("direction", np.array([term.direction]), "target tip direction")
    return None


def run_targets(run: RunRecording) -> tuple[Target, ...]:
    """The run's targets: the objective terms of the recorded scenario (the arm inlined, so the
    scenario file need not exist), else the endpoint drawn in ``/twin/scene``."""
    sc_md = run.recording.metadata.get("twin.scenario", {})
    try:
        sc = scenario_from_dict({**json.loads(sc_md["json"]), "arm": arm_to_dict(run.arm)})
        return tuple(t for t in map(_target, sc.objective.terms) if t is not None)
    except (KeyError, ValueError, TypeError, TwinError):
        pass  # no scenario, or one another version of twin wrote: fall back to the scene
    for _t, scene in topic_messages(run.recording, "/twin/scene")[-1:]:
        for e in scene.get("entities", []):
            if e.get("id") == "target" and e.get("spheres"):
                p = e["spheres"][0]["pose"]["position"]
                return (Target("endpoint", np.array([[p["x"], p["y"], p["z"]]]),
                               "target (endpoint)"),)
    return ()


# ------------------------------------------------------------------------------------------
# geometry: the view box, obstacle surfaces clipped to it, 2-D hulls


def _frame(axis) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orthonormal ``(e1, e2, a)`` with ``a`` along ``axis``."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    helper = np.eye(3)[int(np.argmin(np.abs(a)))]
    e1 = np.cross(a, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(a, e1), a


def _bounds(ob: Obstacle) -> tuple[np.ndarray, np.ndarray] | None:
    """Axis-aligned bounds of a bounded obstacle, from its surface samples (None: infinite)."""
    if not ob.bounded:
        return None
    pts = np.vstack([g.reshape(-1, 3) for g in _surfaces(ob)])
    return pts.min(0), pts.max(0)


def view_box(points: np.ndarray, obstacles, length: float) -> tuple[np.ndarray, np.ndarray]:
    """A cube around ``points (n, 3)`` (the arm, base and targets), grown to hold the bounded
    obstacles near them (within ``length``, at most ``2 length`` across): far or huge ones
    would shrink the arm to a dot, and are clipped instead."""
    lo, hi = points.min(0), points.max(0)
    for ob in obstacles:
        b = _bounds(ob)
        if b is None:
            continue
        gap = np.max(np.maximum(b[0] - hi, lo - b[1]))
        if gap < length and np.max(b[1] - b[0]) <= 2 * length:
            lo, hi = np.minimum(lo, b[0]), np.maximum(hi, b[1])
    c, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo))
    half = 1.1 * half + 0.05 * length
    return c - half, c + half


_U = np.linspace(0, 2 * np.pi, 33)


def _sphere_surfaces(ob, lo, hi) -> list[np.ndarray]:
    v = np.linspace(0, np.pi, 17)
    d = np.stack([np.outer(np.cos(_U), np.sin(v)), np.outer(np.sin(_U), np.sin(v)),
                  np.outer(np.ones_like(_U), np.cos(v))], axis=-1)
    return [np.asarray(ob.center) + ob.radius * d]


def _cylinder_surfaces(ob, lo, hi) -> list[np.ndarray]:
    e1, e2, a = _frame(ob.axis)
    c = np.asarray(ob.center, dtype=float)
    if ob.length is None:  # infinite: the part of the axis that can meet the box
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])])
        s = (corners - c) @ a
        t0, t1 = s.min() - ob.radius, s.max() + ob.radius
    else:
        t0, t1 = -ob.length / 2, ob.length / 2
    ring = np.cos(_U)[:, None] * e1 + np.sin(_U)[:, None] * e2  # (33, 3)
    t = np.linspace(t0, t1, 41)
    grids = [c + ob.radius * ring[:, None, :] + t[None, :, None] * a]
    if ob.length is not None:
        rho = np.linspace(0.0, ob.radius, 5)
        for end in (t0, t1):
            grids.append(c + end * a + rho[None, :, None] * ring[:, None, :])
    return grids


def _box_surfaces(ob, lo, hi) -> list[np.ndarray]:
    R = np.asarray(ob.rotation, dtype=float)
    h = np.asarray(ob.half_sizes, dtype=float)
    g = np.linspace(-1.0, 1.0, 9)
    grids = []
    for k in range(3):
        i, j = [m for m in range(3) if m != k]
        for sign in (-1.0, 1.0):
            local = np.zeros((9, 9, 3))
            local[..., i], local[..., j] = np.meshgrid(g, g, indexing="ij")
            local[..., k] = sign
            grids.append(np.asarray(ob.center) + (local * h) @ R.T)
    return grids


def _halfspace_surfaces(ob, lo, hi) -> list[np.ndarray]:
    """Its boundary plane, clipped to the box."""
    e1, e2, n = _frame(ob.normal)
    p = np.asarray(ob.point, dtype=float)
    mid = 0.5 * (lo + hi)
    q = mid - ((mid - p) @ n) * n
    D = float(np.linalg.norm(hi - lo))
    s = np.linspace(-D, D, 61)
    S, T = np.meshgrid(s, s, indexing="ij")
    return [q + S[..., None] * e1 + T[..., None] * e2]


def _capsule_surfaces(ob, lo, hi) -> list[np.ndarray]:
    """The side (a tube of the segment's length) and the two hemispherical caps."""
    e1, e2, a = _frame(ob.axis)
    c = np.asarray(ob.center, dtype=float)
    ring = np.cos(_U)[:, None] * e1 + np.sin(_U)[:, None] * e2
    t = np.linspace(-ob.length / 2, ob.length / 2, 41)
    grids = [c + ob.radius * ring[:, None, :] + t[None, :, None] * a]
    half = np.linspace(0, np.pi / 2, 9)  # polar angle from the cap's pole
    for end, sign in zip(ob.ends(), (-1.0, 1.0), strict=True):
        d = (np.sin(half)[None, :, None] * ring[:, None, :]
             + sign * np.cos(half)[None, :, None] * a)
        grids.append(end + ob.radius * d)
    return grids


#: Each obstacle kind's surface grids (:func:`twin.spec.obstacles.by_kind`).
_SURFACES = {"sphere": _sphere_surfaces, "cylinder": _cylinder_surfaces, "box": _box_surfaces,
             "halfspace": _halfspace_surfaces, "capsule": _capsule_surfaces}


def _surfaces(ob: Obstacle, lo: np.ndarray | None = None,
              hi: np.ndarray | None = None) -> list[np.ndarray]:
    """Surface grids ``(m, k, 3)`` of an obstacle; points outside the box ``[lo, hi]`` are NaN
    (matplotlib leaves those facets out: a clipped drawing of an infinite or far obstacle).
    Without a box (bounded obstacles only) nothing is clipped."""
    grids = by_kind(_SURFACES, ob, "twin.viz.recording")(ob, lo, hi)
    if lo is None:
        return grids
    tol = 1e-9 * float(np.max(hi - lo))
    out = []
    for grid in grids:
        inside = np.all((grid >= lo - tol) & (grid <= hi + tol), axis=-1)
        grid = np.where(inside[..., None], grid, np.nan)
        if inside.any():
            out.append(grid)
    return out


def _hull(p: np.ndarray) -> np.ndarray:
    """Convex hull ``(k, 2)`` of 2-D points (monotone chain; collinear points give a segment)."""
    pts = sorted(set(map(tuple, np.round(p, 12).tolist())))
    if len(pts) <= 2:
        return np.array(pts)

    def half(seq):
        h: list = []
        for q in seq:
            while len(h) >= 2 and ((h[-1][0] - h[-2][0]) * (q[1] - h[-2][1])
                                   - (h[-1][1] - h[-2][1]) * (q[0] - h[-2][0])) <= 0:
                h.pop()
            h.append(q)
        return h

    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1])


def _obstacle_label(i: int, ob: Obstacle, shown: bool) -> str:
    name = f" '{ob.name}'" if ob.name else ""
    return f"obstacle {i}: {ob.label}{name}" + ("" if shown else " (outside the view)")


# ------------------------------------------------------------------------------------------
# the matplotlib figure


def _caption(run: RunRecording, t_ns: int) -> str:
    """Second title line: loads, verdict (from ``twin.result``), truncation."""
    loads = run.params.loads
    parts = ["no loads"]
    if loads.any:
        parts = [f"gravity ({', '.join(f'{x:.3g}' for x in loads.gravity)})" + (
            f", tip force {tuple(loads.tip_force)}" if np.any(loads.tip_force) else "")]
    result = run.recording.metadata.get("twin.result", {})
    try:
        if "goal_met" in result:
            met = json.loads(result["goal_met"])
            err, tol = json.loads(result.get("tip_error", "null")), json.loads(
                result.get("tolerance", "null"))
            parts.append(f"goal {'met' if met else 'NOT met'}" + (
                f": error {err:.3g} L (tolerance {tol:g} L)" if err is not None and tol else ""))
        elif "target_error_twin_over_L" in result:
            err = json.loads(result["target_error_twin_over_L"])
            if err is not None:
                parts.append(f"target error {err:.3g} L")
    except (ValueError, TypeError):
        pass  # a result written by another version: leave the verdict out
    state = f"state at t = {t_ns / 1e9:.6g} (arm time units)"
    if not run.complete:
        state = f"TRUNCATED recording: last saved {state}"
    return "; ".join([state, *parts])


def _lines(run: RunRecording) -> tuple[list[tuple[str, str, str, np.ndarray]], int]:
    """(label, colour, style, points) of each recorded centerline's last message, labelled as
    true to the run (loaded or not), and the latest of their times."""
    loaded = run.params.loads.any
    labels = {"/twin/centerline": "twin (loaded)" if loaded else "twin",
              "/statics/centerline": "loaded statics (Kirchhoff rod)" if loaded else
              "statics (Kirchhoff rod, no loads)"}
    lines, t_last = [], 0
    for topic, (label, color, ls) in CENTERLINE_STYLES.items():
        final = _final(run, topic)
        if final is not None:
            lines.append((label or labels[topic], color, ls, final[1]))
            t_last = max(t_last, final[0])
    return lines, t_last


def centerline_figure(run: RunRecording):
    """The figure ``centerlines.png`` shows (returned, for tests and notebooks): a 3-D view and
    the x-y, x-z and y-z projections of the last recorded twin, intrinsic and statics
    centerlines, the base (clamp) and its axis, the targets and the obstacles; one legend.

    Raises:
        EmptyRecording: no centerline was recorded.
    """
    check_plottable(run)
    plt = pyplot()
    from matplotlib.lines import Line2D

    L, units = run.arm.length, run.arm.units
    lines, t_last = _lines(run)
    # a path's settled poses, faint; one waypoint's is the final pose, drawn bold anyway
    waypoints = waypoint_poses(run)
    if len(waypoints) < 2:
        waypoints = []
    elif lines[0][0].startswith("twin"):
        lines[0] = (f"{lines[0][0]}, final pose", *lines[0][1:])
    targets = run_targets(run)
    tip = lines[0][3][-1]  # the twin's when recorded (it comes first), else the model's
    axis = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.15 * L]])  # the clamp's d3 = +z
    pts = [x for *_, x in lines] + waypoints + [axis]
    pts += [tg.points if tg.kind != "direction" else tip + 0.25 * L * tg.points
            for tg in targets]
    lo, hi = view_box(np.vstack(pts), run.params.obstacles, L)

    fig = plt.figure(figsize=(10.5, 9.6))
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    views = [(fig.add_subplot(2, 2, k), ij, title) for k, ij, title in
             ((2, (0, 1), "top view (x-y)"), (3, (0, 2), "side view (x-z)"),
              (4, (1, 2), "side view (y-z)"))]
    handles = []
    for x in waypoints:
        ax3.plot(x[:, 0], x[:, 1], x[:, 2], "-", color="C0", lw=1, alpha=0.35, gid="waypoint")
        for ax, (i, j), _ in views:
            ax.plot(x[:, i], x[:, j], "-", color="C0", lw=1, alpha=0.35, gid="waypoint")
    for label, color, ls, x in lines:
        ax3.plot(x[:, 0], x[:, 1], x[:, 2], ls, color=color, lw=2)
        for ax, (i, j), _ in views:
            ax.plot(x[:, i], x[:, j], ls, color=color, lw=2)
        handles.append(Line2D([], [], color=color, ls=ls, lw=2, label=label))
        if waypoints and color == "C0":
            handles.append(Line2D([], [], color="C0", lw=1, alpha=0.35, label=(
                f"twin settled at each of the {len(waypoints)} waypoints")))
    ax3.quiver(*axis[0], *(axis[1] - axis[0]), color="k", lw=1.5, arrow_length_ratio=0.3)
    ax3.scatter([0], [0], [0], marker="s", s=60, color="k", depthshade=False)
    for ax, (i, j), _ in views:
        ax.annotate("", xy=(axis[1, i], axis[1, j]), xytext=(axis[0, i], axis[0, j]),
                    arrowprops=dict(arrowstyle="-|>", color="k", lw=1.5))
        ax.plot([0], [0], "ks", ms=7)
    handles.append(Line2D([], [], color="k", marker="s", lw=1.5,
                          label="base (clamp) and its axis"))
    for tg in targets:
        handles.append(_draw_target(ax3, views, tg, tip, L))
    if np.any(run.params.loads.gravity):
        handles.append(_draw_gravity(ax3, views, run, lo, hi))
    for i, ob in enumerate(run.params.obstacles):
        handles.append(_draw_obstacle(ax3, views, i, ob, lo, hi))
    unit = f" ({units})" if units else ""
    ax3.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(lo[2], hi[2]),
            xlabel=f"x{unit}", ylabel=f"y{unit}", zlabel=f"z{unit}", title="3-D view")
    ax3.set_box_aspect((1, 1, 1))
    for ax, (i, j), title in views:
        ax.set(xlim=(lo[i], hi[i]), ylim=(lo[j], hi[j]), aspect="equal", title=title,
               xlabel=f"{'xyz'[i]}{unit}", ylabel=f"{'xyz'[j]}{unit}")
        ax.grid(True, alpha=0.3)
    scenario = run.recording.metadata.get("twin.scenario", {}).get("name")
    fig.suptitle(f"{run.arm.name}: twin {run.command or 'run'}"
                 + (f" of {scenario}" if scenario else "") + f", N = {run.params.n_segments}"
                 f"\n{_caption(run, t_last)}", fontsize=11)
    fig.tight_layout(rect=(0, 0.01 + 0.024 * math.ceil(len(handles) / 2), 1, 1))
    fig.legend(handles=handles, loc="lower center", ncol=2, fontsize=9, frameon=False)
    return fig


def _draw_obstacle(ax3, views, i: int, ob: Obstacle, lo: np.ndarray, hi: np.ndarray):
    """Draw an obstacle clipped to the view box (surfaces in 3-D, convex hulls of their
    projections in 2-D); returns its legend handle."""
    from matplotlib.patches import Patch, Polygon

    grids = _surfaces(ob, lo, hi)
    # a plane seen from above covers the whole view: keep it faint there
    alpha = 0.12 if ob.kind == "halfspace" else 0.3
    for g in grids:
        ax3.plot_surface(g[..., 0], g[..., 1], g[..., 2], color=_OBSTACLE_COLOR, alpha=0.25,
                         linewidth=0, shade=True)
    pts = np.vstack([g.reshape(-1, 3) for g in grids]) if grids else np.zeros((0, 3))
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts):
        for ax, (a, b), _ in views:
            ax.add_patch(Polygon(_hull(pts[:, [a, b]]), closed=True, alpha=alpha,
                                 facecolor=_OBSTACLE_COLOR, edgecolor=_OBSTACLE_COLOR))
    return Patch(facecolor=_OBSTACLE_COLOR, alpha=0.4, label=_obstacle_label(i, ob, bool(grids)))


def gravity_label(run: RunRecording) -> str:
    """The gravity arrow's legend: the gravity number (8.12) of the recorded arm and loads
    (docs/physics.md Sec. 8.7) and ``|g|`` (the arm's units); ``|g|`` alone when the number
    cannot be formed (no density recorded)."""
    loads = run.params.loads
    g = float(np.linalg.norm(loads.gravity))
    try:
        G = gravity_number(run.arm, loads)
    except (TwinError, ValueError, ZeroDivisionError):
        return f"gravity: |g| = {g:.3g}"
    return f"gravity: gravity number {G:.3g} (|g| = {g:.3g})"


def _draw_gravity(ax3, views, run: RunRecording, lo: np.ndarray, hi: np.ndarray):
    """An arrow along gravity, a fifth of the view across, in the view's upper corner at low
    x, high y (away from the base at the origin); in a projection that gravity is normal to, a
    dot (out of the page) or a cross (into it). Returns its legend handle."""
    from matplotlib.lines import Line2D

    span = float(np.max(hi - lo))
    d = np.asarray(run.params.loads.gravity, dtype=float)
    d = 0.2 * span * d / np.linalg.norm(d)
    m = 0.14 * span
    c = np.array([lo[0] + m, hi[1] - m, hi[2] - m])
    a = c - d / 2
    ax3.quiver(*a, *d, color=_GRAVITY_COLOR, lw=2, arrow_length_ratio=0.3, gid="gravity")
    for ax, (i, j), _ in views:
        if math.hypot(d[i], d[j]) > 0.05 * np.linalg.norm(d):
            ax.annotate("", xy=(a[i] + d[i], a[j] + d[j]), xytext=(a[i], a[j]), gid="gravity",
                        arrowprops=dict(arrowstyle="-|>", color=_GRAVITY_COLOR, lw=2))
        else:  # along the viewing axis: the sign of its component out of the page
            out = float(np.cross(np.eye(3)[i], np.eye(3)[j]) @ d)
            ax.plot([c[i]], [c[j]], marker=r"$\odot$" if out > 0 else r"$\otimes$", ms=14,
                    color=_GRAVITY_COLOR, ls="", gid="gravity")
        ax.annotate("g", (c[i], c[j]), xytext=(8, 8), textcoords="offset points",
                    color=_GRAVITY_COLOR, fontsize=10)
    return Line2D([], [], color=_GRAVITY_COLOR, marker=">", ms=8, lw=2,
                  label=gravity_label(run))


def _draw_target(ax3, views, tg: Target, tip: np.ndarray, L: float):
    """Draw a target (a star, a dotted curve, or an arrow from the tip for a direction);
    returns its legend handle."""
    from matplotlib.lines import Line2D

    p = tg.points
    if tg.kind == "endpoint":
        ax3.scatter(p[:, 0], p[:, 1], p[:, 2], marker="*", s=200, color=_TARGET_COLOR,
                    depthshade=False)
        for ax, (i, j), _ in views:
            ax.plot(p[:, i], p[:, j], "*", ms=14, color=_TARGET_COLOR)
        return Line2D([], [], color=_TARGET_COLOR, marker="*", ms=12, ls="", label=tg.label)
    if tg.kind == "curve":
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], ":.", color=_TARGET_COLOR, ms=6)
        for ax, (i, j), _ in views:
            ax.plot(p[:, i], p[:, j], ":.", color=_TARGET_COLOR, ms=6)
        return Line2D([], [], color=_TARGET_COLOR, marker=".", ms=8, ls=":", label=tg.label)
    d = 0.25 * L * p[0]  # a direction: an arrow from the tip
    ax3.quiver(*tip, *d, color=_TARGET_COLOR, arrow_length_ratio=0.25)
    for ax, (i, j), _ in views:
        ax.annotate("", xy=(tip[i] + d[i], tip[j] + d[j]), xytext=(tip[i], tip[j]),
                    arrowprops=dict(arrowstyle="->", color=_TARGET_COLOR, lw=1.5))
    return Line2D([], [], color=_TARGET_COLOR, marker=">", ms=8, ls="-", label=tg.label)


def export_png(run: RunRecording, directory: str | os.PathLike, *, render: bool = True,
               width: int = 640, height: int = 480) -> list[str]:
    """Write ``centerlines.png`` (:func:`centerline_figure`) and, if ``render`` and offscreen
    OpenGL works (``MUJOCO_GL=egl``), ``render_final.png``: MuJoCo's render of the last logged
    state (:func:`render_final`). Returns the paths written.

    Raises:
        EmptyRecording: no centerline was recorded (checked before anything is written).
    """
    fig = centerline_figure(run)
    out = Path(directory)
    path = save_figure(fig, out / "centerlines.png", dpi=100)
    written = [str(path)]
    if render:
        try:
            written.append(str(render_final(run, out / "render_final.png", width, height)))
        except Exception as e:  # no OpenGL here: the matplotlib figure stands alone
            warnings.warn(f"offscreen MuJoCo render not available ({e}); wrote the matplotlib "
                          "figure only", stacklevel=2)
    return written


# ------------------------------------------------------------------------------------------
# the MuJoCo render


def render_final(run: RunRecording, path: str | os.PathLike, width: int = 640,
                 height: int = 480) -> Path:
    """Render the last logged state offscreen to ``path`` (PNG).

    MuJoCo picks its OpenGL backend when it is imported (``MUJOCO_GL``); unless that was
    ``egl`` or ``osmesa``, the render runs in a child process with ``MUJOCO_GL=egl``
    (headless), in a temporary working directory so that nothing it may write (a MuJoCo log)
    lands in the caller's."""
    if os.environ.get("MUJOCO_GL") in ("egl", "osmesa"):
        return _render_final(run, Path(path), width, height)
    path = Path(path).absolute()
    cmd = [sys.executable, "-m", "twin.viz.recording", "render",
           str(Path(run.recording.path).absolute()), str(path), str(width), str(height)]
    # the child finds this twin even when it is run from a source tree, not installed
    source_root = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, "MUJOCO_GL": "egl",
           "PYTHONPATH": os.pathsep.join(p for p in (source_root, os.environ.get("PYTHONPATH"))
                                         if p)}
    with tempfile.TemporaryDirectory(prefix="twin-render-") as cwd:
        done = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True,
                              timeout=120)
    if done.returncode != 0:
        lines = (done.stderr or done.stdout).strip().splitlines()
        raise RuntimeError(lines[-1] if lines else f"exit code {done.returncode}")
    return path


def _add_visual(body, **kw) -> None:
    """A geom that only shows: no collisions (contype = conaffinity = 0), no mass, group 2."""
    body.add_geom(contype=0, conaffinity=0, group=2, mass=0.0, **kw)


def render_spec(run: RunRecording, xml: str, points: np.ndarray) -> mujoco.MjSpec:
    """The recorded model (MJCF ``xml``) dressed for a picture: a gridded floor under
    everything, a skybox, a light from above, the base clamp, the targets and a camera
    ``render_view`` that frames ``points (n, 3)`` (the arm and the targets). Only world
    geoms that collide with nothing, lights, textures and a camera are added: bodies, joints
    and the obstacles are untouched, so the physics is the recorded one; the twin never
    steps this model anyway."""
    spec = mujoco.MjSpec.from_string(xml)
    L, R0 = run.arm.length, run.arm.outer_radius
    world = spec.worldbody
    spec.add_texture(name="render_sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.93, 0.95, 0.98],
                     rgb2=[0.55, 0.65, 0.78], width=256, height=1536)
    spec.add_texture(name="render_grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.62, 0.65, 0.69],
                     rgb2=[0.55, 0.58, 0.62], mark=mujoco.mjtMark.mjMARK_EDGE,
                     markrgb=[0.3, 0.32, 0.36], width=512, height=512)
    cell = 10.0 ** math.floor(math.log10(L / 4))  # a round grid step, a few per arm length
    mat = spec.add_material(name="render_grid", texuniform=True,
                            texrepeat=[1.0 / (2 * cell), 1.0 / (2 * cell)])
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "render_grid"
    lo, hi = points.min(0), points.max(0)
    centre = 0.5 * (lo + hi)
    floor_z = min(0.0, float(lo[2])) - 1.5 * R0
    for ob in run.params.obstacles:  # a floor-like half-space not far below: show it above
        if ob.kind == "halfspace" and ob.normal[2] / np.linalg.norm(ob.normal) > 0.999 and \
                ob.point[2] > floor_z - L:
            floor_z = min(floor_z, float(ob.point[2]) - 0.02 * L)
    size = 2.0 * float(np.max(hi - lo)) + 2 * L
    _add_visual(world, name="render_floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                size=[size, size, cell], pos=[centre[0], centre[1], floor_z],
                material="render_grid")
    _add_visual(world, name="render_clamp", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[2.5 * R0, 0.5 * (-floor_z), 0], pos=[0, 0, 0.5 * floor_z],
                rgba=[0.3, 0.3, 0.32, 1])
    for k, tg in enumerate(run_targets(run)):
        if tg.kind == "endpoint":
            # larger than the arm and translucent: a reached target still shows, around the tip
            _add_visual(world, name=f"render_target{k}", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                        size=[1.6 * R0, 0, 0], pos=tg.points[0], rgba=[0.9, 0.1, 0.15, 0.45])
        elif tg.kind == "curve":
            for i, (a, b) in enumerate(zip(tg.points[:-1], tg.points[1:], strict=True)):
                if np.linalg.norm(b - a) > 0:
                    _add_visual(world, name=f"render_target{k}_{i}", fromto=[*a, *b],
                                type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.2 * R0, 0, 0],
                                rgba=[0.9, 0.1, 0.15, 0.6])
    world.add_light(name="render_top", pos=[centre[0], centre[1], hi[2] + 3 * L],
                    dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                    diffuse=[0.35, 0.35, 0.35], castshadow=False)  # the model's light
    # casts them; a second shadow map straight from above streaks the floor
    spec.visual.headlight.ambient = [0.25, 0.25, 0.25]
    spec.visual.headlight.diffuse = [0.3, 0.3, 0.3]
    _add_camera(world, points, L)
    return spec


def _add_camera(world, points: np.ndarray, L: float) -> None:
    """Camera ``render_view`` seeing all of ``points`` from matplotlib's default 3-D viewpoint
    (azimuth -60 deg, elevation 30 deg), so the render and ``centerlines.png`` agree."""
    fovy = 45.0
    c = 0.5 * (points.min(0) + points.max(0))
    r = max(float(np.max(np.linalg.norm(points - c, axis=1))), 0.1 * L)
    az, el = math.radians(-60.0), math.radians(30.0)
    back = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    eye = c + back * 1.15 * r / math.sin(math.radians(fovy / 2))
    right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([right, up, back]).ravel())
    world.add_camera(name="render_view", pos=eye, quat=quat, fovy=fovy)


def _logged_twin(run: RunRecording):
    """The twin in the last logged state, its rest configuration that of the logged
    activation."""
    states = topic_messages(run.recording, "/twin/state")
    if not states:
        raise RecordingError(f"{run.path}: no /twin/state to render")
    twin = run.build_twin()
    restore_state(twin, states[-1][1])
    return twin


def _render_model(run: RunRecording, twin, points: np.ndarray) -> mujoco.MjModel:
    """The dressed model (:func:`render_spec`) from the attached MJCF, the model the run
    simulated; from the rebuilt twin's when there is no attachment or it does not fit the
    twin (written by another version of twin)."""
    tm = twin.model
    names = [mujoco.mj_id2name(tm, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(tm.ngeom)]
    attached = next((a for a in run.recording.attachments if a.name == MODEL_ATTACHMENT), None)
    for xml in ([attached.data.decode()] if attached is not None else []) + [to_mjcf(twin.spec)]:
        try:
            m = render_spec(run, xml, points).compile()
        except ValueError:  # MJCF this MuJoCo cannot read: try the next source
            continue
        if (m.nbody, m.njnt, m.nq) == (tm.nbody, tm.njnt, tm.nq) and all(
                n is None or mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) >= 0
                for n in names):
            return m
    raise RecordingError(f"{run.path}: cannot build a model to render")


def _render_final(run: RunRecording, path: Path, width: int, height: int) -> Path:
    """Render the last logged state to ``path`` in this process (OpenGL must work here)."""
    twin = _logged_twin(run)
    pts = [twin.node_positions()] + [tg.points for tg in run_targets(run)
                                     if tg.kind != "direction"]
    m, tm = _render_model(run, twin, np.vstack(pts)), twin.model
    # the rest configuration of the logged activation lives in these model fields (twin.sim)
    m.body_pos[:], m.body_quat[:], m.jnt_axis[:] = tm.body_pos, tm.body_quat, tm.jnt_axis
    for g in range(tm.ngeom):
        name = mujoco.mj_id2name(tm, mujoco.mjtObj.mjOBJ_GEOM, g)
        if name:
            k = m.geom(name).id
            m.geom_size[k], m.geom_pos[k], m.geom_quat[k] = (tm.geom_size[g], tm.geom_pos[g],
                                                             tm.geom_quat[g])
            m.geom_rbound[k] = tm.geom_rbound[g]
    d = mujoco.MjData(m)
    d.qpos[:] = twin.data.qpos
    mujoco.mj_forward(m, d)
    w = min(width, int(m.vis.global_.offwidth))
    h = min(height, int(m.vis.global_.offheight))
    with mujoco.Renderer(m, h, w) as r:
        r.update_scene(d, camera="render_view")
        img = r.render()
    pyplot().imsave(path, img)
    return path


def _main(argv: list[str]) -> int:
    """``python -m twin.viz.recording render IN.mcap OUT.png W H`` (used by render_final)."""
    if len(argv) != 5 or argv[0] != "render":
        print("usage: python -m twin.viz.recording render IN.mcap OUT.png WIDTH HEIGHT",
              file=sys.stderr)
        return 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = load_run(argv[1])
    _render_final(run, Path(argv[2]), int(argv[3]), int(argv[4]))
    return 0


__all__ = ["CENTERLINE_STYLES", "Target", "centerline_figure", "check_plottable", "export_png",
           "gravity_label", "render_final", "render_spec", "run_targets", "view_box",
           "waypoint_poses"]


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))

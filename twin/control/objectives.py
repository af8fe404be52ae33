"""Cost functionals of the inverse problem (paper Sec. III, Eqs. 7-8) with exact gradients.

    endpoint       J = w |r_G - r(L)|^2                                  (Eq. 7)
    configuration  J = w sum_i w_i |r_G(S_i) - r(Z_i)|^2                 (Eq. 8)
    direction      J = w |d_G - d3(L)|^2 = 2 w (1 - cos angle(d_G, d3(L)))

A complex objective is their weighted sum. With ``dr = dr/dGamma`` and ``dd3 = d d3/dGamma``
from :func:`twin.model.kinematics.shape_jacobian`, the gradients are ``2 w (r - r_G)^T dr`` and
``2 w (d3 - d_G)^T dd3``. All functions take a batch ``(B,)`` of kinematics
(:class:`~twin.control.problem.Kinematics`), whatever produced the pose: the intrinsic model,
the loaded statics or a settled twin (:func:`pose_kinematics`), so every goal error is measured
by this one module.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.spec.scenario import ConfigurationTerm, DirectionTerm, EndpointTerm, Objective


@dataclass(frozen=True, eq=False)
class CompiledTerm:
    """One term on the evaluation grid ``Zs`` of a :class:`~twin.control.problem.Problem`."""

    kind: str  # "endpoint" | "configuration" | "direction"
    weight: float
    index: np.ndarray  # (k,) rows of Zs
    target: np.ndarray  # (k, 3): points r_G, or the unit direction d_G (k = 1)
    w: np.ndarray  # (k,) point weights w_i (ones for endpoint and direction)


def compile_objective(objective: Objective, grid_index, L: float) -> tuple[CompiledTerm, ...]:
    """``grid_index(Z (k,)) -> (k,)`` locates reference coordinates on the evaluation grid."""
    out = []
    for term in objective.terms:
        if isinstance(term, EndpointTerm):
            out.append(CompiledTerm("endpoint", term.weight, grid_index(np.array([L])),
                                    np.array([term.target], dtype=float), np.ones(1)))
        elif isinstance(term, ConfigurationTerm):
            out.append(CompiledTerm("configuration", term.weight,
                                    grid_index(np.asarray(term.at, dtype=float)),
                                    np.asarray(term.points, dtype=float),
                                    np.asarray(term.weights, dtype=float)))
        elif isinstance(term, DirectionTerm):
            out.append(CompiledTerm("direction", term.weight, grid_index(np.array([L])),
                                    np.array([term.direction], dtype=float), np.ones(1)))
        else:  # pragma: no cover - the spec loader only builds the three kinds
            raise TypeError(f"unknown objective term {term!r}")
    return tuple(out)


def objective_value(terms: tuple[CompiledTerm, ...], kin, *, grad: bool):
    """Cost ``J (B,)``, its gradient ``(B, n)`` (or None) and each term's deviation ``(B,)``.

    Deviation: endpoint distance, configuration RMS distance ``sqrt(sum w_i |e_i|^2 / sum w_i)``,
    direction angle in radians.
    """
    B = kin.r.shape[0]
    J = np.zeros(B)
    dJ = np.zeros((B, kin.n)) if grad else None
    deviations = []
    for t in terms:
        if t.kind == "direction":
            x = kin.d3[:, t.index[0], :]  # (B, 3)
            e = x - t.target[0]
            sq = np.sum(e * e, axis=-1)
            J += t.weight * sq
            deviations.append(2 * np.arcsin(np.clip(np.sqrt(sq) / 2, 0.0, 1.0)))
            if grad:
                dJ += 2 * t.weight * np.einsum("bc,bcn->bn", e, kin.dd3_at(t.index[0]))
            continue
        e = kin.r[:, t.index, :] - t.target  # (B, k, 3)
        sq = np.sum(e * e, axis=-1) @ t.w  # (B,)
        J += t.weight * sq
        deviations.append(np.sqrt(sq / np.sum(t.w)))
        if grad:
            dJ += 2 * t.weight * np.einsum("k,bkc,bkcn->bn", t.w, e, kin.dr[:, t.index])
    return J, dJ, deviations


def objective_residuals(terms: tuple[CompiledTerm, ...], kin, *, jac: bool = True):
    """Residuals ``e (B, q)`` with ``sum e^2 = J`` and (``jac``) their Jacobian ``(B, q, n)``:
    ``sqrt(w w_i) (r(Z_i) - r_G(S_i))`` per point, ``sqrt(w) (d3(L) - d_G)`` per direction."""
    es, des = [], []
    B = kin.r.shape[0]
    for t in terms:
        if t.kind == "direction":
            i = t.index[0]
            s = np.sqrt(t.weight)
            es.append(s * (kin.d3[:, i, :] - t.target[0]))
            if jac:
                des.append(s * kin.dd3_at(i))
            continue
        s = np.sqrt(t.weight * t.w)[None, :, None]  # (1, k, 1)
        es.append((s * (kin.r[:, t.index, :] - t.target)).reshape(B, -1))
        if jac:
            des.append((s[..., None] * kin.dr[:, t.index]).reshape(B, -1, kin.n))
    e = np.concatenate(es, axis=1)
    return e, (np.concatenate(des, axis=1) if jac else None)


def term_errors(terms: tuple[CompiledTerm, ...], kin, length: float) -> list[dict]:
    """Each term's goal error on the first pose of ``kin``: the one measure every verdict uses
    (solve, path, simulate, validate; docs/physics.md Sec. 6).

    Position terms: ``"error"`` = the term's deviation over ``length``, i.e. the endpoint
    distance ``|r(L) - r_G| / L`` or the configuration's weighted RMS distance
    ``sqrt(sum w_i |r(Z_i) - r_G(S_i)|^2 / sum w_i) / L`` (the norm Eq. 8 minimises);
    direction terms: ``"angle"`` of ``d3(L)`` to the target, in radians."""
    _, _, deviations = objective_value(terms, kin, grad=False)
    out = []
    for t, d in zip(terms, deviations, strict=True):
        if t.kind == "direction":
            out.append({"type": "direction", "angle": float(d[0])})
        else:
            out.append({"type": t.kind, "error": float(d[0]) / length})
    return out


def goal_error(errors: list[dict]) -> float | None:
    """The worst position term's error (a fraction of ``L``) of :func:`term_errors`, or
    ``None`` when the objective has only direction terms."""
    pos = [e["error"] for e in errors if "error" in e]
    return max(pos) if pos else None


def plan_error(problem, result) -> float | None:
    """A plan's own goal error, a fraction of ``L``: the worst position term's deviation of a
    solve's ``result`` (intrinsic or loaded: its ``deviations``, one per term of
    ``problem.plan``), the measure of :func:`goal_error` (``None``: only direction terms)."""
    L = problem.arm.length
    return goal_error([{"error": d / L} for t, d in zip(problem.plan.terms, result.deviations,
                                                         strict=True) if t.kind != "direction"])


__all__ = ["CompiledTerm", "compile_objective", "goal_error", "objective_residuals",
           "objective_value", "plan_error", "term_errors"]

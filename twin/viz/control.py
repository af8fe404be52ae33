"""The picture of a closed-loop run (``twin export --png`` of a ``twin control`` recording,
docs/control.md): the goal error / L over the measurements, commanded (the controller's model
at the command, before its measurement) against measured, with the tolerance and the met
threshold; below it the tip's coordinates, predicted against measured.

Everything drawn comes from the recording (:class:`twin.record.control_log.ControlRun`): the
measured errors from ``/control/measurement``, the predicted tips from ``/control/command``,
the target (an endpoint objective's) from the scenario in the ``twin.control`` metadata.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from twin.record.errors import EmptyRecording
from twin.viz import pyplot, save_figure


def endpoint_target(sc) -> np.ndarray | None:
    """The target of a scenario whose objective is a single endpoint term (else ``None``: the
    commanded error of any other objective needs positions the recording does not hold)."""
    from twin.spec.scenario import EndpointTerm

    terms = sc.objective.terms
    if len(terms) == 1 and isinstance(terms[0], EndpointTerm):
        return np.asarray(terms[0].target, dtype=float)
    return None


def commanded_errors(run, sc) -> np.ndarray | None:
    """The model's predicted goal error / L at each command of ``run`` (``None`` unless the
    objective of its scenario ``sc`` is one endpoint): ``|predicted tip - target| / L``, the
    measured error's counterpart."""
    target = endpoint_target(sc)
    if target is None:
        return None
    pred = np.array([[c["predicted_tip"][a] for a in "xyz"] for c in run.command_messages])
    return np.linalg.norm(pred - target, axis=1) / sc.arm.length


def export_control_png(run, directory) -> list[str]:
    """Write ``control_error.png`` (module docstring) into ``directory``; returns its path.

    Raises:
        EmptyRecording: the run has no measurement; nothing is written.
    """
    meas, cmds = run.measurement_messages, run.command_messages
    n = min(len(meas), len(cmds))
    if n == 0:
        raise EmptyRecording(f"{run.path}: nothing to plot: the control run has no measurement")
    from twin.spec.scenario import scenario_from_dict

    sc = scenario_from_dict(run.scenario, source=f"{run.path} (twin.control scenario)")
    k = np.arange(1, n + 1)
    measured = np.array([m["error"] for m in meas[:n]])
    commanded = commanded_errors(run, sc)
    plt = pyplot()
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(7.0, 7.0), sharex=True)
    ax.semilogy(k, measured, "o-", color="C1", label="measured (plant)")
    if commanded is not None:
        ax.semilogy(k, commanded[:n], "s--", color="C0",
                    label="commanded (model's prediction at the command)")
    tol = json.loads(run.metadata["tolerance"]) if "tolerance" in run.metadata else None
    thr = (run.result or {}).get("met_threshold")
    if tol is not None:
        ax.axhline(tol, color="0.3", lw=1, label=f"tolerance {tol:g} L")
    if thr is not None and thr != tol:
        ax.axhline(thr, color="0.3", lw=1, ls=":", label=f"met threshold {thr:.3g} L")
    ax.set_ylabel("goal error / L")
    verdict = ("no verdict (run cut short)" if run.result is None else
               "goal met" if run.result["goal_met"] else "goal NOT met")
    ax.set_title(f"twin control {run.metadata.get('name', '')}: {verdict}")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    for i, a in enumerate("xyz"):
        bx.plot(k, [m["tip"][a] for m in meas[:n]], "o-", color=f"C{i + 2}",
                label=f"measured {a}")
        bx.plot(k, [c["predicted_tip"][a] for c in cmds[:n]], "x--", color=f"C{i + 2}",
                alpha=0.7, label=f"commanded {a}")
    bx.set_xlabel("measurement")
    bx.set_ylabel("tip position")
    bx.set_xticks(k)
    bx.legend(fontsize=7, ncol=3)
    bx.grid(True, alpha=0.3)
    fig.tight_layout()
    return [str(save_figure(fig, Path(directory) / "control_error.png", dpi=100))]


__all__ = ["commanded_errors", "endpoint_target", "export_control_png"]

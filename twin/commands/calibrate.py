"""``twin calibrate ARM.toml DATA``: fit arm parameters to a measured run (docs/calibration.md).

Exit 0 when every requested parameter was identified, 1 when some could not be (they are
reported, held at their nominal values, and the calibrated arm is still written).
"""

from __future__ import annotations

import argparse
import dataclasses

from twin.commands import CommandResult, add_measured_run, add_option, command_parser
from twin.commands._args import number, output_file
from twin.commands._work import Progress, check_size
from twin.errors import UsageError


def register(sub) -> None:
    p = command_parser(
        sub, "calibrate", run, input="arm",
        help="fit arm parameters (moduli, fiber angles, sector gains and offsets, density, "
             "payload, base pose) to a measured run",
        description="Nonlinear least squares of measured marker positions against the loaded "
        "statics (the intrinsic model when the run is unloaded), with outlier rejection, "
        "standard errors and an identifiability check. DATA is a .csv or an .mcap (twin's own "
        "channel, or a ROS 2 bag with --mapping); see docs/formats.md.")
    add_measured_run(p)
    p.add_argument("--fit", default=None, metavar="P,P,...",
                   help="parameters to fit: young, helix_angle, gain, offset, density, payload, "
                        "base_pose, or single ones like helix_angle[1], gain[0][2] (default: "
                        "helix_angle,gain, and young when the run is loaded)")
    p.add_argument("--noise", type=number(gt=0.0), default=None, metavar="SIGMA",
                   help="marker noise per component, the arm's length unit (the robust loss's "
                        "scale; default 1%% of L, then estimated from the residuals)")
    p.add_argument("--orientation-noise", type=number(gt=0.0), default=None, metavar="RAD",
                   help="tip orientation noise per rotation-vector component, radians, when "
                        "the run measures the tip orientation (default: estimated from the "
                        "residuals, like the marker noise)")
    p.add_argument("--out", type=output_file(".toml"), default=None, metavar="CALIBRATED.toml",
                   help="write the calibrated arm (every command accepts it)")
    add_option(p, "--plot", help="measured vs predicted shapes, to PNG")
    add_option(p, "--quiet")
    add_option(p, "--allow-long")


def _fit_list(args, data) -> list[str]:
    if args.fit is None:
        return ["young", "helix_angle", "gain"] if data.loaded else ["helix_angle", "gain"]
    fit = [t.strip() for t in args.fit.replace(" ", "").split(",") if t.strip()]
    if not fit:
        raise UsageError("--fit: expected at least one parameter")
    return fit


def _g(v) -> str:
    return "-" if v is None else f"{v:.6g}"


def _text(res, arm_name: str) -> str:
    lines = [f"arm {arm_name}: calibrated on the {res.model} model, residual RMS "
             f"{res.residual_rms:.4g} (noise sigma {res.sigma:.3g}), {len(res.outliers)} "
             f"outlier(s) rejected, condition number {res.condition_number:.3g}",
             f"  {'parameter':<22}{'nominal':>13}{'estimate':>13}{'std error':>13}"]
    for n, a, e, s, ok, why in zip(res.names, res.nominal, res.estimates, res.std_errors,
                                   res.identifiable, res.why_not, strict=True):
        tail = "" if ok else f"   NOT identifiable: {why}"
        lines.append(f"  {n:<22}{_g(a):>13}{_g(e):>13}{_g(s):>13}{tail}")
    if res.orientation_rms is not None:
        lines.append(f"  tip orientation: RMS angle error {res.orientation_rms:.3g} rad "
                     f"(noise sigma {res.orientation_sigma:.3g} rad per component)")
    for a, b, c in res.correlated:
        lines.append(f"  correlated: {a} and {b} ({c:+.4f})")
    for o in res.outliers:
        what = "tip orientation" if o.marker == "tip_orientation" else f"marker {o.marker}"
        lines.append(f"  outlier: sample {o.sample}, {what}: {o.residual:.4g}")
    lines.append("  residual RMS per sample: " + ", ".join(
        f"{s}: {v:.3g}" for s, v in zip(res.samples, res.per_sample, strict=True)))
    lines.append("  residual RMS per marker: " + ", ".join(
        f"{m}: {v:.3g}" for m, v in zip(res.markers, res.per_marker, strict=True)))
    n_ok = sum(res.identifiable)
    lines.append(f"identified {n_ok} of {len(res.names)} parameters" +
                 ("" if n_ok == len(res.names) else " (the others held at nominal)"))
    return "\n".join(lines)


def _plot(path, arm, data, res) -> str:
    import numpy as np

    from twin.control.calibrate import MeasurementModel, parameters
    from twin.viz.measured import save_fit_figure

    def positions(Z):  # the data's own Z: their predictions (centreline points matched)
        d = data if Z is data.Z else dataclasses.replace(
            data, Z=np.asarray(Z), markers=tuple(map(str, range(len(Z)))),
            positions=np.zeros((data.n_samples, len(Z), 3)))
        params = parameters(res.arm, d, ["base_pose", *(["payload"] if data.loaded and
                                                        res.arm.density else [])])
        vals = [*res.extra["base_rotation"], *res.extra["base_translation"]]
        vals += [res.extra.get("payload", 0.0)] * (len(params) - 6)
        return MeasurementModel(res.arm, d, params).predict(vals)

    Zc = np.linspace(0.0, arm.length, 41)
    keep = np.zeros(data.positions.shape[:2], bool)
    names = {m: k for k, m in enumerate(data.markers)}
    si = {s: i for i, s in enumerate(data.samples)}
    for o in res.outliers:
        keep[si[o.sample], names[o.marker]] = True
    return str(save_fit_figure(path, data.positions, positions(data.Z), positions(Zc), keep,
                               title=f"{arm.name}: residual RMS {res.residual_rms:.3g}"))


def _estimate(arm, data, params) -> float:
    """Seconds: one evaluation of every sample at the nominal arm (the second: warm-started
    like those of the fit), timed, times the evaluations a fit of this size takes
    (:func:`~twin.control.calibrate.evaluations_estimate`)."""
    import time

    from twin.control.calibrate import MeasurementModel, evaluations_estimate

    model = MeasurementModel(arm, data, params)
    nominal = [p.nominal for p in params]
    model.predict(nominal)
    t0 = time.perf_counter()
    model.predict(nominal)
    return (time.perf_counter() - t0) * evaluations_estimate(len(params))


def run(args: argparse.Namespace) -> CommandResult:
    from twin.control.calibrate import calibrate, parameters
    from twin.record.measured import read_measurements
    from twin.spec.arm import load_arm
    from twin.spec.arm_toml import write_arm
    from twin.spec.measured import check_against

    arm = load_arm(args.arm)
    data = read_measurements(args.data, args.mapping)
    check_against(data, arm)
    fit = _fit_list(args, data)
    params = parameters(arm, data, fit)  # names checked before the work
    check_size("calibrate", _estimate(arm, data, params),
               f"{data.n_samples} samples x {len(params)} parameters",
               "fit fewer parameters or samples", allow=args.allow_long, quiet=args.quiet)
    res = calibrate(arm, data, fit, noise=args.noise, orientation_noise=args.orientation_noise,
                    progress=Progress(
        "calibrate", "model evaluations (total estimated)", quiet=args.quiet))
    out = None
    if args.out:
        out = str(write_arm(res.arm, args.out))
        res = dataclasses.replace(res, out=out)
    d = res.to_dict()
    text = _text(res, arm.name) + (f"\ncalibrated arm: {out}" if out else "")
    if args.plot:
        d["plot"] = _plot(args.plot, arm, data, res)
        text += f"\nfigure: {d['plot']}"
    return CommandResult(data=d, text=text, exit_code=0 if all(res.identifiable) else 1)

"""``wheelsink estimate``: soil parameters from a recorded probe stream, per soil segment
(:func:`terramech.offline.estimate_stream`), with their intervals and the class mixture of the last
segment that ``wheelsink assess`` reads."""
from __future__ import annotations

import argparse
import sys

from ._common import EXIT_INTERRUPTED, err, prepare_out, require_extra

NAME = "estimate"

#: the files ``--out DIR`` receives
_OUTPUTS = ("estimate.json", "history.csv", "convergence.png")


def add_parser(sub) -> argparse.ArgumentParser:
    """Add ``estimate`` to the argparse subparsers object ``sub``."""
    e = sub.add_parser(NAME, help="soil parameters from a recorded probe stream, per soil segment",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Kalman-filter a recorded probe stream (measurements CSV of "
                                   "`wheelsink measure` joined with the limb's force / slip CSV), split it "
                                   "where the soil changes, and estimate the identifiable soil parameters of "
                                   "each segment with their intervals. Force CSV columns: frame or time_s, "
                                   "load_n, slip, optional drawbar_pull_n, torque_nm, x_m (carriage position; "
                                   "SI units).",
                       epilog="outputs (--out DIR): estimate.json (top level: the last segment's estimate, "
                              "which `wheelsink assess` reads;\n  'segments': each segment's time and position "
                              "span and estimate), history.csv (one row per solve,\n  written as it goes, with a "
                              "'segment' column), convergence.png (seams as dotted lines).\n"
                              "exit codes: 0 estimate written; 2 bad input (unreadable log, forces that do not "
                              "join the\n  measurements, bad option, unwritable --out, no usable sample); "
                              "130 interrupted (history.csv kept).")
    e.add_argument("log", metavar="LOG.csv", help="measurements CSV (or one CSV with both parts)")
    e.add_argument("--forces", metavar="FORCES.csv", help="force / slip CSV, joined on frame or time_s")
    e.add_argument("--wheel", default="probe_wheel", help="probe wheel: library name or YAML (default probe_wheel)")
    e.add_argument("--prior", default="mix",
                   help="prior: mix (default: the class priors mixed by their evidence on the log's first "
                        "300 samples, moment-matched), auto (the class with the highest evidence there), "
                        "generic (the estimator's own default, a generic sand prior), a class prior (sand, "
                        "loam, clay, simulant, or default: the broad one that covers every library soil; "
                        "configs/priors), or a soil library name / YAML to centre it on")
    e.add_argument("--window", type=int, default=100, help="samples in the estimation window (default 100)")
    e.add_argument("--solve-every", type=int, metavar="N",
                   help="solve every N accepted samples (default: the window; 1 solves at every sample, "
                        "as an online estimator does)")
    e.add_argument("--rate-hz", type=float, default=10.0, help="frame rate when the logs have no time_s")
    noise = e.add_argument_group("nominal noise (1-sigma; per-sample std columns of the log take precedence; "
                                 "the force noise is then learned from the residuals, weakly tied to it)")
    noise.add_argument("--force-noise-frac", type=float, metavar="F",
                       help="force and torque noise as a fraction of each reading (default 0.02)")
    noise.add_argument("--force-floor-n", type=float, metavar="N", help="absolute force noise floor, N (default 0.05)")
    noise.add_argument("--slip-noise", type=float, metavar="S", help="slip noise (default 0.005)")
    noise.add_argument("--angle-noise-deg", type=float, metavar="DEG",
                       help="entry / departure angle noise where the log has no std, deg (default 0.5)")
    noise.add_argument("--sinkage-noise-mm", type=float, metavar="MM",
                       help="sinkage noise where the log has no std, mm (default 0.3)")
    noise.add_argument("--geometry-bias-share", type=float, metavar="S",
                       help="share of the vision errors' variance that is constant over a run, taken as a "
                            "consider bias (default 0.3, measured on this pipeline's closed loops; 0 where the "
                            "geometry errors are independent frame to frame, e.g. generated logs)")
    noise.add_argument("--fixed-noise", action="store_true",
                       help="take the nominal (or per-sample) force noise as known: do not learn it from the data")
    e.add_argument("--no-segments", action="store_true", help="one estimate for the whole log (no soil-change split)")
    e.add_argument("--no-mixture", action="store_true",
                   help="with --prior mix on a log without drawbar pull and torque: do not write the last "
                        "segment's class mixture (the class posteriors on its last 300 samples, which "
                        "`wheelsink assess` averages P(go) over; about 25 s)")
    e.add_argument("--out", metavar="DIR", help="write estimate.json, history.csv and convergence.png here")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    return e


#: ``wheelsink estimate`` noise options -> (MeasurementNoise field, factor to SI, upper bound in SI)
_NOISE_OPTIONS = {
    "force_noise_frac": ("force_frac", 1.0, 1.0),
    "force_floor_n": ("force_floor_n", 1.0, float("inf")),
    "slip_noise": ("slip_std", 1.0, 1.0),
    "angle_noise_deg": ("angle_std_rad", 3.141592653589793 / 180.0, 3.141592653589793 / 2),
    "sinkage_noise_mm": ("sinkage_std_m", 1e-3, float("inf")),
}


def _noise_from_args(args):
    """The estimator's MeasurementNoise from the CLI options (ValueError naming the option)."""
    import math

    from terramech.estimate import MeasurementNoise

    values = {}
    for key, (field, factor, upper) in _NOISE_OPTIONS.items():
        value = getattr(args, key, None)
        if value is None:
            continue
        option = "--" + key.replace("_", "-")
        if not (math.isfinite(value) and 0.0 < value * factor < upper):
            bound = "" if math.isinf(upper) else f" and below {upper / factor:g}"
            raise ValueError(f"{option} = {value!r}: expected a positive finite 1-sigma{bound}")
        values[field] = value * factor
    # z and theta1 of one frame come from the same circle and line: their errors are correlated,
    # so the estimator must not average them as independent
    from wheelsink.uncertainty import BIAS_SHARE

    share = getattr(args, "geometry_bias_share", None)
    share = BIAS_SHARE if share is None else share
    if not (math.isfinite(share) and 0.0 <= share < 1.0):
        raise ValueError(f"--geometry-bias-share = {share!r}: expected a share in [0, 1)")
    return MeasurementNoise(fuse_sinkage=False, learn_scale=not getattr(args, "fixed_noise", False),
                            geometry_bias_share=share, **values)


def _prior_from_arg(name: str, wheel, samples=(), noise=None):
    """The estimator's prior from ``--prior``: ``mix`` (the CLI's default,
    :func:`terramech.priors.mixed_prior`: the class priors mixed by their evidence on the log's
    first ``AUTO_PRIOR_SAMPLES`` samples), ``auto`` (the class with the highest evidence there),
    both with the evidence table printed; ``generic`` (the estimator's own default,
    :meth:`terramech.SoilPrior.generic` ``("sand")``), a class prior (terramech.priors: sand, loam, clay,
    simulant, default), else a soil library name or YAML the prior is centred on (raises
    SoilConfigError / TerramechError naming it). Why mix is the default: README, Priors."""
    from terramech import load_soil
    from terramech.estimate import SoilPrior
    from terramech.priors import PRIOR_CLASSES, auto_prior, class_prior

    if name == "generic":
        return SoilPrior.generic("sand")
    if name in PRIOR_CLASSES:
        return class_prior(name, float(wheel.width_m))
    if name in ("auto", "mix"):
        prior, table = auto_prior(samples, wheel, noise=noise, mix=name == "mix")
        _print_evidence(name, prior, table)
        return prior
    return SoilPrior.from_soil(load_soil(name), wheel.width_m)


def _print_evidence(name, prior, table) -> None:
    from terramech.priors import AUTO_PRIOR_SAMPLES

    scores = ", ".join(f"{row.prior_class} {row.log_evidence:.1f}" for row in table)
    print(f"--prior {name}: {prior.name} (log evidence on the first {AUTO_PRIOR_SAMPLES} samples: {scores}"
          f"{'; residual-cost proxy, no evidence' if any(r.fallback for r in table) else ''})")


def _mix_prior(samples, wheel, noise):
    """``--prior mix`` (:func:`terramech.priors.mix_prior`) with its evidence table printed;
    returns the prior, the class mixture of the first samples (or None) and their count."""
    from terramech.priors import AUTO_PRIOR_SAMPLES, mix_prior

    prior, table, mixture = mix_prior(samples, wheel, noise=noise)
    _print_evidence("mix", prior, table)
    return prior, mixture, min(len(samples), AUTO_PRIOR_SAMPLES)


def _segment_json(segment) -> dict:
    # x_span_m: the positions the segment covers; estimate_x_span_m: those its estimate speaks for
    # (a closed segment's last frames are already the next soil's), where wheelsink map places it
    span, own = segment.x_span_m, segment.estimate_x_span_m
    return {"index": segment.index, "start_time_s": segment.start_time_s, "end_time_s": segment.end_time_s,
            "x_span_m": None if span is None else [span[0], span[1]],
            "estimate_x_span_m": None if own is None else [own[0], own[1]], "samples": segment.samples,
            "usable": segment.usable, "estimate": segment.estimate.as_dict() if segment.estimate is not None else None}


def _last_segment_mixture(last_samples, result, wheel, noise, known=None) -> dict | None:
    """The class mixture of the last soil segment, as estimate.json's ``class_mixture`` block.

    :func:`terramech.priors.class_mixture` on the segment's last ``AUTO_PRIOR_SAMPLES`` samples:
    one estimator per class prior, weighted by what the data identify. Written for a segment
    without drawbar pull and torque (:func:`terramech.priors.traction_measured`), where c and phi
    rest on the prior and one moment-matched prior is not the classes' spread; ``wheelsink
    assess`` averages P(go) over these class posteriors (Hoeting et al. 1999).
    ``last_samples``: the last segment's samples. ``known``: the mixture already run on them
    (:func:`_mix_prior`, where the segment is the whole log), or None. Returns None (and says
    why) when no class gives an estimate."""
    from terramech import TerramechError
    from terramech.priors import AUTO_PRIOR_SAMPLES, class_mixture

    last = result.segments[-1] if result.segments else None
    tail = list(last_samples)[-AUTO_PRIOR_SAMPLES:]
    if known is not None:
        mix = known
    else:
        print(f"class mixture: {len(tail)} samples of the last segment under each class prior ...", flush=True)
        try:
            mix = class_mixture(tail, wheel, noise=noise)
        except TerramechError as exc:
            print(f"class mixture: none written ({exc})")
            return None
    print("class mixture: " + ", ".join(f"{c} {w:.2f}" for w, _, c in mix.components))
    return {"segment": last.index if last is not None else 0, "samples": len(tail), "weighting": "identified",
            "components": [{"class": c, "weight": w, "estimate": e.as_dict()} for w, e, c in mix.components]}


def run(args) -> int:
    """Estimate and write ``--out``; 0 done, 2 bad input, 130 interrupted (history.csv kept)."""
    require_extra("estimate", NAME)
    import json
    import math
    from pathlib import Path

    from terramech import SoilConfigError, TerramechError, load_wheel
    from terramech.offline import estimate_stream, format_estimate, plot_convergence
    from terramech.probe_log import read_probe_log

    if args.window < 1 or (args.solve_every is not None and args.solve_every < 1):
        return err("--window and --solve-every: expected positive integers")
    try:
        noise = _noise_from_args(args)
        samples = read_probe_log(args.log, args.forces, rate_hz=args.rate_hz)
        wheel = load_wheel(args.wheel)
        # mix and auto run the estimator on the data: after the input and --out checks (no work before them)
        by_evidence = args.prior in ("auto", "mix")
        prior = None if by_evidence else _prior_from_arg(args.prior, wheel, samples, noise)
    except (ValueError, SoilConfigError, TerramechError) as exc:  # ProbeLogError is a ValueError
        return err(str(exc))
    if not samples:
        return err(f"{args.log}: no rows")
    if args.forces and not any(math.isfinite(s.load_n) or math.isfinite(s.slip) for s in samples):
        return err(f"{args.forces} does not join {args.log}: no force row shares a frame or time_s with the "
                    f"{len(samples)} measurement rows")
    out = Path(args.out) if args.out else None
    if out is not None:
        problem = prepare_out(out, (args.log, args.forces), _OUTPUTS)
        if problem:
            return err(problem)
    head_mixture = None
    if by_evidence:
        try:
            if args.prior == "mix":
                prior, head_mixture, head_n = _mix_prior(samples, wheel, noise)
            else:
                prior = _prior_from_arg(args.prior, wheel, samples, noise)
        except TerramechError as exc:
            return err(str(exc))
    from tqdm import tqdm

    history = None
    names = None
    rows = {"written": 0, "done": 0}

    def on_solve(t, segment, est):
        nonlocal names
        if history is None:
            return
        if names is None:
            names = est.names
            history.write("time_s,segment," + ",".join(f"{n},{n}_lo,{n}_hi" for n in names) + "\n")
        cells = []
        for n in names:
            f = math.degrees(1.0) if n == "phi" else 1.0
            lo, hi = est.interval(n)
            cells += [f"{est.value(n) * f:.6g}", f"{lo * f:.6g}", f"{hi * f:.6g}"]
        history.write(f"{t:.4f},{segment}," + ",".join(cells) + "\n")
        history.flush()  # an interrupted run keeps every row so far
        rows["written"] += 1

    try:
        if out is not None:
            history = open(out / "history.csv", "w")
        with tqdm(total=len(samples), unit="sample", disable=args.no_progress, leave=False) as bar:
            def progress(k):
                rows["done"] += k
                bar.update(k)

            result = estimate_stream(samples, wheel, prior=prior, window=args.window, solve_every=args.solve_every,
                                     noise=noise, detect_changes=not args.no_segments, progress=progress,
                                     on_solve=on_solve)
    except KeyboardInterrupt:
        kept = (f"{out / 'history.csv'} keeps {rows['written']} rows" if history is not None
                else "nothing written")
        print(f"wheelsink: interrupted after {rows['done']} of {len(samples)} samples; {kept} (no estimate.json)",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:
        return err(f"{exc.filename or args.out}: {exc.strerror or exc}")
    finally:
        if history is not None:
            history.close()
    if result.usable == 0:
        if out is not None:
            (out / "history.csv").unlink(missing_ok=True)
        reasons = ", ".join(f"{k} {v}" for k, v in result.rejected.most_common())
        return err(f"no estimate: 0 of {result.samples} samples usable ({reasons})")
    counts = ", ".join(f"{k} {v}" for k, v in sorted(result.filter_counts.items()))
    print(f"{args.log}: {result.samples} samples, {result.usable} usable; Kalman filter: {counts}")
    if len(result.segments) > 1:
        for seg in result.segments:
            span = seg.x_span_m
            where = f", x {span[0]:.3f}-{span[1]:.3f} m" if span is not None else ""
            print(f"segment {seg.index}: t {seg.start_time_s:.2f}-{seg.end_time_s:.2f} s{where}, "
                  f"{seg.samples} samples")
        print(f"last segment ({result.segments[-1].index}), the one estimate.json's top level holds:")
    print(format_estimate(result.estimate))
    mixture, interrupted = None, False
    last_samples = samples[-result.segments[-1].samples:] if result.segments and result.segments[-1].samples \
        else samples
    from terramech.priors import traction_measured

    if args.prior == "mix" and not args.no_mixture and not traction_measured(last_samples):
        try:
            whole = head_n == len(samples) and len(last_samples) == len(samples)
            mixture = _last_segment_mixture(last_samples, result, wheel, noise, head_mixture if whole else None)
        except KeyboardInterrupt:  # the estimate is done: keep it, without the mixture
            interrupted = True
            print("wheelsink: interrupted in the class mixture; estimate.json written without it", file=sys.stderr)
    if out is not None:
        try:
            data = result.estimate.as_dict()
            data["segment"] = result.segments[-1].index if result.segments else 0
            data["segments"] = [_segment_json(s) for s in result.segments]
            if mixture is not None:
                data["class_mixture"] = mixture
            (out / "estimate.json").write_text(json.dumps(data, indent=2))
            plot_convergence(result, out / "convergence.png")
        except OSError as exc:
            return err(f"{exc.filename or args.out}: {exc.strerror or exc}")
        print(f"wrote {out / 'estimate.json'}, {out / 'history.csv'}, {out / 'convergence.png'} (phi in degrees)")
    return EXIT_INTERRUPTED if interrupted else 0

"""Coverage of the window estimator on generated streams with iid or serially correlated vision
errors: does the estimate stay honest when the camera's frame errors are correlated?

Each stream is a stream-study stream (:mod:`sim.stream_study`: its schedules, noise and outliers)
with the geometry error model of ``geometry_bias_share`` / ``geometry_corr_frames``
(:func:`terramech.stream.line_error`), estimated by :func:`terramech.offline.estimate_stream`
under a given :class:`terramech.estimate.MeasurementNoise`. Reported per case: the 2-sigma
coverage of k_eq, n and phi and the spread (std) of the z of ln k_eq, (ln k_hat - ln k) / sigma,
which is 1 for an honest estimator.

Run: ``python -m sim.serial_coverage [streams]`` (about 1.5 s per stream and case on one core).

Measured (30 streams, 6 soils, forces on and off, 5 % outliers; coverage of k_eq / n / phi,
std of the z of ln k_eq; 2026-12-18, the run-constant share considered per 0.4 mm depth bin,
``terramech.window_estimator.BIAS_DEPTH_BIN_M``; in brackets the one constant bias before it):

==================  =====================  ==================  ============
errors              estimator              coverage            z std
==================  =====================  ==================  ============
iid                 independent (before)   0.93 / 0.97 / 0.97  0.93
iid                 serial                 0.93 / 0.97 / 0.97  0.93
iid                 serial + bias 0.3      1.00 / 1.00 / 1.00  0.30 (0.50)
bias 0.3, tau 7     independent (before)   0.60 / 0.53 / 0.73  2.73
bias 0.3, tau 7     serial                 0.77 / 0.73 / 0.80  1.84
bias 0.3, tau 7     serial + bias 0.3      0.97 / 0.97 / 0.83  0.93 (1.19)
==================  =====================  ==================  ============

These streams' bias is one constant for every depth, so the bins (each its own bias) over-cover
it; the rendered frames' error changes with the depth (tests/terramech/test_depth_bias.py has
both kinds).
"""

from __future__ import annotations

import math
import sys

import numpy as np

__all__ = ["SOILS", "stream_scores", "coverage_table"]

#: Soils of the study: sands, a loam, a clay and two simulants (slip-sinkage included).
SOILS = ("shibly2005_dry_sand", "hit_lss1_ding2015", "dlr_mars_simulant", "shibly2005_sandy_loam",
         "wong2008_clayey_soil_thailand_38", "mars_simulant_zhou2023")


def stream_scores(seed: int, soil: str, forces: bool, bias_share: float, corr_frames: float, noise) -> dict:
    """Scores of one generated stream: ``{"k_eq", "n", "phi": 2-sigma interval covers the truth
    (bool), "z": z of ln k_eq, "sigma": its 1-sigma, "ln_k": ln k_hat}``."""
    import terramech as tm
    from sim.stream_study import noisy_samples, stream_from_dict, stream_schedules, truth_values
    from terramech.offline import estimate_stream
    from terramech.stream import StreamNoise, simulate_stream

    spec = stream_from_dict({"seed": seed, "soil": soil, "forces": forces, "bound": False,
                             "geometry_bias_share": bias_share, "geometry_corr_frames": corr_frames},
                            check_sinkage=False)
    s, wheel = tm.load_soil(spec["soil"]), tm.load_wheel(spec["wheel"])
    load, slip = stream_schedules(spec, s, wheel)
    quiet = StreamNoise(sinkage_m=0.0, angle_rad=0.0, force_frac=0.0, slip=0.0, outlier_frac=0.0)
    _, truth = simulate_stream(s, wheel, load_n=load, slip=slip, rate_hz=spec["rate_hz"],
                               rebound_ratio=spec["rebound_ratio"], noise=quiet, seed=seed)
    samples, _ = noisy_samples(truth, spec, np.random.default_rng([seed, 0x57E4]))
    est = estimate_stream(samples, wheel, noise=noise).estimate
    true = truth_values(truth)
    out = {}
    for name in ("k_eq", "n", "phi"):
        lo, hi = est.interval(name)
        out[name] = bool(lo <= true[name] <= hi)
    i = est._index("k_eq")
    out["sigma"] = math.sqrt(float(est.est_covariance[i, i]))
    out["ln_k"] = float(est.est_values[i])
    out["z"] = (out["ln_k"] - math.log(true["k_eq"])) / out["sigma"]
    return out


def coverage_table(streams: int = 30, cases=None, estimators=None) -> list[dict]:
    """Coverage per (error model, estimator) over ``streams`` streams (soils cycled, forces on
    for even seeds, off for odd ones). Returns rows with ``case``, ``estimator``, ``k_eq``, ``n``,
    ``phi`` (coverage), ``z_std`` and ``z_abs_max``."""
    from terramech.estimate import MeasurementNoise

    cases = cases or {"iid": (0.0, 0.0), "bias 0.3, tau 7": (0.3, 7.0)}
    estimators = estimators or {
        "independent (before)": MeasurementNoise(serial_correlation=False),
        "serial": MeasurementNoise(),
        "serial + bias 0.3": MeasurementNoise(geometry_bias_share=0.3),
    }
    rows = []
    for case, (share, tau) in cases.items():
        for label, noise in estimators.items():
            scores = [stream_scores(seed, SOILS[seed % len(SOILS)], seed % 2 == 0, share, tau, noise)
                      for seed in range(streams)]
            z = np.array([r["z"] for r in scores])
            rows.append({"case": case, "estimator": label,
                         **{k: float(np.mean([r[k] for r in scores])) for k in ("k_eq", "n", "phi")},
                         "z_std": float(np.std(z)), "z_abs_max": float(np.max(np.abs(z)))})
            print(f"{case:18s} {label:22s} k_eq {rows[-1]['k_eq']:.2f} n {rows[-1]['n']:.2f} "
                  f"phi {rows[-1]['phi']:.2f} z_std {rows[-1]['z_std']:.2f} |z|max {rows[-1]['z_abs_max']:.1f}",
                  flush=True)
    return rows


if __name__ == "__main__":
    coverage_table(int(sys.argv[1]) if len(sys.argv) > 1 else 30)

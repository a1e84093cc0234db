"""Offline estimation of a recorded probe stream: Kalman filter, then the window estimator.

:func:`estimate_stream` is what ``wheelsink estimate LOG.csv`` runs; it keeps the estimate after
every solve so the convergence can be plotted (:func:`plot_convergence`).
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Callable, Iterable

import numpy as np

from .estimate import MeasurementNoise, SoilEstimate, SoilPrior, WindowEstimator
from .filter import FilteredStream
from .params import Wheel
from .stream import OwnRutGate

__all__ = ["OfflineResult", "estimate_stream", "plot_convergence", "format_estimate"]


@dataclass
class OfflineResult:
    """Result of :func:`estimate_stream`.

    Attributes
    ----------
    estimate : SoilEstimate
        The estimate after the last sample.
    times_s : ndarray
        Sample time of each entry of ``history``.
    history : list of SoilEstimate
        The estimate after each solve.
    filter_counts : Counter
        The Kalman filter's reasons (``updated`` and each rejection) over the stream.
    samples : int
        Samples in the stream.
    """

    estimate: SoilEstimate
    times_s: np.ndarray
    history: list = field(default_factory=list)
    filter_counts: Counter = field(default_factory=Counter)
    samples: int = 0


def estimate_stream(samples: Iterable, wheel: Wheel, *, prior: SoilPrior | None = None, window: int = 100,
                    solve_every: int = 1, noise: MeasurementNoise | None = None,
                    progress: Callable[[int], None] | None = None) -> OfflineResult:
    """Filter a probe stream and estimate the soil from it, keeping the estimate's history.

    Parameters
    ----------
    samples : iterable of ProbeSample
        The stream in time order (:func:`terramech.probe_log.read_probe_log`).
    wheel : Wheel
        Probe wheel.
    prior : SoilPrior, optional
        Default :meth:`SoilPrior.generic` ``("sand")``.
    window : int
        Samples in the estimator's window.
    solve_every : int
        Solve every this many accepted samples.
    noise : MeasurementNoise, optional
        The estimator's residual weighting.
    progress : callable, optional
        Called with the number of samples done after each one (a progress bar's ``update``).

    Returns
    -------
    OfflineResult
    """
    stream = FilteredStream(keep=False)
    estimator = WindowEstimator(wheel, prior, window=window, solve_every=solve_every, noise=noise)
    rut_gate = OwnRutGate(float(wheel.radius_m))
    history, times = [], []
    last = None
    n = 0
    for sample in samples:
        record = stream.push(sample)
        # the raw sample: the estimator has its own robust loss and gate, while the filter's gate
        # also drops the frames of fast load changes, the informative ones. Where the log has the
        # carriage position, frames on the probe's own deeper rut measure that rut: left out.
        if rut_gate.push(record):
            sample = replace(sample, status="own_rut")
        est = estimator.push(sample)
        n += 1
        if est is not last:
            history.append(est)
            times.append(record.time_s)
            last = est
        if progress is not None:
            progress(1)
    # pending samples (solve_every > 1) get their solve; an empty stream gives the prior's
    final = last if last is not None and estimator.pending_samples == 0 else estimator.estimate()
    return OfflineResult(estimate=final, times_s=np.asarray(times), history=history,
                         filter_counts=Counter(stream.counts), samples=n)


def format_estimate(est: SoilEstimate, truth: dict | None = None) -> str:
    """A plain-text table of an estimate: value, 2-sigma interval, identified (and truth)."""
    units = {"k_eq": "N/m^(n+2)", "n": "-", "c": "Pa", "phi": "deg", "K": "m", "c1": "-", "c2": "-"}
    rows = []
    for name in est.names:
        f = math.degrees(1.0) if name == "phi" else 1.0
        lo, hi = est.interval(name)
        row = [name if name != "phi" else "phi", units[name], f"{est.value(name) * f:.4g}",
               f"[{lo * f:.4g}, {hi * f:.4g}]", "yes" if est.identifiable[est.names.index(name)] else "no"]
        if truth is not None:
            row.append(f"{truth[name] * f:.4g}" if name in truth else "")
        rows.append(row)
    header = ["parameter", "unit", "value", "2-sigma interval", "identified"] + (["truth"] if truth else [])
    widths = [max(len(str(r[i])) for r in [header] + rows) for i in range(len(header))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(r, widths)) for r in [header] + rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    tail = [f"k_eq is kc / b + kphi at the probe width b = {est.width_m * 1e3:.1f} mm (kc and kphi are not separable)",
            f"solver: {est.solver_status}; samples used {est.samples_used}; residual RMS {est.residual_rms:.2f}"]
    if est.weak_directions:
        tail.append("poorly determined: " + "; ".join(est.weak_directions))
    if est.rejected:
        tail.append("rejected: " + ", ".join(f"{k} {v}" for k, v in sorted(est.rejected.items())))
    return "\n".join(lines + tail)


def plot_convergence(result: OfflineResult, path, truth: dict | None = None) -> None:
    """Each parameter against time with its 2-sigma band (and the truth when given), as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not result.history:
        return
    names = result.history[0].names
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 1.6 * len(names)), sharex=True)
    t = result.times_s
    for ax, name in zip(axes, names):
        f = math.degrees(1.0) if name == "phi" else 1.0
        v = np.array([e.value(name) for e in result.history]) * f
        band = np.array([e.interval(name) for e in result.history]) * f
        ax.fill_between(t, band[:, 0], band[:, 1], color="tab:blue", alpha=0.25, lw=0, label="2 sigma")
        ax.plot(t, v, color="tab:blue", lw=1.2, label="estimate")
        if truth is not None and name in truth:
            ax.axhline(truth[name] * f, color="k", ls="--", lw=1, label="truth")
        if name in ("k_eq", "K"):
            ax.set_yscale("log")
        ax.set_ylabel(name + (" (deg)" if name == "phi" else ""))
    axes[0].legend(loc="upper right", fontsize=7, ncol=3)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

"""A study's self-contained HTML report (matplotlib PNGs embedded) from its results rows.

Everything comes from the rows of ``results.csv`` (strings, as :func:`sim.sweep.read_results`
gives them), so the report can be rebuilt from the table alone.

Calibration (both study kinds; one case per stream, or per run and patch reached):

* coverage table: per parameter, the share of 2-sigma intervals that cover the truth with its
  exact binomial 95 % interval (Clopper & Pearson 1934; target 90-99 %), the share within
  tolerance and, for streams, the information bound's expected share within tolerance (what an
  efficient estimator would reach on the same streams, :func:`sim.stream_study.information_bound`);
* verdicts on the clear cases (|true margin| > 10 %): agreement with the verdict from the true
  soil (target >= 99 %) and the wrong-way verdicts (GO on a NO_GO soil or the reverse; target 0);
* P(go) reliability: P(go) in ten equal bins against the observed share of GO-by-truth, the
  largest bin error and the expected calibration error, ECE = sum_b (n_b / N) |mean P_b - freq_b|
  (Naeini, Cooper & Hauskrecht 2015; targets <= 0.1 and <= 0.05);
* coverage per soil and per noise model (where a failure sits);
* closed loop: the soil-change metrics (seams found within 10 frames, runs without a spurious
  segment, target >= 95 %, travel after a seam until the verdict is the new soil's, target <= 10 cm).

Closed-loop plots besides: sinkage error against the true sinkage and against the image noise (or
each swept axis when noise is not swept), the verdict confusion matrix, the soil parameters'
estimation errors against the samples the estimate used, and the run time per run.
"""
from __future__ import annotations

import html
import math
from pathlib import Path

import numpy as np

from planner.report import _png, _table, fmt_number, label_with_unit, write_page

__all__ = ["write_study_report", "study_summary", "patch_records", "calibration_records", "binomial_interval",
           "reliability", "coverage_table", "verdict_stats", "segment_stats", "breakdown", "calibration_text",
           "decision_stats", "COVERAGE_TARGET", "SEAM_FRAMES", "VERDICT_TRAVEL_M", "DECISION_TRAVEL_TARGETS_M"]

#: (parameter, label, factor for plotting, tolerance line or None)
_ERRORS = (("k_eq", "k_eq error (%)", 100.0, 5.0), ("n", "n error", 1.0, 0.05), ("c", "c error (Pa)", 1.0, None),
           ("phi_deg", "phi error (deg)", 1.0, 1.0))
_VERDICTS_EST = ("GO", "NO_GO", "UNKNOWN")
_VERDICTS_TRUE = ("GO", "NO_GO")


def _f(v) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return math.nan
    return x


def _patch_count(rows) -> int:
    n = 0
    for r in rows:
        while f"p{n}.soil" in r:
            n += 1
    return n


def patch_records(rows: list[dict]) -> list[dict]:
    """One record per (run, patch) the probe reached (frames > 0) in the successful runs."""
    out = []
    for r in rows:
        if r.get("status") != "ok":
            continue
        seen = set()
        for i in range(_patch_count([r])):
            p = f"p{i}."
            soil = r.get(p + "soil", "")
            # sim.loop tells patches apart by soil name: a soil repeated along the bin is one record
            if not _f(r.get(p + "frames")) > 0 or soil in seen:
                continue
            seen.add(soil)
            rec = {"run": int(_f(r["index"])), "patch": i, "soil": r.get(p + "soil", ""),
                   "verdict_estimate": r.get(p + "verdict_estimate", ""),
                   "verdict_truth": r.get(p + "verdict_truth", ""),
                   "samples_used": _f(r.get(p + "samples_used")), "true_sinkage_mm": _f(r.get(p + "true_sinkage_mm")),
                   "mean_abs_dz_mm": _f(r.get(p + "mean_abs_dz_mm")), "max_abs_dz_mm": _f(r.get(p + "max_abs_dz_mm")),
                   "p_go": _f(r.get(p + "p_go"))}
            for name, *_ in _ERRORS:
                rec[name + "_err"] = _f(r.get(f"{p}{name}_err"))
                rec[name + "_covered"] = r.get(f"{p}{name}_covered", "")
                rec[name + "_within_tol"] = r.get(f"{p}{name}_within_tol", "")
            out.append(rec)
    return out


def _axis_values(rows, col):
    vals = [r.get(col, "") for r in rows]
    nums = [_f(v) for v in vals]
    if all(math.isfinite(x) for x in nums):
        return np.asarray(nums), None
    cats = sorted(set(vals), key=str)
    return np.asarray([cats.index(v) for v in vals], float), cats


def _figures(rows: list[dict], axes: list[str]) -> list[tuple[str, str]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs = []
    ok = [r for r in rows if r.get("status") == "ok"]
    recs = patch_records(rows)

    # 1. sinkage error against the true sinkage
    fig, ax = plt.subplots(figsize=(8, 4.5))
    soils = sorted({r["soil"] for r in recs})
    for k, soil in enumerate(soils):
        sel = [r for r in recs if r["soil"] == soil]
        x = [r["true_sinkage_mm"] for r in sel]
        ax.plot(x, [r["mean_abs_dz_mm"] for r in sel], "o", color=f"C{k}", label=f"{soil}: mean |dz|")
        ax.plot(x, [r["max_abs_dz_mm"] for r in sel], "^", mfc="none", color=f"C{k}", label=f"{soil}: max |dz|")
    ax.set_xlabel("true sinkage, mean over the patch's measured frames (mm)")
    ax.set_ylabel("vision sinkage error |dz| (mm)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    if recs:
        ax.legend(fontsize=7)
    fig.tight_layout()
    figs.append(("Sinkage error against sinkage (one point per run and patch)", _png(fig)))

    # 2. sinkage error against noise (or each swept axis)
    noise_col = "param.image.noise_std_dn"
    cols = [noise_col] if noise_col in axes else list(axes)
    cols = cols[:4] or ["index"]
    fig, axs = plt.subplots(1, len(cols), figsize=(4.2 * len(cols), 4), squeeze=False)
    for ax, col in zip(axs[0], cols):
        if ok:
            x, cats = _axis_values(ok, col)
            ax.plot(x, [_f(r.get("mean_abs_dz_mm")) for r in ok], "o", color="tab:red", label="mean |dz|")
            ax.plot(x, [_f(r.get("max_abs_dz_mm")) for r in ok], "^", mfc="none", color="tab:red", label="max |dz|")
            if cats is not None:
                ax.set_xticks(range(len(cats)))
                ax.set_xticklabels([c if len(c) < 18 else c[:16] + ".." for c in cats], rotation=20, fontsize=7)
        label = col[len("param."):] if col.startswith("param.") else col
        ax.set_xlabel(label + (" (image noise, DN)" if col == noise_col else ""))
        ax.set_ylabel("vision sinkage error, whole run (mm)")
        ax.grid(alpha=0.3)
    axs[0][0].legend(fontsize=7)
    fig.tight_layout()
    figs.append(("Sinkage error against image noise" if cols == [noise_col] else
                 "Sinkage error against the swept axes (no noise axis in this study)", _png(fig)))

    # 3. verdict confusion matrix
    m = np.zeros((len(_VERDICTS_TRUE), len(_VERDICTS_EST)), int)
    for r in recs:
        if r["verdict_truth"] in _VERDICTS_TRUE and r["verdict_estimate"] in _VERDICTS_EST:
            m[_VERDICTS_TRUE.index(r["verdict_truth"]), _VERDICTS_EST.index(r["verdict_estimate"])] += 1
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    ax.imshow(m, cmap="Blues", vmin=0, vmax=max(1, m.max()))
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            ax.text(j, i, str(m[i, j]), ha="center", va="center", fontsize=12,
                    color="white" if m[i, j] > 0.6 * max(1, m.max()) else "black")
    ax.set_xticks(range(len(_VERDICTS_EST)))
    ax.set_xticklabels(_VERDICTS_EST)
    ax.set_yticks(range(len(_VERDICTS_TRUE)))
    ax.set_yticklabels(_VERDICTS_TRUE)
    ax.set_xlabel("verdict from the estimate")
    ax.set_ylabel("verdict from the true parameters")
    fig.tight_layout()
    figs.append(("Verdict confusion matrix (run-patches the probe reached)", _png(fig)))

    # 4. estimation error against samples used
    fig, axs = plt.subplots(2, 2, figsize=(9, 6))
    for ax, (name, label, f, tol) in zip(axs.ravel(), _ERRORS):
        for covered, mk, lab in (("1", "o", "truth inside 2-sigma"), ("0", "x", "truth outside 2-sigma")):
            sel = [r for r in recs if r[name + "_covered"] == covered]
            ax.plot([r["samples_used"] for r in sel], [r[name + "_err"] * f for r in sel], mk, label=lab,
                    color="tab:blue" if covered == "1" else "tab:red")
        if tol is not None:
            ax.axhspan(-tol, tol, color="tab:green", alpha=0.12, lw=0, label="tolerance")
        ax.axhline(0, color="k", lw=0.8)
        ax.set_xlabel("samples used by the estimate")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axs[0][0].legend(fontsize=7)
    fig.tight_layout()
    figs.append(("Estimation error against samples used (per run and patch)", _png(fig)))

    figs.append(("Run time per run", _runtime_figure(rows)))
    return figs


def _runtime_figure(rows: list[dict]) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3.6))
    idx = [int(_f(r.get("index"))) for r in rows]
    wall = [_f(r.get("wall_s")) for r in rows]
    colours = ["tab:blue" if r.get("status") == "ok" else "tab:red" for r in rows]
    ax.bar(idx, np.nan_to_num(wall), color=colours)
    for i, r in zip(idx, rows):
        rtf = _f(r.get("real_time_factor"))
        if math.isfinite(rtf):
            ax.text(i, np.nan_to_num(_f(r.get("wall_s"))), f"{rtf:.2f}", ha="center", va="bottom", fontsize=7)
    ax.set_xlabel("run index (blue ok, red failed; number: real-time factor of the loop)")
    ax.set_ylabel("wall time per run (s)")
    fig.tight_layout()
    return _png(fig)


def study_summary(rows: list[dict]) -> list[list]:
    """The summary table: [what, value] rows."""
    ok = [r for r in rows if r.get("status") == "ok"]
    recs = patch_records(rows)
    wall = np.array([_f(r.get("wall_s")) for r in ok])
    rtf = np.array([_f(r.get("real_time_factor")) for r in ok])
    out = [["runs", len(rows)], ["ok", len(ok)], ["failed", len(rows) - len(ok)],
           ["run-patches reached", len(recs)]]
    if recs:
        match = sum(r["verdict_estimate"] == r["verdict_truth"] for r in recs)
        wrong = sum(r["verdict_estimate"] in _VERDICTS_TRUE and r["verdict_estimate"] != r["verdict_truth"]
                    for r in recs)
        unknown = sum(r["verdict_estimate"] == "UNKNOWN" for r in recs)
        out += [["verdict = truth", f"{match} of {len(recs)}"], ["verdict the wrong way round", wrong],
                ["verdict UNKNOWN", unknown]]
        dz = np.array([r["mean_abs_dz_mm"] for r in recs])
        out.append(["vision mean |dz| (mm), median over run-patches",
                    f"{np.nanmedian(dz):.3f}" if np.isfinite(dz).any() else ""])
        for name, label, f, _ in _ERRORS:
            e = np.array([r[name + "_err"] for r in recs]) * f
            cov = [r[name + "_covered"] for r in recs if r[name + "_covered"] in ("0", "1")]
            tol = [r[name + "_within_tol"] for r in recs if r[name + "_within_tol"] in ("0", "1")]
            if np.isfinite(e).any():
                out.append([f"{label}: median |err|", fmt_number(np.nanmedian(np.abs(e)))])
            if cov:
                out.append([f"{name}: truth inside 2-sigma", f"{cov.count('1')} of {len(cov)}"])
            if tol:
                out.append([f"{name}: within tolerance", f"{tol.count('1')} of {len(tol)}"])
    if wall.size:
        out += [["wall time per run (s): mean / max",
                 f"{fmt_number(np.nanmean(wall))} / {fmt_number(np.nanmax(wall))}"],
                ["wall time, all runs added (s)", fmt_number(np.nansum(wall))]]
    if np.isfinite(rtf).any():
        out.append(["loop real-time factor, mean", f"{np.nanmean(rtf):.3f}"])
    return out


def _stream_summary(rows: list[dict]) -> list[list]:
    ok = [r for r in rows if r.get("status") == "ok"]
    wall = np.array([_f(r.get("wall_s")) for r in ok])
    est = np.array([_f(r.get("estimate_s")) for r in ok])
    bound = np.array([_f(r.get("bound_s")) for r in ok])
    gated = np.array([_f(r.get("gated_share")) for r in ok])
    out = [["streams", len(rows)], ["ok", len(ok)], ["failed", len(rows) - len(ok)]]
    mism = [_flag(r.get("model_mismatch")) for r in ok]
    if any(m is not None for m in mism):
        out.append(["flagged model_mismatch", _pct(*_share(mism))])
    if gated.size:
        out.append(["gated share of the last window: median / max",
                    f"{np.nanmedian(gated):.3f} / {np.nanmax(gated):.3f}"])
    if wall.size:
        out += [["wall time per run (s): mean / max",
                 f"{fmt_number(np.nanmean(wall))} / {fmt_number(np.nanmax(wall))}"],
                ["  of which the estimate (s), mean", fmt_number(np.nanmean(est)) if np.isfinite(est).any() else "-"],
                ["  of which the information bound (s), mean",
                 fmt_number(np.nanmean(bound)) if np.isfinite(bound).any() else "-"],
                ["wall time, all runs added (s)", fmt_number(np.nansum(wall))]]
    return out


def write_study_report(path, study, rows: list[dict]) -> Path:
    """Write the study report (self-contained HTML) for the rows of this study's runs: the
    summary, the calibration sections (both kinds), the plots and the table of runs."""
    kind = getattr(study, "kind", "closed_loop")
    axes = [f"param.{a.path}" for a in study.axes]
    if kind == "streams":
        figs = [("Estimation error against the noise scale (per stream)", _stream_error_figure(rows)),
                ("Run time per run", _runtime_figure(rows))]
        base = "generated probe streams (sim.stream_study)"
    else:
        figs = _figures(rows, axes)
        base = f"base scenario {html.escape(study.base_scenario)}"
    title = f"wheelsink study: {study.name}"
    parts = [f"<h1>{html.escape(title)}</h1>",
             f"<p>study file {html.escape(str(study.source))}; {kind} study; {base}; "
             f"{study.mode} sweep over {', '.join(html.escape(a.path) for a in study.axes)}; study seed {study.seed}; "
             f"verdicts for rover {html.escape(study.rover)}.</p>"]
    parts.append("<h2>Summary</h2>" + _table(_stream_summary(rows) if kind == "streams" else study_summary(rows),
                                             ["quantity", "value"]))
    parts += _calibration_parts(study, rows)
    for caption, data in figs:
        parts.append(f"<h2>{html.escape(caption)}</h2><img src='data:image/png;base64,{data}'>")
    table = []
    if kind == "streams":
        header = ["run", "status"] + [label_with_unit(a[len("param."):]) for a in axes] + [
            "verdict (estimate / truth)", "P(go)", "k_eq error (relative)", "n error", "gated share", "wall time (s)",
            "reason"]
        for r in rows:
            table.append([r.get("index"), r.get("status")] + [r.get(a, "") for a in axes] +
                         [f"{r.get('verdict_estimate', '')} / {r.get('verdict_truth', '')}", r.get("p_go", ""),
                          r.get("k_eq_err", ""), r.get("n_err", ""), r.get("gated_share", ""), r.get("wall_s", ""),
                          r.get("reason", "")])
    else:
        header = ["run", "status"] + [label_with_unit(a[len("param."):]) for a in axes] + [
            "patch 0 verdict (estimate / truth)", "mean |dz| (mm)", "wall time (s)", "reason"]
        for r in rows:
            table.append([r.get("index"), r.get("status")] + [r.get(a, "") for a in axes] +
                         [f"{r.get('p0.verdict_estimate', '')} / {r.get('p0.verdict_truth', '')}",
                          r.get("mean_abs_dz_mm", ""), r.get("wall_s", ""), r.get("reason", "")])
    parts.append("<h2>Runs</h2>" + _table(table, header))
    return write_page(path, title, parts)


# -- calibration ------------------------------------------------------------------------------------

#: share of 2-sigma intervals that should cover the truth (a Gaussian's 95.4 %, with room)
COVERAGE_TARGET = (0.90, 0.99)
#: parameters the coverage target (COVERAGE_TARGET) is set on (the rest are reported without one)
_COVERAGE_TARGETED = ("k_eq", "n", "n1", "c", "phi_deg")
#: parameters with a "within tolerance in >= 90 %" target (k_eq: as the information bound allows)
_TOLERANCE_TARGETED = ("n", "c", "phi_deg")
_ORDER = ("k_eq", "n", "n1", "c", "phi_deg", "K", "c1", "c2")
SEAM_FRAMES = 10
VERDICT_TRAVEL_M = 0.10
#: Travel from a patch's start to a lasting correct verdict on clear cases: median and 95th
#: percentile targets, m (issue 17).
DECISION_TRAVEL_TARGETS_M = (0.03, 0.08)
_BINS = 10


def _flag(v) -> bool | None:
    """A results cell as a bool ('1' / '0' / 'True' / 'False'); None when empty."""
    if v in ("1", "True", "true", True, 1):
        return True
    if v in ("0", "False", "false", False, 0):
        return False
    return None


def _param_names(keys, prefix: str = "") -> list[str]:
    names = {k[len(prefix):-len("_covered")] for k in keys if k.startswith(prefix) and k.endswith("_covered")
             and "." not in k[len(prefix):]}
    return [n for n in _ORDER if n in names] + sorted(names - set(_ORDER))


def calibration_records(rows: list[dict], kind: str = "closed_loop") -> list[dict]:
    """One calibration case per successful stream (``kind="streams"``) or per run and patch the
    probe reached (closed loop; a soil repeated along the bin is one case, as in :func:`patch_records`).

    Each record: ``run``, ``soil``, ``noise_model`` ('' in the closed loop), ``params`` (name ->
    {err, covered, within_tol, identified}), ``verdict_estimate``, ``verdict_truth``, ``p_go``,
    ``true_margin``, ``clear_case`` and ``bound`` (name -> expected share within tolerance).
    """
    from .stream_study import CLEAR_MARGIN

    out = []
    for r in rows:
        if r.get("status") != "ok":
            continue
        if kind == "streams":
            prefixes = [""]
        else:
            prefixes, seen = [], set()
            for i in range(_patch_count([r])):
                soil = r.get(f"p{i}.soil", "")
                if _f(r.get(f"p{i}.frames")) > 0 and soil not in seen:
                    seen.add(soil)
                    prefixes.append(f"p{i}.")
        for pre in prefixes:
            params = {}
            for name in _param_names(r, pre):
                params[name] = {"err": _f(r.get(f"{pre}{name}_err")), "covered": _flag(r.get(f"{pre}{name}_covered")),
                                "within_tol": _flag(r.get(f"{pre}{name}_within_tol")),
                                "identified": _flag(r.get(f"{pre}{name}_identified"))}
            margin = _f(r.get(pre + "true_margin"))
            clear = _flag(r.get(pre + "clear_case"))
            out.append({"run": int(_f(r.get("index"))), "soil": r.get(pre + "soil", ""),
                        "noise_model": r.get("noise_model", "") if kind == "streams" else "",
                        "params": params, "verdict_estimate": r.get(pre + "verdict_estimate", ""),
                        "verdict_truth": r.get(pre + "verdict_truth", ""), "p_go": _f(r.get(pre + "p_go")),
                        "true_margin": margin,
                        "clear_case": clear if clear is not None else (abs(margin) > CLEAR_MARGIN
                                                                        if math.isfinite(margin) else None),
                        "bound": {n: _f(r.get(f"bound_p_{n}")) for n in ("k_eq", "n", "n1", "c", "phi_deg")
                                  if kind == "streams" and math.isfinite(_f(r.get(f"bound_p_{n}")))}})
    return out


def binomial_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper & Pearson 1934) two-sided interval of a binomial share k / n; (nan, nan) for n = 0."""
    from scipy.stats import beta

    if n <= 0:
        return math.nan, math.nan
    a = 1.0 - level
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def reliability(p, y, bins: int = _BINS) -> dict:
    """P(go) reliability: equal-width bins of ``p`` against the observed frequency of ``y`` (1 =
    GO by the truth).

    Returns a dict: ``edges`` (bins + 1), per bin ``count``, ``mean_p`` and ``freq`` (NaN where
    empty), ``max_error`` (largest |mean_p - freq| over the non-empty bins) with that bin's
    ``max_error_count`` and the 95 % Clopper-Pearson interval of its frequency
    (``max_error_ci``), ``inconsistent_bins`` (the bins whose frequency interval misses their
    mean P(go)) of ``bins_used``, ``ece`` (expected calibration error, the count-weighted mean of
    |mean_p - freq|) and ``n``.
    """
    p = np.asarray(p, float)
    y = np.asarray(y, float)
    keep = np.isfinite(p) & np.isfinite(y)
    p, y = np.clip(p[keep], 0.0, 1.0), y[keep]
    edges = np.linspace(0.0, 1.0, bins + 1)
    idx = np.minimum(np.searchsorted(edges, p, side="right") - 1, bins - 1)
    count = np.bincount(idx, minlength=bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_p = np.bincount(idx, weights=p, minlength=bins) / count
        freq = np.bincount(idx, weights=y, minlength=bins) / count
    err = np.abs(mean_p - freq)
    full = count > 0
    n = int(count.sum())
    worst = int(np.nanargmax(np.where(full, err, np.nan))) if n else -1
    hits = np.bincount(idx, weights=y, minlength=bins).round().astype(int)
    # a bin of one or two patches has a frequency of 0, 0.5 or 1 whatever P(go) says: the
    # Clopper-Pearson interval of its frequency says whether its error is evidence of anything
    ci = [binomial_interval(int(hits[b]), int(count[b])) for b in range(bins)]
    inconsistent = [b for b in range(bins) if count[b] and not ci[b][0] <= mean_p[b] <= ci[b][1]]
    return {"edges": edges, "count": count, "mean_p": mean_p, "freq": freq, "n": n,
            "max_error": float(err[full].max()) if n else math.nan,
            "max_error_count": int(count[worst]) if n else 0,
            "max_error_ci": ci[worst] if n else (math.nan, math.nan),
            "inconsistent_bins": inconsistent, "bins_used": int(full.sum()),
            "ece": float(np.sum(count[full] * err[full]) / n) if n else math.nan}


def _share(flags) -> tuple[int, int]:
    vals = [v for v in flags if v is not None]
    return sum(vals), len(vals)


def coverage_table(records: list[dict]) -> list[dict]:
    """Per parameter: covered k of n with the share's 95 % interval, within tolerance k of n, the
    information bound's mean expected share within tolerance (NaN where not computed), the share
    identified and the median |error|."""
    names = [n for n in _ORDER if any(n in r["params"] for r in records)]
    names += sorted({n for r in records for n in r["params"]} - set(names))
    out = []
    for name in names:
        ps = [r["params"][name] for r in records if name in r["params"]]
        k, n = _share(p["covered"] for p in ps)
        kt, nt = _share(p["within_tol"] for p in ps)
        ki, ni = _share(p["identified"] for p in ps)
        bounds = [r["bound"][name] for r in records if name in r.get("bound", {})]
        errs = np.array([p["err"] for p in ps], float)
        lo, hi = binomial_interval(k, n)
        out.append({"name": name, "covered": k, "n": n, "share": k / n if n else math.nan, "ci": (lo, hi),
                    "within_tol": kt, "n_tol": nt, "tol_share": kt / nt if nt else math.nan,
                    "bound_share": float(np.mean(bounds)) if bounds else math.nan, "n_bound": len(bounds),
                    "identified": ki, "n_identified": ni,
                    "median_abs_err": float(np.nanmedian(np.abs(errs))) if np.isfinite(errs).any() else math.nan})
    return out


def verdict_stats(records: list[dict]) -> dict:
    """Verdicts on the clear cases and the P(go) reliability over all cases with a true verdict."""
    clear = [r for r in records if r["clear_case"] and r["verdict_truth"] in _VERDICTS_TRUE]
    agree = sum(r["verdict_estimate"] == r["verdict_truth"] for r in clear)
    wrong = sum(r["verdict_estimate"] in _VERDICTS_TRUE and r["verdict_estimate"] != r["verdict_truth"]
                for r in clear)
    wrong_all = sum(r["verdict_estimate"] in _VERDICTS_TRUE and r["verdict_truth"] in _VERDICTS_TRUE
                    and r["verdict_estimate"] != r["verdict_truth"] for r in records)
    unknown = sum(r["verdict_estimate"] == "UNKNOWN" for r in clear)
    cases = [r for r in records if r["verdict_truth"] in _VERDICTS_TRUE and math.isfinite(r["p_go"])]
    rel = reliability([r["p_go"] for r in cases], [r["verdict_truth"] == "GO" for r in cases])
    go = sum(r["verdict_truth"] == "GO" for r in records)
    return {"clear": len(clear), "agree": agree, "agree_share": agree / len(clear) if clear else math.nan,
            "agree_ci": binomial_interval(agree, len(clear)), "wrong_way": wrong, "wrong_way_all": wrong_all,
            "unknown_clear": unknown, "cases": len(records), "go_by_truth": go, "reliability": rel}


def segment_stats(rows: list[dict]) -> dict:
    """Closed loop: seams crossed and found within :data:`SEAM_FRAMES` frames, runs without a
    spurious segment, travel after a seam until the verdict is the new soil's (over the seams the
    probe passed by at least :data:`VERDICT_TRAVEL_M`)."""
    ok = [r for r in rows if r.get("status") == "ok"]
    seams = found = 0
    delays, travel, decided = [], [], 0
    within = 0
    for r in ok:
        for i in range(_patch_count([r])):
            p = f"p{i}."
            f = _flag(r.get(p + "seam_found"))
            if f is None:
                continue
            seams += 1
            found += f
            d = _f(r.get(p + "seam_delay_frames"))
            if math.isfinite(d):
                delays.append(d)
            if _f(r.get(p + "travel_in_patch_m")) >= VERDICT_TRAVEL_M:
                decided += 1
                t = _f(r.get(p + "travel_to_verdict_m"))
                travel.append(t)
                within += math.isfinite(t) and t <= VERDICT_TRAVEL_M
    spurious = [_f(r.get("spurious_segments")) for r in ok]
    clean = sum(s == 0 for s in spurious if math.isfinite(s))
    n_sp = sum(math.isfinite(s) for s in spurious)
    t = np.array(travel, float)
    return {"seams": seams, "found": found, "delays": delays, "runs": n_sp, "runs_clean": clean,
            "clean_ci": binomial_interval(clean, n_sp), "decided": decided, "travel_within": within,
            "median_travel_m": float(np.median(np.where(np.isfinite(t), t, np.inf))) if t.size else math.nan}


def decision_stats(rows: list[dict]) -> dict:
    """Closed loop: how soon and how rightly each patch was decided (``sim.study_runner._decision_metrics``).

    Over the patches reached: frames decided the wrong way more than one contact length past the
    patch's start (target 0), and the share of patches whose k_eq was within 5 % by 15 s. Over
    the clear cases (|true margin| > 10 %) that the probe crossed by at least the 95th-percentile
    target: the travel from the patch's start to a lasting correct verdict, a patch never decided
    counted as infinite travel (so it fails both percentiles rather than leaving the sample).
    """
    ok = [r for r in rows if r.get("status") == "ok"]
    wrong = patches = wrong_patches = 0
    travel, k_in, k_n, k_none = [], 0, 0, 0
    for r in ok:
        for i in range(_patch_count([r])):
            p = f"p{i}."
            w = _f(r.get(p + "wrong_way_past_contact_frames"))
            if not math.isfinite(w):
                continue
            patches += 1
            wrong += int(w)
            wrong_patches += w > 0
            k = _flag(r.get(p + "k_eq_within_5pct_by_15s"))
            if k is None:
                k_none += 1
            else:
                k_n += 1
                k_in += k
            if _flag(r.get(p + "clear_case")) and _f(r.get(p + "travel_in_patch_m")) >= DECISION_TRAVEL_TARGETS_M[1]:
                t = _f(r.get(p + "decision_travel_m"))
                travel.append(t if math.isfinite(t) else math.inf)
    t = np.array(travel, float)
    pct = (lambda q: float(np.percentile(t, q, method="inverted_cdf"))) if t.size else (lambda q: math.nan)
    return {"patches": patches, "wrong_way_frames": wrong, "wrong_way_patches": wrong_patches,
            "clear_crossed": int(t.size), "never_decided": int(np.sum(~np.isfinite(t))),
            "median_travel_m": pct(50), "p95_travel_m": pct(95), "k_eq_within": k_in, "k_eq_cases": k_n,
            "k_eq_no_estimate": k_none}


def _decision_rows(d: dict) -> list[list]:
    lo, hi = DECISION_TRAVEL_TARGETS_M

    def cm(v):
        return "never" if v == math.inf else f"{100 * v:.1f}" if math.isfinite(v) else "-"

    return [["patches reached", d["patches"]],
            ["frames decided the wrong way > one contact length into a patch (target 0)",
             f"{d['wrong_way_frames']} (in {d['wrong_way_patches']} patches)"],
            [f"clear cases crossed by >= {100 * hi:.0f} cm (never decided)",
             f"{d['clear_crossed']} ({d['never_decided']})"],
            [f"travel to a lasting correct verdict (cm): median (target <= {100 * lo:.0f}) / "
             f"95th percentile (target <= {100 * hi:.0f})", f"{cm(d['median_travel_m'])} / {cm(d['p95_travel_m'])}"],
            ["k_eq within 5 % by 15 s into the patch (no estimate by then)",
             f"{_pct(d['k_eq_within'], d['k_eq_cases'])} ({d['k_eq_no_estimate']})"]]


def breakdown(records: list[dict], key: str) -> list[dict]:
    """Coverage of the targeted parameters and the clear-case verdict agreement per value of ``key``
    (``soil`` or ``noise_model``)."""
    out = []
    for value in sorted({r[key] for r in records}):
        sel = [r for r in records if r[key] == value]
        row = {key: value, "cases": len(sel)}
        for name in _COVERAGE_TARGETED:
            row[name] = _share(r["params"][name]["covered"] for r in sel if name in r["params"])
        v = verdict_stats(sel)
        row["verdict"] = (v["agree"], v["clear"])
        row["wrong_way"] = v["wrong_way"]
        out.append(row)
    return out


def _pct(k, n) -> str:
    return f"{k}/{n} ({100 * k / n:.0f} %)" if n else "-"


def _coverage_rows(table: list[dict]) -> list[list]:
    lo_t, hi_t = COVERAGE_TARGET
    rows = []
    for t in table:
        share, (lo, hi) = t["share"], t["ci"]
        if t["name"] in _COVERAGE_TARGETED and t["n"]:
            status = "ok" if lo_t <= share <= hi_t else ("LOW" if share < lo_t else "HIGH (too wide)")
        else:
            status = ""
        tol = _pct(t["within_tol"], t["n_tol"])
        tol_status = ""
        if t["n_tol"] and t["name"] in _TOLERANCE_TARGETED:
            tol_status = "ok" if t["tol_share"] >= 0.9 else "LOW"
        bound = f"{100 * t['bound_share']:.0f} % ({t['n_bound']})" if t["n_bound"] else (
            "not computed" if t["name"] in ("k_eq", "n", "n1", "c", "phi_deg") else "")
        rows.append([t["name"], _pct(t["covered"], t["n"]),
                     f"{100 * lo:.0f}-{100 * hi:.0f} %" if t["n"] else "-", status, tol, tol_status, bound,
                     _pct(t["identified"], t["n_identified"]),
                     f"{t['median_abs_err']:.3g}" if math.isfinite(t["median_abs_err"]) else "",
                     _ERROR_UNITS.get(t["name"], "-")])
    return rows


#: Unit of each parameter's error in the results rows (k_eq's is relative: estimate / truth - 1).
_ERROR_UNITS = {"k_eq": "relative", "c": "Pa", "phi_deg": "deg", "K": "m"}
_COVERAGE_HEADER = ["parameter", "2-sigma covers truth", "95 % interval", "target 90-99 %", "within tolerance",
                    "target >= 90 %", "bound: expected within tol.", "identified", "median |error|", "error unit"]


def _verdict_rows(v: dict) -> list[list]:
    rel = v["reliability"]
    lo, hi = v["agree_ci"]
    rows = [["cases (GO by truth)", f"{v['cases']} ({v['go_by_truth']})"],
            ["clear cases (|true margin| > 10 %)", v["clear"]],
            ["verdict = truth on clear cases (target >= 99 %)",
             f"{_pct(v['agree'], v['clear'])}"
             + (f", 95 % interval {100 * lo:.1f}-{100 * hi:.1f} %" if v["clear"] else "")],
            ["wrong-way verdicts on clear cases (target 0)", v["wrong_way"]],
            ["wrong-way verdicts, all cases", v["wrong_way_all"]],
            ["UNKNOWN on clear cases", v["unknown_clear"]],
            ["P(go) reliability: largest bin error (target <= 0.1)",
             (f"{rel['max_error']:.3f} (a bin of {rel['max_error_count']}, its frequency's 95 % interval "
              f"{rel['max_error_ci'][0]:.2f}-{rel['max_error_ci'][1]:.2f})")
             if math.isfinite(rel["max_error"]) else "-"],
            ["P(go) reliability: bins whose 95 % frequency interval misses their mean P(go)",
             f"{len(rel['inconsistent_bins'])} of {rel['bins_used']}" if rel["n"] else "-"],
            ["P(go) reliability: ECE (target <= 0.05)", f"{rel['ece']:.3f}" if math.isfinite(rel["ece"]) else "-"]]
    return rows


def _segment_rows(s: dict) -> list[list]:
    lo, hi = s["clean_ci"]
    d = np.array(s["delays"], float)
    return [["seams crossed", s["seams"]],
            [f"seams found within {SEAM_FRAMES} frames", _pct(s["found"], s["seams"])],
            ["seam delay (frames): median / max", f"{np.median(d):.0f} / {np.max(d):.0f}" if d.size else "-"],
            ["runs without a spurious segment (target >= 95 %)",
             _pct(s["runs_clean"], s["runs"])
             + (f", 95 % interval {100 * lo:.0f}-{100 * hi:.0f} %" if s["runs"] else "")],
            [f"verdict is the new soil's within {100 * VERDICT_TRAVEL_M:.0f} cm of the seam "
             f"(seams passed by >= {100 * VERDICT_TRAVEL_M:.0f} cm)", _pct(s["travel_within"], s["decided"])],
            ["travel to the new verdict, median (m)",
             f"{s['median_travel_m']:.3f}" if math.isfinite(s["median_travel_m"])
             else "never" if s["decided"] else "-"]]


def _breakdown_rows(rows: list[dict], key: str) -> tuple[list[list], list[str]]:
    header = [key, "cases"] + [f"{n} covered" for n in _COVERAGE_TARGETED] + ["clear verdicts = truth", "wrong way"]
    out = [[r[key] or "-", r["cases"]] + [_pct(*r[n]) for n in _COVERAGE_TARGETED] + [_pct(*r["verdict"]),
                                                                                     r["wrong_way"]] for r in rows]
    return out, header


def _format_text(rows: list[list], header: list[str]) -> str:
    widths = [max(len(str(r[i])) for r in [header] + rows) for i in range(len(header))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip() for r in [header] + rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def calibration_text(rows: list[dict], kind: str = "closed_loop") -> str:
    """The calibration in plain text (what ``wheelsink sweep`` prints at the end)."""
    recs = calibration_records(rows, kind)
    if not recs:
        return "calibration: no successful run to score"
    table = _coverage_rows(coverage_table(recs))
    parts = [f"calibration over {len(recs)} {'streams' if kind == 'streams' else 'run-patches'}:",
             _format_text([[r[0], r[1], r[2], r[3], r[4], r[6]] for r in table],
                          ["parameter", "2-sigma covers", "95 % interval", "90-99 %?", "within tol.", "bound"])]
    parts.append(_format_text(_verdict_rows(verdict_stats(recs)), ["verdicts", ""]))
    if kind != "streams":
        parts.append(_format_text(_segment_rows(segment_stats(rows)), ["soil changes", ""]))
        if decision_stats(rows)["patches"]:
            parts.append(_format_text(_decision_rows(decision_stats(rows)), ["decisions", ""]))
    return "\n".join(parts)


def _reliability_figure(rel: dict) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, axc) = plt.subplots(2, 1, figsize=(6.5, 6), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    e = rel["edges"]
    centres = 0.5 * (e[:-1] + e[1:])
    full = rel["count"] > 0
    ax.plot([0, 1], [0, 1], "k--", lw=1, label="perfect calibration")
    ax.bar(centres[full], rel["freq"][full], width=np.diff(e)[full] * 0.9, color="tab:blue", alpha=0.35,
           label="observed share GO by truth")
    ax.plot(rel["mean_p"][full], rel["freq"][full], "o-", color="tab:blue", label="bin: mean P(go), share GO")
    for c, f, n in zip(centres[full], rel["freq"][full], rel["count"][full]):
        ax.text(c, f + 0.02, str(n), ha="center", fontsize=8)
    ax.set_ylim(0, 1.1)
    ax.set_ylabel("observed frequency of GO (truth)")
    ax.set_title(f"largest bin error {rel['max_error']:.3f}, ECE {rel['ece']:.3f} (n = {rel['n']})", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    axc.bar(centres, rel["count"], width=np.diff(e) * 0.9, color="grey")
    axc.set_xlabel("P(go) of the estimate (bin)")
    axc.set_ylabel("cases")
    fig.tight_layout()
    return _png(fig)


def _coverage_figure(table: list[dict]) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.8))
    names = [t["name"] for t in table if t["n"]]
    share = np.array([t["share"] for t in table if t["n"]])
    ci = np.array([t["ci"] for t in table if t["n"]]).reshape(-1, 2)
    x = np.arange(len(names))
    ax.axhspan(*COVERAGE_TARGET, color="tab:green", alpha=0.15, lw=0, label="target 90-99 %")
    ax.errorbar(x, share, yerr=[share - ci[:, 0], ci[:, 1] - share] if len(names) else None, fmt="o",
                color="tab:blue", capsize=4, label="share covered, 95 % interval")
    ax.axhline(0.954, color="k", lw=0.8, ls=":", label="Gaussian 2-sigma (95.4 %)")
    ax.set_xticks(x)
    ax.set_xticklabels(names)
    ax.set_ylim(0, 1.02)
    ax.set_ylabel("2-sigma intervals covering the truth")
    ax.legend(fontsize=8, loc="lower left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return _png(fig)


def _stream_error_figure(rows: list[dict]) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r.get("status") == "ok"]
    fig, axs = plt.subplots(2, 2, figsize=(9, 6))
    scale = np.array([_f(r.get("noise_scale")) for r in ok])
    if not np.isfinite(scale).any():
        scale = np.array([_f(r.get("index")) for r in ok])
    for ax, (name, label, f, tol) in zip(axs.ravel(), _ERRORS):
        for model, mk in (("force", "o"), ("load", "^")):
            for covered, colour in (("1", "tab:blue"), ("0", "tab:red")):
                sel = [i for i, r in enumerate(ok)
                       if r.get("noise_model") == model and r.get(f"{name}_covered") == covered]
                if sel:
                    ax.plot(scale[sel], [_f(ok[i].get(f"{name}_err")) * f for i in sel], mk, color=colour,
                            mfc="none" if model == "load" else colour, ms=4,
                            label=f"noise ~ {model}, truth {'inside' if covered == '1' else 'outside'} 2-sigma")
        if tol is not None:
            ax.axhspan(-tol, tol, color="tab:green", alpha=0.12, lw=0)
        ax.axhline(0, color="k", lw=0.8)
        ax.set_xscale("log")
        ax.set_xlabel("noise scale (x nominal)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axs[0][0].legend(fontsize=6)
    fig.tight_layout()
    return _png(fig)


def _calibration_parts(study, rows: list[dict]) -> list[str]:
    """HTML of the calibration sections."""
    kind = getattr(study, "kind", "closed_loop")
    recs = calibration_records(rows, kind)
    what = "streams" if kind == "streams" else "run-patches the probe reached"
    parts = [f"<h2>Calibration ({len(recs)} {what})</h2>"]
    if not recs:
        return parts + ["<p>No successful run to score.</p>"]
    table = coverage_table(recs)
    parts.append("<h3>Coverage of the 2-sigma intervals, tolerances</h3>"
                 "<p>k_eq's error is relative (tolerance 5 %), n within 0.05, n1 within 0.1, c within "
                 "max(20 %, 150 Pa), phi within 1 deg. The bound column is the mean over the streams of "
                 "P(|error| &lt;= tolerance) for an efficient estimator (the information bound of each "
                 "stream, as <code>wheelsink bench estimate</code> computes it).</p>"
                 + _table(_coverage_rows(table), _COVERAGE_HEADER))
    parts.append(f"<img src='data:image/png;base64,{_coverage_figure(table)}'>")
    v = verdict_stats(recs)
    parts.append("<h3>Verdicts and P(go) reliability</h3>" + _table(_verdict_rows(v), ["quantity", "value"]))
    parts.append("<h3>P(go) reliability diagram</h3><p>P(go) binned in ten equal bins against the observed "
                 "share of cases that are GO by the true soil; numbers: cases per bin.</p>"
                 f"<img src='data:image/png;base64,{_reliability_figure(v['reliability'])}'>")
    rel = v["reliability"]
    rel_rows = [[f"{rel['edges'][i]:.1f}-{rel['edges'][i + 1]:.1f}", int(rel["count"][i]),
                 f"{rel['mean_p'][i]:.3f}" if rel["count"][i] else "",
                 f"{rel['freq'][i]:.3f}" if rel["count"][i] else ""]
                for i in range(len(rel["count"]))]
    parts.append(_table(rel_rows, ["P(go) bin", "cases", "mean P(go)", "share GO by truth"]))
    if kind != "streams":
        parts.append("<h3>Soil changes</h3>" + _table(_segment_rows(segment_stats(rows)), ["quantity", "value"]))
        if decision_stats(rows)["patches"]:
            parts.append("<h3>Decisions</h3>" + _table(_decision_rows(decision_stats(rows)), ["quantity", "value"]))
    keys = ["soil", "noise_model"] if kind == "streams" else ["soil"]
    for key in keys:
        body, header = _breakdown_rows(breakdown(recs, key), key)
        parts.append(f"<h3>Coverage per {key.replace('_', ' ')}</h3>" + _table(body, header))
    return parts

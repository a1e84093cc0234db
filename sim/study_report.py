"""A study's self-contained HTML report (matplotlib PNGs embedded) from its results rows.

Everything comes from the rows of ``results.csv`` (strings, as :func:`sim.sweep.read_results`
gives them), so the report can be rebuilt from the table alone. Plots: sinkage error against
the true sinkage and against the image noise (or each swept axis when noise is not swept), the
verdict confusion matrix (estimate against the verdict from the true parameters), the soil
parameters' estimation errors against the samples the estimate used, and the run time per run.
"""
from __future__ import annotations

import html
import math
from pathlib import Path

import numpy as np

from .report import _png, _table, write_page

__all__ = ["write_study_report", "study_summary", "patch_records"]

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
                   "verdict_estimate": r.get(p + "verdict_estimate", ""), "verdict_truth": r.get(p + "verdict_truth", ""),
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

    # 5. run time per run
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
    figs.append(("Run time per run", _png(fig)))
    return figs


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
                out.append([f"{label}: median |err|", f"{np.nanmedian(np.abs(e)):.4g}"])
            if cov:
                out.append([f"{name}: truth inside 2-sigma", f"{cov.count('1')} of {len(cov)}"])
            if tol:
                out.append([f"{name}: within tolerance", f"{tol.count('1')} of {len(tol)}"])
    if wall.size:
        out += [["wall time per run (s): mean / max", f"{np.nanmean(wall):.1f} / {np.nanmax(wall):.1f}"],
                ["wall time, all runs added (s)", f"{np.nansum(wall):.1f}"]]
    if np.isfinite(rtf).any():
        out.append(["loop real-time factor, mean", f"{np.nanmean(rtf):.3f}"])
    return out


def write_study_report(path, study, rows: list[dict]) -> Path:
    """Write the study report (self-contained HTML) for the rows of this study's runs."""
    axes = [f"param.{a.path}" for a in study.axes]
    figs = _figures(rows, axes)
    title = f"wheelsink study: {study.name}"
    parts = [f"<h1>{html.escape(title)}</h1>",
             f"<p>study file {html.escape(str(study.source))}; base scenario {html.escape(study.base_scenario)}; "
             f"{study.mode} sweep over {', '.join(html.escape(a.path) for a in study.axes)}; study seed {study.seed}; "
             f"verdicts for rover {html.escape(study.rover)}.</p>"]
    parts.append("<h2>Summary</h2>" + _table(study_summary(rows), ["", ""]))
    for caption, data in figs:
        parts.append(f"<h2>{html.escape(caption)}</h2><img src='data:image/png;base64,{data}'>")
    header = ["run", "status"] + [a[len("param."):] for a in axes] + ["patch 0 verdict (estimate / truth)",
                                                                       "mean |dz| mm", "wall s", "reason"]
    table = []
    for r in rows:
        table.append([r.get("index"), r.get("status")] + [r.get(a, "") for a in axes] +
                     [f"{r.get('p0.verdict_estimate', '')} / {r.get('p0.verdict_truth', '')}",
                      r.get("mean_abs_dz_mm", ""), r.get("wall_s", ""), r.get("reason", "")])
    parts.append("<h2>Runs</h2>" + _table(table, header))
    return write_page(path, title, parts)

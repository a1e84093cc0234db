"""The run report of the onboard chain: self-contained HTML, plots (embedded PNG), overlay frames, summary.

``sim.loop`` writes it for a closed-loop run, :mod:`planner.replay` for a recorded session
(no ``true_*`` columns there: no truth line).

Everything is taken from plain arrays (the loop's logs), so a report can be rebuilt from the
CSV files of a run.

Tables (:func:`_table`, both reports): every decimal number is shown to :data:`TABLE_DIGITS`
significant digits (:func:`fmt_number`; integers, counts and seeds as they are), and a column or
row label names its unit in parentheses where the quantity has one (:func:`label_with_unit`
turns the logs' ``*_s``, ``*_m``, ``*_mm``, ``*_deg``, ``*_n`` ... key names into ``(s)``,
``(m)`` ...); a table whose rows are different quantities has a ``unit`` column.
"""
from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path

import numpy as np

__all__ = ["write_report", "PARAMETER_PLOTS", "TABLE_DIGITS", "fmt_number", "label_with_unit", "PARAMETER_UNITS"]

#: Significant digits of the numbers in the HTML tables.
TABLE_DIGITS = 4
#: Key-name suffix -> unit (longest first: ``_m_s`` before ``_s``), the repo's naming convention.
_UNIT_SUFFIXES = (("_m_s", "m/s"), ("_mm", "mm"), ("_deg", "deg"), ("_rad", "rad"), ("_px", "px"), ("_hz", "Hz"),
                  ("_nm", "N m"), ("_pa", "Pa"), ("_kg", "kg"), ("_n", "N"), ("_s", "s"), ("_m", "m"))
#: Units of the soil parameters as the summaries hold them (phi in deg there, c in Pa; "-" dimensionless).
PARAMETER_UNITS = {"k_eq": "N/m^(n+2)", "n": "-", "c": "Pa", "phi": "deg", "phi_deg": "deg", "K": "m", "c1": "-",
                   "c2": "-", "n1": "-"}


def fmt_number(v, digits: int = TABLE_DIGITS) -> str:
    """A float to ``digits`` significant digits (``%g``: ``2700080.0`` -> ``2.7e+06``); "" for NaN / inf."""
    v = float(v)
    return f"{v:.{digits}g}" if math.isfinite(v) else ""


def label_with_unit(key: str) -> str:
    """A log key as a table label with its unit: ``wall_s`` -> ``wall (s)``,
    ``camera.distance_m`` -> ``camera.distance (m)``; keys without a unit suffix lose their underscores."""
    for suffix, unit in _UNIT_SUFFIXES:
        if key.endswith(suffix) and len(key) > len(suffix):
            return f"{key[:-len(suffix)].replace('_', ' ')} ({unit})"
    return key.replace("_", " ")


def _cell(v) -> str:
    """A table cell: decimals (floats, or strings of one, as results.csv gives them) rounded by
    :func:`fmt_number`, lists element by element, everything else as it is."""
    if isinstance(v, bool) or v is None:
        return "" if v is None else str(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return fmt_number(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_cell(x) for x in v) + "]"
    text = str(v)
    if any(ch in text for ch in ".eE") and not text.strip().lower().lstrip("+-").startswith(("inf", "nan")):
        try:
            return fmt_number(float(text))
        except ValueError:
            pass
    return text

#: (parameter, axis label, factor from SI, log axis)
PARAMETER_PLOTS = (("k_eq", "k_eq (N/m^(n+2))", 1.0, True), ("n", "n", 1.0, False),
                   ("c", "c (kPa)", 1e-3, False), ("phi", "phi (deg)", 180.0 / math.pi, False))


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _patch_spans(ax, times, patches):
    """Shade alternate patches and label them along the top of ``ax``."""
    if len(times) == 0:
        return
    edges = [0] + [i for i in range(1, len(patches)) if patches[i] != patches[i - 1]] + [len(patches)]
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        t0, t1 = times[a], times[b - 1]
        if k % 2:
            ax.axvspan(t0, t1, color="0.92", lw=0, zorder=0)
        ax.text(0.5 * (t0 + t1), 1.0, patches[a], transform=ax.get_xaxis_transform(), ha="center",
                va="bottom", fontsize=7, color="0.35")


def _figures(frames: dict, estimates: dict, truth_by_patch: dict) -> list[tuple[str, str]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(frames["time_s"])
    patches = list(frames["patch"])
    figs = []

    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    series = (("sinkage_m", 1e3, "sinkage (mm)"), ("theta1_rad", 180 / math.pi, "entry angle (deg)"),
              ("theta2_rad", 180 / math.pi, "departure angle (deg)"))
    for ax, (key, f, label) in zip(axes, series):
        if "true_" + key in frames:  # a simulated run has the truth; a replayed session has none
            ax.plot(t, np.asarray(frames["true_" + key]) * f, color="k", lw=1.2, label="truth")
        meas = np.asarray(frames["meas_" + key], dtype=float) * f
        ax.plot(t, meas, ".", ms=3, color="tab:red", label="measured (vision)")
        if "own_rut" in frames:
            rut = np.asarray(frames["own_rut"], dtype=bool)
            ax.plot(t[rut], meas[rut], "o", ms=4, mfc="none", mec="tab:orange", mew=0.8,
                    label="on its own deeper rut (not used for the soil)")
        if "filt_" + key in frames:
            m = np.asarray(frames["filt_" + key]) * f
            s = np.asarray(frames["filt_" + key.replace("_m", "_std_m").replace("_rad", "_std_rad")]) * f
            ax.plot(t, m, color="tab:blue", lw=1, label="Kalman filter")
            ax.fill_between(t, m - 2 * s, m + 2 * s, color="tab:blue", alpha=0.2, lw=0)
        ax.set_ylabel(label)
        _patch_spans(ax, t, patches)
    axes[0].legend(fontsize=7, loc="upper left", ncol=3)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    figs.append(("Measured against true sinkage and contact angles", _png(fig)))

    if estimates and len(estimates.get("time_s", [])):
        te = np.asarray(estimates["time_s"])
        fig, axes = plt.subplots(len(PARAMETER_PLOTS), 1, figsize=(9, 8), sharex=True)
        est_patch = list(estimates["patch"])
        for ax, (name, label, f, log) in zip(axes, PARAMETER_PLOTS):
            v = np.asarray(estimates[name]) * f
            lo, hi = np.asarray(estimates[name + "_lo"]) * f, np.asarray(estimates[name + "_hi"]) * f
            for p in dict.fromkeys(est_patch):
                sel = np.array([q == p for q in est_patch])
                ax.plot(te[sel], v[sel], color="tab:blue", lw=1.2)
                ax.fill_between(te[sel], lo[sel], hi[sel], color="tab:blue", alpha=0.25, lw=0)
                if p in truth_by_patch and name in truth_by_patch[p]:
                    ax.hlines(truth_by_patch[p][name] * f, te[sel].min(), te[sel].max(), colors="k",
                              linestyles="--", lw=1)
            if log:
                ax.set_yscale("log")
            ax.set_ylabel(label)
            _patch_spans(ax, t, patches)
        axes[-1].set_xlabel("time (s)")
        axes[0].set_title("estimate (blue, 2-sigma band) and truth (dashed) per patch", fontsize=9)
        fig.tight_layout()
        figs.append(("Soil-parameter convergence with confidence bands", _png(fig)))

    x = np.asarray(frames["x_m"])
    fig, axes = plt.subplots(2, 1, figsize=(9, 5))
    axes[0].plot(x, np.asarray(frames["p_go"]), color="tab:green", lw=1.5, label="P(go) from the estimate")
    if "p_go_true" in frames:
        axes[0].plot(x, np.asarray(frames["p_go_true"]), color="k", ls="--", lw=1, label="from the true parameters")
    axes[0].set_ylim(-0.05, 1.05)
    axes[0].set_xlabel("carriage position (m)")
    axes[0].set_ylabel("P(go)")
    axes[0].legend(fontsize=7)
    axes[1].plot(t, np.asarray(frames["setpoint_n"]), color="tab:orange", lw=1.2, label="setpoint")
    axes[1].plot(t, np.asarray(frames["load_n"]), color="tab:purple", lw=0.8, alpha=0.8, label="measured load")
    axes[1].set_xlabel("time (s)")
    axes[1].set_ylabel("normal force (N)")
    axes[1].legend(fontsize=7)
    _patch_spans(axes[1], t, patches)
    fig.tight_layout()
    figs.append(("P(go) along the path; limb setpoint against the measured force", _png(fig)))
    return figs


def _table(rows: list[list], header: list[str]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_cell(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def write_report(path, *, title: str, frames: dict, estimates: dict, summary: dict,
                 truth_by_patch: dict, overlays: list[tuple[str, bytes]] = ()) -> Path:
    """Write the self-contained report.

    Parameters
    ----------
    path : path of the HTML file.
    title : str
    frames : dict of arrays, one entry per camera frame: ``time_s``, ``x_m``, ``patch``,
        ``meas_/filt_`` (and, from the simulator, ``true_``) + ``sinkage_m``, ``theta1_rad``,
        ``theta2_rad`` (and the filter's ``*_std_*``), ``setpoint_n``, ``load_n``, ``p_go``
        (optional ``p_go_true``).
    estimates : dict of arrays, one entry per estimator solve: ``time_s``, ``patch`` and per
        parameter of :data:`PARAMETER_PLOTS` the value and ``_lo`` / ``_hi`` (2 sigma), SI.
    summary : the run's ``summary.json`` content (``patches`` list, ``vision``, ``run``, and
        ``decisions``, :func:`planner.onboard.decision_summary`, listed as "decided at x").
    truth_by_patch : patch name -> {parameter: true value, SI}.
    overlays : (caption, PNG bytes) of a few frames.
    """
    figs = _figures(frames, estimates, truth_by_patch)
    parts = [f"<h1>{html.escape(title)}</h1>"]
    run = summary.get("run", {})
    if run:
        parts.append(_table([[label_with_unit(k), v] for k, v in run.items()], ["run", "value"]))
    rows = []
    for p in summary.get("patches", []):
        for name, est in p.get("parameters", {}).items():
            rows.append([p["name"], "phi" if name == "phi_deg" else name, PARAMETER_UNITS.get(name, ""),
                         est.get("truth", ""), est.get("estimate", ""),
                         est.get("interval_2sigma", ""), "yes" if est.get("identifiable") else "no",
                         "yes" if est.get("covered") else "no"])
    if rows:
        parts.append("<h2>Soil parameters per patch</h2>")
        parts.append(_table(rows, ["patch", "parameter", "unit", "truth", "estimate", "2-sigma interval", "identified",
                                   "truth inside"]))
    vrows = [[p["name"], p.get("verdict_estimate", ""), p.get("verdict_truth", ""), p.get("p_go", ""),
              p.get("vision", {}).get("frames_ok", ""), p.get("vision", {}).get("mean_abs_sinkage_err_mm", ""),
              p.get("vision", {}).get("max_abs_sinkage_err_mm", ""), p.get("vision", {}).get("mean_angle_err_deg", "")]
             for p in summary.get("patches", [])]
    if vrows:
        parts.append("<h2>Verdicts and vision per patch</h2>")
        parts.append(_table(vrows, ["patch", "verdict (estimate)", "verdict (true parameters)", "P(go)",
                                    "frames ok", "mean |dz| (mm)", "max |dz| (mm)", "mean angle error (deg)"]))
    drows = []
    for d in summary.get("decisions", []):
        last = d.get("lasting")
        where = "" if last is None or last["x_m"] is None else f" from x {fmt_number(last['x_m'])} m"
        lasting = "undecided at its end" if last is None else f"{last['verdict']}{where}"
        drows.append([d["segment"], d.get("decided_at_x_m", ""), d.get("decided_at_time_s", ""), d.get("verdict", ""),
                      d.get("p_go", ""), len(d.get("events", [])), lasting])
    if drows:
        parts.append("<h2>Decided at x, per segment</h2>")
        parts.append(_table(drows, ["segment", "decided at x (m)", "at time (s)", "verdict", "P(go)", "events",
                                    "lasting decision"]))
    for caption, data in figs:
        parts.append(f"<h2>{html.escape(caption)}</h2><img src='data:image/png;base64,{data}'>")
    if overlays:
        parts.append("<h2>Overlay frames</h2><div class='ov'>")
        for caption, png in overlays:
            b64 = base64.b64encode(png).decode("ascii")
            parts.append(f"<figure><img src='data:image/png;base64,{b64}'><figcaption>{html.escape(caption)}"
                         "</figcaption></figure>")
        parts.append("</div>")
    return write_page(path, title, parts)


_STYLE = ("body{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}"
          "table{border-collapse:collapse;margin:1em 0;font-size:13px}"
          "td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}th{background:#f3f3f3}"
          "img{max-width:100%}.ov figure{display:inline-block;width:31%;margin:0.5%}"
          ".ov figcaption{font-size:11px}")


def write_page(path, title: str, parts: list[str]) -> Path:
    """A self-contained HTML page of ``parts`` (HTML fragments) under ``title``."""
    doc = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
           f"<style>{_STYLE}</style></head><body>{''.join(parts)}</body></html>")
    path = Path(path)
    path.write_text(doc)
    return path


def round_json(v, nd: int = 6):
    """A summary.json number: ``nd`` significant digits, None for NaN / inf (JSON has neither)."""
    v = float(v)
    return float(f"{v:.{nd}g}") if math.isfinite(v) else None


def csv_cell(v):
    """A CSV cell of the run logs: floats by their shortest repr, which reads back to the same
    double, so ``wheelsink estimate frames.csv`` gets the run's samples bit for bit (empty for
    NaN / inf); anything else as it is."""
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return "" if not math.isfinite(v) else repr(v)
    return v


def write_columns_csv(path, table: dict) -> Path:
    """Write a table of equal-length columns (name -> sequence) as CSV, one row per index, cells
    by :func:`csv_cell` (``frames.csv`` and ``estimates.csv`` of a run or a replay); returns the path."""
    import csv

    path = Path(path)
    keys = list(table)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for row in zip(*(table[k] for k in keys)):
            w.writerow([csv_cell(v) for v in row])
    return path

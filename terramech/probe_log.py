"""Recorded probe streams: the measurements CSV of ``wheelsink measure`` joined with the limb's
force / slip log, as :class:`terramech.stream.ProbeSample` records.

Force / slip CSV columns (one row per frame; mm and degrees nowhere here):

=================  ==========================================================================
``frame``          frame number, as in the measurements CSV (the join key), or
``time_s``         sample time, s (the join key when either file lacks ``frame``)
``load_n``         normal load W from the force sensor, N (required)
``slip``           wheel slip s in (-1, 1): driving s = 1 - v / (omega R) >= 0, braking (skid)
                   s = omega R / v - 1 < 0 (required; read as given, range left to the consumer)
``drawbar_pull_n`` drawbar pull DP, N (optional; empty = not measured)
``torque_nm``      wheel torque T, N m (optional)
``x_m``            wheel-centre position along the track (carriage odometry), m (optional;
                   with it :func:`terramech.estimate_stream` leaves out the frames whose rear
                   contact rides on the probe's own deeper rut, :class:`terramech.OwnRutGate`)
=================  ==========================================================================

1-sigma columns (all optional; empty or absent = the consumer's default noise). The
measurements CSV carries the vision ones, the force / slip log the limb ones:

===========================  ================================================================
``sinkage_std_mm``           1-sigma of the sinkage, mm (vision quality figure)
``entry_angle_std_deg``      1-sigma of the entry angle theta1, deg (vision)
``departure_angle_std_deg``  1-sigma of the departure angle theta2, deg (vision)
``load_std_n``               1-sigma of the normal load W, N (force sensor)
``drawbar_pull_std_n``       1-sigma of the drawbar pull DP, N
``torque_std_nm``            1-sigma of the wheel torque T, N m
``slip_std``                 1-sigma of the slip reading, dimensionless
``sinkage_bias_mm``          1-sigma of the vision's thin-strip sinkage bias, mm (hard-edged
                             cameras: :func:`wheelsink.uncertainty.thin_strip_bias_m`; one
                             unknown amplitude shared by the frames, considered by the estimator)
===========================  ================================================================

One file may also carry both parts (the measurement columns and the force columns in the same
rows). Sample times: ``time_s`` where present, else ``frame / rate_hz``. A row whose values
cannot be parsed becomes a sample with NaN in those fields (the filter rejects and counts it);
a missing column or an unreadable file is a :class:`ProbeLogError` naming the file and column,
and so is a force / slip log none of whose rows joins a measurement row (no shared frame or
time value: a log of another run, or frames counted from another origin), naming both files.

``wheelsink simulate``'s ``frames.csv`` is read as it is (detected by its ``meas_sinkage_m``
column; no forces file then, it holds both parts): the measured geometry and its 1-sigma in SI
(:data:`SIMULATE_COLUMNS`), the limb's noisy readings ``load_n``, ``slip``, ``drawbar_pull_n``,
``torque_nm``, the carriage position ``x_m`` and ``time_s`` under the names above; the truth
columns (``true_*``) and the chain's outputs (filter, setpoint, P(go)) are not read. The samples
are the ones the closed loop's onboard chain took (:meth:`planner.onboard.OnboardChain.join`).
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

from .stream import LIMB_STD_FIELDS, ProbeSample

__all__ = ["ProbeLogError", "read_probe_log", "FORCE_COLUMNS", "LIMB_STD_COLUMNS", "write_probe_log",
           "SIMULATE_COLUMNS", "is_simulate_log"]

FORCE_COLUMNS = ("load_n", "slip")
_OPTIONAL_FORCE_COLUMNS = ("drawbar_pull_n", "torque_nm", "x_m")
#: Optional 1-sigma columns of the limb channels (force / slip log), in ProbeSample's units.
LIMB_STD_COLUMNS = LIMB_STD_FIELDS
_GEOMETRY_COLUMNS = ("sinkage_mm", "entry_angle_deg", "departure_angle_deg")
NAN = float("nan")
#: ProbeSample field -> column of ``wheelsink simulate``'s frames.csv (SI units there).
SIMULATE_COLUMNS = {"sinkage_m": "meas_sinkage_m", "theta1_rad": "meas_theta1_rad", "theta2_rad": "meas_theta2_rad",
                    "sinkage_std_m": "meas_sinkage_std_m", "theta1_std_rad": "meas_theta1_std_rad",
                    "theta2_std_rad": "meas_theta2_std_rad", "load_n": "load_n", "slip": "slip",
                    "drawbar_pull_n": "drawbar_pull_n", "torque_nm": "torque_nm", "x_m": "x_m"}


class ProbeLogError(ValueError):
    """A probe log that cannot be read at all; the message names the file and the column."""


def _read_rows(path: Path) -> tuple[list[str], list[dict]]:
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            rows = list(reader)
            return list(reader.fieldnames or []), rows
    except OSError as exc:
        raise ProbeLogError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    except (csv.Error, UnicodeDecodeError) as exc:
        raise ProbeLogError(f"{path}: not a CSV file ({exc})") from exc


def _num(row: dict, key: str, scale: float = 1.0) -> float:
    """The value of ``key`` times ``scale``, NaN when empty or not a number."""
    text = (row.get(key) or "").strip()
    if not text:
        return NAN
    try:
        return float(text) * scale
    except ValueError:
        return NAN


def _key(row: dict, column: str):
    value = _num(row, column)
    if not math.isfinite(value):
        return None
    return int(value) if column == "frame" else round(value, 6)


def read_probe_log(measurements_csv, forces_csv=None, *, rate_hz: float = 10.0) -> list[ProbeSample]:
    """The probe stream of a recorded run, one sample per measured frame, in time order.

    Parameters
    ----------
    measurements_csv : path
        CSV written by ``wheelsink measure`` (``sinkage_mm``, ``entry_angle_deg``,
        ``departure_angle_deg``, ``status`` and, where present, the ``*_std_*`` columns).
    forces_csv : path, optional
        The limb's force / slip log (module docstring); omit when ``measurements_csv`` has the
        force columns itself.
    rate_hz : float
        Frame rate for sample times when there is no ``time_s`` column, Hz.

    Returns
    -------
    list of ProbeSample (SI units). Frames of the measurements CSV without a force row get NaN
    load and slip, so the filter counts them instead of silently dropping them.

    Raises
    ------
    ProbeLogError
        Unreadable file, missing column, no join key, a force / slip log whose rows join no
        measurement row, or a non-positive ``rate_hz``.
    """
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ProbeLogError(f"rate_hz = {rate_hz!r}: expected a positive frame rate in Hz")
    mpath = Path(measurements_csv)
    mcols, mrows = _read_rows(mpath)
    if is_simulate_log(mcols):
        if forces_csv is not None:
            raise ProbeLogError(f"{mpath} is a `wheelsink simulate` frames.csv: it holds the limb's readings itself; "
                                f"give no forces file ({forces_csv})")
        return _simulate_samples(mpath, mcols, mrows)
    for col in ("status", *_GEOMETRY_COLUMNS):
        if col not in mcols:
            raise ProbeLogError(f"{mpath}: missing column {col!r} (expected a `wheelsink measure` CSV)")
    if forces_csv is None:
        fpath, fcols, frows = mpath, mcols, mrows
    else:
        fpath = Path(forces_csv)
        fcols, frows = _read_rows(fpath)
    for col in FORCE_COLUMNS:
        if col not in fcols:
            raise ProbeLogError(f"{fpath}: missing column {col!r} (force / slip log: load_n, slip, "
                                "optional drawbar_pull_n, torque_nm, x_m, 1-sigma columns; keyed by frame or time_s)")
    join = next((c for c in ("frame", "time_s") if c in mcols and c in fcols), None)
    if join is None:
        raise ProbeLogError(f"{fpath}: no join key: both files need a 'frame' or a 'time_s' column")
    forces = {}
    if fpath == mpath:
        forces = None
    else:
        for row in frows:
            k = _key(row, join)
            if k is not None:
                forces[k] = row
        keys = {_key(row, join) for row in mrows} - {None}
        if keys and not keys & forces.keys():
            raise ProbeLogError(f"{fpath}: no row joins {mpath}: none of its {join!r} values matches "
                                f"the measurements' ({len(forces)} force rows, {len(keys)} measured frames)")
    samples = []
    for i, row in enumerate(mrows):
        frow = row if forces is None else forces.get(_key(row, join), {})
        t = _num(row, "time_s")
        if not math.isfinite(t):
            t = _num(frow, "time_s")
        if not math.isfinite(t):
            frame = _num(row, "frame")
            t = (frame if math.isfinite(frame) else i) / rate_hz
        status = (row.get("status") or "").strip() or "bad_frame"
        samples.append(ProbeSample(
            time_s=t,
            sinkage_m=_num(row, "sinkage_mm", 1e-3),
            theta1_rad=_num(row, "entry_angle_deg", math.pi / 180),
            theta2_rad=_num(row, "departure_angle_deg", math.pi / 180),
            load_n=_num(frow, "load_n"), slip=_num(frow, "slip"),
            drawbar_pull_n=_num(frow, "drawbar_pull_n"), torque_nm=_num(frow, "torque_nm"),
            sinkage_std_m=_num(row, "sinkage_std_mm", 1e-3),
            theta1_std_rad=_num(row, "entry_angle_std_deg", math.pi / 180),
            theta2_std_rad=_num(row, "departure_angle_std_deg", math.pi / 180),
            sinkage_bias_m=_num(row, "sinkage_bias_mm", 1e-3),
            status=status, x_m=_num(frow, "x_m"),
            **{col: _num(frow, col) for col in LIMB_STD_COLUMNS}))
    samples.sort(key=lambda s: s.time_s if math.isfinite(s.time_s) else math.inf)
    return samples


def is_simulate_log(columns) -> bool:
    """Whether CSV ``columns`` are those of ``wheelsink simulate``'s frames.csv (module docstring)."""
    return "meas_sinkage_m" in columns and "status" in columns


def _simulate_samples(path: Path, columns, rows) -> list[ProbeSample]:
    """The samples of a simulate frames.csv (module docstring), in time order."""
    for col in ("time_s", *SIMULATE_COLUMNS.values()):
        if col not in columns:
            raise ProbeLogError(f"{path}: missing column {col!r} of a `wheelsink simulate` frames.csv")
    samples = [ProbeSample(time_s=_num(row, "time_s"), status=(row.get("status") or "").strip() or "bad_frame",
                           **{field: _num(row, col) for field, col in SIMULATE_COLUMNS.items()},
                           sinkage_bias_m=_num(row, "meas_sinkage_bias_m"),
                           **{col: NAN for col in LIMB_STD_COLUMNS})
               for row in rows]
    samples.sort(key=lambda s: s.time_s if math.isfinite(s.time_s) else math.inf)
    return samples


def write_probe_log(path, samples) -> None:
    """Write ``samples`` as one CSV with both parts (``read_probe_log(path)`` reads it back).

    Every column of the module's tables is written, the 1-sigma ones included (empty where NaN);
    records without the limb 1-sigma fields (older ProbeSample-like objects) write them empty.
    """
    cols = ["frame", "time_s", "status", *_GEOMETRY_COLUMNS, "sinkage_std_mm", "entry_angle_std_deg",
            "departure_angle_std_deg", *FORCE_COLUMNS, *_OPTIONAL_FORCE_COLUMNS, *LIMB_STD_COLUMNS, "sinkage_bias_mm"]

    def fmt(v, scale=1.0):
        return "" if not math.isfinite(v) else repr(v * scale)

    deg = 180 / math.pi
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for i, s in enumerate(samples):
            w.writerow([i, fmt(s.time_s), s.status, fmt(s.sinkage_m, 1e3), fmt(s.theta1_rad, deg),
                        fmt(s.theta2_rad, deg), fmt(s.sinkage_std_m, 1e3), fmt(s.theta1_std_rad, deg),
                        fmt(s.theta2_std_rad, deg), fmt(s.load_n), fmt(s.slip), fmt(s.drawbar_pull_n),
                        fmt(s.torque_nm), fmt(getattr(s, "x_m", NAN)),
                        *(fmt(getattr(s, col, NAN)) for col in LIMB_STD_COLUMNS),
                        fmt(getattr(s, "sinkage_bias_m", NAN), 1e3)])

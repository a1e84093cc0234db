"""Accuracy of a method against generated ground truth (the checks and the benchmark share it)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import Config, config_from_dict

__all__ = ["FrameError", "AccuracySummary", "config_for_camera", "evaluate_method", "summarise",
           "DegradedRecord", "DegradedSummary", "evaluate_degraded", "summarise_degraded", "is_wrong", "beyond_limits",
           "WRONG_Z_M", "WRONG_ANGLE_RAD"]

#: The gross-error limits: an ok row is wrong when off by more than max(3 sigma, 0.3 mm)
#: in z or max(3 sigma, 1 deg) in theta1.
WRONG_Z_M = 0.3e-3
WRONG_ANGLE_RAD = math.radians(1.0)


@dataclass(frozen=True)
class FrameError:
    """One frame's measurement against its truth. Errors are NaN unless both are valid."""

    truth_contact: bool  #: wheel in view and in contact
    truth_sinkage_m: float
    status: str
    sinkage_err_m: float
    center_err_px: float
    entry_err_rad: float
    departure_err_rad: float
    time_ms: float
    sinkage_std_m: float = float("nan")  #: the method's own 1-sigma (NaN where it gives none)
    entry_err_signed_rad: float = float("nan")  #: signed theta1 error, wrapped to (-pi, pi]
    entry_std_rad: float = float("nan")


@dataclass(frozen=True)
class AccuracySummary:
    method: str
    frames: int
    contact_frames: int
    detected: int  #: ok rows among in-contact frames
    false_ok: int  #: ok rows on frames out of contact or out of view
    mean_abs_sinkage_err_mm: float
    median_abs_sinkage_err_mm: float
    max_rel_err_pct_8mm: float  #: worst relative error over frames with z >= 8 mm
    frames_8mm: int
    frames_8mm_within_1pct: int
    mean_center_err_px: float
    max_center_err_px: float
    mean_angle_err_deg: float  #: mean over entry and departure
    mean_time_ms: float
    #: RMS of error / the method's own sigma over the ok in-contact frames (NaN without sigma)
    rms_norm_z: float = float("nan")
    rms_norm_theta1: float = float("nan")

    def row(self) -> list[str]:
        def f(v, nd=2):
            return "-" if not math.isfinite(v) else f"{v:.{nd}f}"

        return [self.method, f"{self.detected}/{self.contact_frames}", str(self.false_ok),
                f(self.mean_abs_sinkage_err_mm, 3), f(self.median_abs_sinkage_err_mm, 3), f(self.max_rel_err_pct_8mm),
                f"{self.frames_8mm_within_1pct}/{self.frames_8mm}", f(self.mean_center_err_px),
                f(self.max_center_err_px), f(self.mean_angle_err_deg), f(self.rms_norm_z), f(self.rms_norm_theta1),
                f(self.mean_time_ms, 1)]

    HEADER = ["method", "ok/contact", "false ok", "mean abs dz mm", "median abs dz mm", "max rel % (z>=8mm)",
              "<=1 % (z>=8mm)", "mean centre px", "max centre px", "mean angle deg", "RMS dz/sigma",
              "RMS dth1/sigma", "ms/frame"]


def config_for_camera(camera, *, wheel_radius_m=0.08, radius_px=(350.0, 400.0), travel="right",
                      **detection) -> Config:
    """A measurement config for a generated camera (its exact homography)."""
    return config_from_dict({
        "wheel": {"radius_m": wheel_radius_m, "travel_direction": travel},
        "camera": {"homography": camera.homography_config()},
        "detection": {"radius_px": list(radius_px), **detection},
    }, source="<generated camera>")


def _angle_err(a, b):
    return abs(math.atan2(math.sin(a - b), math.cos(a - b)))


def evaluate_method(method: str, dataset, *, config_kwargs=None) -> list[FrameError]:
    """Run ``method`` cold on each (frame, truth, camera) triple; per-frame errors.

    Each frame is measured from a fresh state (cold search), since the frames of a generated
    set are independent scenes.
    """
    from .pipeline import make_detector

    config_kwargs = config_kwargs or {}
    out = []
    cache = {}
    for frame, truth, camera in dataset:
        key = id(camera)
        if key not in cache:
            cache.clear()
            cache[key] = make_detector(config_for_camera(camera, **config_kwargs), method)
        det = cache[key]
        if hasattr(det, "reset"):
            det.reset()
        m = det.measure(frame)
        contact = bool(truth.in_view and truth.in_contact)
        nan = float("nan")
        if m.ok and contact:
            out.append(FrameError(contact, truth.sinkage_m, m.status, m.sinkage_m - truth.sinkage_m,
                                  math.hypot(m.center_px[0] - truth.center_px[0], m.center_px[1] - truth.center_px[1]),
                                  _angle_err(m.entry_angle_rad, truth.entry_angle_rad),
                                  _angle_err(m.departure_angle_rad, truth.departure_angle_rad), m.time_ms,
                                  m.sinkage_std_m, _signed_angle(m.entry_angle_rad, truth.entry_angle_rad),
                                  m.entry_angle_std_rad))
        else:
            out.append(FrameError(contact, truth.sinkage_m if contact else nan, m.status, nan, nan, nan, nan,
                                  m.time_ms))
    return out


def summarise(method: str, errors: list[FrameError]) -> AccuracySummary:
    contact = [e for e in errors if e.truth_contact]
    ok = [e for e in contact if e.status == "ok"]
    false_ok = sum(1 for e in errors if not e.truth_contact and e.status == "ok")
    dz = np.array([abs(e.sinkage_err_m) for e in ok])
    deep = [e for e in ok if e.truth_sinkage_m >= 0.008]
    rel = np.array([abs(e.sinkage_err_m) / e.truth_sinkage_m for e in deep])
    n_deep_truth = sum(1 for e in contact if e.truth_sinkage_m >= 0.008)
    cen = np.array([e.center_err_px for e in ok])
    ang = np.array([e.entry_err_rad for e in ok] + [e.departure_err_rad for e in ok])
    times = np.array([e.time_ms for e in errors], dtype=float)
    with_sigma = [e for e in ok if e.sinkage_std_m > 0 and e.entry_std_rad > 0]  # NaN compares False

    def rms(v):
        return float(np.sqrt(np.mean(np.square(v)))) if len(v) else float("nan")

    def mean(a):
        return float(np.mean(a)) if a.size else float("nan")

    return AccuracySummary(
        method=method, frames=len(errors), contact_frames=len(contact), detected=len(ok), false_ok=false_ok,
        mean_abs_sinkage_err_mm=mean(dz) * 1e3,
        median_abs_sinkage_err_mm=float(np.median(dz)) * 1e3 if dz.size else float("nan"),
        max_rel_err_pct_8mm=float(rel.max() * 100) if rel.size else float("nan"),
        frames_8mm=n_deep_truth, frames_8mm_within_1pct=int((rel <= 0.01).sum()),
        mean_center_err_px=mean(cen), max_center_err_px=float(cen.max()) if cen.size else float("nan"),
        mean_angle_err_deg=math.degrees(mean(ang)) if ang.size else float("nan"),
        mean_time_ms=float(np.nanmean(times)) if np.isfinite(times).any() else float("nan"),
        rms_norm_z=rms([e.sinkage_err_m / e.sinkage_std_m for e in with_sigma]),
        rms_norm_theta1=rms([e.entry_err_signed_rad / e.entry_std_rad for e in with_sigma]))


@dataclass(frozen=True)
class DegradedRecord:
    """One degraded frame's measurement against the clean frame's truth (errors NaN unless ok)."""

    kind: str
    status: str
    reason: str
    truth_sinkage_m: float
    sinkage_err_m: float
    entry_err_rad: float  #: signed, wrapped to (-pi, pi]
    departure_err_rad: float
    sinkage_std_m: float
    entry_std_rad: float
    departure_std_rad: float
    time_ms: float


def beyond_limits(sinkage_err_m, sinkage_std_m, entry_err_rad, entry_std_rad) -> bool:
    """Errors beyond the gross-error limits: |dz| > max(3 sigma_z, 0.3 mm) or |dtheta1| >
    max(3 sigma_1, 1 deg)."""
    return bool(abs(sinkage_err_m) > max(3 * sinkage_std_m, WRONG_Z_M)
                or abs(entry_err_rad) > max(3 * entry_std_rad, WRONG_ANGLE_RAD))


def is_wrong(rec: DegradedRecord) -> bool:
    """An ok row wrong beyond the gross-error limits (:func:`beyond_limits`)."""
    if rec.status != "ok":
        return False
    return beyond_limits(rec.sinkage_err_m, rec.sinkage_std_m, rec.entry_err_rad, rec.entry_std_rad)


def _signed_angle(a, b):
    return math.atan2(math.sin(a - b), math.cos(a - b))


def evaluate_degraded(dataset, method: str = "wtb-wcp", *, config_kwargs=None) -> list[DegradedRecord]:
    """Measure each :class:`wheelsink.synth.DegradedFrame` cold, with its camera's exact
    homography (which knows nothing of the degradation, lens distortion included)."""
    from .pipeline import make_detector

    config_kwargs = config_kwargs or {}
    out, cache = [], {}
    for d in dataset:
        key = id(d.camera)
        if key not in cache:
            cache.clear()
            cache[key] = make_detector(config_for_camera(d.camera, **config_kwargs), method)
        det = cache[key]
        if hasattr(det, "reset"):
            det.reset()
        m = det.measure(d.frame)
        t = d.truth
        nan = float("nan")
        if m.ok:
            out.append(DegradedRecord(d.kind, m.status, m.reason, t.sinkage_m, m.sinkage_m - t.sinkage_m,
                                      _signed_angle(m.entry_angle_rad, t.entry_angle_rad),
                                      _signed_angle(m.departure_angle_rad, t.departure_angle_rad),
                                      m.sinkage_std_m, m.entry_angle_std_rad, m.departure_angle_std_rad, m.time_ms))
        else:
            out.append(DegradedRecord(d.kind, m.status, m.reason, t.sinkage_m, nan, nan, nan, nan, nan, nan,
                                      m.time_ms))
    return out


@dataclass(frozen=True)
class DegradedSummary:
    """Per degradation kind: how many frames, how many measured, how many of those wrong beyond
    the limits (:func:`is_wrong`), the RMS of error / sigma and the worst |dz|."""

    kind: str
    frames: int
    ok: int
    wrong: int
    rms_norm_z: float
    rms_norm_theta1: float
    rms_norm_theta2: float
    max_abs_dz_mm: float
    mean_sigma_z_mm: float

    @property
    def measured_share(self) -> float:
        return self.ok / self.frames if self.frames else float("nan")

    def row(self) -> list[str]:
        f = lambda v, nd=2: "-" if not math.isfinite(v) else f"{v:.{nd}f}"  # noqa: E731
        return [self.kind, f"{self.ok}/{self.frames}", f"{100 * self.measured_share:.0f}", str(self.wrong),
                f(self.rms_norm_z), f(self.rms_norm_theta1), f(self.rms_norm_theta2), f(self.max_abs_dz_mm, 3),
                f(self.mean_sigma_z_mm, 3)]

    HEADER = ["degradation", "ok/frames", "measured %", "wrong ok", "RMS dz/sigma", "RMS dth1/sigma",
              "RMS dth2/sigma", "max abs dz mm", "mean sigma z mm"]


def summarise_degraded(records: list[DegradedRecord]) -> list[DegradedSummary]:
    """One :class:`DegradedSummary` per kind (in first-seen order), then "all degraded" (every
    kind but "clean")."""
    kinds = list(dict.fromkeys(r.kind for r in records))
    groups = [(k, [r for r in records if r.kind == k]) for k in kinds]
    groups.append(("all degraded", [r for r in records if r.kind != "clean"]))
    out = []
    for k, rs in groups:
        ok = [r for r in rs if r.status == "ok"]
        rms = lambda v: float(np.sqrt(np.mean(np.square(v)))) if len(v) else float("nan")  # noqa: E731
        out.append(DegradedSummary(
            kind=k, frames=len(rs), ok=len(ok), wrong=sum(is_wrong(r) for r in ok),
            rms_norm_z=rms([r.sinkage_err_m / r.sinkage_std_m for r in ok]),
            rms_norm_theta1=rms([r.entry_err_rad / r.entry_std_rad for r in ok]),
            rms_norm_theta2=rms([r.departure_err_rad / r.departure_std_rad for r in ok]),
            max_abs_dz_mm=max((abs(r.sinkage_err_m) for r in ok), default=float("nan")) * 1e3,
            mean_sigma_z_mm=float(np.mean([r.sinkage_std_m for r in ok])) * 1e3 if ok else float("nan")))
    return out

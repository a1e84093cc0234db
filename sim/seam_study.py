"""Soil-change detection on generated streams: seams between two library soils and seamless
streams, through :class:`terramech.segments.SegmentedEstimator`, without PyBullet.

A seam stream is soil A for ``before`` frames, then soil B for ``after`` frames, one load and slip
schedule running on across the seam (the rover's load does not know the soil changed): the
noise-free truth per soil from :func:`terramech.simulate_stream`, the noise and the geometry
outliers from the stream study's generator (:func:`sim.stream_study.noisy_samples`). The common
base load is the geometric mean of the two soils' baseline loads (:func:`sim.stream_study.baseline_load_n`)
times a random factor, and both soils must carry the stream's extreme loads within the stream
study's sinkage range (:func:`sim.stream_study.stream_from_dict`); a pair that does not is drawn
again. Similar pairs (the closest ones in the forces they carry at one geometry) are included on
purpose: a missed seam there may not matter, and :func:`seam_study` says whether the probe rover's
verdict differs between the two soils (:class:`planner.PassabilityModel`).

The camera's error character is a choice (:func:`seam_cases` ``camera``): ``"white"``, independent
geometry errors whose 1-sigmas the samples report truly (as the stream study's default), or
``"loop"``, the closed loop's camera (wheelsink.uncertainty): one serially correlated line error
(an AR(1) with a run-constant bias, :func:`terramech.stream.line_error`) on the sinkage and both
angles, running on across the seam, and 1-sigmas reported 0.5-2x off; run those with the loop's
estimator noise (:func:`loop_noise`).

Scoring (per stream): the first alarm at or after the seam and at most ``max_delay`` frames
after it is the detection, its delay the alarm's frame index minus the seam's; every other alarm
is a spurious segment. Seamless streams score their alarms as spurious only.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .stream_study import StreamSpecError, baseline_load_n, noisy_samples, stream_from_dict

__all__ = ["SeamCase", "seam_cases", "concatenated_stream", "loop_noise", "run_seam_case", "seam_study",
           "soil_dissimilarity"]

#: frames after the seam within which a detection counts (the study target: 10; README, Calibration)
TARGET_FRAMES = 10


@dataclass(frozen=True, eq=False)
class SeamCase:
    """One generated stream.

    Attributes
    ----------
    soils : tuple of str
        Library soil names in stream order (one: a seamless stream).
    seam_index : int or None
        Index of the first sample of the second soil; None for a seamless stream.
    samples : list of ProbeSample
    settings : dict
        The draws behind it: noise_scale, outlier_frac, noise_model, forces, load_n (base, N),
        slip_high, seed.
    """

    soils: tuple
    seam_index: int | None
    samples: list
    settings: dict


def soil_dissimilarity(soil_a, soil_b, wheel) -> float:
    """Largest relative difference of W, DP and T between two soils at one geometry (sinkage
    17 % of R, slip 0.3, theta2 from a 0.2 rebound; :func:`terramech.wheel_forces`), -: how far
    apart a load-and-force test can tell them at best."""
    import terramech as tm

    theta1 = math.acos(1.0 - 0.17)
    theta2 = float(tm.theta2_from_rebound(theta1, 0.2))
    fa, fb = (tm.wheel_forces(theta1_rad=theta1, slip=0.3, soil=s, wheel=wheel, theta2_rad=theta2)
              for s in (soil_a, soil_b))
    pairs = ((fa.load_n, fb.load_n), (fa.drawbar_pull_n, fb.drawbar_pull_n), (fa.torque_nm, fb.torque_nm))
    return max(abs(float(b) - float(a)) / max(abs(float(a)), abs(float(b)), 1e-9) for a, b in pairs)


#: the closed loop's camera (wheelsink.uncertainty, measured on the closed loops): lag-1
#: autocorrelation 0.4-0.9 of the frame errors, so AR(1) correlation times tau = (1 + r) / (1 - r)
#: of 2.3-19 frames (median 7), a run-constant share of the mean square about 0.3, and per-frame
#: 1-sigmas reported 0.5-2x off the actual ones
LOOP_CORR_FRAMES = (2.3, 19.0)
LOOP_BIAS_SHARE = (0.1, 0.5)
LOOP_STD_ERROR = (0.5, 2.0)


def _draw_settings(rng: np.random.Generator, camera: str = "white") -> dict:
    out = {"noise_scale": float(rng.uniform(0.5, 3.0)), "outlier_frac": float(rng.uniform(0.0, 0.1)),
           "noise_model": str(rng.choice(["force", "load"])), "forces": bool(rng.random() < 0.75),
           "slip_high": float(rng.uniform(0.2, 0.6)), "load_factor": float(rng.uniform(0.7, 1.3)),
           "geometry_bias_share": 0.0, "geometry_corr_frames": 0.0, "vision_std_error": 1.0}
    if camera == "loop":
        # drawn after the white settings, so a seed's white draws stay what they were
        out["geometry_corr_frames"] = float(math.exp(rng.uniform(*np.log(LOOP_CORR_FRAMES))))
        out["geometry_bias_share"] = float(rng.uniform(*LOOP_BIAS_SHARE))
        out["vision_std_error"] = float(math.exp(rng.uniform(*np.log(LOOP_STD_ERROR))))
    return out


def joint_schedules(soils, wheel, total: int, slip_high: float, load_factor: float = 1.0) -> tuple:
    """One load and slip schedule across soils in a row: ``(base_n, load, slip)``, the load steps
    (:func:`terramech.stream.load_schedule`) around ``load_factor`` times the geometric mean of
    the soils' baseline loads (:func:`sim.stream_study.baseline_load_n`, N) and the slip triangle
    from 0.05 to ``slip_high``, ``total`` samples each."""
    from terramech.stream import load_schedule, slip_schedule

    base = math.exp(float(np.mean([math.log(baseline_load_n(s, wheel)) for s in soils]))) * load_factor
    return base, load_schedule(total, base), slip_schedule(total, low=0.05, high=slip_high)


def concatenated_stream(names, counts, settings: dict, wheel, seed: int) -> list | None:
    """Noisy samples of the soils ``names`` for ``counts`` frames each, one load and slip
    schedule across them, or None when a soil does not carry the loads within the sinkage range.

    The noise is drawn once over the whole stream (:func:`sim.stream_study.noisy_samples` on the
    soils' noise-free truths joined): a serially correlated camera error runs on across the seam
    with one run-constant bias, as one camera pose does in the closed loop.

    Parameters
    ----------
    names : sequence of str
        Library soils in stream order.
    counts : sequence of int
        Frames of each.
    settings : dict
        ``noise_scale``, ``outlier_frac``, ``noise_model`` (force | load), ``forces`` (DP and T
        measured), ``slip_high`` (the slip triangle runs 0.05 to it), ``load_factor`` (times the
        geometric mean of the soils' baseline loads); optional, the camera's error character
        (absent: white, as reported): ``geometry_bias_share`` (run-constant share of the
        geometry errors' mean square), ``geometry_corr_frames`` (their AR(1) correlation time,
        frames; :func:`terramech.stream.line_error`) and ``vision_std_error`` (actual over
        reported geometry 1-sigma: the samples report their 1-sigmas divided by it).
    wheel : terramech.Wheel
    seed : int
    """
    import terramech as tm

    soils = [tm.load_soil(n) for n in names]
    total = int(sum(counts))
    base, load, slip = joint_schedules(soils, wheel, total, settings["slip_high"], settings["load_factor"])
    camera = {"geometry_bias_share": float(settings.get("geometry_bias_share", 0.0)),
              "geometry_corr_frames": float(settings.get("geometry_corr_frames", 0.0))}
    specs = []
    for name, soil in zip(names, soils):
        try:
            specs.append(stream_from_dict({"soil": name, "load_factor": base / baseline_load_n(soil, wheel),
                                           "slip_high": settings["slip_high"], "noise_scale": settings["noise_scale"],
                                           "outlier_frac": settings["outlier_frac"],
                                           "noise_model": settings["noise_model"], "forces": settings["forces"],
                                           "samples": total, **camera}))
        except StreamSpecError:
            return None
    rng = np.random.default_rng(seed)
    truths, start = [], 0
    for soil, count in zip(soils, counts):
        part = slice(start, start + count)
        _, truth = tm.simulate_stream(soil, wheel, load_n=load[part], slip=slip[part], seed=int(rng.integers(2**31)))
        truths.append(truth)
        start += count
    arrays = ("sinkage_m", "theta1_rad", "theta2_rad", "load_n", "slip", "drawbar_pull_n", "torque_nm", "outlier",
              "dropped")
    joined = dataclasses.replace(truths[0], time_s=np.arange(total) / specs[0]["rate_hz"],
                                 **{a: np.concatenate([getattr(t, a) for t in truths]) for a in arrays})
    samples, _ = noisy_samples(joined, specs[0], rng)
    ratio = float(settings.get("vision_std_error", 1.0))
    if ratio != 1.0:
        samples = [dataclasses.replace(s, sinkage_std_m=s.sinkage_std_m / ratio,
                                       theta1_std_rad=s.theta1_std_rad / ratio,
                                       theta2_std_rad=s.theta2_std_rad / ratio) for s in samples]
    return samples


def seam_cases(n_pairs: int = 60, n_seamless: int = 30, *, seed: int = 0, similar_pairs: int = 20,
               before: int = 200, after: int = 150, seamless_samples: int = 350,
               wheel: str = "probe_wheel", camera: str = "white") -> list[SeamCase]:
    """Seeded seam and seamless streams (see the module docstring).

    Parameters
    ----------
    n_pairs : int
        Seam streams; the first ``similar_pairs`` of them on the most similar soil pairs of the
        library (:func:`soil_dissimilarity`), the rest on random pairs, each in random order.
    n_seamless : int
        One-soil streams of ``seamless_samples`` frames on random library soils.
    seed : int
    before, after : int
        Frames of the first and of the second soil.
    wheel : str
        Probe wheel (configs/wheels).
    camera : str
        ``"white"``: independent geometry errors with their true 1-sigmas reported; ``"loop"``:
        the closed loop's camera, per stream an AR(1) correlation time drawn log-uniform in
        :data:`LOOP_CORR_FRAMES`, a run-constant bias share uniform in :data:`LOOP_BIAS_SHARE`
        and the reported 1-sigmas off by a factor log-uniform in :data:`LOOP_STD_ERROR`
        (:func:`concatenated_stream`); run them with :func:`loop_noise`.

    Returns
    -------
    list of SeamCase
        Seam streams first, then the seamless ones.
    """
    import terramech as tm

    if camera not in ("white", "loop"):
        raise ValueError(f"camera = {camera!r} is not one of ['white', 'loop']")

    rng = np.random.default_rng(seed)
    w = tm.load_wheel(wheel)
    names = tm.list_soils()
    soils = {n: tm.load_soil(n) for n in names}
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]]
    ranked = sorted(pairs, key=lambda p: soil_dissimilarity(soils[p[0]], soils[p[1]], w))
    similar = list(ranked)
    cases: list[SeamCase] = []
    while len(cases) < n_pairs:
        if len(cases) < similar_pairs and similar:
            pair = similar.pop(0)
        else:
            pair = pairs[int(rng.integers(len(pairs)))]
        pair = pair if rng.random() < 0.5 else pair[::-1]
        settings = _draw_settings(rng, camera)
        settings["seed"] = int(rng.integers(2**31))
        samples = concatenated_stream(pair, (before, after), settings, w, settings["seed"])
        if samples is not None:
            cases.append(SeamCase(soils=tuple(pair), seam_index=before, samples=samples, settings=settings))
    while len(cases) < n_pairs + n_seamless:
        name = names[int(rng.integers(len(names)))]
        settings = _draw_settings(rng, camera)
        settings["seed"] = int(rng.integers(2**31))
        samples = concatenated_stream((name,), (seamless_samples,), settings, w, settings["seed"])
        if samples is not None:
            cases.append(SeamCase(soils=(name,), seam_index=None, samples=samples, settings=settings))
    return cases


def loop_noise():
    """The closed loop's estimator noise model (:func:`sim.loop.run_loop`): theta1 not fused with
    the sinkage, the camera's measured run-constant bias share considered
    (wheelsink.uncertainty.BIAS_SHARE), serial correlation learned."""
    from terramech.estimate import MeasurementNoise
    from wheelsink.uncertainty import BIAS_SHARE

    return MeasurementNoise(fuse_sinkage=False, geometry_bias_share=BIAS_SHARE)


def run_seam_case(case: SeamCase, *, window: int = 100, solve_every: int = 5, detector_options: dict | None = None,
                  max_delay: int = 50, wheel: str = "probe_wheel", noise=None) -> dict:
    """One stream through :class:`~terramech.segments.SegmentedEstimator` (``noise``: its
    :class:`~terramech.estimate.MeasurementNoise`, default the estimator's; :func:`loop_noise`
    for the closed loop's).

    Returns
    -------
    dict
        ``alarms`` (frame indices of the new segments), ``delay_frames`` (int or None: missed or
        seamless), ``spurious`` (alarms that are not the detection), ``soils``, ``seam_index``.
    """
    import terramech as tm
    from terramech.segments import SegmentedEstimator

    seg = SegmentedEstimator(tm.load_wheel(wheel), noise=noise, window=window, solve_every=solve_every,
                             detector_options=detector_options)
    alarms = [k for k, s in enumerate(case.samples) if seg.push(s).new_segment]
    delay = None
    if case.seam_index is not None:
        hits = [k - case.seam_index for k in alarms if 0 <= k - case.seam_index <= max_delay]
        delay = hits[0] if hits else None
    spurious = len(alarms) - (delay is not None)
    return {"soils": case.soils, "seam_index": case.seam_index, "alarms": alarms, "delay_frames": delay,
            "spurious": spurious, "settings": case.settings}


def _verdict(name: str, model) -> bool:
    import terramech as tm

    return bool(model.predict(tm.load_soil(name), 0.0).go)


def seam_study(cases: list[SeamCase], *, rover: str = "probe_rover", **options) -> dict:
    """Run every case (:func:`run_seam_case` with ``options``) and summarise.

    Returns
    -------
    dict
        ``seams``, ``found`` (within :data:`TARGET_FRAMES`), ``delay_median``, ``delay_p90`` and
        ``share_within_target`` (of the seams, missed ones counted as beyond), ``missed`` (list of
        (soil A, soil B, same verdict for ``rover``)), ``runs``, ``runs_clean`` (no spurious
        segment), ``spurious_per_run``, ``seamless_clean`` (of the seamless streams), ``results``
        (per case).
    """
    from planner import PassabilityModel, load_rover

    results = [run_seam_case(c, **options) for c in cases]
    seams = [r for r in results if r["seam_index"] is not None]
    delays = np.array([r["delay_frames"] for r in seams if r["delay_frames"] is not None], float)
    model = PassabilityModel(load_rover(rover))
    missed = [(a, b, _verdict(a, model) == _verdict(b, model))
              for r in seams if r["delay_frames"] is None for a, b in [r["soils"]]]
    late = sum(1 for r in seams if r["delay_frames"] is not None and r["delay_frames"] > TARGET_FRAMES)
    seamless = [r for r in results if r["seam_index"] is None]
    return {
        "seams": len(seams),
        "found": int(np.sum(delays <= TARGET_FRAMES)),
        "late": late,
        "delay_median": float(np.median(delays)) if delays.size else math.nan,
        "delay_p90": float(np.percentile(delays, 90)) if delays.size else math.nan,
        "share_within_target": float(np.sum(delays <= TARGET_FRAMES)) / max(len(seams), 1),
        "missed": missed,
        "runs": len(results),
        "runs_clean": sum(r["spurious"] == 0 for r in results),
        "spurious_per_run": float(np.mean([r["spurious"] for r in results])) if results else math.nan,
        "seamless_clean": sum(r["spurious"] == 0 for r in seamless),
        "seamless": len(seamless),
        "results": results,
    }

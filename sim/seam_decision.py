"""Seam-aware verdicts and the sequential decision on generated seam streams (issue 17): the
onboard chain's verdict per frame against the verdict of the true soil under the probe.

A stream is library soils in a row (:func:`seam_stream`: one load and slip schedule across them,
the readings blended over a contact length after each seam), with carriage positions ``dx_m``
apart (3.3 mm: the closed loops' 3.3 cm/s at 10 Hz). :func:`run_chain` steps an
:class:`planner.onboard.OnboardChain` (no setpoint: the stream's load is the schedule's) over it,
and :func:`seam_scores` reads, per patch, against ``PassabilityModel.predict(soil)``:

* ``wrong_past_margin``: frames more than ``margin_m`` past the patch's start whose verdict is the
  previous soil's GO / NO_GO where the patch's own is the other;
* ``lasting_m``: travel from the patch's start to the first frame from which the verdict is the
  true one on every frame to the patch's end (None: never);
* ``decided_m`` and ``decided_verdict``: travel to the first ``decided`` event of a segment that
  starts on the patch or before it and the verdict it announced (the first decision on the patch).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["SeamStream", "seam_stream", "run_chain", "seam_scores"]

#: Carriage travel per frame, m (the closed loops' 3.3 cm/s at 10 Hz).
DX_M = 0.0033


@dataclasses.dataclass(frozen=True)
class SeamStream:
    """Samples of soils in a row: ``samples``, ``names`` (soil per patch), ``starts`` (first frame
    of each patch), ``truth_go`` (the true verdict of each patch, GO True), ``contact_m`` (R sin
    theta1 at each patch's start, the true entry angle there, m)."""

    samples: list
    names: tuple
    starts: tuple
    truth_go: tuple
    contact_m: tuple


def seam_stream(names, counts, *, seed: int, blend_frames: int | None = None, slip_high: float = 0.3,
                wheel=None, rover: str = "probe_rover", dx_m: float = DX_M) -> SeamStream:
    """The stream of ``names`` for ``counts`` frames each (module notes).

    Every soil is generated over the whole stream with one load and slip schedule and one seed
    (:func:`terramech.simulate_stream`, its default noise: the draws are the same for every soil),
    and each patch takes its soil's frames. Over the first ``blend_frames`` frames of a patch the
    readings (sinkage, angles, DP, T) go linearly from the previous soil's to the patch's, weight
    (j + 1) / (blend_frames + 1) on frame j: the contact straddling the seam for a contact length
    (default: R sin theta1 at the seam over ``dx_m``), as the closed loop's wheel does.

    Parameters
    ----------
    names : sequence of str
        Library soils in stream order.
    counts : sequence of int
        Frames of each.
    seed : int
    blend_frames : int, optional
    slip_high : float
        Top of the slip triangle (:func:`terramech.stream.slip_schedule`).
    wheel : terramech.Wheel, optional
        Default the probe wheel.
    rover : str
        The rover the true verdicts are for.
    dx_m : float
        Carriage travel per frame, m.
    """
    import terramech as tm
    from planner import PassabilityModel, load_rover

    from .seam_study import joint_schedules

    wheel = wheel if wheel is not None else tm.load_wheel("probe_wheel")
    soils = [tm.load_soil(n) for n in names]
    total = int(sum(counts))
    _, load, slip = joint_schedules(soils, wheel, total, slip_high)
    streams = [tm.simulate_stream(s, wheel, load_n=load, slip=slip, seed=seed)[0] for s in soils]
    starts = tuple(int(v) for v in np.cumsum([0, *counts[:-1]]))
    radius = float(wheel.radius_m)
    samples = []
    contact = []
    fields = ("sinkage_m", "theta1_rad", "theta2_rad", "drawbar_pull_n", "torque_nm")
    for i, (a, n) in enumerate(zip(starts, counts)):
        th1 = float(np.nanmedian([s.theta1_rad for s in streams[i][a:a + 10]]))
        contact.append(radius * math.sin(th1))
        blend = blend_frames if blend_frames is not None else max(1, round(contact[-1] / dx_m))
        for k in range(a, a + n):
            s = streams[i][k]
            j = k - a
            if i > 0 and j < blend:
                w = (j + 1) / (blend + 1)
                old = streams[i - 1][k]
                s = dataclasses.replace(old if w < 0.5 else s, **{f: (1.0 - w) * getattr(old, f) + w * getattr(s, f)
                                                                 for f in fields})
            samples.append(dataclasses.replace(s, x_m=dx_m * k))
    model = PassabilityModel(load_rover(rover))
    go = tuple(bool(model.predict(s, 0.0).go) for s in soils)
    return SeamStream(samples=samples, names=tuple(names), starts=starts, truth_go=go, contact_m=tuple(contact))


def run_chain(stream: SeamStream, *, seam_aware: bool = True, rover: str = "probe_rover", window: int = 100,
              solve_every: int = 5, noise=None, **options):
    """The chain's steps over the stream (:class:`planner.onboard.OnboardChain` with the rover's
    passability model and no setpoint; ``options`` more of its keyword arguments); returns
    ``(chain, steps)``."""
    import terramech as tm
    from planner import PassabilityModel, load_rover
    from planner.onboard import OnboardChain

    chain = OnboardChain(tm.load_wheel("probe_wheel"), noise=noise, window=window, solve_every=solve_every,
                         model=PassabilityModel(load_rover(rover)), seam_aware=seam_aware, **options)
    return chain, [chain.step(s) for s in stream.samples]


def _verdicts(steps) -> np.ndarray:
    """Per frame: 1 GO, 0 NO_GO, -1 neither (UNKNOWN or no assessment)."""
    from planner.passability import Verdict

    out = np.full(len(steps), -1, int)
    for k, st in enumerate(steps):
        if st.assessment is not None and st.assessment.verdict in (Verdict.GO, Verdict.NO_GO):
            out[k] = int(st.assessment.verdict == Verdict.GO)
    return out


def seam_scores(stream: SeamStream, chain, steps, *, margin_m: float | None = None) -> list[dict]:
    """Per patch: ``name``, ``truth`` (GO / NO_GO), ``wrong_past_margin`` (frames; 0 on the first
    patch), ``margin_m`` (the patch's contact length R sin theta1 unless given), ``lasting_m``,
    ``decided_m``, ``decided_verdict`` (module notes)."""
    v = _verdicts(steps)
    x = np.array([s.x_m for s in stream.samples], float)
    bounds = [*stream.starts, len(steps)]
    out = []
    for i, name in enumerate(stream.names):
        a, b = bounds[i], bounds[i + 1]
        truth = int(stream.truth_go[i])
        margin = stream.contact_m[i] if margin_m is None else float(margin_m)
        wrong = 0
        if i > 0 and stream.truth_go[i - 1] != stream.truth_go[i]:
            past = (x[a:b] - x[a]) > margin
            wrong = int(np.sum(past & (v[a:b] == 1 - truth)))
        bad = np.flatnonzero(v[a:b] != truth)
        first_lasting = a + (int(bad[-1]) + 1 if bad.size else 0)
        lasting = float(x[first_lasting] - x[a]) if first_lasting < b else None
        decided = [e for e in chain.decisions if e.kind == "decided" and a <= e.frame < b]
        out.append({"name": name, "truth": "GO" if truth else "NO_GO", "wrong_past_margin": wrong,
                    "margin_m": margin, "lasting_m": lasting,
                    "decided_m": float(decided[0].x_m - x[a]) if decided else None,
                    "decided_verdict": decided[0].verdict if decided else None,
                    "decided_segment": decided[0].segment if decided else None})
    return out

"""Seam-aware verdicts and the sequential decision of the onboard chain (issue 17), against a
generated stream with a known seam (GO clayey loam, then NO_GO sandy loam for the probe rover,
the readings blended over one contact length after the seam: sim.seam_decision) and the true
soils' verdicts (PassabilityModel.predict)."""
import math

import pytest

from planner import PassabilityModel, load_rover
from planner.onboard import DecisionEvent, decision_summary, lasting_decisions
from planner.passability import Verdict
from sim.seam_decision import run_chain, seam_scores, seam_stream
from terramech import load_soil

GO_SOIL, NO_GO_SOIL = "wong2008_north_gower_clayey_loam", "wong2008_rubicon_sandy_loam"


@pytest.fixture(scope="module")
def crossing():
    stream = seam_stream((GO_SOIL, NO_GO_SOIL), (100, 110), seed=1)
    chain, steps = run_chain(stream, solve_every=10)
    return stream, chain, steps


def test_the_stream_has_the_verdicts_of_its_soils():
    model = PassabilityModel(load_rover("probe_rover"))
    assert bool(model.predict(load_soil(GO_SOIL), 0.0).go) and not bool(model.predict(load_soil(NO_GO_SOIL), 0.0).go)


def test_verdict_is_unknown_from_the_suspect_level_to_the_confirmed_change(crossing):
    stream, chain, steps = crossing
    seam = stream.starts[1]
    alarm = next(k for k, s in enumerate(steps) if s.new_segment)
    first = next(k for k, s in enumerate(steps) if s.change_suspect)
    # the suspect level fires on the seam's frames, before the change is confirmed
    assert seam <= first < alarm
    for s in steps[first:alarm]:
        assert s.assessment is not None and s.assessment.verdict == Verdict.UNKNOWN and math.isnan(s.p_go)
        reason = s.assessment.reasons[0]
        assert "soil-change statistic reached" in reason and "suspect level" in reason and "said GO, P(go)" in reason
        assert not s.decided
    # and not before the seam on this clean first patch
    assert not any(s.change_suspect for s in steps[:seam])


def test_no_old_verdict_a_contact_length_past_the_seam(crossing):
    stream, chain, steps = crossing
    scores = seam_scores(stream, chain, steps)
    assert scores[1]["margin_m"] == pytest.approx(stream.contact_m[1])
    assert scores[1]["wrong_past_margin"] == 0
    # the baseline of that count: the old GO is on the frames up to the suspect level
    seam = stream.starts[1]
    assert steps[seam].assessment.verdict == Verdict.GO


def test_each_patch_is_decided_in_its_own_segment_the_way_its_soil_is(crossing):
    stream, chain, steps = crossing
    x = [s.x_m for s in stream.samples]
    seam = stream.starts[1]
    decided = [e for e in chain.decisions if e.kind == "decided"]
    assert [e.segment for e in decided] == [0, 1]
    truth = ["GO" if go else "NO_GO" for go in stream.truth_go]
    for e, a, b, want in zip(decided, (0, seam), (seam, len(x)), truth):
        assert x[a] <= e.x_m <= x[b - 1]
        assert e.verdict == want
        assert steps[e.frame].decided and steps[e.frame].decision is e
        assert all(s.segment == e.segment for s in steps[e.frame:b])
    # the first patch's decision was lost to the suspected change, not flipped
    lost = [e for e in chain.decisions if e.kind == "lost"]
    assert lost and lost[0].segment == 0 and "soil-change statistic" in lost[0].reason
    assert not any(e.kind == "flipped" for e in chain.decisions)
    # the new segment never says GO (its later events, if any, are losses to UNKNOWN and returns)
    assert all(e.verdict == "NO_GO" for e in chain.decisions if e.segment == 1)
    assert lasting_decisions(chain.decisions)[0] is None
    rows = decision_summary(chain.decisions)
    assert [r["segment"] for r in rows] == [0, 1] and rows[1]["verdict"] == "NO_GO"
    assert rows[1]["decided_at_x_m"] == pytest.approx(decided[1].x_m) and rows[0]["lasting"] is None


def _event(kind, segment, frame, verdict="GO"):
    return DecisionEvent(kind=kind, segment=segment, frame=frame, x_m=0.01 * frame, time_s=0.1 * frame,
                         verdict=verdict, p_go=0.99 if verdict == "GO" else 0.01)


def test_lasting_decision_is_the_last_one_not_lost_after():
    events = [_event("decided", 0, 3), _event("lost", 0, 9), _event("redecided", 0, 12),
              _event("decided", 1, 20, "NO_GO"), _event("flipped", 1, 30, "GO"),
              _event("decided", 2, 40), _event("lost", 2, 45)]
    lasting = lasting_decisions(events)
    assert lasting[0].frame == 12 and lasting[1].verdict == "GO" and lasting[2] is None
    rows = decision_summary(events)
    assert [(r["segment"], r["decided_at_x_m"], r["verdict"], len(r["events"])) for r in rows] == [
        (0, 0.03, "GO", 3), (1, 0.2, "NO_GO", 2), (2, 0.4, "GO", 2)]
    assert rows[0]["lasting"]["frame"] == 12 and rows[2]["lasting"] is None


def test_the_old_segment_estimate_stays_on_its_own_span(crossing):
    stream, chain, steps = crossing
    seam_x = stream.samples[stream.starts[1]].x_m
    alarm = next(k for k, s in enumerate(steps) if s.new_segment)
    first, second = chain.segments[:2]
    # the closed segment ran to the frame before the alarm, on the new soil; its estimate is of
    # the frames before the change's estimated start, within the blend of the seam
    assert first.x_max_m == pytest.approx(stream.samples[alarm - 1].x_m)
    assert first.estimate_x_max_m < first.x_max_m
    assert first.estimate_x_max_m <= seam_x + stream.contact_m[1]
    assert second.estimate_x_span_m == second.x_span_m


def test_without_seam_awareness_the_old_verdict_stands_until_the_alarm(crossing):
    stream, _, steps = crossing
    # the same frames without the suspect relabel: the chain's assessment on the suspect frames
    # is the old segment's GO (read back out of the relabel's own reason)
    suspect = [s for s in steps if s.change_suspect]
    assert suspect and all("whose estimate said GO" in s.assessment.reasons[0] for s in suspect)


def test_decision_event_as_dict_is_json_ready():
    e = DecisionEvent(kind="lost", segment=2, frame=7, x_m=math.nan, time_s=0.7, verdict="GO", p_go=math.nan,
                      reason="r")
    assert e.as_dict() == {"kind": "lost", "segment": 2, "frame": 7, "x_m": None, "time_s": 0.7, "verdict": "GO",
                           "p_go": None, "reason": "r"}

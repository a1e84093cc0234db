"""An estimate stays on the positions it speaks for (issue 17): the replay's map and the
along-track placement put a closed segment's estimate on its estimate span, not on the frames of
the next soil the segment held until the change was confirmed."""
import json
from types import SimpleNamespace

import numpy as np
import pytest

from planner import PassabilityModel, load_rover
from planner.placement import placements_from_files
from planner.replay import ReplayConfig, _session_map
from terramech.coordinates import C_REF_PA, COORDINATE_NAMES
from terramech.segments import Segment

LOAM, SNOW = "wong2008_north_gower_clayey_loam", "wong2008_snow_us"


def _estimate(belief):
    """A duck-typed SoilEstimate of a belief (what the replay's map reads)."""
    return SimpleNamespace(est_values=belief.mean, est_covariance=belief.cov, width_m=belief.width_m,
                           samples_used=60, noise_scale={}, model_mismatch=False, solver_status="Solve_Succeeded")


def _segment(index, x_span, own_span, estimate):
    return Segment(index=index, start_time_s=0.0, end_time_s=1.0, x_min_m=x_span[0], x_max_m=x_span[1], samples=60,
                   usable=60, estimate=estimate, estimate_x_min_m=own_span[0], estimate_x_max_m=own_span[1])


def test_replay_map_keeps_the_old_estimate_on_its_own_span(belief_of):
    loam, snow = belief_of(LOAM), belief_of(SNOW)
    # segment 0 logged 0-0.40 m, the change confirmed at 0.40 m; its estimate is of 0-0.30 m
    chain = SimpleNamespace(model=PassabilityModel(load_rover("probe_rover")),
                            segments=[_segment(0, (0.0, 0.40), (0.0, 0.30), _estimate(loam)),
                                      _segment(1, (0.403, 0.8), (0.403, 0.8), _estimate(snow))])
    frames = {"x_m": np.linspace(0.0, 0.8, 50).tolist()}
    pmap, note = _session_map(chain, frames, ReplayConfig())
    assert pmap is not None, note
    y = ReplayConfig().track_y_m
    # 0.39 m: in segment 0's logged span, 9 cm past its estimate's (beyond the 3 cm influence
    # radius), 1.3 cm before segment 1's: the snow's belief alone (a fused cell would differ)
    np.testing.assert_allclose(pmap.belief_at(*pmap.cell_of(0.39, y)).mean, snow.mean, atol=1e-12)
    assert pmap.belief_at(*pmap.cell_of(0.35, y)) is None  # neither estimate speaks for it
    np.testing.assert_allclose(pmap.belief_at(*pmap.cell_of(0.15, y)).mean, loam.mean, atol=1e-12)


def _write(path, belief, segments):
    block = {"width_m": belief.width_m, "estimation": {"coordinates": list(COORDINATE_NAMES), "c_ref_pa": C_REF_PA,
                                                      "values": belief.mean.tolist(),
                                                      "covariance": belief.cov.tolist()}}
    data = {**block, "solver_status": "Solve_Succeeded",
            "segments": [{**s, "estimate": block} for s in segments]}
    path.write_text(json.dumps(data))
    return path


def test_along_track_placement_reads_the_estimate_span(belief_of, tmp_path):
    loam = belief_of(LOAM)
    segments = [{"index": 0, "x_span_m": [0.0, 1.0], "estimate_x_span_m": [0.0, 0.6]},
                {"index": 1, "x_span_m": [1.0, 3.0], "estimate_x_span_m": [1.0, 3.0]}]
    path = _write(tmp_path / "e.json", loam, segments)
    placed = placements_from_files([path], [(5.0, 5.0)], along_track_deg=0.0)
    # segment 0 at the middle of its estimate span (0.3 m), 1.7 m before the last one's (2.0 m)
    assert [p.xy for p in placed] == [pytest.approx((3.3, 5.0)), pytest.approx((5.0, 5.0))]
    # a file without estimate spans (written before them): the logged spans, as before
    for s in segments:
        del s["estimate_x_span_m"]
    placed = placements_from_files([_write(tmp_path / "old.json", loam, segments)], [(5.0, 5.0)],
                                   along_track_deg=0.0)
    assert placed[0].xy == pytest.approx((3.5, 5.0))

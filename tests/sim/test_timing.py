"""Render / physics / rut timings, printed for the benchmark table (not asserted: no wall-clock tests)."""
from sim import time_split


def test_time_split_reports():
    t = time_split(None, n_frames=5)
    print(f"physics {t['physics_ms_per_sim_s']:.0f} ms per simulated s, render {t['render_ms']:.0f} ms "
          f"({t['width_px']}x{t['height_px']} ER_TINY_RENDERER), rut refresh {t['rut_refresh_ms']:.1f} ms")
    assert all(t[k] > 0 for k in ("physics_ms_per_sim_s", "render_ms", "rut_refresh_ms"))


def test_tile_window_hides_nothing_visible():
    """Only tiles near the wheel exist as bodies; the frame equals one with every tile built."""
    from sim import ProbeScene
    import numpy as np

    with ProbeScene() as a, ProbeScene(all_tiles=True) as b:
        for _ in range(48):
            a.step(), b.step()
        assert np.array_equal(a.render(), b.render())

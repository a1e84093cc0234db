"""Render / physics / rut timings, printed for the benchmark table (not asserted: no wall-clock tests)."""
from sim import time_split


def test_time_split_reports():
    t = time_split(None, n_frames=5)
    print(f"physics {t['physics_ms_per_sim_s']:.0f} ms per simulated s, render {t['render_ms']:.0f} ms "
          f"({t['width_px']}x{t['height_px']} ER_TINY_RENDERER), rut refresh {t['rut_refresh_ms']:.1f} ms")
    assert all(t[k] > 0 for k in ("physics_ms_per_sim_s", "render_ms", "rut_refresh_ms"))


def _wheel_disc_mask(scene, radius_m):
    """Camera pixels inside the circle of ``radius_m`` about the wheel centre on the face plane."""
    import cv2
    import numpy as np

    from sim.camera import apply_homography

    t = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    pts = apply_homography(scene.camera.plane_to_camera(),
                           np.column_stack([radius_m * np.cos(t), radius_m * np.sin(t)]))
    h, w = scene.sc.camera.height_px, scene.sc.camera.width_px
    mask = np.zeros((h, w), np.uint8)
    cv2.fillPoly(mask, [np.round(pts).astype(np.int32)], 1)
    return mask.astype(bool)


def test_tile_window_and_coarse_tiles_change_nothing_the_vision_sees():
    """Only tiles near the wheel exist as bodies, and only those within R + 2 cm of it on the full
    grid. Against a scene with every tile built on the full grid: the frames agree exactly on the
    wheel face (all the soil seen in front of it included); in the ring just outside the rim that
    the radius search reaches (R + 7 mm), where soil far behind the wheel shows, they differ by
    less than half a grey level on average; the wheelsink measurements agree to 1 um and 1e-5 rad."""
    import numpy as np

    from sim import ProbeScene
    from wheelsink import Detector

    with ProbeScene() as a, ProbeScene(all_tiles=True) as b:
        det_a, det_b = Detector(a.vision_config()), Detector(b.vision_config())
        face = _wheel_disc_mask(a, a.R - 0.001)
        ring = _wheel_disc_mask(a, a.R + 0.008) & ~face
        assert 0.1 < face.mean() < 0.6
        coarse_seen = 0
        for k in range(150):
            a.advance_frame(), b.advance_frame()
            if k % 25:
                continue
            fa, fb = a.render(), b.render()
            coarse_seen += sum(s > 1 for s in a._tile_strides)
            diff = np.abs(fa.astype(int) - fb).max(axis=2)
            assert not diff[face].any(), k
            assert diff[ring].mean() < 0.5, k
            assert diff.mean() < 0.5, k
            ma, mb = det_a.measure(fa), det_b.measure(fb)
            # the ring moves the rim fit by a hair: a thousandth of the measurement noise at most
            assert ma.status == mb.status == "ok" and abs(ma.sinkage_m - mb.sinkage_m) < 1e-6, k
            assert abs(ma.entry_angle_rad - mb.entry_angle_rad) < 1e-5, k
            assert abs(ma.departure_angle_rad - mb.departure_angle_rad) < 1e-5, k
        assert coarse_seen > 0  # the coarse drawing was exercised


def test_background_colour_equals_the_wall_it_replaces():
    """The far-plane pixels get BACKDROP_RGB; rendering the dark wall quad the scene used to carry
    (0.16, 0.17, 0.19, on the far side of the bin, following the carriage) gives the same frame."""
    import numpy as np

    from sim import ProbeScene
    from sim.scene import BACKDROP_RGB

    with ProbeScene() as scene:
        for _ in range(3):
            scene.advance_frame()
        composited = scene.render()
        p, cid, sc = scene.p, scene.cid, scene.sc
        y = sc.bin_width_m / 2
        verts = [[-0.7, y, -0.1], [0.7, y, -0.1], [0.7, y, 0.6], [-0.7, y, 0.6]]
        vis = p.createVisualShape(p.GEOM_MESH, vertices=verts, indices=[0, 1, 2, 0, 2, 3], normals=[[0, -1, 0]] * 4,
                                  uvs=[[0, 0], [1, 0], [1, 1], [0, 1]], rgbaColor=[0.16, 0.17, 0.19, 1.0],
                                  physicsClientId=cid)
        p.createMultiBody(0, -1, vis, basePosition=[scene.limb_position()[0], 0.0, 0.0], physicsClientId=cid)
        with_wall = scene.render()
    background = np.all(composited == np.array(BACKDROP_RGB[::-1], np.uint8), axis=2)
    assert background.mean() > 0.1  # the wall fills a good part of the frame
    assert np.array_equal(composited, with_wall)

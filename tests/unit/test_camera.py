"""The overhead camera model, the frame maker and the tracker config."""

import json
import math

import numpy as np
import pytest

from anicov.fields import InputError
from anicov.wire import TileGrid, TruthFrame
from tracker.camera import Camera, observe
from tracker.config import load_tracker_config, tracker_config_from_dict
from tracker.frames import FrameMaker

BOUNDS = (0.0, 0.0, 4.7, 5.7)  # 470 x 570 pixels of exactly 1 cm


def _rng(seed=0):
    return np.random.default_rng(seed)


def test_camera_covers_the_bounds_with_square_pixels():
    camera = Camera.covering(BOUNDS)
    assert (camera.width_px, camera.height_px, camera.frame_rate_hz) == (470, 570, 30.0)
    assert math.isclose(camera.metres_per_px, 0.01)
    np.testing.assert_allclose(camera.origin_xy_m, (0.0, 0.0), atol=1e-12)
    wide = Camera.covering((0.0, 0.0, 10.0, 2.0), margin_m=0.5)
    assert math.isclose(wide.metres_per_px, 11.0 / 470)  # width limits the scale
    corner = wide.to_pixels([[-0.5, 1.0]])[0]
    assert math.isclose(corner[0], 0.0, abs_tol=1e-9) and math.isclose(corner[1], 285.0)


def test_perfect_camera_reports_the_truth():
    camera = Camera.covering(BOUNDS, quantise=False)
    xy = np.array([[1.2345, 2.3456], [4.0, 0.1]])
    detected, measured, theta = observe(xy, [0.5, -3.0], camera, _rng())
    assert detected.all()
    np.testing.assert_allclose(measured, xy, atol=1e-12)
    np.testing.assert_allclose(theta, [0.5, -3.0])


def test_quantisation_reports_the_centre_of_the_pixel():
    camera = Camera.covering(BOUNDS)
    detected, measured, _ = observe([[1.2345, 2.3401], [0.0, 0.0]], [0.0, 0.0], camera, _rng())
    np.testing.assert_allclose(measured, [[1.235, 2.345], [0.005, 0.005]], atol=1e-9)
    assert detected.all()


def test_robots_outside_the_image_are_not_detected():
    camera = Camera.covering(BOUNDS)
    detected, measured, theta = observe(
        [[-0.01, 1.0], [4.71, 1.0], [1.0, 1.0]], [0, 0, 0], camera, _rng()
    )
    np.testing.assert_array_equal(detected, [False, False, True])
    assert np.isnan(measured[:2]).all() and np.isnan(theta[:2]).all()


def test_noise_has_the_configured_spread_and_is_seeded():
    camera = Camera.covering(
        BOUNDS, quantise=False, pixel_noise_std_px=2.0, heading_noise_std_rad=0.1
    )
    xy = np.full((20000, 2), 2.0)
    _, measured, theta = observe(xy, np.zeros(20000), camera, _rng(1))
    std_px = np.std(measured - 2.0, axis=0) / camera.metres_per_px
    np.testing.assert_allclose(std_px, [2.0, 2.0], rtol=0.03)
    assert math.isclose(np.std(theta), 0.1, rel_tol=0.03)
    again = observe(xy[:5], np.zeros(5), camera, _rng(1))[1]
    np.testing.assert_array_equal(again, measured[:5])


def test_missed_detections_follow_their_probability():
    camera = Camera.covering(BOUNDS, miss_probability=0.25)
    detected, _, _ = observe(np.full((20000, 2), 1.0), np.zeros(20000), camera, _rng(2))
    assert math.isclose(1.0 - detected.mean(), 0.25, abs_tol=0.01)
    assert observe([[1.0, 1.0]], [0.0], Camera.covering(BOUNDS, miss_probability=1.0), _rng())[
        0
    ].tolist() == [False]


def test_camera_parameters_are_validated():
    with pytest.raises(InputError, match="camera.miss_probability"):
        Camera.covering(BOUNDS, miss_probability=1.5)
    with pytest.raises(InputError, match="camera.latency_s"):
        Camera.covering(BOUNDS, latency_s=-0.1)
    with pytest.raises(InputError, match="camera.frame_rate_hz"):
        Camera.covering(BOUNDS, frame_rate_hz=0)


def _truth(stamp_s, seq, xy, ids=None):
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    ids = list(range(len(xy))) if ids is None else ids
    return TruthFrame(
        stamp_s=stamp_s,
        seq=seq,
        radius_m=0.05,
        ids=ids,
        x_m=xy[:, 0],
        y_m=xy[:, 1],
        theta_rad=np.zeros(len(xy)),
    )


def _maker(latency_s=0.0, frame_rate_hz=10.0, **effects):
    camera = Camera.covering(
        BOUNDS, quantise=False, latency_s=latency_s, frame_rate_hz=frame_rate_hz, **effects
    )
    return FrameMaker(camera, TileGrid.from_bounds(BOUNDS, 2.0), _rng())


def test_every_tile_gets_a_frame_and_robots_land_in_their_tile():
    maker = _maker()
    (frame,) = maker.on_truth(_truth(0.0, 0, [[0.5, 0.5], [3.0, 5.0], [2.5, 0.1]]))
    assert [p.tile for p in frame] == TileGrid.from_bounds(BOUNDS, 2.0).all_tiles()
    assert len(frame) == 3 * 3
    by_tile = {p.tile: p.ids.tolist() for p in frame}
    assert by_tile[(0, 0)] == [0] and by_tile[(1, 2)] == [1] and by_tile[(1, 0)] == [2]
    assert sum(len(ids) for ids in by_tile.values()) == 3
    assert all(p.seq == 0 and p.stamp_s == 0.0 for p in frame)
    tile = next(p for p in frame if p.tile == (1, 2))
    np.testing.assert_allclose(tile.xy_m, [[3.0, 5.0]])


def test_frames_sample_the_latest_truth_at_each_instant():
    """Truth at 100 Hz, camera at 10 Hz: frame k reports the truth stamped <= k / 10."""
    maker = _maker()
    released = []
    for step_index in range(31):
        stamp = step_index * 0.01 + 0.003  # truth stamps never fall on a frame instant
        released += maker.on_truth(_truth(stamp, step_index, [[stamp, 1.0]]))
    assert [frame[0].seq for frame in released] == [1, 2, 3]
    for frame in released:
        (robot,) = [p for p in frame if len(p)]
        exposure = frame[0].stamp_s
        assert math.isclose(exposure, frame[0].seq / 10)
        assert exposure - 0.01 < robot.x_m[0] <= exposure  # the truth just before t_k
    assert maker.skipped_frames == 0


def test_latency_delays_release_but_not_the_stamp():
    maker = _maker(latency_s=0.05)
    out = [
        (stamp, maker.on_truth(_truth(stamp, i, [[1.0, 1.0]])))
        for i, stamp in enumerate(np.arange(0.0, 0.3, 0.01))
    ]
    releases = [(round(stamp, 6), f[0].stamp_s) for stamp, frames in out for f in frames]
    assert releases == [(0.05, 0.0), (0.15, 0.1), (0.25, 0.2)]


def test_gaps_in_the_truth_skip_frames_and_a_restart_resets():
    maker = _maker()
    assert len(maker.on_truth(_truth(0.0, 0, [[1.0, 1.0]]))) == 1
    (frame,) = maker.on_truth(_truth(0.55, 1, [[1.0, 1.0]]))  # instants 0.1 .. 0.5 passed
    assert frame[0].seq == 5 and maker.skipped_frames == 4
    (frame,) = maker.on_truth(_truth(0.0, 0, [[2.0, 2.0]]))  # the world restarted
    assert frame[0].seq == 0 and maker.restarts == 1


def test_missed_robots_are_absent_and_frames_are_reproducible():
    def run(seed):
        camera = Camera.covering(
            BOUNDS, miss_probability=0.5, pixel_noise_std_px=1.0, frame_rate_hz=10.0
        )
        maker = FrameMaker(camera, TileGrid.from_bounds(BOUNDS, 2.0), _rng(seed))
        xy = np.column_stack([np.linspace(0.2, 4.5, 40), np.linspace(0.2, 5.5, 40)])
        (frame,) = maker.on_truth(_truth(0.0, 0, xy))
        return np.concatenate([p.ids for p in frame]), np.concatenate([p.x_m for p in frame])

    ids, x = run(3)
    assert 5 < len(ids) < 35
    ids_again, x_again = run(3)
    np.testing.assert_array_equal(ids, ids_again)
    np.testing.assert_array_equal(x, x_again)


GOOD = {
    "region": [[0, 0], [4, 0], [4, 3], [0, 3]],
    "tile_size_m": 1.5,
    "seed": 4,
    "camera": {"latency_s": 0.05, "pixel_noise_std_px": 0.5, "margin_m": 0.1},
}


def test_tracker_config_file(tmp_path):
    path = tmp_path / "tracker.json"
    path.write_text(json.dumps(GOOD))
    config = load_tracker_config(path)
    assert (config.grid.nx, config.grid.ny, config.seed) == (3, 2, 4)
    assert config.camera.latency_s == 0.05 and config.camera.quantise
    assert config.camera.width_px == 470 and config.camera.frame_rate_hz == 30.0
    assert math.isclose(config.camera.metres_per_px, max(4.2 / 470, 3.2 / 570))
    assert (
        tracker_config_from_dict({"region": GOOD["region"], "tile_size_m": 1}).camera.latency_s == 0
    )


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"tile_size_m": -1}, "tracker-config.tile_size_m"),
        ({"tile_size_m": 0.01}, "tracker-config: tiles"),
        ({"camera": {"latency": 0.1}}, "tracker-config.camera"),
        ({"camera": {"miss_probability": 2}}, "tracker-config.camera.miss_probability"),
        ({"camera": {"width_px": 0}}, "tracker-config.camera.width_px"),
        ({"camera": {"quantise": 1}}, "tracker-config.camera.quantise"),
        ({"seed": -1}, "tracker-config.seed"),
        ({"region": "square"}, "tracker-config.region"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_tracker_config_errors_name_the_field(change, field):
    with pytest.raises(InputError, match=field):
        tracker_config_from_dict({**GOOD, **change})

"""The benchmark's accuracy metrics, on known values."""
import os

import numpy as np
import pytest

import ccap
from conftest import SOURCE_DIR

pytestmark = pytest.mark.skipif(not ccap.HAS_METRICS, reason="built without the benchmark (CCAP_BUILD_BENCH=OFF)")
TRUTH = os.path.join(SOURCE_DIR, "data", "sample", "groundtruth.json")


def test_error_stats_known_values():
    s = ccap.error_stats([4.0, 1.0, 100.0, 2.0, 3.0])
    assert (s.count, s.mean, s.median, s.p95, s.max) == (5, 22.0, 3.0, 100.0, 100.0)
    assert ccap.error_stats([]).count == 0


def test_point_and_centre_errors_against_the_sample_truth():
    truth = ccap.read_truth(TRUTH)
    scored = truth.scored_frames()
    assert scored == list(range(truth.first_frame + 1, truth.last_frame))
    exact = {f: truth.points(f) for f in scored}
    assert ccap.point_errors(truth, exact).max() == 0
    moved = {f: xy + (3.0, 4.0) for f, xy in exact.items()}
    e = ccap.point_errors(truth, moved)
    assert len(e) == len(scored) * truth.rig.num_points
    np.testing.assert_allclose(e, 5.0, rtol=0, atol=1e-12)
    s = ccap.point_error(truth, moved)
    assert s.mean == pytest.approx(5.0) and s.max == pytest.approx(5.0)
    c = ccap.centre_stats(truth, {f: truth.centres(f) + (0.0, 6.0) for f in scored}, tolerance=5.0)
    assert c.mean == pytest.approx(6.0) and c.within == 0.0
    c = ccap.centre_stats(truth, {f: truth.centres(f) + (0.0, 4.0) for f in scored}, tolerance=5.0)
    assert c.within == 1.0


def test_contour_error_of_the_true_curves_is_zero():
    truth = ccap.read_truth(TRUTH)
    curves = {f: truth.curves(f) for f in truth.scored_frames()}
    s = ccap.contour_stats(truth, curves)
    assert s.mean == pytest.approx(0.0, abs=1e-9) and s.within == 1.0 and s.segments > 0
    assert ccap.distance_to_polyline((0.0, 5.0), np.array([[-1.0, 0.0], [1.0, 0.0]])) == 5.0


def test_the_solve_scored_against_the_truth(td_tools):
    truth = ccap.read_truth(TRUTH)
    TD = td_tools / "out" / "td"
    solved = ccap.read_solved_file(str(TD / "solved.json"))
    shot = ccap.read_shot_file(str(TD / "shot.json"))
    linear = {f: shot.interpolate(f) for f in truth.scored_frames()}
    # ccap tracks the sample far better than the linear interpolation between its two keys.
    assert ccap.point_error(truth, solved).mean < 0.5 * ccap.point_error(truth, linear).mean


def test_error_across_and_along_the_contour():
    truth = ccap.read_truth(TRUTH)
    neighbours = np.array(truth.rig.curvature_neighbours)
    moved = {}
    for f in truth.scored_frames():
        gt = truth.points(f)
        t = gt[neighbours[:, 1]] - gt[neighbours[:, 0]]
        t /= np.hypot(t[:, 0], t[:, 1])[:, None]
        normal = np.stack([-t[:, 1], t[:, 0]], axis=1)
        moved[f] = gt + 2.0 * t + 3.0 * normal  # 2 px along the contour, 3 px across it
    rows = ccap.error_components(truth, moved)
    assert rows.shape == (len(truth.scored_frames()) * truth.rig.num_points, 3)
    np.testing.assert_allclose(rows, np.tile([13 ** 0.5, 3.0, 2.0], (len(rows), 1)), rtol=0, atol=1e-9)
    np.testing.assert_allclose(rows[:, 0], ccap.point_errors(truth, moved), rtol=0, atol=1e-12)


def test_centre_error_of_pretracked_centres(td_tools):
    truth = ccap.read_truth(TRUTH)
    TD = td_tools / "out" / "td"
    centers = ccap.read_centers_file(str(TD / "centers.json"))
    pre = ccap.centre_error(truth, centers, pretracked=True)
    used = ccap.centre_error(truth, centers)
    assert pre.count == used.count == len(truth.scored_frames()) * truth.rig.num_parts
    assert 0.5 < pre.within <= 1.0 and pre.mean < 5.0
    assert used.mean != pre.mean  # README's edit moved the head's centre on frame 1006 by 4 px

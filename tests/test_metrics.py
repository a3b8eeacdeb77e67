"""Eq. 8 against hand-computed cases."""
import numpy as np
import pytest

from harness.metrics import max_deviation, point_to_polyline, rms_deviation, track_length


def test_distance_to_polyline_not_only_to_samples():
    line = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    pts = np.array([[5.0, 1.0], [11.0, 5.0], [-3.0, 4.0], [10.0, 0.0]])
    d, s = point_to_polyline(pts, line)
    np.testing.assert_allclose(d, [1.0, 1.0, 5.0, 0.0])
    np.testing.assert_allclose(s, [5.0, 15.0, 0.0, 10.0])
    assert max_deviation(pts, line) == 5.0
    assert rms_deviation(pts, line) == pytest.approx(np.sqrt((1 + 1 + 25) / 4))
    np.testing.assert_allclose(track_length(line), [0, 10, 20])


def test_points_on_a_finely_sampled_arc_have_zero_deviation():
    a = np.linspace(0, np.pi / 2, 2001)
    arc = 20 * np.column_stack([np.cos(a), np.sin(a)])
    pts = 20 * np.column_stack([np.cos(a[::37] + 1e-4), np.sin(a[::37] + 1e-4)])
    # the chord sagitta of a 20 m arc sampled every 0.0157 m is R (1 - cos(da/2)) ~ 6e-7 m
    assert max_deviation(pts, arc) < 1e-6

"""Backend-free camera maths: the pinhole model, labels and their colours.

What a camera sees in a world is a backend check and lives in the conformance
suite (harness/sim/conformance/), which every backend runs.
"""

import numpy as np
import pytest

from harness.sim.camera import FOOD, LABELS, NEST, PALETTE, SKY, CameraSpec, _pinhole, pixel_fractions


def test_pinhole_columns_run_left_to_right_and_rows_top_to_bottom():
    spec = CameraSpec(width=64, height=32, fov_deg=90.0)
    x, y = _pinhole(spec)
    assert x.shape == (64,) and y.shape == (32,)
    assert np.all(np.diff(x) < 0) and np.all(np.diff(y) < 0)   # column 0 left (+), row 0 up (+)
    np.testing.assert_allclose(x, -x[::-1])                     # symmetric about the optical axis
    np.testing.assert_allclose(y, -y[::-1])
    # the outer pixel centres lie half a pixel inside the 90° field of view (tan 45° = 1)
    assert x[0] == pytest.approx(1 - 1 / 64)
    # square pixels: vertical slopes step as the horizontal offsets do
    np.testing.assert_allclose(np.diff(y), np.diff(x)[: len(y) - 1])


def test_pixel_fractions_count_each_robots_share_of_a_label():
    lab = np.full((2, 4, 4), SKY, np.int8)
    lab[0, :2] = FOOD
    lab[1, 0, 0] = NEST
    np.testing.assert_allclose(pixel_fractions(lab, FOOD), [0.5, 0.0])
    np.testing.assert_allclose(pixel_fractions(lab, NEST), [0.0, 1 / 16])


def test_every_label_has_a_colour():
    assert PALETTE.shape == (len(LABELS), 3) and PALETTE.dtype == np.uint8
    assert len({tuple(c) for c in PALETTE}) == len(LABELS)

"""Backend-free geometry: shape outlines and their convex pieces."""

import numpy as np

from harness.sim import geometry


def test_geometry_shapes():
    for shape in geometry.SHAPES:
        a = geometry.area(shape, 1.0)
        assert 0 < a <= 1.0 + 1e-9
        pieces = geometry.convex_pieces(shape, 1.0)
        if shape != "disc":
            shoelace = lambda v: 0.5 * abs(np.dot(v[:, 0], np.roll(v[:, 1], -1))  # noqa: E731
                                           - np.dot(v[:, 1], np.roll(v[:, 0], -1)))
            total = sum(shoelace(p) for p in pieces)
            assert abs(total - a) < 1e-9

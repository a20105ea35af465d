"""firmware_py.angles.wrap_angle: the one wrap, to [−π, π) (docs/conventions.md), for numbers and arrays alike.

Pinned at the edges, where the conventions differ: π maps to −π, −π stays, and a hair below −π (where
floating-point `%` rounds to exactly 2π) still lands in [−π, π), not on π."""
import math

import numpy as np
import pytest

from firmware_py.angles import wrap_angle
from firmware_py.observation import build_observations

EDGES = [(math.pi, -math.pi), (-math.pi, -math.pi), (3 * math.pi, -math.pi), (-3 * math.pi, -math.pi),
         (float(np.nextafter(-math.pi, -4.0)), -math.pi), (float(np.nextafter(math.pi, 0.0)), None),
         (0.0, 0.0), (2 * math.pi, 0.0)]


@pytest.mark.parametrize("angle, expected", EDGES)
def test_the_edges_of_the_range(angle, expected):
    for wrapped in (wrap_angle(angle), float(wrap_angle(np.array([angle]))[0])):
        assert -math.pi <= wrapped < math.pi
        if expected is not None:
            assert wrapped == pytest.approx(expected, abs=1e-12)


def test_a_number_gives_a_float_and_an_array_an_array_of_the_same_values():
    a = np.linspace(-20.0, 20.0, 801)
    arr = wrap_angle(a)
    assert isinstance(wrap_angle(1.0), float) and arr.shape == a.shape
    assert np.array_equal(arr, [wrap_angle(float(v)) for v in a])
    assert np.all((arr >= -math.pi) & (arr < math.pi))
    assert np.allclose(np.exp(1j * arr), np.exp(1j * a))  # the same direction


def test_the_observations_tangent_preview_wraps_the_same_way():
    """The preview is the ahead-tangent minus the tangent, wrapped: π ahead is −π (its old copy said +π)."""
    obs = build_observations("heading_preview", np.zeros(1), np.ones(1), np.zeros((1, 8)), 1.0,
                             head_yaw_rad=np.zeros(1), tangent_yaw_rad=np.array([0.5]),
                             tangent_ahead_rad=np.array([[0.5 + math.pi, 0.5 - math.pi]]))
    assert list(obs[0, 4:6]) == pytest.approx([-math.pi, -math.pi])

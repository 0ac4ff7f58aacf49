"""The planar map diagnostics (bench/tools/planar_maps.py): winding number and per-coordinate R^2."""
import numpy as np

from bench.tools.planar_maps import CENTRE, per_coordinate_r2, radius_correlation, ring_profile


def _positions(n=4000, seed=0):
    return np.random.default_rng(seed).uniform(1.0, 40.0, size=(n, 2))


def test_an_affine_map_winds_once_and_is_explained():
    s = _positions()
    z = (s - CENTRE) @ np.array([[0.0, 0.2], [0.3, 0.0]]) + 1.0      # a reflection, scaled
    _, _, winding = ring_profile(z, s)
    assert abs(winding) == 1
    np.testing.assert_allclose(per_coordinate_r2(z, s), [1.0, 1.0])
    assert radius_correlation(z, s) > 0.9


def test_a_ring_folded_back_on_itself_has_winding_zero():
    """The angle around the centre mapped onto half a turn and back (a fold along a line
    through the centre), the distance from the centre kept."""
    s = _positions()
    d = s - CENTRE
    r, theta = np.linalg.norm(d, axis=1), np.arctan2(d[:, 0], d[:, 1])
    folded = np.abs(theta) / 2.0                                         # [0, pi/2]: turns back
    z = np.stack([r * np.cos(folded), r * np.sin(folded)], axis=1)
    _, means, winding = ring_profile(z, s)
    assert winding == 0 and means.max() - means.min() < 100.0
    assert radius_correlation(z, s) > 0.99
    r2 = per_coordinate_r2(z, s)
    assert r2.min() < 0.3 < 0.7 < r2.max()                              # one explained, one not

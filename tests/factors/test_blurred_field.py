"""The blurred-image obstacle potential (magics'): ``BlurredField`` and the obstacle factor
reading it.

Independent answers: a half-plane blurred by the truncated Gaussian in closed form, central
finite differences, the kind's own ``gtsam.CustomFactor``, and (in the planner) the joint LM
optimum of a frozen junction state.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gbp_gtsam.factors import BlurredField, DistanceField, ObstacleFactor
from gbp_gtsam.factors.blurred_field import gaussian_taps
from gbp_gtsam.testing import (
    assert_fast_path_matches,
    assert_jacobians_match,
    assert_kernel_matches_custom_factor,
    assert_kernel_shapes,
)

RES = 0.1


def _phi(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.vectorize(math.erf)(x / math.sqrt(2.0)))


def blurred_half_plane(x: np.ndarray, blur: float, support: float, edge: float) -> np.ndarray:
    """Obstacle where ``x < edge``, blurred by a Gaussian of ``blur`` cut at ``support``
    standard deviations: ``∫ w(t) 1[x + t < edge] dt`` with ``w`` the truncated density."""
    z = np.clip((edge - x) / blur, -support, support)
    return (_phi(z) - _phi(-support)) / (2.0 * _phi(support) - 1.0)


def _half_plane(res: float, width: float = 10.0, rows: int = 12):
    """Occupancy ``x < 0`` on ``[-width/2, width/2] × [0, rows·res]``."""
    c = (np.arange(int(round(width / res))) + 0.5) * res - width / 2
    occ = np.broadcast_to(c < 0.0, (rows, c.size)).copy()
    return occ, (-width / 2, width / 2, 0.0, rows * res)


@pytest.fixture(scope="module")
def disc():
    c = (np.arange(100) + 0.5) * RES
    X, Y = np.meshgrid(c - 5.0, 5.0 - c)  # centred world, 10 m wide
    occ = np.hypot(X - 1.0, Y + 0.5) <= 1.5
    return BlurredField.from_occupancy(occ, (-5.0, 5.0, -5.0, 5.0), blur=0.6, expansion=0.3)


def _states(rng, n, lo=-4.5, hi=4.5):
    return np.concatenate([rng.uniform(lo, hi, (n, 2)), rng.normal(size=(n, 2))], axis=1)


@pytest.mark.parametrize(("blur", "support"), [(0.5, 2.0), (0.8, 3.0), (0.3, 1.0)])
def test_a_blurred_half_plane_is_the_truncated_gaussian_cdf(blur, support):
    """At pixel centres and between them (the spline): within the weight of the kernel's end
    tap (the sampled kernel's departure from the continuous one at its cut) plus 1e-3 of the
    closed form, at pixels of blur / 15 to blur / 40; exactly 1 and 0 beyond the kernel's
    reach (plus a pixel)."""
    res = 0.02
    occ, ext = _half_plane(res)
    fld = BlurredField.from_occupancy(occ, ext, blur=blur, support=support)
    rng = np.random.default_rng(0)
    x = rng.uniform(-4.0, 4.0, 3000)
    p = np.stack([x, rng.uniform(0.0, 12 * res, x.size)], axis=1)
    want = blurred_half_plane(x, blur, support, 0.0)
    h = fld.value(p)
    end_tap = gaussian_taps(blur, support, res)[0]
    assert end_tap < 0.025
    np.testing.assert_allclose(h, want, atol=end_tap + 1e-3)
    reach = support * blur + 2 * res  # (the kernel's cut plus the spline's two pixels)
    assert np.all(h[x > reach] == 0.0)
    np.testing.assert_allclose(h[x < -reach], 1.0, rtol=0, atol=1e-12)
    # the slope: the truncated density, -w(-x) (h falls as x grows)
    g = fld.gradient(p)
    inner = np.abs(x) < support * blur - 2 * res
    dens = np.exp(-0.5 * (x / blur) ** 2) / (blur * math.sqrt(2 * math.pi))
    dens /= 2.0 * _phi(np.array(support)) - 1.0
    # (the sampled kernel's sum differs from its integral by about the end tap's weight:
    # 2 % at a 1σ cut, 30 taps; the spline smooths the kink at the cut over two pixels)
    np.testing.assert_allclose(g[inner, 0], -dens[inner], atol=0.05 * dens.max())
    np.testing.assert_allclose(g[:, 1], 0.0, atol=1e-12)  # (rounding: the weights sum to 1)


def test_expansion_moves_the_edge_by_its_length():
    res = 0.02
    occ, ext = _half_plane(res)
    fld = BlurredField.from_occupancy(occ, ext, blur=0.5, expansion=0.7)
    x = np.linspace(-3.0, 3.0, 601)
    p = np.stack([x, np.full_like(x, 0.1)], axis=1)
    np.testing.assert_allclose(
        fld.value(p), blurred_half_plane(x, 0.5, 2.0, 0.7), atol=2e-3 + 0.5 * res
    )


def test_outside_the_image_h_is_zero_and_flat(disc):
    pts = np.array([[-5.01, 0.0], [5.2, 1.0], [0.0, 6.0], [1.0, -5.5], [1.0, -0.5]])
    h, g = disc._lookup(pts)
    np.testing.assert_array_equal(h[:4], 0.0)
    np.testing.assert_array_equal(g[:4], 0.0)
    assert h[4] > 0.9999  # the disc's centre (the separable kernel's square reaches out)
    assert np.all((disc.image >= 0) & (disc.image <= 1))


def test_the_gradient_is_the_values_finite_differences(disc):
    rng = np.random.default_rng(1)
    p = rng.uniform(-4.9, 4.9, (4000, 2))
    frac = (p / RES - 0.5) % 1.0  # off the interpolant's cell edges
    p = p[np.all((frac > 0.01) & (frac < 0.99), axis=1)]
    eps = 1e-6
    num = np.stack(
        [
            (disc.value(p + eps * e) - disc.value(p - eps * e)) / (2 * eps)
            for e in np.eye(2)
        ],
        axis=1,
    )
    np.testing.assert_allclose(disc.gradient(p), num, atol=1e-7)
    assert np.abs(num).max() > 0.3  # (the field has slope where it is tested)


@pytest.mark.parametrize("batch", [1, 7, 1000])
def test_the_factor_on_a_blurred_field_has_the_kinds_shapes(disc, batch):
    rng = np.random.default_rng(batch)
    assert_kernel_shapes(ObstacleFactor(disc), (_states(rng, batch),), {})


def test_the_factor_reads_h_and_its_gradient_and_skips_exactly_where_h_is_zero(disc):
    rng = np.random.default_rng(2)
    kind = ObstacleFactor(disc, d_o=1.5, offset=0.7)  # (d_o and offset: unused)
    x = _states(rng, 2000, -5.5, 5.5)
    h, grad = disc._lookup(x[:, :2])
    e, (j,) = kind.error((x,), {})
    np.testing.assert_array_equal(e[:, 0], h)
    np.testing.assert_array_equal(j[:, 0, :2], grad)
    np.testing.assert_array_equal(j[:, 0, 2:], 0.0)
    skip = kind.skip((x,), {})
    assert skip.any() and not skip.all()
    np.testing.assert_array_equal(skip, h == 0.0)
    assert np.all(j[skip] == 0.0)  # skipping sends exactly what the factor would
    lin = kind.linearize((x,), {})
    np.testing.assert_allclose(lin.lam[~skip][:, 0, 0], grad[~skip, 0] ** 2 / kind.sigma**2)


def test_the_factors_jacobian_against_finite_differences(disc):
    rng = np.random.default_rng(3)
    kind = ObstacleFactor(disc)
    x = _states(rng, 800)
    frac = (x[:, :2] / RES - 0.5) % 1.0
    x = x[np.all((frac > 0.01) & (frac < 0.99), axis=1)]
    assert (kind.error((x,), {})[0] > 0).sum() > 100
    assert_jacobians_match(kind, (x,), {}, eps=1e-6, rtol=1e-6, atol=1e-6)


def test_the_custom_factor_and_the_gbp_kernel_agree(disc):
    rng = np.random.default_rng(4)
    kind = ObstacleFactor(disc)
    x = _states(rng, 60, -2.0, 3.5)
    assert_kernel_matches_custom_factor(kind, (x,), {}, skipped_are_zero=True)


def test_the_engines_fast_path_is_the_generic_linearisation(disc):
    kind = ObstacleFactor(disc)
    assert kind.has_linearize_batch_last
    rng = np.random.default_rng(5)
    x = _states(rng, 3000, -6.0, 6.0)
    x = x[~kind.skip((x,), {})]
    assert_fast_path_matches(kind, (x,), {})


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"blur": 0.0}, "blur must be a positive"),
        ({"blur": float("nan")}, "blur must be a positive"),
        ({"blur": 1.0, "support": 0.0}, "support must be a positive"),
        ({"blur": 1.0, "support": float("inf")}, "support must be a positive"),
        ({"blur": 1.0, "expansion": -0.1}, "expansion must be >= 0"),
    ],
)
def test_bad_field_parameters_are_refused(kw, match):
    fld = DistanceField.from_occupancy(np.eye(20, dtype=bool), (0.0, 2.0, 0.0, 2.0))
    with pytest.raises(ValueError, match=match):
        BlurredField.from_distance_field(fld, **kw)


def test_the_gbpplanner_mode_refuses_a_blurred_field(disc):
    with pytest.raises(ValueError, match="BlurredField is read in mode 'sdf' only"):
        ObstacleFactor(disc, mode="gbpplanner")

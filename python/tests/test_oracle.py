"""The oracles from Python: values against their formulas, errors by name."""

import numpy as np
import pytest
from frontier.oracle import BumpSum, GaussianBump, GaussianProcess, Grid


def gaussian(states, center, sigma, amplitude):
    r2 = ((states - np.asarray(center)) ** 2).sum(axis=1)
    return amplitude * np.exp(-r2 / (2 * sigma**2))


def test_a_bump_and_its_gradient_match_the_formula_in_2d_and_3d():
    rng = np.random.default_rng(0)
    for d in (2, 3):
        center = [0.5] * d
        bump = GaussianBump(center, 0.12, 0.8)
        s = rng.uniform(0, 1, (1000, d)).astype(np.float32)
        u, g = bump.value_grad(s)
        want = gaussian(s.astype(np.float64), center, 0.12, 0.8)
        np.testing.assert_allclose(u, want, rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(bump.value(s), u, rtol=0, atol=0)
        grad = -(s - 0.5) / 0.12**2 * want[:, None]
        np.testing.assert_allclose(g, grad, rtol=1e-4, atol=1e-6)
        assert u.dtype == np.float32 and g.shape == (1000, d)


def test_one_state_gives_a_number_and_float64_input_is_accepted():
    bump = GaussianBump([0.5, 0.5], 0.12)
    assert bump.value([0.5, 0.5]) == pytest.approx(1.0)
    u, g = bump.value_grad(np.array([0.62, 0.5]))
    assert isinstance(u, float) and g.shape == (2,)
    assert u == pytest.approx(np.exp(-0.5), rel=1e-5)


def test_a_sum_of_bumps_is_the_sum():
    a, b = GaussianBump([0.2, 0.8], 0.08), GaussianBump([0.8, 0.2], 0.08, 0.5)
    s = np.random.default_rng(1).uniform(0, 1, (200, 2))
    np.testing.assert_allclose(BumpSum([a, b]).value(s), a.value(s) + b.value(s), rtol=1e-5, atol=1e-7)


def test_the_level_set_of_a_bump_is_its_circle():
    bump = GaussianBump([0.5, 0.5], 0.12)
    (loop,) = bump.level_set(0.5, resolution=200)
    radius = 0.12 * np.sqrt(2 * np.log(2))
    np.testing.assert_allclose(np.linalg.norm(loop - 0.5, axis=1), radius, atol=2e-3)
    np.testing.assert_array_equal(loop[0], loop[-1])


def test_a_gaussian_process_is_low_on_its_data_and_high_far_from_it():
    rng = np.random.default_rng(2)
    data = rng.uniform(0.1, 0.4, (400, 2))
    gp = GaussianProcess(data, length_scale=0.08, prior_std=1.0, noise_std=0.05)
    assert 0 < gp.inducing <= 256
    assert gp.value([0.25, 0.25]) < 0.2
    assert gp.value([0.9, 0.9]) > 0.99
    u, g = gp.value_grad(rng.uniform(0, 1, (50, 2)))
    assert u.shape == (50,) and g.shape == (50, 2) and ((u >= 0) & (u <= 1)).all()
    h = 1e-3
    s = np.array([0.45, 0.3])
    fd = [(gp.value(s + h * e) - gp.value(s - h * e)) / (2 * h) for e in np.eye(2)]
    np.testing.assert_allclose(gp.value_grad(s)[1], fd, rtol=2e-2, atol=2e-2)


def test_a_grid_reads_back_its_source():
    gp = GaussianProcess(np.random.default_rng(3).uniform(0.1, 0.4, (300, 2)))
    grid = Grid(gp, cells=(128, 128))
    s = np.random.default_rng(4).uniform(0, 1, (500, 2))
    np.testing.assert_allclose(grid.value(s), gp.value(s), atol=2e-2)


def test_bad_arguments_are_named():
    bump = GaussianBump([0.5, 0.5], 0.12)
    with pytest.raises(ValueError, match=r"states: expected an array of shape \(N, 2\)"):
        bump.value(np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"states\[1, 0\]: expected a finite number, got NaN"):
        bump.value([[0.1, 0.2], [np.nan, 0.3]])
    with pytest.raises(ValueError, match="sigma"):
        GaussianBump([0.5, 0.5], -1.0)
    with pytest.raises(ValueError, match="length_scale"):
        GaussianProcess(np.zeros((3, 2)), length_scale=0.0)
    with pytest.raises(ValueError, match="u_mid = 1.5 has no level set"):
        bump.check_level(1.5)
    with pytest.raises(ValueError, match="cells"):
        Grid(bump, cells=(2, 64))

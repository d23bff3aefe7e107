"""The rewards from Python against a plain numpy implementation of their formulas."""

import numpy as np
import pytest
from frontier.oracle import GaussianBump
from frontier.shaping import Pessimistic, StateIntrinsic, VectorField


def transitions(n, d=2, seed=0):
    rng = np.random.default_rng(seed)
    s = rng.uniform(0.2, 0.8, (n, d)).astype(np.float32)
    return s, (s + rng.uniform(-0.1, 0.1, (n, d))).astype(np.float32)


def vector_field_numpy(oracle, s, sn, u_mid, k_align, k_rot, w):
    u, g = oracle.value_grad(s)
    u, g = u.astype(np.float64), g.astype(np.float64)
    delta = (sn - s).astype(np.float64)
    align = np.tanh(u_mid - u) * (g * delta).sum(1)
    beta = 1 - np.abs(np.tanh(u - u_mid))
    rot = beta * ((g @ np.asarray(w).T) * delta).sum(1)
    return k_align * align, k_rot * rot


def test_the_vector_field_is_eq_1():
    bump = GaussianBump([0.5, 0.5], 0.12)
    s, sn = transitions(4096)
    vf = VectorField(0.5, k_align=1.25, k_rot=0.7)
    a, r = vf.terms(bump, s, sn)
    want_a, want_r = vector_field_numpy(bump, s, sn, 0.5, 1.25, 0.7, [[0, 1], [-1, 0]])
    np.testing.assert_allclose(a, want_a, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(r, want_r, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(vf.reward(bump, s, sn), a + r, rtol=1e-6, atol=1e-6)


def test_a_plane_in_3d_and_the_reversed_field():
    bump = GaussianBump([0.5, 0.5, 0.5], 0.12)
    s, sn = transitions(1000, d=3)
    w = np.zeros((3, 3))
    w[0, 2], w[2, 0] = 1.0, -1.0
    a, r = VectorField(0.5, w=(0, 2), dim=3).terms(bump, s, sn)
    np.testing.assert_allclose(r, vector_field_numpy(bump, s, sn, 0.5, 1, 1, w)[1], rtol=1e-4, atol=1e-5)
    _, r_rev = VectorField(0.5, w=(0, 2), dim=3, reverse=True).terms(bump, s, sn)
    np.testing.assert_array_equal(r_rev, -r)
    _, r_matrix = VectorField(0.5, w=w, dim=3).terms(bump, s, sn)
    np.testing.assert_array_equal(r_matrix, r)


def test_the_potential_difference_is_the_change_of_log_cosh():
    bump = GaussianBump([0.5, 0.5], 0.12)
    s, sn = transitions(500)
    a, _ = VectorField(0.4, alignment="potential_difference").terms(bump, s, sn)
    psi = lambda x: np.log(np.cosh(bump.value(x).astype(np.float64) - 0.4))  # noqa: E731
    np.testing.assert_allclose(a, psi(s) - psi(sn), atol=1e-5)


def test_the_baselines():
    bump = GaussianBump([0.5, 0.5], 0.12)
    s, sn = transitions(2000)
    un = bump.value(sn)
    want = un - 10.0 * (un > 0.6)
    np.testing.assert_allclose(StateIntrinsic(0.5).reward(bump, s, sn), want, rtol=1e-6)
    np.testing.assert_allclose(Pessimistic(2.0).reward(bump, s, sn), -2.0 * un, rtol=1e-6)


def test_one_transition_gives_a_number():
    r = VectorField().reward(GaussianBump([0.5, 0.5], 0.12), [0.6, 0.5], [0.6, 0.55])
    assert isinstance(r, float) and r > 0


def test_bad_arguments_are_named():
    bump = GaussianBump([0.5, 0.5], 0.12)
    s, sn = transitions(10)
    with pytest.raises(ValueError, match=r"next_states: expected 10 rows"):
        VectorField().reward(bump, s, sn[:5])
    with pytest.raises(ValueError, match=r"next_states\[2, 1\]: expected a finite number"):
        bad = sn.copy()
        bad[2, 1] = np.inf
        VectorField().reward(bump, s, bad)
    with pytest.raises(ValueError, match="oracle: expected an oracle of dimension 3"):
        VectorField(dim=3, w=(0, 1)).reward(bump, np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="w"):
        VectorField(w=[[0, 1], [1, 0]])
    with pytest.raises(ValueError, match="alignment"):
        VectorField(alignment="exact")
    with pytest.raises(ValueError, match="k_rot: expected a finite number"):
        VectorField(k_rot=float("nan"))
    with pytest.raises(TypeError, match="oracle"):
        VectorField().reward("bump", s, sn)

"""Pseudo-inverses, projectors, task priority, activation: vs numpy/scipy and finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from jax.test_util import check_grads

from mrjax import control as mc


def _rand(rng, m, n, rank=None):
    A = rng.standard_normal((m, n))
    if rank is not None and rank < min(m, n):
        U, s, Vt = np.linalg.svd(A, full_matrices=False)
        s[rank:] = 0.0
        A = (U * s) @ Vt
    return A


@pytest.mark.parametrize("m,n,rank", [(3, 6, None), (6, 13, None), (6, 7, 4), (2, 3, 1), (6, 6, None)])
def test_pinv_matches_numpy(m, n, rank):
    rng = np.random.default_rng(m * 100 + n)
    for _ in range(5):
        A = _rand(rng, m, n, rank)
        np.testing.assert_allclose(np.asarray(mc.pinv(jnp.asarray(A))), np.linalg.pinv(A), atol=1e-10)


def test_damped_pinv_exact_away_from_singularity_and_finite_at_it():
    rng = np.random.default_rng(1)
    dpinv = jax.jit(lambda J: mc.damped_pinv(J, sv_eps=0.05, lam_max=0.02))
    for _ in range(20):
        A = _rand(rng, 6, 13)
        Ap = dpinv(jnp.asarray(A))
        if np.linalg.svd(A, compute_uv=False)[-1] > 0.05:
            np.testing.assert_allclose(np.asarray(Ap), np.linalg.pinv(A), atol=1e-10)
            np.testing.assert_allclose(A @ np.asarray(Ap), np.eye(6), atol=1e-10)
    for A in [np.zeros((3, 6)), _rand(rng, 6, 7, 3), np.outer([1.0, 0, 0], [1.0, 2, 3])]:
        Ap = np.asarray(dpinv(jnp.asarray(A)))
        assert np.all(np.isfinite(Ap))
        # damped inverse norm is bounded by 1 / (2 lambda) at a singularity
        assert np.linalg.norm(Ap, 2) <= 1.0 / (2 * 0.02) + 1e-9
    # fixed damping: the closed form of Tikhonov regularisation
    A = _rand(rng, 4, 7)
    lam2 = 0.3
    ref = A.T @ np.linalg.inv(A @ A.T + lam2 * np.eye(4))
    np.testing.assert_allclose(np.asarray(mc.damped_pinv(jnp.asarray(A), lam2)), ref, atol=1e-12)


def test_null_projector_properties_vs_scipy_null_space():
    rng = np.random.default_rng(2)
    for m, n, rank in [(3, 6, None), (6, 7, None), (6, 13, 5)]:
        J = _rand(rng, m, n, rank)
        P = np.asarray(mc.null_projector(jnp.asarray(J)))
        N = scipy.linalg.null_space(J)
        np.testing.assert_allclose(P, N @ N.T, atol=1e-10)
        np.testing.assert_allclose(P, P.T, atol=1e-12)
        np.testing.assert_allclose(P @ P, P, atol=1e-10)
        np.testing.assert_allclose(J @ P, 0.0, atol=1e-10)


def test_task_priority_primary_exact_secondary_projected():
    rng = np.random.default_rng(3)
    n = 13
    for _ in range(10):
        J1, J2, J3 = _rand(rng, 6, n), _rand(rng, 4, n), _rand(rng, 2, n)
        x1, x2, x3 = rng.standard_normal(6), rng.standard_normal(4), rng.standard_normal(2)
        z = rng.standard_normal(n)
        qd = np.asarray(mc.task_priority([jnp.asarray(J1), jnp.asarray(J2), jnp.asarray(J3)], [jnp.asarray(x1), jnp.asarray(x2), jnp.asarray(x3)], jnp.asarray(z)))
        np.testing.assert_allclose(J1 @ qd, x1, atol=1e-10)
        # the lower levels only add motion in the primary task's null space
        P1 = np.eye(n) - np.linalg.pinv(J1) @ J1
        np.testing.assert_allclose(qd - np.linalg.pinv(J1) @ x1, P1 @ (qd - np.linalg.pinv(J1) @ x1), atol=1e-10)
        # (7.13) literally, with numpy
        J2p, J3p = np.linalg.pinv(J2), np.linalg.pinv(J3)
        P2, P3 = np.eye(n) - J2p @ J2, np.eye(n) - J3p @ J3
        ref = np.linalg.pinv(J1) @ x1 + P1 @ (J2p @ x2 + P2 @ (J3p @ x3 + P3 @ z))
        np.testing.assert_allclose(qd, ref, atol=1e-9)
    # gradient projection (7.11) leaves the primary task untouched
    qd = mc.task_priority([jnp.asarray(J1)], [jnp.asarray(x1)], jnp.asarray(5.0 * z), sv_eps=0.01, lam_max=0.01)
    np.testing.assert_allclose(J1 @ np.asarray(qd), x1, atol=1e-10)


def test_custom_and_damped_derivatives_vs_finite_differences():
    rng = np.random.default_rng(4)
    A = _rand(rng, 6, 13)
    S = jnp.asarray(A @ A.T)
    check_grads(jax.jit(mc.min_eigenvalue), (S,), order=1, modes=["fwd", "rev"], atol=1e-6, rtol=1e-6)
    # near a singularity, where the damping is switched on (sigma_min < sv_eps)
    B = _rand(rng, 6, 13, rank=5) + 1e-3 * _rand(rng, 6, 13)
    sv = jax.jit(lambda J: mc.sv_damping(J, 0.05, 0.02))
    dp = jax.jit(lambda J: mc.damped_pinv(J, sv_eps=0.05, lam_max=0.02))
    check_grads(sv, (jnp.asarray(B),), order=1, modes=["rev"], atol=1e-6, rtol=1e-5)
    for J in (jnp.asarray(A), jnp.asarray(B)):
        check_grads(dp, (J,), order=1, modes=["rev"], atol=1e-4, rtol=1e-3)
    # the eigendecomposition path equals the closed form with the damping of sv_damping (Cholesky path)
    for J in (A, np.asarray(B), _rand(rng, 6, 7, rank=4)):
        lam2 = float(sv(jnp.asarray(J)))
        ref = J.T @ np.linalg.inv(J @ J.T + lam2 * np.eye(6))
        np.testing.assert_allclose(np.asarray(dp(jnp.asarray(J))), ref, atol=1e-9)
    # derivatives w.r.t. the damping parameters, where the damping is active
    dpp = jax.jit(lambda J, e, l: mc.damped_pinv(J, sv_eps=e, lam_max=l))
    check_grads(dpp, (jnp.asarray(B), jnp.asarray(0.05), jnp.asarray(0.02)), order=1, modes=["fwd", "rev"], atol=1e-4, rtol=1e-3)
    # the gradient at an exactly singular Jacobian is finite
    g = jax.grad(lambda J: jnp.sum(mc.damped_pinv(J, sv_eps=0.05, lam_max=0.02)))(jnp.zeros((3, 6)))
    assert np.all(np.isfinite(np.asarray(g)))


def _w_numpy(a, b):
    # (8.5) evaluated independently, in numpy
    out = np.zeros_like(a)
    out[a < 0] = 1.0
    m = (a >= 0) & (a <= b)
    with np.errstate(divide="ignore"):
        out[m] = 0.5 * (1 - np.tanh(1.0 / (1.0 - a[m] / b) - b / a[m]))
    return out


def test_activation_values_smoothness_and_gradients():
    b = 0.2
    a = np.linspace(-0.1, 0.3, 4001)
    w = np.asarray(mc.activation(jnp.asarray(a), b))
    np.testing.assert_allclose(w, _w_numpy(a, b), atol=1e-12)
    assert np.all(np.diff(w) <= 1e-15) and w.min() >= 0 and w.max() <= 1
    dw = np.asarray(jax.jit(jax.vmap(jax.grad(lambda x: mc.activation(x, b))))(jnp.asarray(a)))
    assert np.all(np.isfinite(dw))
    # continuity of the derivative across 0 and beta (C-infinity: flat there)
    for edge in (0.0, b):
        k = np.argmin(np.abs(a - edge))
        assert abs(dw[k - 1]) < 1e-6 and abs(dw[k + 1]) < 1e-6
    for x in (0.03, 0.17):
        check_grads(jax.jit(mc.activation), (jnp.asarray(x), jnp.asarray(b)), order=1, atol=1e-4, rtol=1e-4, eps=1e-5)
    # elementwise broadcast
    assert mc.activation(jnp.zeros((3, 1, 2)), jnp.full((2,), 0.2)).shape == (3, 1, 2)


def test_repulsive_velocity_pushes_away_from_the_nearest_limit():
    q_min, q_max, beta, H = jnp.array([-1.0] * 3), jnp.array([1.0] * 3), jnp.array([0.2] * 3), jnp.array([20.0] * 3)
    q = jnp.array([-0.95, 0.0, 0.9])
    qd, w = mc.repulsive_velocity(q, q_min, q_max, beta, H)
    assert float(qd[0]) > 0 and float(qd[1]) == 0.0 and float(qd[2]) < 0
    np.testing.assert_allclose(float(qd[0]), 20 * float(w[0]) * (-0.8 + 0.95), rtol=1e-12)
    _, wb = mc.repulsive_velocity(q, q_min, q_max, beta, H, kind="binary")
    np.testing.assert_array_equal(np.asarray(wb), [1.0, 0.0, 1.0])

"""Pseudo-inverses, null-space projectors and task-priority resolution (Ch. 7.2).

Hand-written rather than taken from a library because the controller needs a
pseudo-inverse that is (a) exact away from singularities (so the highest-priority
task is met to round-off, J J^+ v = v), (b) finite at and near singularities, and
(c) smooth, so gradients of long rollouts w.r.t. gains stay finite. An SVD-based
pseudo-inverse has none of (b)-(c) under autodiff (its derivative contains
1/(s_i^2 - s_j^2) and 1/s terms); ``numpy``/``jax.numpy.linalg.pinv`` truncate
singular values, which is discontinuous. Here the damped least-squares inverse
J^T (J J^T + lambda^2 I)^{-1} has its damping lambda^2 switched on smoothly only
when the smallest singular value of J drops below a threshold ("numerical
filtering", Nakamura & Hanafusa 1986; Chiaverini 1997). With that damping, one
symmetric eigendecomposition of J J^T gives both the smallest singular value and
the inverse, under a custom JVP (the derivative of a matrix inverse, with
d lambda_min = v^T dA v); with a fixed damping it is one Cholesky factorisation.
Both derivatives are tested against finite differences.

All kernels are written for one problem (matrices without batch axes) and are
lifted with ``jax.vmap`` by callers.
"""

from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl

from mrjax._precision import full_precision

__all__ = [
    "pinv",
    "damped_pinv",
    "sv_damping",
    "min_eigenvalue",
    "null_projector",
    "task_priority",
]


@full_precision
def pinv(J: jax.Array, *, rtol: float | None = None) -> jax.Array:
    """Moore-Penrose pseudo-inverse (7.7), J^+ = J^T (J J^T)^{-1} for full row rank.

    Exact (SVD with rank truncation, like ``numpy.linalg.pinv``); differentiable
    where the rank is constant. Use :func:`damped_pinv` inside controllers.

    Args:
        J: ``(m, n)`` matrix.
        rtol: relative cut-off for small singular values; default
            ``max(m, n) * eps(dtype)``.

    Returns:
        ``(n, m)`` pseudo-inverse.

    >>> import jax.numpy as jnp
    >>> pinv(jnp.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])).shape
    (3, 2)
    """
    J = jnp.asarray(J)
    if rtol is None:
        rtol = max(J.shape[-2:]) * float(jnp.finfo(J.dtype).eps)
    return jnp.linalg.pinv(J, rtol=rtol)


@jax.custom_jvp
def min_eigenvalue(A: jax.Array) -> jax.Array:
    """Smallest eigenvalue of a symmetric matrix ``A (m, m)``; JVP d(lambda) = v^T dA v."""
    return jnp.linalg.eigvalsh(A)[0]


@min_eigenvalue.defjvp
def _min_eigenvalue_jvp(primals, tangents):
    (A,), (dA,) = primals, tangents
    w, V = jnp.linalg.eigh(A)
    v = V[:, 0]
    dA_sym = 0.5 * (dA + dA.T)
    return w[0], v @ dA_sym @ v


def sv_damping(J: jax.Array, sv_eps, lam_max) -> jax.Array:
    """Singular-value-aware damping lambda^2 for :func:`damped_pinv` (numerical filtering).

    lambda^2 = lam_max^2 (1 - s_min^2 / sv_eps^2)^2 when s_min < sv_eps, else 0, where
    s_min is the smallest singular value of ``J (m, n)`` (m <= n). The schedule is C^1
    in J, so the inverse is exact away from singularities and finite at them.

    Args:
        J: ``(m, n)`` task Jacobian.
        sv_eps: singular-value threshold (same units as J).
        lam_max: damping at a singularity (same units as J).

    Returns:
        scalar lambda^2.
    """
    return _sv_schedule(min_eigenvalue(J @ J.T), sv_eps, lam_max)[0]


def _sv_schedule(w0, sv_eps, lam_max):
    """lambda^2 of :func:`sv_damping` from the smallest eigenvalue ``w0`` of J J^T, and r."""
    s2 = jnp.maximum(w0, 0.0)
    r = jnp.clip(1.0 - s2 / jnp.square(sv_eps), 0.0, 1.0)
    return jnp.square(lam_max) * jnp.square(r), r, s2


@jax.custom_jvp
def _sv_damped_inverse(M, sv_eps, lam_max):
    """(M + lambda^2 I)^{-1} for ``M = J J^T (m, m)`` with lambda^2 of :func:`sv_damping`.

    One symmetric eigendecomposition M = V diag(w) V^T gives both the damping (from w_0,
    the smallest eigenvalue) and the inverse V diag(1 / (w + lambda^2)) V^T: one LAPACK
    call where an eigenvalue solve plus a Cholesky factorisation and two triangular solves
    were three to four (the controller step calls this three times). The JVP is the
    derivative of the matrix inverse, d(A^{-1}) = -A^{-1} dA A^{-1} with
    dA = dM + d(lambda^2) I and d(w_0) = v_0^T dM v_0 (:func:`min_eigenvalue`), so it has no
    1/(w_i - w_j) terms of an eigenvector derivative and is finite at repeated eigenvalues.
    """
    return _sv_damped_inverse_parts(M, sv_eps, lam_max)[0]


def _sv_damped_inverse_parts(M, sv_eps, lam_max):
    """(inverse, smallest eigenvector v_0, w_0, r, s2) of :func:`_sv_damped_inverse`."""
    w, V = jnp.linalg.eigh(M)
    lam2, r, s2 = _sv_schedule(w[0], sv_eps, lam_max)
    return (V / (w + lam2)[None, :]) @ V.T, V[:, 0], w[0], r, s2


@_sv_damped_inverse.defjvp
def _sv_damped_inverse_jvp(primals, tangents):
    (M, sv_eps, lam_max), (dM, d_eps, d_lam) = primals, tangents
    inv, v, w0, r, s2 = _sv_damped_inverse_parts(M, sv_eps, lam_max)
    dM = 0.5 * (dM + dM.T)
    ds2 = jnp.where(w0 > 0, v @ dM @ v, 0.0)
    eps2 = jnp.square(sv_eps)
    # r = 1 - s2 / eps2 inside (0, 1); constant (clipped) outside
    dr = jnp.where((r > 0) & (r < 1), -ds2 / eps2 + 2.0 * s2 * d_eps / (eps2 * sv_eps), 0.0)
    dlam2 = 2.0 * lam_max * d_lam * jnp.square(r) + 2.0 * jnp.square(lam_max) * r * dr
    dA = dM + dlam2 * jnp.eye(M.shape[0], dtype=M.dtype)
    return inv, -(inv @ dA @ inv)


@full_precision
def damped_pinv(J: jax.Array, lam2=None, *, sv_eps=None, lam_max=None) -> jax.Array:
    """Damped least-squares inverse J^T (J J^T + lambda^2 I)^{-1} (7.7 with damping).

    With ``lam2 = 0`` and full row rank this is the Moore-Penrose inverse (7.7)/(7.19).
    Give either ``lam2`` (fixed damping) or ``sv_eps`` and ``lam_max`` (damping from
    :func:`sv_damping`, exact away from singularities). Smooth in J and in the damping;
    finite for any finite J when the damping is positive.

    Args:
        J: ``(m, n)`` matrix, m <= n (task rows by joints).
        lam2: scalar lambda^2 >= 0.
        sv_eps, lam_max: singular-value-aware damping parameters.

    Returns:
        ``(n, m)`` inverse.

    >>> import jax.numpy as jnp
    >>> J = jnp.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])   # rank 1
    >>> bool(jnp.all(jnp.isfinite(damped_pinv(J, sv_eps=0.1, lam_max=0.05))))
    True
    """
    J = jnp.asarray(J)
    m = J.shape[-2]
    if lam2 is None:
        if sv_eps is None or lam_max is None:
            raise TypeError("damped_pinv: give lam2, or both sv_eps and lam_max")
        dt = J.dtype
        return J.T @ _sv_damped_inverse(J @ J.T, jnp.asarray(sv_eps, dt), jnp.asarray(lam_max, dt))
    M = J @ J.T + lam2 * jnp.eye(m, dtype=J.dtype)
    c = jsl.cho_factor(M, lower=True)
    return jsl.cho_solve(c, J).T


@full_precision
def null_projector(J: jax.Array, J_pinv: jax.Array | None = None) -> jax.Array:
    """Orthogonal projector onto the null space of J, P = I - J^+ J (7.8).

    Args:
        J: ``(m, n)``.
        J_pinv: ``(n, m)`` its (damped) pseudo-inverse; default :func:`pinv`.

    Returns:
        ``(n, n)``; symmetric and idempotent when ``J_pinv`` is the exact inverse.
    """
    if J_pinv is None:
        J_pinv = pinv(J)
    n = J.shape[-1]
    return jnp.eye(n, dtype=J.dtype) - J_pinv @ J


@full_precision
def task_priority(
    jacobians: Sequence[jax.Array],
    velocities: Sequence[jax.Array],
    qdot_null: jax.Array | None = None,
    *,
    sv_eps=None,
    lam_max=None,
) -> jax.Array:
    """Hierarchical task-priority resolution (7.9), (7.11), (7.13).

    qdot = J1^+ x1 + P1 (J2^+ x2 + P2 (J3^+ x3 + ... + P_l qdot_null)),
    with P_i = I - J_i^+ J_i. Task 1 has the highest priority and is met exactly
    (J1 qdot = x1) when J1 has full row rank. With one task and ``qdot_null = k_g
    grad H`` this is the gradient projection method (7.11).

    Args:
        jacobians: task Jacobians ``(m_i, n)``, highest priority first.
        velocities: desired task velocities ``(m_i,)``.
        qdot_null: optional ``(n,)`` arbitrary joint velocity projected last.
        sv_eps, lam_max: if given, singular-value-aware damping (:func:`damped_pinv`);
            otherwise the exact :func:`pinv`.

    Returns:
        ``(n,)`` joint velocity.

    >>> import jax.numpy as jnp
    >>> J1 = jnp.array([[1.0, 1.0, 0.0]]); J2 = jnp.array([[0.0, 1.0, 1.0]])
    >>> qd = task_priority([J1, J2], [jnp.array([1.0]), jnp.array([0.5])])
    >>> round(float((J1 @ qd)[0]), 5)
    1.0
    """
    if len(jacobians) != len(velocities) or not jacobians:
        raise TypeError("task_priority: need as many velocities as (at least one) jacobians")

    def inv(J):
        return pinv(J) if sv_eps is None else damped_pinv(J, sv_eps=sv_eps, lam_max=lam_max)

    n = jacobians[0].shape[-1]
    acc = jnp.zeros((n,), jacobians[0].dtype) if qdot_null is None else qdot_null
    # Build from the lowest priority outwards: acc <- J_i^+ x_i + P_i acc.
    for J, x in zip(reversed(list(jacobians)), reversed(list(velocities))):
        Jp = inv(J)
        acc = Jp @ x + acc - Jp @ (J @ acc)
    return acc

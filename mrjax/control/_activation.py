"""Smooth joint-limit activation (8.5) and repulsive joint velocities (8.3)-(8.4).

Elementwise functions; they broadcast over any leading axes (no vmap needed).
The tanh activation has essential singularities at alpha = 0 and alpha = beta
(where it is flat: every derivative vanishes); it is evaluated with a safe
``where`` so values and gradients stay finite everywhere.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["activation", "binary_activation", "repulsive_velocity"]


def activation(alpha, beta) -> jax.Array:
    """Smooth activation w(alpha) of (8.5), elementwise, values in [0, 1].

    w = 1 for alpha < 0 (beyond the limit); w = 1/2 [1 - tanh(1/(1 - alpha/beta) - beta/alpha)]
    for alpha in [0, beta]; w = 0 for alpha > beta. C-infinity in alpha.

    Args:
        alpha: distance to a joint limit (rad), any shape.
        beta: width of the smooth band (rad, > 0), broadcastable to ``alpha``.

    Returns:
        w with the broadcast shape of ``alpha`` and ``beta``.

    >>> import jax.numpy as jnp
    >>> [round(float(v), 3) for v in activation(jnp.array([-0.1, 0.0, 0.1, 0.2, 0.3]), 0.2)]
    [1.0, 1.0, 0.5, 0.0, 0.0]
    """
    alpha = jnp.asarray(alpha)
    beta = jnp.asarray(beta, dtype=alpha.dtype) if not hasattr(beta, "dtype") else beta
    alpha, beta = jnp.broadcast_arrays(alpha, beta)
    inside = (alpha > 0) & (alpha < beta)
    b = jnp.where(inside, beta, jnp.ones_like(beta))
    a = jnp.where(inside, alpha, 0.5 * b)
    arg = 1.0 / (1.0 - a / b) - b / a
    w_in = 0.5 * (1.0 - jnp.tanh(arg))
    return jnp.where(inside, w_in, jnp.where(alpha <= 0, 1.0, 0.0).astype(w_in.dtype))


def binary_activation(alpha, beta) -> jax.Array:
    """Binary activation of the related work ([188, 189]): 1 inside the band (alpha < beta), else 0."""
    alpha = jnp.asarray(alpha)
    return jnp.where(alpha < beta, 1.0, 0.0).astype(alpha.dtype)


def repulsive_velocity(q, q_min, q_max, beta, H, active=None, *, kind: str = "tanh"):
    """Repulsive joint velocity qdot+ = H W (q_T - q), (8.3)-(8.4), per joint.

    The threshold q_T is the one nearest the current position: q_T = q_min + beta when
    alpha_min < alpha_max, else q_max - beta, with alpha_min = q - q_min and
    alpha_max = q_max - q; W holds the activation (8.5) of that side.

    Args:
        q: ``(..., n)`` joint positions (rad).
        q_min, q_max: ``(..., n)`` joint limits q_L (rad).
        beta: ``(..., n)`` band widths (rad): q_Tmin = q_min + beta, q_Tmax = q_max - beta.
        H: ``(..., n)`` diagonal gains (1/s).
        active: optional ``(..., n)`` bool, joints whose limits are enforced.
        kind: ``"tanh"`` (8.5) or ``"binary"`` (baseline).

    Returns:
        (qdot_plus, w), both ``(..., n)``.
    """
    act = {"tanh": activation, "binary": binary_activation}[kind]
    a_min = q - q_min
    a_max = q_max - q
    lower = a_min < a_max
    alpha = jnp.where(lower, a_min, a_max)
    q_T = jnp.where(lower, q_min + beta, q_max - beta)
    w = act(alpha, beta)
    if active is not None:
        w = jnp.where(active, w, jnp.zeros_like(w))
    return H * w * (q_T - q), w

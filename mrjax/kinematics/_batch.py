"""Batch lifting: broadcast leading axes, flatten, ``vmap`` a one-problem kernel, unflatten."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mrjax._errors import InputError


def batch_shape(named: dict[str, tuple[object, int]]) -> tuple[int, ...]:
    """Broadcast the leading (batch) shapes of arrays ``{name: (array, n_trailing)}``."""
    shapes = {k: tuple(a.shape[: a.ndim - nt]) for k, (a, nt) in named.items()}
    try:
        return tuple(jnp.broadcast_shapes(*shapes.values()))
    except ValueError:
        desc = ", ".join(f"{k} batch {s}" for k, s in shapes.items())
        raise InputError(f"{', '.join(named)}: leading (batch) axes do not broadcast: {desc}") from None


def vmap_flat(kernel, batch: tuple[int, ...], arrays, trailing):
    """Apply ``kernel(*one_problem)`` over ``batch``; ``trailing[i]`` is ``arrays[i]``'s per-problem rank.

    Returns the kernel's outputs (a pytree) with leading axes ``batch``.
    """
    flat = []
    for a, nt in zip(arrays, trailing):
        core = a.shape[a.ndim - nt :]
        flat.append(jnp.broadcast_to(a, batch + core).reshape((-1,) + core))
    out = jax.vmap(kernel)(*flat)
    return jax.tree_util.tree_map(lambda x: x.reshape(batch + x.shape[1:]), out)

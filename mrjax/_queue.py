"""A fixed-shape work queue for batches of iterative per-problem solvers (JAX).

Why: a vmapped ``lax.while_loop`` runs in lock step until its slowest problem
stops, and the iteration counts of mrjax's exact solvers vary a lot between
problems (the Q-distance's dual-simplex chains ~2.5x, the epsilon search
~3x). Here ``slots`` problems run side by side; every ``period`` steps the
lanes whose problem ended write its result and load the next pending problem,
so a batch costs about ``sum(steps) / slots`` lane-steps per lane instead of
``max(steps)``. Every problem follows exactly the steps it would alone, so the
results equal the lock-step ones. Shapes are static; it runs under ``jit`` on
CPU and GPU. No library we know of offers this for JAX (jax's own loops are
either lock step under ``vmap`` or sequential under ``lax.map``).
"""

from __future__ import annotations

from typing import Callable, Optional

import jax
import jax.numpy as jnp
from jax import lax


def guard(step: Callable, running: Callable) -> Callable:
    """``state -> state``: one ``step`` where ``running(state)``, else the state unchanged (one problem)."""

    def guarded(s):
        new = step(s)
        r = running(s)
        return jax.tree_util.tree_map(lambda a, b: jnp.where(r, a, b), new, s)

    return guarded


def work_queue(
    load: Callable,
    step: Callable,
    running: Callable,
    result: Callable,
    n: int,
    *,
    slots: int,
    period: int = 8,
    active: Optional[jax.Array] = None,
    unroll: bool = False,
    block_step: Optional[Callable] = None,
):
    """Run ``n`` problems through ``slots`` lanes; return the stacked ``result`` of each.

    Args:
        load: ``(i, valid) -> state`` of problem ``i`` (a traced int32 scalar,
            ``0 <= i < n``); with ``valid`` False the state must not be
            ``running`` (an empty lane).
        step: ``state -> state``, one iteration of one problem.
        running: ``state -> bool`` scalar.
        result: ``state -> pytree`` of one problem's result.
        n: static problem count.
        slots: static lanes (clipped to ``n``).
        period: static steps between refills.
        active: optional ``(n,)`` bool; inactive problems are not run and get
            ``result(load(0, False))``.
        unroll: static; unroll the ``period`` steps between refills (one
            loop iteration per refill instead of ``period + 1``: on a GPU each
            loop iteration waits for its condition on the host).

    Returns:
        ``result``'s pytree with a leading axis of ``n``.
    """
    N = int(n)
    S = max(1, min(int(slots), N))
    active = jnp.ones((N,), bool) if active is None else jnp.asarray(active, bool)
    order = jnp.nonzero(active, size=N, fill_value=N)[0].astype(jnp.int32)  # active problems first
    n_act = jnp.sum(active, dtype=jnp.int32)

    def load_lane(i):
        return load(jnp.minimum(i, N - 1), i < N)

    guarded = guard(step, running)

    lane = jnp.where(jnp.arange(S) < n_act, order[:S], N)
    state = jax.vmap(load_lane)(lane)
    empty = result(load(jnp.int32(0), jnp.asarray(False)))
    out = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (N,) + jnp.shape(x)), empty)

    def cond(carry):
        return jnp.any(carry[1] < N)

    def body(carry):
        state, lane, ptr, out = carry
        if block_step is None:
            state = lax.fori_loop(0, period, lambda _, s: jax.vmap(guarded)(s), state, unroll=bool(unroll))
        else:
            state = block_step(state)
        fin = ~jax.vmap(running)(state) & (lane < N)
        idx = jnp.where(fin, lane, N)
        out = jax.tree_util.tree_map(lambda o, r: o.at[idx].set(r, mode="drop"), out, jax.vmap(result)(state))
        nxt = ptr + jnp.cumsum(fin, dtype=jnp.int32) - 1
        new_lane = jnp.where(fin, jnp.where(nxt < n_act, order[jnp.minimum(nxt, N - 1)], N), lane)

        def refill(state):
            fresh = jax.vmap(load_lane)(new_lane)
            return jax.tree_util.tree_map(lambda a, b: jnp.where(fin.reshape((S,) + (1,) * (a.ndim - 1)), a, b), fresh, state)

        state = lax.cond(jnp.any(fin), refill, lambda s: s, state)
        return state, new_lane, ptr + jnp.sum(fin, dtype=jnp.int32), out

    return lax.while_loop(cond, body, (state, lane, jnp.minimum(n_act, S), out))[3]

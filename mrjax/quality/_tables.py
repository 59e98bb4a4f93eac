"""Quality tables over all grasps, pairs and N-tuples (Ch. 3.4, (3.20)-(3.23)).

The dissertation evaluates the cooperative metric for every combination of the
robots' grasp hypotheses (e.g. 395 x 395 = 156k pairs).  Here one jitted,
vmapped kernel evaluates a chunk of combinations at a time: the combination's
wrench set is gathered inside the kernel from the per-robot wrench sets (so the
G1 x G2 x W x 6 tensor is never materialised), its torque part is rescaled to a
common torque scale, and the single-problem metric kernel runs on it.  Chunks
are sharded over all devices present along their batch axis.

Torque scale for a combination (``torque_scale=``):

- ``"combined"`` (default): (3.20) applied to the multi-robot grasp, i.e. the
  distance from the centre of mass to the furthest contact of *all* robots, so
  that the MGWS (3.21) has one consistent force/torque unit;
- ``"own"``: (3.20) read per robot (each robot's wrenches keep the lambda of its
  own contacts);
- a float: one common lambda, e.g. the object's max radius (GraspIt!).
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mrjax._errors import InputError
from mrjax.quality._containers import WrenchSet
from mrjax.quality._table import QualityTable


def _as_list(wrench_sets) -> list[WrenchSet]:
    if isinstance(wrench_sets, WrenchSet):
        raise InputError("wrench_sets: expected a sequence of WrenchSet (one per robot), got a single WrenchSet")
    out = list(wrench_sets)
    if len(out) < 1:
        raise InputError("wrench_sets: expected at least one WrenchSet")
    for i, ws in enumerate(out):
        if not isinstance(ws, WrenchSet):
            raise InputError(f"wrench_sets[{i}]: expected a WrenchSet, got {type(ws).__name__}")
        if ws.w.ndim != 3:
            raise InputError(
                f"wrench_sets[{i}]: expected one leading grasp axis, w of shape (G, W, 6), got {tuple(ws.w.shape)}"
            )
    return out


def _devices_mesh():
    devs = jax.devices()
    if len(devs) <= 1:
        return None
    return jax.sharding.Mesh(np.array(devs), ("b",))


def _combine(ws_list: Sequence[WrenchSet], idx: Sequence[jax.Array], torque_scale):
    """Gather one combination's wrench set: concat robots' wrenches, common lambda.

    Args:
        ws_list: per-robot WrenchSets with w (G_i, W_i, 6).
        idx: per-robot scalar grasp index.
    Returns:
        w (sum W_i, 6), mask (sum W_i,).
    """
    ws_g = [ws.w[i] for ws, i in zip(ws_list, idx)]
    masks = [ws.mask[i] for ws, i in zip(ws_list, idx)]
    lams = [jnp.asarray(ws.torque_scale)[i] if jnp.ndim(ws.torque_scale) else jnp.asarray(ws.torque_scale)
            for ws, i in zip(ws_list, idx)]
    if isinstance(torque_scale, str):
        if torque_scale == "combined":
            lam = lams[0]
            for l in lams[1:]:
                lam = jnp.maximum(lam, l)
            targets = [lam] * len(lams)
        else:  # "own"
            targets = lams
    else:
        targets = [jnp.asarray(torque_scale, dtype=ws_g[0].dtype)] * len(lams)
    parts = []
    for w, l_own, l_new in zip(ws_g, lams, targets):
        safe = jnp.where(l_new > 0, l_new, 1.0)
        scale = jnp.where(l_new > 0, l_own / safe, 1.0)
        parts.append(jnp.concatenate([w[:, :3], w[:, 3:] * scale], axis=-1))
    return jnp.concatenate(parts, axis=0), jnp.concatenate(masks, axis=0)


def _check_torque_scale(torque_scale):
    if isinstance(torque_scale, str):
        if torque_scale not in ("combined", "own"):
            raise InputError(f"torque_scale: expected 'combined', 'own' or a positive float, got {torque_scale!r}")
    else:
        try:
            v = float(torque_scale)
        except (TypeError, ValueError):
            raise InputError(f"torque_scale: expected 'combined', 'own' or a positive float, got {torque_scale!r}") from None
        if not (v > 0 and math.isfinite(v)):
            raise InputError(f"torque_scale: expected a positive finite float, got {torque_scale!r}")


def combination_apply(
    kernel: Callable,
    wrench_sets: Sequence[WrenchSet],
    *,
    torque_scale="combined",
    chunk_size: int = 16384,
    shard: bool = True,
):
    """Apply a single-problem ``kernel(w (W, 6), mask (W,)) -> pytree`` to every combination.

    Combinations are the Cartesian product of the robots' grasp axes, evaluated
    in chunks of ``chunk_size`` by one jitted vmapped function (traced once per
    shapes and chunk size) and, when several devices are present, sharded along
    the chunk's batch axis.

    Returns:
        The kernel's output pytree with leading axes ``(G_1, ..., G_N)`` (NumPy).
    """
    ws_list = _as_list(wrench_sets)
    _check_torque_scale(torque_scale)
    if chunk_size < 1:
        raise InputError(f"chunk_size: expected a positive integer, got {chunk_size}")
    grid = tuple(int(ws.w.shape[0]) for ws in ws_list)
    total = int(np.prod(grid))
    if total == 0:
        raise InputError(f"wrench_sets: every robot needs at least one grasp, got grasp counts {grid}")
    mesh = _devices_mesh() if shard else None
    n_dev = 1 if mesh is None else mesh.devices.size
    chunk = min(int(chunk_size), total)
    chunk = int(math.ceil(chunk / n_dev) * n_dev)
    fn = _chunk_fn(kernel, len(ws_list), torque_scale if isinstance(torque_scale, str) else float(torque_scale))
    strides = np.cumprod((grid[1:] + (1,))[::-1])[::-1]
    outs = []
    for start in range(0, total, chunk):
        flat = np.arange(start, start + chunk)
        flat = np.where(flat < total, flat, 0)
        idx = [(flat // int(s)) % g for s, g in zip(strides, grid)]
        idx = np.stack(idx, axis=0).astype(np.int32)
        idx_dev = jnp.asarray(idx)
        if mesh is not None:
            idx_dev = jax.device_put(idx_dev, jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec(None, "b")))
        res = fn(tuple(ws_list), idx_dev)
        n_valid = min(chunk, total - start)
        outs.append(jax.tree_util.tree_map(lambda a: np.asarray(a)[:n_valid], res))
    cat = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, axis=0), *outs)
    return jax.tree_util.tree_map(lambda a: a.reshape(grid + a.shape[1:]), cat)


_CHUNK_CACHE: dict = {}


def _chunk_fn(kernel, n_robots: int, torque_scale):
    key = (kernel, n_robots, torque_scale)
    fn = _CHUNK_CACHE.get(key)
    if fn is None:

        def one(ws_tuple, idx_col):
            w, mask = _combine(ws_tuple, [idx_col[r] for r in range(n_robots)], torque_scale)
            return kernel(w, mask)

        @jax.jit
        def fn(ws_tuple, idx):
            return jax.vmap(lambda col: one(ws_tuple, col), in_axes=1)(idx)

        _CHUNK_CACHE[key] = fn
    return fn

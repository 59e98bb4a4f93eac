"""The dual-simplex chain of :mod:`mrjax.quality._lp` on padded tiles, as one XLA loop or one Pallas GPU kernel.

Why: on a GPU, XLA runs every pivot of :func:`mrjax.quality._lp._chain_step`
as several kernels that each read a lane's tableau from device memory and
write it back (a 7 x 60 float32 tableau is 1.7 kB per lane; 32,768 lanes
per step), and every loop iteration waits for its condition on the host. A
Pallas kernel (Triton on NVIDIA GPUs) runs ``steps`` pivots of a block of
lanes with their tableaus held on chip and touches device memory once per
block of pivots. No library offers a batched exact simplex for JAX (see
:mod:`mrjax.quality._lp`), so this is written by hand.

The formulation is the chain's, pivot for pivot (same pricing, Harris ratio
test, Bland fallback, warm start, dynamic right-hand-side order), written
with the operations a Triton kernel has: no slices, gathers or boolean
reductions on values, only masked sums, min/max/arg-reductions over one
axis, and elementwise selects. The tableau is padded to power-of-two sides
(Triton blocks): ``M1 = 2^a`` rows (``m`` constraint rows, zero rows marked
redundant, the cost row last) and ``C = 2^b`` columns (``n`` structural
columns, masked padding columns, then the ``R_pad = 2^c >= R`` right-hand
sides, the padding ones marked done from the start). Artificial ``i`` is
column index ``n_pad + i`` inside and ``n + i`` in the results, as in
:func:`mrjax.quality._lp.solve_lp_dual_chain`.

The same per-lane step runs under ``jax.vmap`` in an XLA loop (any backend;
the test reference for the kernel) or inside :func:`tile_steps_pallas`
(``interpret=True`` runs the kernel on a CPU, for tests).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import jax_dataclasses as jdc
from jax import lax
from jaxtyping import Array, Float, Int

from mrjax._queue import guard
from mrjax.quality._lp import (
    LP_INFEASIBLE,
    LP_ITERATION_LIMIT,
    LP_NOT_REACHED,
    LP_OPTIMAL,
    DualChainSolution,
    _default_max_iter,
    _standard_form,
    lp_tolerances,
)

__all__ = ["TileStatic", "tile_static", "tile_init", "tile_step", "tile_result", "tile_steps_xla", "tile_steps_pallas"]

_I32 = jnp.int32


def _pow2(x: int) -> int:
    p = 1
    while p < x:
        p *= 2
    return p


class TileStatic(NamedTuple):
    """Static sizes and options of one padded chain."""

    m: int
    n: int
    R: int
    M1: int  # rows of the tile (constraint rows, padding rows, the cost row last)
    C: int  # columns of the tile
    n_pad: int  # structural columns incl. padding; right-hand side k is column n_pad + k
    R_pad: int
    max_iter: int
    degenerate_switch: int
    stop_on_infeasible: bool


def tile_static(m: int, n: int, R: int, max_iter=None, degenerate_switch: int = 8, stop_on_infeasible: bool = False):
    """Tile sizes of a chain with ``A: (m, n)`` and ``R`` right-hand sides."""
    M1 = _pow2(m + 1)
    R_pad = _pow2(R)
    C = _pow2(n + R_pad)
    return TileStatic(m, n, R, M1, C, C - R_pad, R_pad,
                      _default_max_iter(m, n) if max_iter is None else int(max_iter),
                      int(degenerate_switch), bool(stop_on_infeasible))


@jdc.pytree_dataclass
class TileConsts:
    """Per-lane constants (int32 where the chain has bools: kernel operands)."""

    col_mask: Int[Array, "C"]
    pivot: Float[Array, ""]
    feas: Float[Array, ""]
    ratio: Float[Array, ""]
    tol_h: Float[Array, ""]


@jdc.pytree_dataclass
class TileState:
    """Per-lane state of the padded chain."""

    T: Float[Array, "M1 C"]
    basis: Int[Array, "M1"]
    redundant: Int[Array, "M1"]
    k: Int[Array, ""]  # right-hand side being solved; R_pad when the chain is over
    itk: Int[Array, ""]
    it: Int[Array, ""]
    ndeg: Int[Array, ""]
    obj: Float[Array, "R_pad"]
    status: Int[Array, "R_pad"]
    bases: Int[Array, "R_pad M1"]
    done: Int[Array, "C"]  # per column; only right-hand-side columns are read


def tile_init(c, A, B, col_mask, st: TileStatic, active=True):
    """Padded tableau ``[A 0 | B 0]`` over the cost row, the free-artificial basis, empty results (ONE problem)."""
    dtype, c, A, B, col_mask, _ = _standard_form(c, A, B, col_mask, st.max_iter)
    m, n, R, M1, C, n_pad, R_pad = st.m, st.n, st.R, st.M1, st.C, st.n_pad, st.R_pad
    tol = lp_tolerances(A, B, c)
    tol_h = (jnp.finfo(dtype).eps ** 0.7) * jnp.maximum(jnp.max(jnp.abs(c)), 1.0)
    top = jnp.concatenate([A, jnp.zeros((m, n_pad - n), dtype), B, jnp.zeros((m, R_pad - R), dtype)], axis=1)
    cost = jnp.concatenate([c, jnp.zeros((C - n,), dtype)])[None, :]
    T = jnp.concatenate([top, jnp.zeros((M1 - 1 - m, C), dtype), cost], axis=0)
    rows = jnp.arange(M1, dtype=_I32)
    cols = jnp.arange(C, dtype=_I32)
    basis0 = n_pad + rows
    consts = TileConsts(
        col_mask=jnp.concatenate([col_mask, jnp.zeros((C - n,), bool)]).astype(_I32),
        pivot=tol.pivot, feas=tol.feas, ratio=tol.ratio, tol_h=tol_h,
    )
    s0 = TileState(
        T=T,
        basis=basis0,
        redundant=((rows >= m) & (rows < M1 - 1)).astype(_I32),
        k=jnp.where(active, 0, R_pad).astype(_I32),
        itk=_I32(0),
        it=_I32(0),
        ndeg=_I32(0),
        obj=jnp.zeros((R_pad,), dtype),
        status=jnp.full((R_pad,), LP_NOT_REACHED, _I32),
        bases=jnp.broadcast_to(basis0, (R_pad, M1)),
        done=(cols >= n_pad + R).astype(_I32),
    )
    return consts, s0


def _any(x):
    return jnp.max(x.astype(_I32), axis=0) > 0


def _argmax(x):
    if x.dtype == jnp.bool_:
        x = x.astype(_I32)
    return lax.argmax(x, 0, _I32)


def _argmin(x):
    return lax.argmin(x, 0, _I32)


def tile_step(cs: TileConsts, s: TileState, st: TileStatic) -> TileState:
    """One pivot of the padded chain, or the end of the current right-hand side's LP (ONE lane).

    Pivot for pivot :func:`mrjax.quality._lp._chain_step` with ``dynamic_order``
    (see there for the rules); only operations a Triton kernel has.
    """
    M1, C, n_pad, R_pad = st.M1, st.C, st.n_pad, st.R_pad
    cm = M1 - 1
    T = s.T
    dtype = T.dtype
    rowi = lax.iota(_I32, M1)
    coli = lax.iota(_I32, C)
    ri = lax.iota(_I32, R_pad)
    is_row = rowi < cm
    is_rhs = coli >= n_pad
    col_mask = cs.col_mask > 0
    redundant = (s.redundant > 0) & is_row
    basis, k, itk, ndeg = s.basis, s.k, s.itk, s.ndeg
    art = (basis >= n_pad) & is_row
    free = art & ~redundant
    any_free = _any(free)
    zero = jnp.zeros((), dtype)
    # the pending right-hand side closest to feasible at the current basis (T changes only by a pivot, and every
    # finish below happens without one, so both finishes share this sum)
    infeas = jnp.sum(jnp.where(is_row[:, None], jnp.minimum(T, zero), zero), axis=0)  # (C,)

    def next_rhs(done):
        pending = is_rhs & ~done
        j = _argmax(jnp.where(pending, infeas, -jnp.inf))
        return jnp.where(_any(pending), j - n_pad, R_pad).astype(_I32)

    def rhs_col(k):
        return jnp.sum(jnp.where((coli == n_pad + k)[None, :], T, zero), axis=1)  # (M1,)

    def cost_at(T, k):
        return jnp.sum(jnp.where((rowi == cm)[:, None] & (coli == n_pad + k)[None, :], T, zero))

    def row_state(v):
        return is_row & ~art & (v < -cs.feas), _any(redundant & (jnp.abs(v) > cs.feas))

    done = s.done > 0
    neg0, bad0 = row_state(rhs_col(k))
    opt0 = (k < R_pad) & ~any_free & ~_any(neg0) & ~bad0
    here0 = opt0 & (ri == k)
    status0 = jnp.where(here0, LP_OPTIMAL, s.status)
    obj0 = jnp.where(here0, -cost_at(T, k), s.obj)
    bases0 = jnp.where(here0[:, None], basis[None, :], s.bases)
    done0 = done | (opt0 & (coli == n_pad + k))
    k = jnp.where(opt0, next_rhs(done0), k)
    itk = jnp.where(opt0, 0, itk)
    ndeg = jnp.where(opt0, 0, ndeg)
    live = k < R_pad
    v = rhs_col(k)
    neg, bad = row_state(v)
    bland = ndeg >= st.degenerate_switch
    r_free = jnp.where(bland, _argmax(free), _argmax(jnp.where(free, jnp.abs(v), -1.0)))
    rn2 = jnp.sum(jnp.where(col_mask[None, :], T * T, zero), axis=1)
    score = jnp.where(neg, v * v / jnp.maximum(rn2, cs.pivot * cs.pivot), -1.0)
    r_neg = jnp.where(bland, _argmin(jnp.where(neg, basis, jnp.iinfo(jnp.int32).max)), _argmax(score))
    r = jnp.where(any_free, r_free, r_neg)
    has_row = any_free | _any(neg)
    bad_redundant = live & bad
    rowsel = rowi == r
    row = jnp.sum(jnp.where(rowsel[:, None], T, zero), axis=0)  # (C,)
    vr = jnp.sum(jnp.where(rowsel, v, zero))
    pos_ok = col_mask & (row > cs.pivot)
    neg_ok = col_mask & (row < -cs.pivot)
    want_pos = jnp.where(any_free, jnp.where(jnp.abs(vr) <= cs.feas, _any(pos_ok), vr > 0), False)
    elig = jnp.where(want_pos, pos_ok, neg_ok)
    has_col = _any(elig)
    d = jnp.maximum(jnp.sum(jnp.where((rowi == cm)[:, None], T, zero), axis=0), zero)
    absrow = jnp.abs(row)
    safe_row = jnp.where(elig, absrow, 1.0)
    ratio = jnp.where(elig, d / safe_row, jnp.inf)
    theta = jnp.min(ratio)
    theta_h = jnp.min(jnp.where(elig, (d + cs.tol_h) / safe_row, jnp.inf))
    tie = elig & (ratio <= jnp.where(bland, theta + cs.ratio, theta_h))
    j = jnp.where(bland, _argmax(tie), _argmax(jnp.where(tie, absrow, -1.0)))

    optimal_k = live & ~has_row & ~bad_redundant
    newly_redundant = live & has_row & any_free & ~has_col & (jnp.abs(vr) <= cs.feas)
    infeasible_k = bad_redundant | (live & has_row & ~has_col & ~newly_redundant)
    limit_k = live & (itk >= st.max_iter)
    do = live & has_row & has_col & ~bad_redundant & ~limit_k
    colj = jnp.sum(jnp.where((coli == j)[None, :], T, zero), axis=1)  # (M1,)
    p = jnp.sum(jnp.where(rowsel, colj, zero))
    prow = row / jnp.where(p == 0, 1.0, p)
    Tp = jnp.where(rowsel[:, None], prow[None, :], T - colj[:, None] * prow[None, :])
    T = jnp.where(do, Tp, T)
    basis = jnp.where(do & rowsel, j, basis)
    redundant_out = jnp.where(newly_redundant & rowsel, 1, s.redundant)

    finish = optimal_k | infeasible_k | (limit_k & ~optimal_k)
    stat = jnp.where(optimal_k, LP_OPTIMAL, jnp.where(infeasible_k, LP_INFEASIBLE, LP_ITERATION_LIMIT))
    here = finish & (ri == k)
    status = jnp.where(here, stat, status0)
    zk = -cost_at(T, k)
    obj = jnp.where(here, jnp.where(optimal_k, zk, jnp.where(infeasible_k, jnp.inf, 0.0)), obj0)
    bases = jnp.where(here[:, None], basis[None, :], bases0)
    stop = (infeasible_k & st.stop_on_infeasible) | (limit_k & ~optimal_k)
    done = done0 | (finish & (coli == n_pad + k))
    k = jnp.where(stop, R_pad, jnp.where(finish, next_rhs(done), k))
    regular = do & ~any_free
    ndeg = jnp.where(regular, jnp.where(theta <= cs.ratio, ndeg + 1, 0), jnp.where(finish, 0, ndeg))
    itk = jnp.where(finish, 0, itk + do.astype(_I32))
    return TileState(
        T=T, basis=basis.astype(_I32), redundant=redundant_out.astype(_I32), k=k.astype(_I32), itk=itk.astype(_I32),
        it=(s.it + do.astype(_I32)).astype(_I32), ndeg=ndeg.astype(_I32), obj=obj.astype(dtype),
        status=status.astype(_I32), bases=bases.astype(_I32), done=done.astype(_I32),
    )  # fmt: skip


def tile_running(s: TileState, st: TileStatic):
    return s.k < st.R_pad


def tile_result(s: TileState, st: TileStatic) -> DualChainSolution:
    """The unpadded :class:`DualChainSolution` of ONE lane (artificial ``i`` as ``n + i``)."""
    b = s.bases[: st.R, : st.m]
    b = jnp.where(b >= st.n_pad, b - st.n_pad + st.n, b)
    return DualChainSolution(objective=s.obj[: st.R], basis=b, status=s.status[: st.R], iterations=s.it)


def _guarded(cs, s, st):
    return guard(lambda x: tile_step(cs, x, st), lambda x: tile_running(x, st))(s)


def tile_steps_xla(cs: TileConsts, s: TileState, st: TileStatic, steps: int) -> TileState:
    """``steps`` guarded pivots of a batch of lanes (leading axis), as an XLA loop."""
    return lax.fori_loop(0, steps, lambda _, x: jax.vmap(lambda c, y: _guarded(c, y, st))(cs, x), s)


def tile_steps_pallas(cs: TileConsts, s: TileState, st: TileStatic, steps: int, *, lanes: int = 8,
                      num_warps=None, interpret: bool = False) -> TileState:
    """``steps`` guarded pivots of a batch of lanes in one Pallas kernel (Triton on NVIDIA GPUs).

    Each program holds ``lanes`` tableaus on chip for all ``steps`` pivots and
    reads and writes device memory once. ``interpret=True`` runs it on any
    backend (tests). The results equal :func:`tile_steps_xla`'s up to the
    rounding of the compiled arithmetic.
    """
    from jax.experimental import pallas as pl

    S = s.k.shape[0]
    L = int(lanes)
    S_pad = -(-S // L) * L
    if S_pad != S:  # padding lanes: copies of lane 0, not running
        pad = lambda x: jnp.concatenate([x, jnp.broadcast_to(x[:1], (S_pad - S,) + x.shape[1:])])  # noqa: E731
        cs = jax.tree_util.tree_map(pad, cs)
        s = jax.tree_util.tree_map(pad, s)
        s = dataclasses.replace(s, k=s.k.at[S:].set(st.R_pad))
    c_leaves, c_tree = jax.tree_util.tree_flatten(cs)
    s_leaves, s_tree = jax.tree_util.tree_flatten(s)
    n_c, n_s = len(c_leaves), len(s_leaves)

    def spec(x):
        nd = x.ndim
        return pl.BlockSpec((L,) + x.shape[1:], lambda i, nd=nd: (i,) + (0,) * (nd - 1))

    def kernel(*refs):
        c_vals = [r[...] for r in refs[:n_c]]
        s_vals = [r[...] for r in refs[n_c:n_c + n_s]]
        c = jax.tree_util.tree_unflatten(c_tree, c_vals)
        x = jax.tree_util.tree_unflatten(s_tree, s_vals)
        x = lax.fori_loop(0, steps, lambda _, y: jax.vmap(lambda a, b: _guarded(a, b, st))(c, y), x)
        for r, v in zip(refs[n_c + n_s:], jax.tree_util.tree_leaves(x)):
            r[...] = v

    kw = {}
    if not interpret:  # the Triton backend, named (a pallas_call on a GPU may default to Mosaic GPU)
        from jax.experimental.pallas import triton as plgpu

        params = getattr(plgpu, "CompilerParams", None) or getattr(plgpu, "TritonCompilerParams")  # jax < 0.7: the latter
        kw["compiler_params"] = params(num_warps=None if num_warps is None else int(num_warps), num_stages=1)
    out = pl.pallas_call(
        kernel,
        out_shape=[jax.ShapeDtypeStruct(x.shape, x.dtype) for x in s_leaves],
        grid=(S_pad // L,),
        in_specs=[spec(x) for x in c_leaves + s_leaves],
        out_specs=[spec(x) for x in s_leaves],
        input_output_aliases={n_c + i: i for i in range(n_s)},
        interpret=interpret,
        name="mrjax_dual_chain_tile",
        **kw,
    )(*c_leaves, *s_leaves)
    out = jax.tree_util.tree_unflatten(s_tree, out)
    if S_pad != S:
        out = jax.tree_util.tree_map(lambda x: x[:S], out)
    return out

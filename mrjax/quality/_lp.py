"""Batched dense simplex for small linear programs, in pure JAX.

Standard form, one problem::

    min  c^T x   s.t.  A x = b,  x >= 0,        A: (m, n), m <= ~8, n <= ~200

with an optional column mask (masked columns are fixed at 0). The kernel is
written for ONE problem and lifted with :func:`jax.vmap` (see
:func:`solve_lp_batch`); it uses fixed-shape ``lax.while_loop`` iterations, one
pivot per iteration, so a vmapped batch runs in lock step on CPU or GPU.

Why hand-written: the LP solvers available to JAX either solve one problem at
a time on the host (scipy/HiGHS), or are first-order / interior-point methods
(jaxopt's OSQP/BoxOSQP, mpax's PDLP) that return an approximate interior
point with a residual tolerance, not an exact vertex and its basis. The
Q-distance (Ch. 3.3.2) needs exact objective values (tested to 1e-9 against
HiGHS) and the optimal basis (its derivative is obtained from the basis,
:func:`objective_from_basis`), for millions of tiny LPs at once on a GPU.

Algorithm: two-phase tableau simplex.

* Phase 1: rows are sign-flipped so that ``b >= 0`` and one artificial
  variable per row gives the initial basis; the sum of artificials is
  minimised. A positive optimum (above a dtype tolerance) proves
  infeasibility.
* Phase 2 minimises ``c^T x`` from that basis; artificial columns never
  enter. Artificials still basic (at zero level) leave on any non-zero entry
  of an entering column (ratio 0), so they never become positive; one that
  never leaves sits in a linearly dependent (redundant) row. Both phases run
  in one ``while_loop`` with the phase as per-problem state.
* Pricing: Dantzig's most negative reduced cost; after ``degenerate_switch``
  consecutive degenerate pivots the rule switches to Bland's smallest-index
  rule (entering and leaving) until a non-degenerate pivot happens. Cycling
  can only occur within a run of degenerate pivots and Bland's rule cannot
  cycle, so the method terminates (the objective strictly decreases at every
  non-degenerate pivot, so no basis repeats across runs).
* Ratio test: among rows with a pivot entry above the pivot tolerance and a
  minimal ratio (within a tolerance), the largest pivot entry is chosen
  (Bland mode: the smallest basic index), for numerical stability.

Tolerances follow the dtype (``jnp.finfo``) and the problem's scale.
"""

from __future__ import annotations

import functools
from typing import Optional

import jax
import jax.numpy as jnp
import jax_dataclasses as jdc
from jax import lax
from jaxtyping import Array, Bool, Float, Int

from mrjax._precision import full_precision

__all__ = [
    "LP_OPTIMAL",
    "LP_INFEASIBLE",
    "LP_UNBOUNDED",
    "LP_ITERATION_LIMIT",
    "LPSolution",
    "LPTolerances",
    "lp_tolerances",
    "solve_lp",
    "solve_lp_batch",
    "objective_from_basis",
]

LP_OPTIMAL = 0
LP_INFEASIBLE = 1
LP_UNBOUNDED = 2
LP_ITERATION_LIMIT = 3


@jdc.pytree_dataclass
class LPSolution:
    """Result of :func:`solve_lp` (batched with leading axes under vmap).

    Attributes:
        x: ``(n,)`` primal solution (0 on masked columns; meaningful when optimal).
        objective: ``()`` ``c^T x`` (``+inf`` when infeasible, ``-inf`` when unbounded).
        basis: ``(m,)`` int32 basic column per row; ``n + i`` denotes the
            artificial variable of row ``i`` (at zero level: in redundant rows,
            or at a degenerate optimum; or phase 1 did not finish).
        status: ``()`` int32, one of ``LP_OPTIMAL`` (0), ``LP_INFEASIBLE`` (1),
            ``LP_UNBOUNDED`` (2), ``LP_ITERATION_LIMIT`` (3).
        iterations: ``()`` int32 number of pivots (both phases).
        row_sign: ``(m,)`` +-1, the sign applied to each row so that ``b >= 0``
            (the artificial column of row ``i`` is ``row_sign[i] * e_i`` in the
            original coordinates); used by :func:`objective_from_basis`.
    """

    x: Float[Array, "*batch n"]
    objective: Float[Array, "*batch"]
    basis: Int[Array, "*batch m"]
    status: Int[Array, "*batch"]
    iterations: Int[Array, "*batch"]
    row_sign: Float[Array, "*batch m"]


@jdc.pytree_dataclass
class LPTolerances:
    """Absolute tolerances of one solve (derived by :func:`lp_tolerances`)."""

    pivot: Float[Array, ""]  # smallest admissible pivot entry
    cost: Float[Array, ""]  # reduced cost must be below -cost to enter
    feas: Float[Array, ""]  # phase-1 optimum above this proves infeasibility
    ratio: Float[Array, ""]  # ratios within this are ties / degenerate


def lp_tolerances(A, b, c) -> LPTolerances:
    """Tolerances from the dtype's machine epsilon and the problem's scale.

    float64: pivot ~1e-11, reduced cost ~2e-12, feasibility ~1.5e-8 (relative);
    float32: pivot ~1.4e-5, reduced cost ~6e-6, feasibility ~3.5e-4 (relative).
    """
    eps = jnp.finfo(A.dtype).eps
    sa = jnp.maximum(jnp.max(jnp.abs(A)), 1.0)
    sb = jnp.maximum(jnp.max(jnp.abs(b)), 1.0)
    sc = jnp.maximum(jnp.max(jnp.abs(c)), 1.0)
    return LPTolerances(
        pivot=(eps**0.7) * sa,
        cost=(eps**0.75) * sc * sa,
        feas=(eps**0.5) * sb * sa,
        ratio=(eps**0.75) * sb,
    )


def _pivot(T, r, j):
    """Gauss-Jordan pivot of tableau ``T`` on entry (r, j), safe at a zero pivot."""
    col = T[:, j]
    p = col[r]
    prow = T[r] / jnp.where(p == 0, 1.0, p)
    T = T - col[:, None] * prow[None, :]
    return jnp.where((jnp.arange(T.shape[0]) == r)[:, None], prow[None, :], T)


def _choose_entering(d, eligible, tol_cost, bland):
    """Entering column: most negative reduced cost, or the first negative (Bland)."""
    cand = eligible & (d < -tol_cost)
    has = jnp.any(cand)
    j_dantzig = jnp.argmin(jnp.where(cand, d, jnp.inf))
    j_bland = jnp.argmax(cand)  # first True
    j = jnp.where(bland, j_bland, j_dantzig)
    return has, j


def _simplex(T, basis, col_mask, n, tol, max_iter, degenerate_switch):
    """Both phases in ONE ``while_loop`` (one pivot per iteration; phase is per-problem state).

    Phase 1 (``phase == 1``) minimises the artificial row ``m + 1``. A phase-1
    candidate column without an admissible pivot entry is a tolerance artefact
    (the phase-1 objective is bounded below); it is banned until the next
    pivot. When phase 1 is optimal and feasible, phase 2 minimises row ``m``.
    Artificials still basic then sit at zero level; the phase-2 ratio test
    lets such a row leave (ratio 0) on any non-zero entry of the entering
    column, so they never become positive and leave the basis as soon as
    possible (a row where none ever leaves is redundant). One loop keeps the
    compiled program small, and under ``vmap`` every problem moves on to
    phase 2 as soon as it is ready.

    Returns (T, basis, status, iterations).
    """
    m = basis.shape[0]
    n_cols = T.shape[1] - 1
    eligible = jnp.concatenate([col_mask, jnp.zeros((m,), bool)])
    big = jnp.iinfo(jnp.int32).max

    def cond(s):
        return s[3] < 0

    def body(s):
        T, basis, phase, status, it, ndeg, banned = s
        phase1 = phase == 1
        bland = ndeg >= degenerate_switch
        d = jnp.where(phase1, T[m + 1, :-1], T[m, :-1])
        has_in, j = _choose_entering(d, eligible & ~banned, tol.cost, bland)
        col = T[:m, j]
        rhs = T[:m, -1]
        # ratio test; in phase 2 a basic artificial (zero level) leaves on any non-zero entry
        art = (basis >= n) & ~phase1
        ok = (col > tol.pivot) | (art & (jnp.abs(col) > tol.pivot))
        ratio = jnp.where(art, 0.0, jnp.maximum(rhs, 0.0) / jnp.where(ok, col, 1.0))
        ratio = jnp.where(ok, ratio, jnp.inf)
        theta = jnp.min(ratio)
        tie = ok & (ratio <= theta + tol.ratio)
        r = jnp.where(bland, jnp.argmin(jnp.where(tie, basis, big)), jnp.argmax(jnp.where(tie, jnp.abs(col), -jnp.inf)))
        has_out = jnp.any(ok)

        p1_done = phase1 & ~has_in
        infeas = p1_done & (-T[m + 1, -1] > tol.feas)
        to_phase2 = p1_done & ~infeas
        spurious = phase1 & has_in & ~has_out
        do = has_in & has_out & (it < max_iter)
        T = jnp.where(do, _pivot(T, r, j), T)
        basis = jnp.where(do & (jnp.arange(m) == r), j.astype(basis.dtype), basis)
        banned = jnp.where(do | to_phase2, False, banned | (spurious & (jnp.arange(n_cols) == j)))
        status = jnp.where(
            infeas,
            LP_INFEASIBLE,
            jnp.where(
                ~phase1 & ~has_in,
                LP_OPTIMAL,
                jnp.where(
                    ~phase1 & has_in & ~has_out,
                    LP_UNBOUNDED,
                    jnp.where(it >= max_iter, LP_ITERATION_LIMIT, -1),
                ),
            ),
        ).astype(jnp.int32)
        degenerate = theta <= tol.ratio
        ndeg = jnp.where(do, jnp.where(degenerate, ndeg + 1, 0), jnp.where(to_phase2, 0, ndeg))
        phase = jnp.where(to_phase2, 2, phase)
        it = it + (do | spurious).astype(jnp.int32)
        return T, basis, phase, status, it, ndeg, banned

    s0 = (T, basis, jnp.int32(1), jnp.int32(-1), jnp.int32(0), jnp.int32(0), jnp.zeros((n_cols,), bool))
    T, basis, _, status, it, _, _ = lax.while_loop(cond, body, s0)
    return T, basis, status, it


@full_precision
def solve_lp(
    c: Float[Array, "n"],
    A: Float[Array, "m n"],
    b: Float[Array, "m"],
    col_mask: Optional[Bool[Array, "n"]] = None,
    *,
    max_iter: Optional[int] = None,
    degenerate_switch: int = 8,
) -> LPSolution:
    """Solve ``min c^T x s.t. A x = b, x >= 0`` exactly (one problem; vmap to batch).

    Args:
        c: ``(n,)`` costs.
        A: ``(m, n)`` equality constraint matrix.
        b: ``(m,)`` right-hand side (any sign).
        col_mask: optional ``(n,)`` bool; False columns are absent (x_j = 0).
        max_iter: static cap on the total number of pivots (default
            ``max(64, 6 * (m + n))``).
        degenerate_switch: static; consecutive degenerate pivots after which
            Bland's rule replaces Dantzig's until progress resumes.

    Returns:
        :class:`LPSolution` with the optimal vertex, objective, basis and status.

    >>> import jax.numpy as jnp
    >>> sol = solve_lp(jnp.array([1., 2., 0.]), jnp.array([[1., 1., -1.]]), jnp.array([2.]))
    >>> float(sol.objective), int(sol.status)
    (2.0, 0)
    """
    dtype = jnp.result_type(c.dtype, A.dtype, b.dtype)
    if not jnp.issubdtype(dtype, jnp.floating):
        dtype = jnp.result_type(float)
    c = c.astype(dtype)
    A = A.astype(dtype)
    b = b.astype(dtype)
    m, n = A.shape
    if max_iter is None:
        max_iter = max(64, 6 * (m + n))
    if col_mask is None:
        col_mask = jnp.ones((n,), dtype=bool)
    A = jnp.where(col_mask[None, :], A, 0.0)
    c = jnp.where(col_mask, c, 0.0)
    tol = lp_tolerances(A, b, c)

    sign = jnp.where(b < 0, -1.0, 1.0).astype(dtype)
    As = A * sign[:, None]
    bs = b * sign
    # Tableau: m constraint rows, phase-2 cost row (m), phase-1 cost row (m+1).
    top = jnp.concatenate([As, jnp.eye(m, dtype=dtype), bs[:, None]], axis=1)
    row2 = jnp.concatenate([c, jnp.zeros((m + 1,), dtype)])[None, :]
    row1 = jnp.concatenate([-jnp.sum(As, axis=0), jnp.zeros((m,), dtype), -jnp.sum(bs, keepdims=True)])[None, :]
    T = jnp.concatenate([top, row2, row1], axis=0)
    basis = jnp.arange(n, n + m, dtype=jnp.int32)
    T, basis, status, iterations = _simplex(T, basis, col_mask, n, tol, max_iter, degenerate_switch)

    xb = jnp.maximum(T[:m, -1], 0.0)
    x = jnp.zeros((n + m,), dtype).at[basis].set(xb)[:n]
    obj = jnp.dot(c, x)
    obj = jnp.where(status == LP_INFEASIBLE, jnp.inf, jnp.where(status == LP_UNBOUNDED, -jnp.inf, obj))
    return LPSolution(x=x, objective=obj, basis=basis, status=status, iterations=iterations, row_sign=sign)


@functools.partial(jax.jit, static_argnames=("max_iter", "degenerate_switch"))
def solve_lp_batch(c, A, b, col_mask=None, *, max_iter: Optional[int] = None, degenerate_switch: int = 8) -> LPSolution:
    """:func:`solve_lp` over leading batch axes (``c (..., n)``, ``A (..., m, n)``, ``b (..., m)``).

    Batch axes broadcast against each other; the single-problem kernel is
    lifted with :func:`jax.vmap` over the flattened batch (jitted).

    >>> import jax.numpy as jnp
    >>> sol = solve_lp_batch(jnp.ones((4, 2)), jnp.ones((4, 1, 2)), jnp.arange(4.)[:, None])
    >>> sol.objective.tolist()
    [0.0, 1.0, 2.0, 3.0]
    """
    c = jnp.asarray(c)
    A = jnp.asarray(A)
    b = jnp.asarray(b)
    m, n = A.shape[-2:]
    if col_mask is None:
        col_mask = jnp.ones((n,), dtype=bool)
    col_mask = jnp.asarray(col_mask)
    batch = jnp.broadcast_shapes(c.shape[:-1], A.shape[:-2], b.shape[:-1], col_mask.shape[:-1])
    c = jnp.broadcast_to(c, batch + (n,)).reshape((-1, n))
    A = jnp.broadcast_to(A, batch + (m, n)).reshape((-1, m, n))
    b = jnp.broadcast_to(b, batch + (m,)).reshape((-1, m))
    col_mask = jnp.broadcast_to(col_mask, batch + (n,)).reshape((-1, n))
    f = jax.vmap(lambda c_, A_, b_, k_: solve_lp(c_, A_, b_, k_, max_iter=max_iter, degenerate_switch=degenerate_switch))
    sol = f(c, A, b, col_mask)
    return jax.tree_util.tree_map(lambda a: a.reshape(batch + a.shape[1:]), sol)


@full_precision
def objective_from_basis(c, A, b, basis, row_sign):
    """Differentiable optimal objective ``c_B^T B^{-1} b`` from an optimal basis (one problem).

    Solve the LP under ``stop_gradient`` with :func:`solve_lp`, then call this
    with the live (differentiable) ``c, A, b``: the basis is locally constant
    at a non-degenerate optimum, so this gives the exact derivative of the
    optimal value there (and a valid one-sided derivative at degenerate
    points). Artificial basis entries (``>= n``, redundant rows) use the unit
    column ``row_sign[i] e_i`` with cost 0, which keeps ``B`` non-singular.

    Returns:
        ``(objective, x_B)`` with ``x_B`` of shape ``(m,)``.
    """
    m, n = A.shape
    A_ext = jnp.concatenate([A, jnp.diag(row_sign).astype(A.dtype)], axis=1)
    c_ext = jnp.concatenate([c, jnp.zeros((m,), c.dtype)])
    B = A_ext[:, basis]
    xb = jnp.linalg.solve(B, b)
    return jnp.dot(c_ext[basis], xb), xb

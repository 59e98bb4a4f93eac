"""The nine grasp coordination approaches of Ch. 4.3 for N >= 2 robots, as one kernel.

Hand-written: the approaches are the dissertation's own decision rules; no library has them.

Robots grasp in the order R_1, ..., R_N (``permute_robots`` changes it). Every approach
is a *score* each robot gives to its own hypotheses plus one shared execution rule:

Execution rule (all approaches). Robot k takes the best-scoring hypothesis x among those
that can physically be executed next to the grasps a_1..a_{k-1} already executed, i.e.
for which some completion (a_1..a_{k-1}, x, x_{k+1}..x_N) is ``feasible`` (valid (3.21)
and free of hand–hand collisions). So no approach ever returns a colliding or invalid
combination; by induction a feasible combination is found whenever one exists, and
``ok`` is False (choices -1) only when the table has none. Ties: lowest index.
This rule is mrjax's (the robot's motion planner sees the hands already in place); the
dissertation's (4.3)-(4.19) maximise over the robot's own model alone. ``execution=
"own_model"`` runs them that way: each decentralized robot excludes only what its own
model ``own_feasible`` says it cannot execute next to its models ẑ of the earlier grasps,
and a combination that then collides or is invalid is executed and scores 0 (``ok`` False).

Scores of robot k (0-based position k; ẑ_1..ẑ_{k-1} ∈ G_k are its models of the earlier
grasps, all own-embodiment tables are robot k's):

- CZ (4.1)-(4.2): argmax of the true table over feasible combinations (central planner).
- DIB (4.3)-(4.4): Q_Rk(x).
- DI (4.5)-(4.6): k = 1: Q_R1(x); k > 1: Q_Rk(ẑ_1..ẑ_{k-1}, x), the own-embodiment quality
  of the grasps executed so far plus x (for N = 2 exactly (4.6)).
- DA (4.8)-(4.9): mean over all completions c ∈ G_k^{N-k} of Q_Rk(ẑ, x, c) — the uniform
  expectation over all robots that have not yet grasped (for the last robot: Q_Rk(ẑ, x)).
- DE (4.10)-(4.11): Σ_j PS(1−PS)^{j−1} Q_Rk(ẑ, x, w_j), w_j the completions sorted by
  decreasing own quality (the remaining robots take the best executable completion, each
  candidate executable with probability PS). The weights are divided by their sum
  1−(1−PS)^M (M completions, the same for every x), which leaves the argmax unchanged and
  makes PS = 0 exactly DA and PS = 1 exactly max_c. The sorted completions are part of
  the tables (``CoordinationTables.own_sorted``, sorted once when the tables are built:
  they depend on the table alone), so the decision sums every term, exactly, for every PS.

Decentralized (D*): ẑ_j = the observer's nearest own hypothesis to its noisy observation
of robot j's executed palm pose (see ``_observe``).

Strictly decentralized (SD*, (4.12)-(4.19)): nothing is observed; roles are the grasp
order (R_1 leader, then followers by priority). Robot k predicts ẑ_1..ẑ_{k-1} by running
the decentralized protocol of the same approach in its *own* world — every robot has its
embodiment and hypotheses, observations are exact, and executability is its own model
``own_feasible`` — and then scores like the D-approach with that ẑ. It prefers hypotheses
its own model can execute next to ẑ (for SDIB this is the pruning G_2 − {ŜDIB21} of
(4.13)), among those that are physically executable. Thus SDIB follower = best own grasp
except its own best (4.13); SDI = best reply to its own best (4.15); SDA = best reply to
its own DA-leader choice (4.17); SDE = best reply to its own DE-leader choice (4.19).
With identical embodiments and exact observation SD* and D* coincide (Ch. 5.2.9).

Batch convention: the kernel is written for one problem; ``plan_batch`` lifts it with
``jax.vmap`` over a leading axis of the tables, PS and the observation errors.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Optional

import jax
import jax.numpy as jnp
import jax_dataclasses as jdc
import numpy as np

from mrjax._errors import InputError
from mrjax.coordination._observe import (
    ObservationNoise,
    nearest_hypothesis,
    observe_pose,
    sample_observation_noise,
)
from mrjax.coordination._tables import CoordinationTables
from mrjax._precision import full_precision

APPROACHES = ("CZ", "DIB", "DI", "DA", "DE", "SDIB", "SDI", "SDA", "SDE")
_SCORES = ("IB", "I", "A", "E")

# Incremented each time the decision kernels are traced (tests check one trace per shape).
TRACE_COUNT = {"plan": 0}


@jdc.pytree_dataclass
class Plans:
    """Decisions of several approaches on one table (or a batch of them).

    Attributes:
        choice: ``(..., A, N)`` int32 chosen hypothesis index per approach and robot (-1: none).
        quality: ``(..., A)`` achieved TRUE cooperative quality Q_R1..RN(choice) (0 if none).
        percent: ``(..., A)`` 100 · quality / CZ optimum (0 when the optimum is <= 0).
        ok: ``(..., A)`` bool, a feasible combination was chosen (executable: valid and free of collisions).
        names: approach names, in order.
    """

    choice: jax.Array
    quality: jax.Array
    percent: jax.Array
    ok: jax.Array
    names: jdc.Static[tuple] = APPROACHES

    def as_dict(self) -> dict:
        """``{name: {"choice": [...], "quality": q, "percent": p, "ok": b}}`` (unbatched plans)."""
        c, q, p, o = (np.asarray(a) for a in (self.choice, self.quality, self.percent, self.ok))
        if c.ndim != 2:
            raise InputError(f"as_dict: expected unbatched plans (choice of shape (A, N)), got {c.shape}")
        return {
            n: {"choice": c[i].tolist(), "quality": float(q[i]), "percent": float(p[i]), "ok": bool(o[i])}
            for i, n in enumerate(self.names)
        }


# ----------------------------------------------------------------------------- helpers


def _masked_argmax(score, mask):
    """First index of the max of ``score`` over ``mask``; (-1, False) when mask is empty."""
    neg = jnp.array(-jnp.inf, dtype=score.dtype)
    s = jnp.where(mask, score, neg)
    i = jnp.argmax(s).astype(jnp.int32)
    any_ = jnp.any(mask)
    return jnp.where(any_, i, -1), any_


def _completion_mask(mask_nd, prefix):
    """(G_k,) bool: ``mask_nd[prefix..., x, ...]`` holds for some completion."""
    sub = mask_nd[tuple(jnp.maximum(p, 0) for p in prefix)] if prefix else mask_nd
    if sub.ndim > 1:
        sub = jnp.any(sub.reshape(sub.shape[0], -1), axis=1)
    return sub


def de_weights(m: int, ps, dtype):
    """Normalised (4.10) weights PS(1−PS)^{j−1} / (1 − (1−PS)^M), j = 1..M; uniform at PS = 0."""
    ps = jnp.asarray(ps, dtype=dtype)
    j = jnp.arange(m, dtype=dtype)
    l1p = jnp.log1p(-jnp.minimum(ps, 1.0))  # -inf at PS = 1
    pos = ps > 0
    safe_l1p = jnp.where(ps < 1, l1p, 0.0)
    # (1-PS)^j, exact 0^0 = 1 at PS = 1.
    powj = jnp.where(ps < 1, jnp.exp(j * safe_l1p), (j == 0).astype(dtype))
    total = jnp.where(ps < 1, -jnp.expm1(m * safe_l1p), 1.0)
    w = jnp.where(pos, ps * powj / jnp.where(pos, total, 1.0), 1.0 / m)
    return w


def _scores(kind: str, single, own, prefix, ps, own_sorted=()):
    """Score of every own hypothesis of a robot at grasp position len(prefix).

    ``own`` is the robot's tuple of own tables of orders 2..N; ``prefix`` the modelled
    earlier grasps (indices into the robot's own set); ``own_sorted`` the robot's sorted
    completions per position (empty: sort here).
    """
    n = len(own) + 1
    k = len(prefix)
    pre = tuple(jnp.maximum(p, 0) for p in prefix)
    if kind == "IB" or (kind == "I" and k == 0):
        return single
    if kind == "I":
        return own[k - 1][pre]  # own table of order k + 1, (4.6)
    full = own[n - 2][pre] if pre else own[n - 2]  # (G,)*(N-k)
    if full.ndim == 1:
        return full  # last robot: best reply Q_Rk(ẑ, x), (4.9)/(4.11)
    rows = full.reshape(full.shape[0], -1)
    if kind == "A":
        return jnp.mean(rows, axis=1)  # (4.8)
    if own_sorted:
        srt = own_sorted[k][pre] if pre else own_sorted[k]  # decreasing: Q(x, w_1) >= Q(x, w_2) >= ...
    else:
        srt = -jnp.sort(-rows, axis=1)
    return srt @ de_weights(rows.shape[1], ps, rows.dtype)  # (4.10)


# ----------------------------------------------------------------------------- the kernel


@full_precision
def _plan_one(tables: CoordinationTables, ps, obs_error, rot_weight, approaches: tuple,
              execution: str = "physical"):
    """All requested approaches on one problem (unbatched). Returns Plans fields.

    ``execution`` (static): ``"physical"``, the execution rule of the module docstring; ``"own_model"``,
    each robot of a decentralized approach restricts its choice only by its *own* model of executability
    (``own_feasible`` next to its models ẑ of the earlier grasps; any hypothesis when that model leaves none),
    as (4.3)-(4.19) read literally: the combination executed may then collide or be invalid, and it scores 0
    with ``ok`` False (its choice is kept). CZ, the central planner, is the same under both.
    """
    TRACE_COUNT["plan"] += 1
    n = tables.n_robots
    dtype = tables.true.dtype
    feas = tables.feasible
    literal = execution == "own_model"

    # Leader scores of every robot on its own tables (reused by D and SD protocols).
    leader = {}

    def _sorted(r):
        return tables.own_sorted[r] if tables.own_sorted else ()

    def lead(kind, r):
        if (kind, r) not in leader:
            leader[(kind, r)] = _scores(kind, tables.single[r], tables.own[r], (), ps, _sorted(r))
        return leader[(kind, r)]

    def robot_scores(kind, r, prefix):
        return lead(kind, r) if not prefix else _scores(kind, tables.single[r], tables.own[r], prefix, ps, _sorted(r))

    results = []
    for name in approaches:
        if name == "CZ":  # (4.1)-(4.2): first maximum in C order, found axis by axis
            sub = jnp.where(feas, tables.true, -jnp.inf)
            any_ = jnp.any(feas)
            idx = []
            for _ in range(n):
                best = jnp.max(sub.reshape(sub.shape[0], -1), axis=1) if sub.ndim > 1 else sub
                i = jnp.argmax(best).astype(jnp.int32)
                idx.append(i)
                sub = sub[i]
            idx = jnp.stack(idx)
            results.append((jnp.where(any_, idx, -1), any_))
            continue
        kind = name[-2:] if name.endswith("IB") else name[-1]
        strict = name.startswith("SD")
        actual, ok = [], jnp.array(True)
        for k in range(n):
            own_full = tables.own_feasible[k][n - 2]
            if not strict:
                # (4.6): each earlier grasp observed with noise, modelled by the nearest own hypothesis.
                zhat = []
                for j in range(k):
                    pose_j = tables.poses[j][jnp.maximum(actual[j], 0)]
                    zhat.append(nearest_hypothesis(tables.poses[k], observe_pose(pose_j, obs_error[k, j]), rot_weight))
            else:
                # Self-simulation in the own world: predecessors follow the same rule on own tables.
                zhat = []
                for j in range(k):
                    s = robot_scores(kind, k, zhat)
                    zj, _ = _masked_argmax(s, _completion_mask(own_full, zhat))
                    zhat.append(zj)
            if literal:  # the robot's own model of what it can execute next to ẑ, nothing else
                own_ok = _completion_mask(own_full, zhat)
                mask = jnp.where(jnp.any(own_ok), own_ok, jnp.ones_like(own_ok))
            elif not strict:
                mask = _completion_mask(feas, actual)
            else:
                true_ok = _completion_mask(feas, actual)
                if k > 0:
                    own_ok = _completion_mask(own_full, zhat)
                    both = own_ok & true_ok
                    mask = jnp.where(jnp.any(both), both, true_ok)
                else:
                    mask = true_ok
            s = robot_scores(kind, k, zhat)
            a, any_ = _masked_argmax(s, mask)
            actual.append(a)
            ok = ok & any_
        idx = jnp.stack(actual)
        executed = ok
        if literal:  # executed as chosen: a colliding or invalid combination is a failed grasp
            ok = ok & feas[tuple(jnp.maximum(i, 0) for i in actual)]
        results.append((jnp.where(executed, idx, -1), ok))

    choice = jnp.stack([r[0] for r in results])
    ok = jnp.stack([r[1] for r in results])
    q = tables.true[tuple(jnp.maximum(choice[:, r], 0) for r in range(n))]
    q = jnp.where(ok, q, jnp.zeros((), dtype))
    cz_feas = jnp.where(feas, tables.true, -jnp.inf)
    opt = jnp.max(cz_feas)
    pct = jnp.where(opt > 0, q / jnp.where(opt > 0, opt, 1.0) * 100.0, jnp.zeros((), dtype))
    return choice, q, pct, ok


def _check_approaches(approaches) -> tuple:
    if isinstance(approaches, str):
        approaches = (approaches,)
    out = tuple(str(a).upper() for a in approaches)
    for a in out:
        if a not in APPROACHES:
            raise InputError(f"approach: expected one of {', '.join(APPROACHES)}, got {a!r}")
    if not out:
        raise InputError("approaches: expected at least one approach name")
    return out


def _check_tables(tables) -> CoordinationTables:
    """Validate and drop the static labels, so one compiled kernel serves every table of a shape."""
    if not isinstance(tables, CoordinationTables):
        raise InputError(
            f"tables: expected CoordinationTables (tables_from_arrays / quality_tables), got {type(tables).__name__}"
        )
    return dataclasses.replace(tables, names=(), metric="", source="")


def _check_ps(ps) -> None:
    a = np.asarray(ps)
    if not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a > 1):
        raise InputError(f"ps: expected a probability of success in [0, 1], got {ps}")


EXECUTIONS = ("physical", "own_model")


@functools.partial(jax.jit, static_argnames=("execution",))
def _kernel_all(tables, ps, obs_error, rot_weight, execution="physical"):
    return _plan_one(tables, ps, obs_error, rot_weight, APPROACHES, execution)


_kernel_some = jax.jit(_plan_one, static_argnames=("approaches", "execution"))


def _check_execution(execution) -> str:
    if execution not in EXECUTIONS:
        raise InputError(f"execution: expected one of {EXECUTIONS}, got {execution!r}")
    return execution


def _errors(tables, noise, key):
    n = tables.n_robots
    dtype = tables.true.dtype
    if noise is None:
        noise = ObservationNoise()
    if key is None:
        if noise.sigma_pos != 0 or noise.sigma_rot != 0:
            raise InputError("key: a PRNG key is required when the observation noise is non-zero")
        return jnp.zeros((n, n, 6), dtype=dtype), noise
    return sample_observation_noise(key, n, noise, dtype=dtype), noise


def plan(approach: str, tables: CoordinationTables, *, ps: float = 0.5, noise: Optional[ObservationNoise] = None,
         key=None, execution: str = "physical"):
    """Hypothesis index chosen for every robot by one approach (Ch. 4.3).

    Args:
        approach: one of ``CZ, DIB, DI, DA, DE, SDIB, SDI, SDA, SDE``.
        tables: :class:`CoordinationTables` (unbatched).
        ps: probability of success PS of (4.10) (DE, SDE); 0.5 as in the dissertation.
        noise: observation model of the sequential protocol (default: exact).
        key: PRNG key for the observation noise (needed when it is non-zero).
        execution: ``"physical"`` (default): a robot chooses only among hypotheses that can physically be
            executed next to the grasps already executed, so no approach returns a colliding or invalid
            combination; ``"own_model"``: decentralized robots know only their own model of executability, as
            (4.3)-(4.19) read literally, and the combination they execute may collide or be invalid.

    Returns:
        ``(N,)`` int32 chosen hypothesis per robot, -1 if no feasible combination exists (``"physical"``) or
        no choice was made.

    >>> import numpy as np
    >>> from mrjax.coordination import tables_from_arrays
    >>> q = np.array([0.3, 0.9, 0.5]); pair = np.add.outer(q, q)
    >>> t = tables_from_arrays([q, q], [pair, pair], pair)
    >>> plan("CZ", t).tolist()
    [1, 2]
    """
    tables = _check_tables(tables)
    _check_ps(ps)
    names = _check_approaches(approach)
    if len(names) != 1:
        raise InputError(f"approach: expected one approach name, got {approach!r}")
    execution = _check_execution(execution)
    err, noise = _errors(tables, noise, key)
    dtype = tables.true.dtype
    choice, *_ = _kernel_some(
        tables, jnp.asarray(ps, dtype), err, noise.rot_weight, approaches=names, execution=execution
    )
    return choice[0]


def plan_all(tables: CoordinationTables, *, ps: float = 0.5, noise: Optional[ObservationNoise] = None,
             key=None, execution: str = "physical") -> Plans:
    """All nine approaches on one table in one jitted kernel, with achieved true quality.

    Args:
        tables: :class:`CoordinationTables` (unbatched).
        ps: probability of success PS of (4.10).
        noise: observation model (default exact observation).
        key: PRNG key for the observation noise.
        execution: ``"physical"`` or ``"own_model"`` (see :func:`plan`); under ``"own_model"`` a
            colliding or invalid choice has quality 0 and ``ok`` False.

    Returns:
        :class:`Plans` with ``choice (9, N)``, ``quality (9,)`` (true Q_R1..RN of the
        choice), ``percent (9,)`` of the CZ optimum (4.1), ``ok (9,)``.

    >>> import numpy as np
    >>> from mrjax.coordination import tables_from_arrays
    >>> q = np.array([0.3, 0.9, 0.5]); pair = np.add.outer(q, q)
    >>> p = plan_all(tables_from_arrays([q, q], [pair, pair], pair))
    >>> p.as_dict()["CZ"]["percent"]
    100.0
    """
    tables = _check_tables(tables)
    _check_ps(ps)
    execution = _check_execution(execution)
    err, noise = _errors(tables, noise, key)
    dtype = tables.true.dtype
    choice, q, pct, ok = _kernel_all(tables, jnp.asarray(ps, dtype), err, noise.rot_weight, execution=execution)
    return Plans(choice=choice, quality=q, percent=pct, ok=ok)


@functools.partial(jax.jit, static_argnames=("execution",))
def plan_batch_kernel(tables, ps, obs_error, rot_weight, execution="physical"):
    """jit(vmap) of the nine-approach kernel over a leading batch axis."""
    one = lambda t, p, e, w: _plan_one(t, p, e, w, APPROACHES, execution)  # noqa: E731
    return jax.vmap(one)(tables, ps, obs_error, rot_weight)


def plan_batch(tables: CoordinationTables, ps, obs_error, rot_weight, *, execution: str = "physical") -> Plans:
    """All nine approaches on a batch (vmap over the leading axis of every argument).

    Args:
        tables: CoordinationTables whose every leaf has a leading batch axis B.
        ps: ``(B,)`` probabilities of success.
        obs_error: ``(B, N, N, 6)`` observation errors (see ``sample_observation_noise``).
        rot_weight: ``(B,)`` orientation weight of the pose distance [m/rad].
        execution: ``"physical"`` or ``"own_model"`` (see :func:`plan`).

    Returns:
        :class:`Plans` with leading axis B.
    """
    tables = _check_tables(tables)
    _check_ps(ps)
    execution = _check_execution(execution)
    choice, q, pct, ok = plan_batch_kernel(tables, ps, obs_error, rot_weight, execution=execution)
    return Plans(choice=choice, quality=q, percent=pct, ok=ok)

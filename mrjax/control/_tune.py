"""Differentiable gain tuning: rollout cost, its gradient w.r.t. (K, K_R, H, beta), an optax loop,
and a grid search on the same budget of rollouts for comparison.

The cost is differentiated straight through ``lax.scan`` (reverse mode); every piece of the
step is smooth (tanh activation (8.5), damping switched on smoothly), so the gradient is
finite everywhere, and it is tested against finite differences.
"""

from __future__ import annotations

import itertools
import time

import jax
import jax.numpy as jnp
import jax_dataclasses as jdc
import numpy as np

from mrjax._errors import InputError
from mrjax.control._cases import Case
from mrjax.control._controller import ControlParams
from mrjax.control._rollout import Rollout, rollout

__all__ = ["CostWeights", "rollout_cost", "cost_terms", "tune", "grid_search", "value_and_grad_log", "TUNED_FIELDS"]

#: Parameters tuned by :func:`tune` (positive; optimised as logarithms).
TUNED_FIELDS = ("K", "K_R", "H", "beta")


@jdc.pytree_dataclass
class CostWeights:
    """Weights of the rollout cost terms (each term is a mean over time).

    Attributes:
        tracking: on ||e||^2 of A's world task (m^2).
        relative: on ||e_R||^2 of the relative task (m^2, rad^2).
        margin: on relu(margin_target - alpha)^2 of enforced joints (rad^2).
        violation: on relu(-alpha)^2 (rad^2) — crossing a limit.
        jerk: on ||d^2 qdot / dt^2||^2 ((rad/s^3)^2).
        margin_target: distance to a limit below which the margin term starts (rad).
    """

    tracking: float = 1e2
    relative: float = 1e4
    margin: float = 1e1
    violation: float = 1e5
    jerk: float = 1e-4
    margin_target: float = 0.02


def cost_terms(run: Rollout, case: Case, weights: CostWeights) -> dict:
    """The weighted cost terms of a rollout (dict of scalars); see :class:`CostWeights`."""
    sysm = case.system
    ra, rr = np.asarray(sysm.rows_a), np.asarray(sysm.rows_r)
    e_a = run.info.e_a[:, ra]
    e_r = run.info.e_r[:, rr]
    lim = sysm.limits
    q = run.q
    alpha = jnp.minimum(q - lim.q_min[None, :], lim.q_max[None, :] - q)
    act = lim.active[None, :]
    short = jnp.where(act, jax.nn.relu(weights.margin_target - alpha), 0.0)
    over = jnp.where(act, jax.nn.relu(-alpha), 0.0)
    qdd = (run.qdot[2:] - 2 * run.qdot[1:-1] + run.qdot[:-2]) / (run.dt**2)
    return {
        "tracking": weights.tracking * jnp.mean(jnp.sum(e_a**2, axis=-1)),
        "relative": weights.relative * jnp.mean(jnp.sum(e_r**2, axis=-1)),
        "margin": weights.margin * jnp.mean(jnp.sum(short**2, axis=-1)),
        "violation": weights.violation * jnp.mean(jnp.sum(over**2, axis=-1)),
        "jerk": weights.jerk * jnp.mean(jnp.sum(qdd**2, axis=-1)),
    }


def rollout_cost(params: ControlParams, case: Case, weights: CostWeights | None = None) -> jax.Array:
    """Scalar cost of one closed-loop rollout of ``case`` under ``params``.

    Sum of tracking error, relative pose error, joint-limit margin, limit violation and jerk
    terms (:class:`CostWeights`). Differentiable w.r.t. every leaf of ``params``.

    >>> import jax
    >>> from mrjax import control as mc
    >>> case = mc.planar_case("I", duration=0.5)
    >>> g = jax.grad(mc.rollout_cost)(case.params, case)
    >>> g.H.shape
    (6,)
    """
    weights = weights or CostWeights()
    run = rollout(params, case.system, case.q0, case.references, dt=case.dt)
    return sum(cost_terms(run, case, weights).values())


def _to_theta(params: ControlParams) -> dict:
    return {f: jnp.log(getattr(params, f)) for f in TUNED_FIELDS}


def _from_theta(theta: dict, base: ControlParams) -> ControlParams:
    return jdc.replace(base, **{f: jnp.exp(theta[f]) for f in TUNED_FIELDS})


def _loss_theta(theta, base, case, weights):
    return rollout_cost(_from_theta(theta, base), case, weights)


#: value and gradient of the cost w.r.t. the log-parameters; module-level so that repeated
#: tuning runs of one case shape share one compilation.
value_and_grad_log = jax.jit(jax.value_and_grad(_loss_theta))


def tune(
    case: Case,
    *,
    steps: int = 30,
    learning_rate: float = 0.1,
    weights: CostWeights | None = None,
    params0: ControlParams | None = None,
):
    """Tune K, K_R, H and beta of ``case`` by Adam on the log-parameters (gradient through the rollout).

    Each iteration costs one rollout with its reverse pass.

    Args:
        case: the scenario (its ``params`` are the start unless ``params0``).
        steps: optimiser iterations (= rollouts spent).
        learning_rate: Adam step on log-parameters.
        weights: :class:`CostWeights`.

    Returns:
        (best params, history dict with ``cost`` per iteration, ``best_cost``, ``seconds``).
    """
    import optax

    if steps < 1:
        raise InputError(f"steps: expected >= 1, got {steps}")
    weights = weights or CostWeights()
    base = params0 if params0 is not None else case.params

    opt = optax.adam(learning_rate)
    theta = _to_theta(base)
    state = opt.init(theta)
    hist, best, best_theta = [], np.inf, theta
    t0 = time.perf_counter()
    for _ in range(steps):
        val, g = value_and_grad_log(theta, base, case, weights)
        val = float(val)
        hist.append(val)
        if np.isfinite(val) and val < best:
            best, best_theta = val, theta
        g = jax.tree_util.tree_map(lambda x: jnp.where(jnp.isfinite(x), x, 0.0), g)
        upd, state = opt.update(g, state, theta)
        theta = optax.apply_updates(theta, upd)
    return _from_theta(best_theta, base), {"cost": hist, "best_cost": best, "seconds": time.perf_counter() - t0}


@jax.jit
def _grid_costs(combos, base, case, weights):
    def one(mult):
        p = jdc.replace(base, **{f: getattr(base, f) * mult[i] for i, f in enumerate(TUNED_FIELDS)})
        return rollout_cost(p, case, weights)

    return jax.vmap(one)(combos)


def grid_search(case: Case, *, budget: int = 30, weights: CostWeights | None = None, spread: float = 4.0):
    """Grid search over scalar multipliers of (K, K_R, H, beta) with ``budget`` rollouts (batched with vmap).

    The grid has ``ceil(budget ** (1/4))`` log-spaced multipliers in [1/spread, spread] per parameter
    group, truncated to ``budget`` points, so it spends the same number of rollouts as :func:`tune`
    (a grid evaluation is a forward rollout only).

    Returns:
        (best params, dict with ``best_cost``, ``costs``, ``seconds``).
    """
    weights = weights or CostWeights()
    base = case.params
    m = max(2, int(np.ceil(budget ** 0.25)))
    levels = np.geomspace(1.0 / spread, spread, m)
    combos = np.array(list(itertools.product(levels, repeat=len(TUNED_FIELDS))))
    # keep an even spread of the full grid within the budget
    idx = np.unique(np.linspace(0, len(combos) - 1, min(budget, len(combos))).round().astype(int))
    combos = jnp.asarray(combos[idx], dtype=base.H.dtype)

    t0 = time.perf_counter()
    costs = np.asarray(_grid_costs(combos, base, case, weights))
    k = int(np.nanargmin(np.where(np.isfinite(costs), costs, np.inf)))
    best = jdc.replace(base, **{f: getattr(base, f) * combos[k, i] for i, f in enumerate(TUNED_FIELDS)})
    return best, {"best_cost": float(costs[k]), "costs": costs.tolist(), "seconds": time.perf_counter() - t0}

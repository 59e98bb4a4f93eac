"""Gradients of rollout costs w.r.t. the gains vs finite differences; the tuning loop improves the cost."""

import jax.numpy as jnp
import jax_dataclasses as jdc
import numpy as np

from mrjax import control as mc
from mrjax.control._tune import TUNED_FIELDS, _grid_costs, value_and_grad_log


def _short_case():
    case = mc.planar_case("I", duration=0.3, dt=0.01)
    # start inside both activation bands so every term of the cost depends on H and beta
    q0 = case.q0.at[1].set(-1.62).at[3].set(-0.62)
    return jdc.replace(case, q0=q0)


def test_rollout_cost_gradient_vs_finite_differences_and_tuning():
    case = _short_case()
    w = mc.CostWeights()
    theta = {f: jnp.log(getattr(case.params, f)) for f in TUNED_FIELDS}
    c0, g = value_and_grad_log(theta, case.params, case, w)
    rng = np.random.default_rng(0)
    # forward costs at theta +- eps d through the grid kernel (multipliers exp(+-eps d_f) per group)
    eps = 1e-6
    dirs = rng.standard_normal(len(TUNED_FIELDS))
    mult = jnp.asarray(np.stack([np.exp(eps * dirs), np.exp(-eps * dirs)]))
    fp, fm = np.asarray(_grid_costs(mult, case.params, case, w))
    fd = (fp - fm) / (2 * eps)
    ad = sum(float(jnp.sum(g[f])) * dirs[i] for i, f in enumerate(TUNED_FIELDS))
    assert abs(fd - ad) <= 1e-5 * max(1.0, abs(fd)), (fd, ad)
    assert all(abs(float(jnp.sum(g[f]))) > 0 for f in ("K", "H", "beta"))
    # the optax loop (same compiled gradient) lowers the cost; the grid spends the same budget
    p, hist = mc.tune(case, steps=5, learning_rate=0.2)
    assert len(hist["cost"]) == 5 and hist["best_cost"] < float(c0)
    assert abs(hist["cost"][0] - float(c0)) < 1e-12
    pg, hg = mc.grid_search(case, budget=2)  # same batch shape as the FD pair: no new compile
    assert len(hg["costs"]) == 2 and np.isfinite(hg["best_cost"])

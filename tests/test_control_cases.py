"""Ch. 8.3 reproductions and randomized joint-limit avoidance, against the dissertation's reported behaviour."""

import jax
import jax.numpy as jnp
import jax_dataclasses as jdc
import numpy as np
import pytest

from mrjax import control as mc

DT = 0.01  # 100 Hz as Ch. 8.4; 10,000 steps for the 100 s task


def _run(case, params=None):
    return mc.rollout_jit(case.params if params is None else params, case.system, case.q0, case.references, dt=case.dt)


def _margins(case, run):
    lim = case.system.limits
    q = np.asarray(run.q)
    alpha = np.minimum(q - np.asarray(lim.q_min), np.asarray(lim.q_max) - q)
    return alpha[:, np.asarray(lim.active)].min(axis=0)


def _rel_err(case, run):
    rows = np.asarray(case.system.rows_r)
    return np.abs(np.asarray(run.info.e_r)[:, rows]).max()


@pytest.mark.parametrize("name,rule", [("I", "per_arm"), ("II", "per_arm"), ("III", "coupled")])
def test_limits_never_crossed_and_relative_pose_kept(name, rule):
    case = mc.planar_case(name, rule=rule, dt=DT)
    run = _run(case)
    assert _margins(case, run).min() > 0.0, "a joint limit was crossed"
    active = np.asarray(run.info.w).max(axis=1) > 0
    assert active.any()
    # relative pose (priority 1) stays within 1e-5 m / rad while avoidance is active
    rows = np.asarray(case.system.rows_r)
    assert np.abs(np.asarray(run.info.e_r)[active][:, rows]).max() < 1e-5
    if name == "I":
        # without avoidance (H = 0, same compiled rollout) both limits are crossed: the test can fail
        off = _run(case, jdc.replace(case.params, H=jnp.zeros_like(case.params.H)))
        assert (_margins(case, off) < 0).all()
        # avoidance in a non-redundant system costs world-task tracking (temporarily degraded, Ch. 8.3.2)
        e_on = np.linalg.norm(np.asarray(run.info.e_a)[:, :2], axis=1).max()
        e_off = np.linalg.norm(np.asarray(off.info.e_a)[:, :2], axis=1).max()
        assert e_on > 100 * e_off
    if name == "II":
        # redundancy: negligible path error (Fig. 8.4, green line)
        assert np.linalg.norm(np.asarray(run.info.e_a)[:, :2], axis=1).max() < 1e-5


def test_case_III_with_P_IB_violates_q_B1_as_reported():
    """Ch. 8.3.2: under P_IB, B loses its redundancy to the relative task and q_B1 crosses its limit."""
    case = mc.planar_case("III", rule="per_arm", dt=DT)
    assert case.system.projector == "P_IB"
    m = _margins(case, _run(case))
    assert m[0] > 0.0  # q_A2 (identity block) is kept
    assert m[1] < 0.0  # q_B1 is violated


def test_smooth_activation_continuous_where_binary_baseline_jumps():
    tanh = mc.planar_case("I", dt=DT)
    binary = mc.planar_case("I", activation="binary", dt=DT)
    r_t, r_b = _run(tanh), _run(binary)
    jump_t = np.abs(np.diff(np.asarray(r_t.qdot), axis=0)).max()
    jump_b = np.abs(np.diff(np.asarray(r_b.qdot), axis=0)).max()
    # velocity increments per 10 ms step: the desired speed is 0.01 m/s
    assert jump_t < 1e-3
    assert jump_b > 100 * jump_t
    jerk_t = np.abs(np.diff(np.asarray(r_t.qdot), n=2, axis=0)).max() / DT**2
    assert jerk_t < 1.0  # rad/s^3


def _random_tasks(B, seed=7):
    DT = 0.02
    base = mc.planar_case("II", dt=DT, duration=10.0)
    n_t = base.n_steps
    rng = np.random.default_rng(seed)
    ang = rng.uniform(0, 2 * np.pi, B)
    dist = rng.uniform(0.05, 0.25, B)  # longer moves to the lower left fold arm B (q_B2 -> pi): no redundancy left
    beta = rng.uniform(0.1, 0.3, B)
    q0 = np.asarray(base.q0)
    # a lower limit on q_A2 and an upper limit on q_B2, just outside the activation band
    lo = q0[1] - beta * rng.uniform(0.6, 1.0, B)  # start inside the band, 0.6-1.0 beta from the limit
    hi = q0[4] + beta + rng.uniform(0.005, 0.05, B)
    t = np.arange(n_t) * DT
    s = np.minimum(t / (0.8 * t[-1]), 1.0)
    T0 = np.asarray(base.references.T_ba_ae[0])
    dirs = np.stack([np.cos(ang), np.sin(ang), np.zeros(B)], axis=1) * dist[:, None]
    T = np.broadcast_to(T0, (B, n_t, 4, 4)).copy()
    T[:, :, :3, 3] = T0[:3, 3][None, None, :] + s[None, :, None] * dirs[:, None, :]
    v = np.zeros((B, n_t, 6))
    v[:, :, :3] = np.where((s < 1.0)[None, :, None], dirs[:, None, :] / (0.8 * t[-1]), 0.0)
    refs = jdc.replace(
        base.references,
        T_ba_ae=jnp.asarray(T),
        v_ba_ae=jnp.asarray(v),
        T_ae_be=jnp.broadcast_to(base.references.T_ae_be, (B, n_t, 4, 4)),
        v_ae_rel=jnp.zeros((B, n_t, 6)),
    )
    qmin = np.full((B, 6), -1e3)
    qmax = np.full((B, 6), 1e3)
    which = np.zeros(B, int)  # q_A2: B's q_B2 approaches its folded singularity (pi), where no redundancy helps
    qmin[:, 1] = np.where(which == 0, lo, -1e3)
    qmax[:, 4] = np.where(which == 1, hi, 1e3)
    active = np.zeros(6, bool)
    active[[1, 4]] = True  # the dummy +-1e3 limits never activate

    def one(ref, qmn, qmx, b):
        sysm = jdc.replace(base.system, limits=mc.JointLimits(q_min=qmn, q_max=qmx, active=jnp.asarray(active)))
        p = jdc.replace(base.params, beta=jnp.full((6,), 1.0) * b)
        run = mc.rollout(p, sysm, base.q0, ref, dt=DT)
        alpha = jnp.minimum(run.q - qmn[None, :], qmx[None, :] - run.q)[:, jnp.asarray([1, 4])]
        return alpha.min(), jnp.abs(run.info.e_r[:, jnp.asarray([0, 1, 5])]).max(), run.info.w.max(), run.info.fault.any()

    m, er, wmax, fault = jax.jit(jax.vmap(one))(refs, jnp.asarray(qmin), jnp.asarray(qmax), jnp.asarray(beta))
    return dict(m=np.asarray(m), er=np.asarray(er), wmax=np.asarray(wmax), fault=np.asarray(fault), which=which, ang=ang, dist=dist, beta=beta)


def test_randomized_redundant_tasks_never_cross_limits():
    """1,024 random Case-II tasks (direction, distance, limit, beta), one vmapped rollout each.

    One joint limit per task (q_A2's lower limit, the start inside its band): with the relative task (3 rows) and A's
    (x, y) task, the system keeps one redundant motion, enough for one critical joint.
    """
    r = _random_tasks(1024)
    m, er, wmax = r["m"], r["er"], r["wmax"]
    assert not np.any(r["fault"])
    assert (wmax > 0.0).mean() > 0.9 and (wmax > 0.2).sum() >= 10  # tasks start in the band; some are driven deep
    assert m.min() > 0.0, f"{(m <= 0).sum()} of {len(m)} tasks crossed a limit"
    assert er.max() < 5e-5  # relative pose error bound (m, rad) at 50 Hz

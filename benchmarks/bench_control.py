"""Cooperative controller (8.6): one step for the 13-DoF Jaco + LWR4+ pair vs a QP differential-IK step,
batched 1,000-step rollouts, and the gradient of a 1,000-step rollout w.r.t. the gains.

The QP baseline solves the same tasks in one quadratic programme (quadprog, Goldfarb-Idnani):
relative task as an equality J_R qdot = xdot_R + K_R e_R, the world task in the objective
||J_A qdot - (xdot_A + K e)||^2 + 1e-6 ||qdot||^2, and joint limits as velocity bounds
(q_min - q)/dt <= qdot <= (q_max - q)/dt; its Jacobians come from the same jitted kinematics and
the kinematics time is included, as it is in the controller step. (mink was not used: its
tasks are weighted, not prioritised, so it cannot state the relative task as a hard constraint.)
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks._harness import Rows, percentiles, pinned_cores


def _case():
    from mrjax import control as mc

    return mc.dual_arm_case("C", period=10.0)  # 1,000 steps at 100 Hz


def _step_samples(fn, args_list, n):
    """Latency samples under mrjax.hw.realtime: gc off, SCHED_FIFO when the process is pinned."""
    from mrjax import hw

    out = np.empty(n)
    with hw.realtime(50 if pinned_cores() else None) as rt:
        for i in range(n):
            a = args_list[i % len(args_list)]
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*a))
            out[i] = time.perf_counter() - t0
    _step_samples.last = rt
    return out


def _inputs():
    """The case, its first reference and 16 perturbed configurations (the latency inputs)."""
    case = _case()
    rng = np.random.default_rng(0)
    qs = [jnp.asarray(np.asarray(case.q0) + 0.05 * rng.standard_normal(13), case.q0.dtype) for _ in range(16)]
    return case, case.reference_at(0), qs


def _latency(n_calls: int) -> dict:
    """p50/p90/p99 (us) of one controller step: jit, AOT, AOT with the low-latency options (also with the r sin(theta)
    orientation error, in alternating rounds with the default); and a no-op."""
    from mrjax import control as mc
    from mrjax import hw

    case, ref, qs = _inputs()
    sysm, params = case.system, case.params
    fn = lambda q, r: mc.step(params, mc.ControlState(q), r, system=sysm)[0]  # noqa: E731
    step = jax.jit(fn)
    args = [(q, ref) for q in qs]
    out = {}
    for key, f in (("jit", step), ("aot", step.lower(qs[0], ref).compile()), ("aot_ll", hw.compile_low_latency(fn, qs[0], ref))):
        jax.block_until_ready(f(qs[0], ref))
        s = _step_samples(f, args, n_calls)
        out[key] = percentiles(s * 1e6, ps=(50, 90, 99))
        if key == "jit":
            out["_s_ctrl"] = s
    # the pose error's cost: the default rotation vector (log map of R_d R^T) against r sin(theta) (the vee of its
    # skew part), both AOT with the low-latency options, measured in alternating rounds (same machine state)
    sys_sin = dataclasses.replace(sysm, orientation_error="sin")
    fn_sin = lambda q, r: mc.step(params, mc.ControlState(q), r, system=sys_sin)[0]  # noqa: E731
    pair = {"rotvec": hw.compile_low_latency(fn, qs[0], ref), "sin": hw.compile_low_latency(fn_sin, qs[0], ref)}
    got = {k: [] for k in pair}
    for _ in range(4):
        for k, f in pair.items():
            jax.block_until_ready(f(qs[0], ref))
            got[k].append(_step_samples(f, args, max(1, n_calls // 4)))
    out["orientation"] = {k: percentiles(np.concatenate(v) * 1e6, ps=(50, 90, 99)) for k, v in got.items()}
    noop = jax.jit(lambda q: q + 1).lower(qs[0]).compile()
    out["noop"] = percentiles(_step_samples(noop, [(q,) for q in qs], n_calls) * 1e6, ps=(50, 90, 99))
    return out


def _latency_child(n_calls: int):
    """:func:`_latency` in a fresh CPU process with synchronous dispatch (same cores): (result, "") or (None, why)."""
    import json
    import os
    import subprocess
    import sys

    env = dict(os.environ, JAX_PLATFORMS="cpu")
    if jax.config.values.get("jax_enable_x64"):
        env["JAX_ENABLE_X64"] = "1"
    code = (
        "import json; from mrjax import hw; hw.use_synchronous_cpu_dispatch(); assert hw.cpu_dispatch_is_synchronous();"
        f"from benchmarks.bench_control import _latency; r = _latency({n_calls}); r.pop('_s_ctrl'); print('JSON' + json.dumps(r))"
    )
    try:
        p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=900)
        line = [x for x in p.stdout.splitlines() if x.startswith("JSON")]
        if p.returncode != 0 or not line:
            raise RuntimeError(p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"rc {p.returncode}")
        return json.loads(line[-1][4:]), ""
    except Exception as e:  # noqa: BLE001
        return None, f"{type(e).__name__}: {e}"


def run(quick: bool) -> dict:
    from mrjax import control as mc
    from mrjax import kinematics as mk
    from mrjax.control._tune import TUNED_FIELDS, value_and_grad_log

    cpu = jax.devices("cpu")[0]
    dev = jax.devices()[0]
    on_gpu = dev.platform != "cpu"
    rows = Rows()
    notes = []
    n_calls = 300 if quick else 5000

    with jax.default_device(cpu):
        case, ref, qs = _inputs()
        sysm, params = case.system, case.params
        dtype = str(case.q0.dtype)

        step = jax.jit(lambda q, r: mc.step(params, mc.ControlState(q), r, system=sysm)[0])
        t0 = time.perf_counter()
        step(qs[0], ref).block_until_ready()
        t_compile = time.perf_counter() - t0
        lat = _latency(n_calls)
        s_ctrl = lat.pop("_s_ctrl")
        # the same three in a fresh process that runs CPU computations on the calling thread
        lat_sync, sync_error = _latency_child(n_calls)

        # QP differential IK with the same tasks
        import quadprog

        kin = jax.jit(
            lambda q: mk.relative_kinematics(sysm.arm_a, q[:6], sysm.T_world_ba, sysm.arm_b, q[6:], sysm.T_world_bb)
        )
        qmin = np.asarray(sysm.limits.q_min, np.float64)
        qmax = np.asarray(sysm.limits.q_max, np.float64)
        K, K_R = np.asarray(params.K, np.float64), np.asarray(params.K_R, np.float64)
        T_d, v_d = np.asarray(ref.T_ba_ae, np.float64), np.asarray(ref.v_ba_ae, np.float64)
        T_rd, v_rd = np.asarray(ref.T_ae_be, np.float64), np.asarray(ref.v_ae_rel, np.float64)
        dt = case.dt

        def err(Td, T):
            R = Td[:3, :3] @ T[:3, :3].T
            return np.concatenate([Td[:3, 3] - T[:3, 3], 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])])

        def qp_step(q):
            rk = kin(q)
            J_R = np.asarray(rk.J_R, np.float64)
            T_a = np.asarray(rk.T_world_Ae, np.float64)  # Jaco base = world here
            J_A = np.zeros((6, 13))
            J_A[:, :6] = np.asarray(rk.J_world_A, np.float64)
            v_a = v_d + K * err(T_d, T_a)
            v_r = v_rd + K_R * err(T_rd, np.asarray(rk.T_Ae_Be, np.float64))
            G = J_A.T @ J_A + 1e-6 * np.eye(13)
            a = J_A.T @ v_a
            qn = np.asarray(q, np.float64)
            C = np.concatenate([J_R.T, np.eye(13), -np.eye(13)], axis=1)
            b = np.concatenate([v_r, (qmin - qn) / dt, -(qmax - qn) / dt])
            return quadprog.solve_qp(G, a, C, b, meq=6)[0]

        qp_step(qs[0])
        s_qp = _step_samples(lambda q: qp_step(q), [(q,) for q in qs], max(200, n_calls // 5))
        # agreement of the two on a state with no active limit (informative only)
        diff = float(np.abs(qp_step(qs[0]) - np.asarray(step(qs[0], ref))).max())

        pq = percentiles(s_qp * 1e6, ps=(50, 90, 99))
        rt = _step_samples.last
        size = "13 DoF, batch 1"
        for dispatch, L in (("async dispatch (JAX default)", lat), ("synchronous dispatch", lat_sync)):
            if L is None:
                continue
            for key, label in (("jit", "jit"), ("aot", "AOT-compiled executable"), ("aot_ll", "AOT, low-latency CPU options")):
                pc = L[key]
                for pk, unit in (("p50", "us p50"), ("p90", "us p90"), ("p99", "us p99 (target <= 100)")):
                    if pk == "p90" and key != "aot_ll":
                        continue
                    rows.append(dict(what=f"controller step (8.6), {label}, CPU, {dispatch}", size=size, dtype=dtype,
                                     figure=pc[pk], unit=unit, baseline=pq[pk], ratio=pq[pk] / pc[pk]))
            po = L["orientation"]
            for pk in ("p50", "p99"):
                rows.append(dict(what=f"controller step (8.6), AOT, low-latency CPU options, CPU, {dispatch}: pose error "
                                      "(7.20) as rotation vector (default) vs r sin(theta) (baseline)", size=size,
                                 dtype=dtype, figure=po["rotvec"][pk], unit=f"us {pk}", baseline=po["sin"][pk],
                                 ratio=po["sin"][pk] / po["rotvec"][pk]))
            pn = L["noop"]
            rows.append(dict(what=f"floor: a jitted no-op (q + 1), AOT, CPU, {dispatch}", size="13", dtype=dtype,
                             figure=pn["p99"], unit="us p99", p50=pn["p50"], p90=pn["p90"]))
        notes.append(
            f"latency samples: {n_calls} calls each, gc off; SCHED_FIFO {'on' if rt['sched_fifo'] else 'off'}"
            f"{' (' + rt['sched_error'] + ')' if rt['sched_error'] else ''}; process cores {rt['cpus']}. "
            "Synchronous dispatch = a child process that calls mrjax.hw.use_synchronous_cpu_dispatch() "
            "before its first JAX computation; low-latency options = mrjax.hw.LOW_LATENCY_CPU_OPTIONS"
            + ("" if lat_sync is not None else "; the synchronous-dispatch child failed: " + sync_error)
            + "."
        )
        rows.append(dict(what="step compile time", size="13 DoF", dtype=dtype, figure=t_compile, unit="s", baseline="", ratio=""))
        notes.append(f"baseline = QP differential IK (quadprog) with the same tasks, incl. the same jitted kinematics; max |qdot_QP - qdot_ctrl| on a limit-free state: {diff:.2e} rad/s (the QP weights, the controller prioritises the world task).")

        # gradient of a 1,000-step rollout w.r.t. the gains (CPU)
        theta = {f: jnp.log(getattr(params, f)) for f in TUNED_FIELDS}
        w = mc.CostWeights()
        t0 = time.perf_counter()
        jax.block_until_ready(value_and_grad_log(theta, params, case, w))
        t_gc = time.perf_counter() - t0
        reps = 2 if quick else 5
        t0 = time.perf_counter()
        for _ in range(reps):
            jax.block_until_ready(value_and_grad_log(theta, params, case, w))
        t_g = (time.perf_counter() - t0) / reps
        f_only = jax.jit(lambda p: mc.rollout_cost(p, case, w))
        jax.block_until_ready(f_only(params))
        t0 = time.perf_counter()
        for _ in range(reps):
            jax.block_until_ready(f_only(params))
        t_f = (time.perf_counter() - t0) / reps
        rows.append(dict(what="gradient of a rollout cost w.r.t. K, K_R, H, beta (CPU)", size=f"{case.n_steps} steps, 13 DoF", dtype=dtype, figure=t_g, unit="s", baseline=t_f, ratio=t_g / t_f))
        notes.append(f"gradient baseline = the forward rollout cost alone (ratio = reverse-mode overhead); gradient compile {t_gc:.1f} s.")

    # batched rollouts (default device: GPU when present)
    batch = (100_000 if not quick else 1000) if on_gpu else (8 if quick else 64)
    with jax.default_device(dev):
        case = jax.device_put(_case(), dev)
        sysm, params = case.system, case.params

        def one(q0):
            def body(carry, x):
                q, emax, fault = carry
                r, k = x
                qd, info = mc.step(params, mc.ControlState(q), r, system=sysm)
                e = jnp.where(k >= case.n_steps // 2, jnp.abs(info.e_r).max(), 0.0)  # after convergence
                return (q + case.dt * qd, jnp.maximum(emax, e), fault | info.fault), None

            xs = (case.references, jnp.arange(case.n_steps))
            (q, emax, fault), _ = jax.lax.scan(body, (q0, jnp.zeros((), q0.dtype), jnp.zeros((), bool)), xs)
            return q, emax, fault

        rng = np.random.default_rng(1)
        q0s = jnp.asarray(np.asarray(case.q0)[None, :] + 0.02 * rng.standard_normal((batch, 13)), case.q0.dtype)
        roll = jax.jit(jax.vmap(one))
        t0 = time.perf_counter()
        jax.block_until_ready(roll(q0s))
        t_rc = time.perf_counter() - t0
        t0 = time.perf_counter()
        out = jax.block_until_ready(roll(q0s))
        t_r = time.perf_counter() - t0
        steps = batch * case.n_steps
        rows.append(dict(what=f"batched rollouts ({dev.platform})", size=f"{batch} x {case.n_steps} steps, 13 DoF", dtype=str(case.q0.dtype), figure=steps / t_r, unit="controller steps/s", baseline=1.0 / float(np.median(s_ctrl)), ratio=(steps / t_r) * float(np.median(s_ctrl))))
        notes.append(f"rollouts: {t_r:.3f} s for {batch} rollouts (compile {t_rc:.1f} s); baseline = single-step rate on CPU; max |e_R| over the second half of all rollouts (initial states perturbed by 0.02 rad) {float(np.asarray(out[1]).max()):.2e}; faults {int(np.asarray(out[2]).sum())}.")

    return {"title": "Cooperative controller (mrjax.control)", "rows": rows, "notes": "\n".join(notes)}

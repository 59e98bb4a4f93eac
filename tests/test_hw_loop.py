"""mrjax.hw: fixed-rate loop, watchdog, clamps, safe stop, simulated arm pair."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrjax import hw
from mrjax._errors import InputError


class FakeClock:
    """Deterministic clock: sleep_until jumps; `cost` seconds pass per controller call."""

    def __init__(self):
        self.t = 0.0

    def now(self):
        return self.t

    def sleep_until(self, t):
        self.t = max(self.t, t)


class FakeArm:
    """Integrates commanded velocities exactly at each read; records commands."""

    def __init__(self, clock, n=3, q0=None, stale_after=None):
        self.name, self.n_dof, self.clock = "fake", n, clock
        self.q_min, self.q_max = -np.ones(n), np.ones(n)
        self.qdot_max = np.full(n, 2.0)
        self.q = np.zeros(n) if q0 is None else np.asarray(q0, float)
        self.qdot = np.zeros(n)
        self.t_last = clock.now()
        self.commands, self.stopped = [], 0
        self.stale_after = stale_after

    def read(self):
        t = self.clock.now()
        self.q = self.q + self.qdot * (t - self.t_last)
        self.t_last = t
        stamp = t if self.stale_after is None or t < self.stale_after else self.stale_after
        return hw.JointState(self.q.copy(), self.qdot.copy(), stamp)

    def command_velocity(self, qdot):
        self.qdot = np.asarray(qdot, float).copy()
        self.commands.append(self.qdot.copy())

    def stop(self):
        self.qdot = np.zeros(self.n_dof)
        self.stopped += 1


def _const(v):
    @jax.jit
    def ctrl(s, q, qd, t):
        return jnp.full(q.shape, v, dtype=q.dtype), s

    return ctrl


def test_loop_runs_ticks_without_recompiling_and_keeps_limits():
    clock = FakeClock()
    arm = FakeArm(clock)
    traces = []

    @jax.jit
    def ctrl(s, q, qd, t):
        traces.append(1)
        return 5.0 * jnp.ones_like(q), s  # pushes past speed and joint limits

    rep = hw.run_fixed_rate(ctrl, arm, config=hw.LoopConfig(rate_hz=100, max_ticks=300), clock=clock)
    assert rep.fault is None and rep.ticks == 300
    assert len(traces) == 1, "controller traced more than once"
    cmds = np.array(arm.commands[:-1])
    assert np.all(np.abs(cmds) <= arm.qdot_max + 1e-12)
    arm.read()
    assert np.all(arm.q <= arm.q_max + 1e-12), arm.q
    assert np.allclose(arm.q, arm.q_max)  # it did drive up to the limit
    assert rep.clamped_ticks == 300
    assert np.allclose(arm.commands[-1], 0.0) and arm.stopped == 1
    s = rep.summary()
    assert s["period_p50_s"] == pytest.approx(0.01)
    assert s["deadline_misses"] == 0


def test_nan_command_is_a_fault_with_safe_stop():
    clock = FakeClock()
    arm = FakeArm(clock)

    @jax.jit
    def ctrl(s, q, qd, t):
        return jnp.where(t > 0.05, jnp.nan, 0.1) * jnp.ones_like(q), s

    rep = hw.run_fixed_rate(ctrl, arm, config=hw.LoopConfig(rate_hz=100, max_ticks=50), clock=clock)
    assert rep.fault is not None and "non-finite command" in rep.fault
    assert 4 <= rep.ticks <= 7
    assert np.allclose(arm.commands[-1], 0.0) and arm.stopped == 1


def test_watchdog_trips_on_stale_state():
    clock = FakeClock()
    arm = FakeArm(clock, stale_after=0.2)
    rep = hw.run_fixed_rate(_const(0.1), arm, config=hw.LoopConfig(rate_hz=100, max_ticks=100, stale_periods=3), clock=clock)
    assert rep.fault is not None and "stale" in rep.fault
    assert 21 <= rep.ticks <= 24  # 0.2 s + 3 periods
    assert arm.stopped == 1 and np.allclose(arm.commands[-1], 0.0)


def test_controller_time_starts_after_compiling():
    """On a real-time clock the compile takes seconds; the first tick's t must not include them (a reference
    sampled at t would start ahead of the robot)."""
    import time

    clock = hw.MonotonicClock()
    arm = FakeArm(clock)
    ts = []

    @jax.jit
    def ctrl(s, q, qd, t):
        time.sleep(0.3)  # at trace time: a slow compile
        return jnp.zeros_like(q), t

    rep = hw.run_fixed_rate(ctrl, arm, 0.0, config=hw.LoopConfig(rate_hz=100, max_ticks=5, stale_periods=50),
                            clock=clock, on_tick=lambda k, st, cmd, t: ts.append(float(t)))
    assert rep.fault is None and rep.compile_s >= 0.3
    assert 0.0 <= ts[0] < 0.05 and ts[-1] < 0.3, ts  # ticks 10 ms apart from 0


def test_exception_in_controller_stops_the_arm():
    clock = FakeClock()
    arm = FakeArm(clock)
    calls = []

    def ctrl(s, q, qd, t):
        calls.append(t)
        if len(calls) > 3:
            raise RuntimeError("boom")
        return np.zeros_like(q), s

    rep = hw.run_fixed_rate(ctrl, arm, config=hw.LoopConfig(max_ticks=10), clock=clock)
    assert rep.fault is not None and "boom" in rep.fault and arm.stopped == 1


def test_deadline_misses_are_counted():
    clock = FakeClock()
    arm = FakeArm(clock)

    def slow(s, q, qd, t):
        clock.t += 0.015  # longer than the 10 ms period
        return np.zeros_like(q), s

    rep = hw.run_fixed_rate(slow, arm, config=hw.LoopConfig(rate_hz=100, max_ticks=10), clock=clock)
    assert rep.fault is None and rep.deadline_misses == 10


def test_nan_state_is_a_fault():
    clock = FakeClock()
    arm = FakeArm(clock)
    arm.q[1] = np.nan
    rep = hw.run_fixed_rate(_const(0.0), arm, config=hw.LoopConfig(max_ticks=5), clock=clock)
    assert rep.fault is not None and "non-finite joint state" in rep.fault


def test_realtime_loop_turns_gc_off_inside_and_restores_it():
    import gc

    clock = FakeClock()
    arm = FakeArm(clock)
    seen = []

    def ctrl(s, q, qd, t):
        seen.append(gc.isenabled())
        return np.zeros_like(q), s

    assert gc.isenabled()
    rep = hw.run_fixed_rate(ctrl, arm, config=hw.LoopConfig(max_ticks=5, realtime=True), clock=clock)
    assert rep.fault is None and rep.ticks == 5
    assert rep.realtime["gc_disabled"] and not rep.realtime["sched_fifo"]
    assert seen[:2] == [True, True] and not any(seen[2:])  # compiled outside, ticks inside
    assert gc.isenabled()
    # A fault inside the real-time section restores the settings too.
    rep = hw.run_fixed_rate(_const(float("nan")), arm, config=hw.LoopConfig(max_ticks=5, realtime=True), clock=clock)
    assert rep.fault is not None and gc.isenabled()
    with pytest.raises(InputError, match="rt_priority"):
        hw.LoopConfig(rt_priority=0)
    with pytest.raises(InputError, match="priority"):
        with hw.realtime(priority=150):
            pass


def test_clamp_command_matches_definition():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.uniform(-1, 1, 5)
        cmd = rng.normal(0, 3, 5)
        out, _ = hw.clamp_command(cmd, q, -np.ones(5), np.ones(5), np.full(5, 2.0), 0.01)
        assert np.all(np.abs(out) <= 2.0 + 1e-12)
        qn = q + out * 0.01
        assert np.all(qn <= 1 + 1e-12) and np.all(qn >= -1 - 1e-12)
        # never reverses direction, and unchanged where nothing binds
        assert np.all(out * cmd >= 0)
        free = (np.abs(cmd) <= 2.0) & (q + cmd * 0.01 <= 1) & (q + cmd * 0.01 >= -1)
        assert np.allclose(out[free], cmd[free])


def test_combined_arm_and_bad_input():
    clock = FakeClock()
    a, b = FakeArm(clock, n=2), FakeArm(clock, n=3)
    robot = hw.CombinedArm([a, b])
    assert robot.n_dof == 5
    robot.command_velocity(np.arange(5.0))
    assert np.allclose(a.qdot, [0, 1]) and np.allclose(b.qdot, [2, 3, 4])
    with pytest.raises(InputError, match="qdot"):
        robot.command_velocity(np.zeros(4))
    with pytest.raises(InputError, match="arms"):
        hw.CombinedArm([])
    with pytest.raises(InputError, match="rate_hz"):
        hw.LoopConfig(rate_hz=0)


def test_sim_pair_servo_quality_differs_and_holds_pose():
    pair = hw.SimArmPair(("jaco", "kuka_lwr4p"))
    robot = hw.CombinedArm(pair.handles)
    assert robot.n_dof == 13
    # limits come from the same MJCF the kinematics uses
    from mrjax import kinematics as mk

    for h, name in zip(pair.handles, ("jaco", "kuka_lwr4p")):
        arm = mk.load_arm(name)
        assert np.allclose(h.q_min, np.asarray(arm.q_min)) and np.allclose(h.q_max, np.asarray(arm.q_max))
    q_start = robot.read().q.copy()
    speeds = []

    def record(tick, state, cmd, cs):
        speeds.append(state.qdot.copy())

    rep = hw.run_fixed_rate(_const(0.2), robot, config=hw.LoopConfig(rate_hz=100, max_ticks=30), clock=pair.clock,
                            on_tick=record)
    assert rep.fault is None
    v = np.array(speeds)
    err_jaco = np.abs(v[:, :6] - 0.2).mean()
    err_lwr = np.abs(v[:, 6:] - 0.2).mean()
    assert err_jaco > 2 * err_lwr  # the Jaco's low-level controller is the slower, delayed one
    assert np.abs(v[-1, 6:] - 0.2).max() < 0.02  # the LWR servo has converged
    # zero command holds the pose against gravity (gravity compensation)
    pair2 = hw.SimArmPair(("jaco", "kuka_lwr4p"))
    r2 = hw.CombinedArm(pair2.handles)
    q0 = r2.read().q.copy()
    hw.run_fixed_rate(_const(0.0), r2, config=hw.LoopConfig(max_ticks=50), clock=pair2.clock)
    assert np.abs(r2.read().q - q0).max() < 1e-3
    assert not np.allclose(q_start, robot.read().q)


def test_cooperative_controller_on_sim_pair_keeps_relative_pose():
    """Ch. 8.4 Case A at 100 Hz through the loop on MuJoCo arms: the same jitted mc.step as the rollouts.

    The relative position error stays within the dissertation's hardware figure (<= 5.1-5.9 mm), and
    the slow, delayed Jaco servo (its native controller "was fixed and did not allow tuning") costs
    relative accuracy against equally good servos.
    """
    from mrjax import control as mc
    from mrjax import kinematics as mk

    case = mc.dual_arm_case("A")
    s = case.system
    pa, qa = hw.base_pose(s.T_world_ba)
    pb, qb = hw.base_pose(s.T_world_bb)
    q0 = np.asarray(case.q0)
    P_R = np.array([0.0, 0.5, 0.0])
    worst = {}
    for label, kv, delay in (("slow_jaco", (2.0, 20.0), (10, 0)), ("equal", (20.0, 20.0), (0, 0))):
        pair = hw.SimArmPair(("jaco", "kuka_lwr4p"), base_pos=(pa, pb), base_quat=(qa, qb), kv=kv,
                             delay_steps=delay, q0=(q0[:6], q0[6:]), qdot_max=(1.0, 1.0))
        robot = hw.CombinedArm(pair.handles)
        # the MuJoCo scene's end effectors start where the kinematics says they are
        st = robot.read()
        T = np.asarray(mk.relative_pose(s.arm_a, st.q[:6], s.T_world_ba, s.arm_b, st.q[6:], s.T_world_bb))
        assert np.linalg.norm(T[:3, 3] - P_R) < 1e-6
        policy = hw.controller_policy(case.params, s, case.references, case.dt)
        errs = []

        def rec(tick, state, cmd, cs):
            T = mk.relative_pose(s.arm_a, state.q[:6], s.T_world_ba, s.arm_b, state.q[6:], s.T_world_bb)
            errs.append(float(np.linalg.norm(np.asarray(T)[:3, 3] - P_R)))

        rep = hw.run_fixed_rate(policy, robot, 0, config=hw.LoopConfig(rate_hz=100, max_ticks=300),
                                clock=pair.clock, on_tick=rec)
        assert rep.fault is None and rep.ticks == 300  # no recompilation, no watchdog trip
        worst[label] = max(errs)
    assert worst["slow_jaco"] < 5.1e-3
    assert worst["slow_jaco"] > 1.5 * worst["equal"]


def test_low_latency_compilation_matches_jit_and_never_recompiles():
    def f(q, r):
        return jnp.tanh(q) @ r + jnp.sum(q)

    q, r = jnp.linspace(-1.0, 1.0, 13), jnp.ones((13, 4))
    ref = np.asarray(jax.jit(f)(q, r))
    np.testing.assert_allclose(np.asarray(hw.low_latency_jit(f)(q, r)), ref, rtol=1e-12)
    exe = hw.compile_low_latency(f, q, r)
    np.testing.assert_allclose(np.asarray(exe(q, r)), ref, rtol=1e-12)
    with pytest.raises(TypeError):
        exe(jnp.ones(12), r)  # an AOT executable refuses other shapes instead of recompiling
    # the CPU options are per executable: the process's JAX config is unchanged
    assert not hw.cpu_dispatch_is_synchronous()
    # this session's CPU backend exists already: asking for synchronous dispatch now is an error
    with pytest.raises(RuntimeError, match="before the first JAX computation"):
        hw.use_synchronous_cpu_dispatch()


def test_synchronous_dispatch_in_a_fresh_process():
    import subprocess
    import sys

    code = (
        "import jax; from mrjax import hw; assert jax.config.values[\"jax_cpu_enable_async_dispatch\"], 'import changed config';"
        "hw.use_synchronous_cpu_dispatch(); import jax.numpy as jnp;"
        "x = hw.low_latency_jit(lambda a: a * 2)(jnp.arange(3.0));"
        "print(hw.cpu_dispatch_is_synchronous(), [float(v) for v in x])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "True [0.0, 2.0, 4.0]"


def test_control_loop_command_runs_the_sim_pair_with_synchronous_dispatch(tmp_path):
    """``mrjax control loop``: a fresh process, synchronous CPU dispatch, Case A through run_fixed_rate."""
    import json
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "mrjax.cli", "control", "loop", "--ticks", "40", "--out", str(tmp_path)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads((tmp_path / "loop_A.json").read_text())
    assert res["fault"] is None and res["ticks"] == 40
    assert res["cpu_sync_dispatch"] is True and res["sync_dispatch_note"] is None
    assert 0 < res["compute_p50_us"] <= res["compute_p99_us"] <= res["compute_max_us"]
    assert res["max_relative_position_error_m"] < 5.1e-3  # the dissertation's hardware bound (Ch. 8.4)
    bad = subprocess.run(cmd[:5] + ["--ticks", "0"], capture_output=True, text=True, timeout=300)
    assert bad.returncode != 0 and "--ticks" in bad.stderr

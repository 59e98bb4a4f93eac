"""A fixed-rate control loop that runs a jitted controller on an arm backend (Ch. 8.4).

The controller is the same jitted function used in simulation. It is compiled
before the loop starts (one call on the current state) and the loop checks that
it is never recompiled inside. Every tick: read the state, check it (finite,
fresh: the watchdog), call the controller, check its command (finite), clamp
it (joint speed limits; no motion that would cross a joint limit within the
next period), send it, and wait for the next deadline. Any fault (stale or
non-finite state, non-finite command, a recompilation, an exception) stops the
arm with a zero-velocity command and ends the loop with the fault recorded.

Timing uses a :class:`Clock`; :class:`MonotonicClock` sleeps in real time (and
busy-waits the last fraction of a millisecond, so 1 kHz is reachable), while a
simulated backend can pass a clock that advances its physics instead.
"""

from __future__ import annotations

import contextlib
import gc
import os
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Protocol

import numpy as np

from mrjax._errors import InputError
from mrjax.hw._interface import ArmInterface, JointState
from mrjax.hw._latency import cpu_dispatch_is_synchronous


class Clock(Protocol):
    def now(self) -> float: ...

    def sleep_until(self, t: float) -> None: ...


class MonotonicClock:
    """Wall clock (``time.perf_counter``); sleeps, then spins the last ``spin_s`` seconds."""

    def __init__(self, spin_s: float = 5e-4):
        self.spin_s = float(spin_s)

    def now(self) -> float:
        return time.perf_counter()

    def sleep_until(self, t: float) -> None:
        dt = t - time.perf_counter() - self.spin_s
        if dt > 0:
            time.sleep(dt)
        while time.perf_counter() < t:
            pass


@contextlib.contextmanager
def realtime(priority: Optional[int] = None):
    """Real-time settings for a latency-critical section; everything is restored on exit.

    Inside: Python's garbage collector is off (after a collection and ``gc.freeze``,
    so no collection pause lands in a control period) and, when ``priority`` is given,
    the calling thread runs under ``SCHED_FIFO`` at that priority (Linux; needs
    CAP_SYS_NICE). Pin the *process* before JAX starts (``taskset -c N python ...``)
    for the shortest latency: on a CPU, XLA splits large operations over its thread
    pool, and the hand-off between cores costs far more than a controller step. For
    the same reason, start a real-time process with :func:`use_synchronous_cpu_dispatch`.

    Args:
        priority: SCHED_FIFO priority 1..99, or None to leave the scheduler alone.

    Yields:
        dict of what was applied: ``gc_disabled``, ``sched_fifo`` (bool), ``cpus``
        (the cores the process may run on), ``sched_error`` (why FIFO was refused) and
        ``cpu_sync_dispatch`` (whether JAX runs CPU computations on the calling thread;
        see :func:`use_synchronous_cpu_dispatch`, which must be called at process start).

    >>> with realtime() as rt:
    ...     rt["gc_disabled"]
    True
    """
    if priority is not None and not (isinstance(priority, int) and 1 <= priority <= 99):
        raise InputError(f"priority: expected an integer SCHED_FIFO priority 1..99 or None, got {priority!r}")
    info = {"gc_disabled": False, "sched_fifo": False, "sched_error": None, "cpus": None,
            "cpu_sync_dispatch": cpu_dispatch_is_synchronous()}
    try:
        info["cpus"] = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        pass
    was_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    info["gc_disabled"] = True
    old_policy = old_param = None
    if priority is not None:
        try:
            old_policy, old_param = os.sched_getscheduler(0), os.sched_getparam(0)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            info["sched_fifo"] = True
        except (AttributeError, OSError) as e:
            info["sched_error"] = f"{type(e).__name__}: {e}"
    try:
        yield info
    finally:
        if info["sched_fifo"]:
            os.sched_setscheduler(0, old_policy, old_param)
        gc.unfreeze()
        if was_enabled:
            gc.enable()


@dataclass(frozen=True)
class LoopConfig:
    """Settings of :func:`run_fixed_rate`.

    Attributes:
        rate_hz: control rate (100 Hz as in Ch. 8.4; 1 kHz capable).
        stale_periods: the watchdog trips when the state is older than this many periods.
        limit_margin: keep this far [rad] inside the joint limits.
        max_ticks: stop after this many ticks (None: run until ``should_stop``).
        realtime: run the loop inside :func:`realtime` (gc off, and SCHED_FIFO at
            ``rt_priority`` when that is given).
        rt_priority: SCHED_FIFO priority 1..99 for the loop, or None.
    """

    rate_hz: float = 100.0
    stale_periods: float = 3.0
    limit_margin: float = 0.0
    max_ticks: Optional[int] = None
    realtime: bool = False
    rt_priority: Optional[int] = None

    def __post_init__(self):
        if not (self.rate_hz > 0 and np.isfinite(self.rate_hz)):
            raise InputError(f"rate_hz: expected a positive finite rate, got {self.rate_hz}")
        if not self.stale_periods > 0:
            raise InputError(f"stale_periods: expected > 0, got {self.stale_periods}")
        if self.limit_margin < 0:
            raise InputError(f"limit_margin: expected >= 0, got {self.limit_margin}")
        if self.rt_priority is not None and not (isinstance(self.rt_priority, int) and 1 <= self.rt_priority <= 99):
            raise InputError(f"rt_priority: expected an integer SCHED_FIFO priority 1..99 or None, got {self.rt_priority!r}")


@dataclass
class LoopReport:
    """What happened in a run: tick count, timing statistics and the fault, if any."""

    ticks: int = 0
    deadline_misses: int = 0
    clamped_ticks: int = 0
    fault: Optional[str] = None
    compute_s: list = field(default_factory=list)
    period_s: list = field(default_factory=list)
    compile_s: float = 0.0
    realtime: Optional[dict] = None

    def summary(self) -> dict:
        c = np.asarray(self.compute_s) if self.compute_s else np.zeros(1)
        p = np.asarray(self.period_s) if self.period_s else np.zeros(1)
        return {
            "ticks": self.ticks,
            "deadline_misses": self.deadline_misses,
            "clamped_ticks": self.clamped_ticks,
            "fault": self.fault,
            "compile_s": self.compile_s,
            "realtime": self.realtime,
            "compute_p50_s": float(np.percentile(c, 50)),
            "compute_p99_s": float(np.percentile(c, 99)),
            "compute_max_s": float(c.max()),
            "period_p50_s": float(np.percentile(p, 50)),
            "period_p99_s": float(np.percentile(p, 99)),
        }


def clamp_command(qdot, q, q_min, q_max, qdot_max, dt, margin=0.0):
    """Clamp a joint velocity command to speed limits and to the joint limits over ``dt``.

    Returns:
        (clamped command, whether anything was changed).
    """
    qdot = np.asarray(qdot, float)
    out = np.clip(qdot, -qdot_max, qdot_max)
    lo = (q_min + margin - q) / dt  # most negative speed that stays inside over dt
    hi = (q_max - margin - q) / dt
    out = np.minimum(np.maximum(out, np.minimum(lo, 0.0)), np.maximum(hi, 0.0))
    return out, bool(np.any(out != qdot))


def _cache_size(fn) -> Optional[int]:
    size = getattr(fn, "_cache_size", None)
    return int(size()) if callable(size) else None


def run_fixed_rate(
    controller: Callable[[Any, np.ndarray, np.ndarray, float], tuple],
    robot: ArmInterface,
    controller_state: Any = None,
    *,
    config: LoopConfig = LoopConfig(),
    clock: Optional[Clock] = None,
    should_stop: Optional[Callable[[int, JointState], bool]] = None,
    on_tick: Optional[Callable[[int, JointState, np.ndarray, Any], None]] = None,
) -> LoopReport:
    """Run ``controller`` on ``robot`` at a fixed rate until done or a fault.

    Args:
        controller: a jitted function ``(controller_state, q, qdot, t) ->
            (qdot_cmd (n,), new_controller_state)``; compiled here before the loop; ``t`` is the seconds since the
            loop's start on ``clock``, counted from after the compilation.
        robot: the arm backend (e.g. a :class:`~mrjax.hw.CombinedArm`).
        controller_state: the controller's carried state (pytree), if any.
        config: rate, watchdog and limit settings.
        clock: timing source (default: :class:`MonotonicClock`).
        should_stop: called after every tick; True ends the run cleanly.
        on_tick: called after every tick with (tick, state, command, controller_state).

    Returns:
        A :class:`LoopReport`; ``fault`` is None after a clean stop. After any
        fault the robot has been sent zero velocity and ``stop()``.
    """
    import jax

    if not isinstance(robot, ArmInterface):
        raise InputError(f"robot: expected an ArmInterface backend, got {type(robot).__name__}")
    clock = clock or MonotonicClock()
    dt = 1.0 / config.rate_hz
    stale_s = config.stale_periods * dt
    n = int(robot.n_dof)
    zero = np.zeros(n)
    report = LoopReport()

    def fault(msg: str) -> LoopReport:
        report.fault = msg
        try:
            robot.command_velocity(zero)
        finally:
            robot.stop()
        return report

    state = robot.read()
    try:
        t0 = time.perf_counter()
        # Two warm-up calls: the second sees the state type the controller returns
        # (e.g. a Python int in, an int32 array out), so both variants are compiled.
        cmd, cs1 = controller(controller_state, np.asarray(state.q), np.asarray(state.qdot), 0.0)
        cmd, _ = controller(cs1, np.asarray(state.q), np.asarray(state.qdot), 0.0)
        jax.block_until_ready(cmd)
        report.compile_s = time.perf_counter() - t0
    except Exception as e:  # noqa: BLE001
        return fault(f"controller failed while compiling: {type(e).__name__}: {e}")
    n_compiled = _cache_size(controller)
    if np.shape(cmd) != (n,):
        return fault(f"controller returned a command of shape {np.shape(cmd)}, expected ({n},)")

    # the controller's time starts after compiling: on a real-time clock the compile takes seconds, which the
    # first tick must not see (a reference sampled at t would have jumped ahead by them)
    t_start = clock.now()
    rt = realtime(config.rt_priority) if config.realtime else contextlib.nullcontext()
    with rt as rt_info:
        report.realtime = rt_info
        early = _ticks(controller, robot, controller_state, config, clock, should_stop, on_tick, report,
                       fault, n_compiled, t_start, dt, stale_s)
    if early is not None:
        return early
    robot.command_velocity(zero)
    robot.stop()
    return report


def _ticks(controller, robot, controller_state, config, clock, should_stop, on_tick, report, fault, n_compiled,
           t_start, dt, stale_s):
    """The loop of :func:`run_fixed_rate`; returns the fault report, or None after a clean stop."""
    deadline = clock.now()
    last_tick = None
    tick = 0
    try:
        while config.max_ticks is None or tick < config.max_ticks:
            now = clock.now()
            if last_tick is not None:
                report.period_s.append(now - last_tick)
            last_tick = now
            state = robot.read()
            if not (np.all(np.isfinite(state.q)) and np.all(np.isfinite(state.qdot))):
                return fault(f"non-finite joint state at tick {tick}")
            if now - state.stamp > stale_s:
                return fault(f"stale joint state at tick {tick}: {now - state.stamp:.4f} s old (limit {stale_s:.4f} s)")
            c0 = time.perf_counter()
            cmd, controller_state = controller(controller_state, state.q, state.qdot, now - t_start)
            cmd = np.asarray(cmd, dtype=float)
            report.compute_s.append(time.perf_counter() - c0)
            if n_compiled is not None and _cache_size(controller) != n_compiled:
                return fault(f"controller was recompiled inside the loop at tick {tick}")
            if not np.all(np.isfinite(cmd)):
                return fault(f"non-finite command at tick {tick}")
            cmd, clamped = clamp_command(cmd, state.q, robot.q_min, robot.q_max, robot.qdot_max, dt, config.limit_margin)
            report.clamped_ticks += int(clamped)
            robot.command_velocity(cmd)
            report.ticks = tick = tick + 1
            if on_tick is not None:
                on_tick(tick, state, cmd, controller_state)
            if should_stop is not None and should_stop(tick, state):
                break
            deadline += dt
            if clock.now() > deadline:
                report.deadline_misses += 1
                deadline = clock.now()  # re-phase instead of bursting to catch up
            else:
                clock.sleep_until(deadline)
    except KeyboardInterrupt:
        fault("interrupted")
        raise
    except Exception as e:  # noqa: BLE001
        return fault(f"{type(e).__name__} at tick {tick}: {e}")
    return None

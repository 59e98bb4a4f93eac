"""mrjax.hw: the same jitted controller on arms at a fixed rate (Ch. 8.4).

- :class:`ArmInterface` — read joint state, command joint velocities, limits.
- :class:`CombinedArm` — several arms presented as one robot (the dissertation's
  ros_control plugin abstracted the Jaco and the LWR4+ as a single robot).
- :func:`run_fixed_rate` — fixed-rate loop (100 Hz default, 1 kHz capable):
  compiled before the loop, never recompiled inside, deadline statistics,
  watchdog on stale state, velocity/position clamps, safe stop on any fault;
  ``LoopConfig(realtime=True, rt_priority=...)`` runs it with the garbage collector
  off and under SCHED_FIFO (:func:`realtime`).
- :func:`use_synchronous_cpu_dispatch`, :func:`low_latency_jit`, :func:`compile_low_latency`
  — shorter batch-1 calls on a CPU (run computations on the calling thread; no
  thread pool for the controller's small products).
- :class:`UdpArm`, :class:`UdpArmServer` — the loop in one process, the arm behind a UDP
  bridge in another (a small documented protocol: command timeout, one controller at a
  time, stale and malformed datagrams dropped; with a shared ``key``, HMAC-SHA256-tagged
  datagrams and a session per connection, so forged and replayed ones are dropped;
  :mod:`mrjax.hw._udp`).
- :class:`SimArmPair` — a MuJoCo arm pair with low-level velocity servos of
  different quality (the Jaco's was fixed and slow) and a simulated clock.

Vendor transports (ROS 2, Kinova Kortex, KUKA FRI) are not part of this release:
each needs its vendor SDK, which is not on PyPI. A bridge beside the robot that
speaks the UDP protocol (a few dozen lines of C++ in an FRI or Kortex loop, or
:class:`UdpArmServer` around the SDK's Python binding) connects one.
"""

from mrjax.hw._interface import ArmInterface, CombinedArm, JointState
from mrjax.hw._latency import (
    LOW_LATENCY_CPU_OPTIONS,
    compile_low_latency,
    cpu_dispatch_is_synchronous,
    low_latency_jit,
    use_synchronous_cpu_dispatch,
)
from mrjax.hw._loop import LoopConfig, LoopReport, MonotonicClock, clamp_command, realtime, run_fixed_rate
from mrjax.hw._policy import base_pose, controller_policy
from mrjax.hw._sim import SimArmPair, SimClock
from mrjax.hw._udp import UdpArm, UdpArmServer

__all__ = [
    "LOW_LATENCY_CPU_OPTIONS",
    "ArmInterface",
    "CombinedArm",
    "JointState",
    "LoopConfig",
    "LoopReport",
    "MonotonicClock",
    "SimArmPair",
    "base_pose",
    "controller_policy",
    "SimClock",
    "UdpArm",
    "UdpArmServer",
    "clamp_command",
    "compile_low_latency",
    "cpu_dispatch_is_synchronous",
    "low_latency_jit",
    "realtime",
    "run_fixed_rate",
    "use_synchronous_cpu_dispatch",
]

"""mrjax.hw's UDP transport (``UdpArm`` to a ``UdpArmServer`` in another process on the same host, loopback):
what a loop tick's I/O costs behind a bridge, against the in-process simulated arm pair.

Workload: 13 joints (the Jaco + LWR4+ pair's size). The bridge, a child process, serves an arm that integrates
its commands and logs when each one arrives; the loop side sends one command per tick at 1 kHz (paced by
``MonotonicClock``) and reads the newest state; the bridge streams states at 1 kHz. Figures: the loop side's
``read()`` + ``command_velocity()`` per tick; a command's one-way latency (sent by the loop, applied by the
bridge: both stamped with ``time.perf_counter``, one CLOCK_MONOTONIC on one Linux host); and a state's age when
the loop takes it (sent by the bridge, taken off the socket by ``read()``: at most about one bridge period plus
the delivery). Baseline in the same run: ``read()`` + ``command_velocity()`` of the in-process simulated pair
(``CombinedArm`` of ``SimArmPair``'s handles), paced the same way. The same session with a shared key
(HMAC-SHA256 tags, see *Authentication* in ``mrjax.hw._udp``) against the unkeyed one of the same run: what
authentication adds. CPU only; no JAX in the timed part.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

from benchmarks._harness import Rows, percentiles

_BRIDGE = r"""
import json, time, numpy as np
from mrjax import hw

class Arm:
    name, n_dof = "bench13", 13
    q_min, q_max, qdot_max = -np.full(13, 1e9), np.full(13, 1e9), np.full(13, 1e9)
    def __init__(self):
        self.q, self.qd, self.t, self.log, self.done = np.zeros(13), np.zeros(13), time.perf_counter(), [], False
    def read(self):
        t = time.perf_counter()
        self.q, self.t = self.q + self.qd * (t - self.t), t
        return hw.JointState(self.q.copy(), self.qd.copy(), t)
    def command_velocity(self, v):
        self.log.append((float(v[0]), time.perf_counter()))
        self.qd = np.asarray(v, float)
    def stop(self):
        self.qd, self.done = np.zeros(13), True

arm = Arm()
server = hw.UdpArmServer(arm, rate_hz=RATE, command_timeout=1.0, key=KEY)
print(json.dumps({"port": server.address[1]}), flush=True)
stats = server.serve(should_stop=lambda: arm.done, duration=600)
print(json.dumps({"log": arm.log, "stats": stats}), flush=True)
"""


def _paced(n, rate_hz, tick):
    """Call ``tick(i)`` ``n`` times at ``rate_hz``; returns the per-call seconds."""
    from mrjax import hw

    clock, dt = hw.MonotonicClock(), 1.0 / rate_hz
    out = np.empty(n)
    deadline = clock.now()
    for i in range(n):
        t0 = time.perf_counter()
        tick(i)
        out[i] = time.perf_counter() - t0
        deadline += dt
        clock.sleep_until(deadline)
    return out


def _session(n: int, rate: float, key):
    """One loop session against the bridge in a child process: per-tick I/O [s], command latencies [s] of the
    commands applied, state ages [s], commands lost, the bridge's stats."""
    from mrjax import hw

    child = subprocess.Popen([sys.executable, "-c", _BRIDGE.replace("RATE", str(rate)).replace("KEY", repr(key))],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        port = json.loads(child.stdout.readline())["port"]
        ua = hw.UdpArm(("127.0.0.1", port), key=key)
        cmd = np.zeros(13)
        sent = np.full(n, np.nan)
        age = np.full(n, np.nan)

        def tick(i):
            st = ua.read()
            age[i] = st.stamp - ua.peer_stamp
            cmd[0] = float(i)
            sent[i] = time.perf_counter()
            ua.command_velocity(cmd)

        io = _paced(n, rate, tick)
        ua.close()
        tail, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
    res = json.loads(tail.strip().splitlines()[-1])
    applied = {int(v): t for v, t in res["log"] if v >= 0}
    got = np.array([i for i in range(n) if i in applied])
    lat = np.array([applied[i] - sent[i] for i in got])
    return io, lat, age[np.isfinite(age)], n - len(got), res["stats"]


def run(quick: bool) -> dict:
    from mrjax import hw

    n, rate = (500, 1000.0) if quick else (5000, 1000.0)
    rows, notes = Rows(), []
    # the baseline: the in-process simulated pair
    pair = hw.SimArmPair()
    local = hw.CombinedArm(pair.handles)
    zero = np.zeros(local.n_dof)
    base = _paced(n, rate, lambda i: (local.read(), local.command_velocity(zero)))
    base_cmd = _paced(n, rate, lambda i: local.command_velocity(zero))
    key = bytes(range(32))
    io, lat, age, lost, stats = _session(n, rate, None)
    io_k, lat_k, _, lost_k, stats_k = _session(n, rate, key)
    # a second round of each, in the other order (a 2-core host's process wake-ups drift between sessions)
    io_k2, lat_k2, _, lost_k2, _ = _session(n, rate, key)
    io2, lat2, _, lost2, _ = _session(n, rate, None)
    io_a, lat_a, io_ka, lat_ka = (np.concatenate(x) for x in ((io, io2), (lat, lat2), (io_k, io_k2), (lat_k, lat_k2)))
    lost_a, lost_ka = lost + lost2, lost_k + lost_k2
    # what the tags cost in CPU time: one COMMAND packed with its tag, one STATE verified and unpacked
    from mrjax.hw import _udp

    v13, v26 = np.zeros(13), np.zeros(26)
    st_plain = _udp._pack(_udp.STATE, 13, 7, 0.0, v26)
    st_keyed = _udp._pack(_udp.STATE, 13, 7, 0.0, v26, key=key)
    reps = 2000 if quick else 20000

    def per_call(f):
        t0 = time.perf_counter()
        for _ in range(reps):
            f()
        return (time.perf_counter() - t0) / reps

    cpu_plain = per_call(lambda: (_udp._pack(_udp.COMMAND, 13, 8, 0.0, v13), _udp._unpack(st_plain, 13)))
    cpu_keyed = per_call(lambda: (_udp._pack(_udp.COMMAND, 13, 8, 0.0, v13, key=key),
                                  _udp._unpack(_udp._open(st_keyed, key), 13, _udp.VERSION_AUTH)))
    p_io, p_base = percentiles(io * 1e6), percentiles(base * 1e6)
    size = f"13 joints, {n} ticks at {rate:.0f} Hz"
    rows.append(dict(what="loop-side I/O per tick, read() + command_velocity(): UdpArm, bridge in another process "
                          "(p50)", size=size, dtype="float64", figure=p_io["p50"], unit="us",
                     baseline=p_base["p50"], ratio=p_io["p50"] / p_base["p50"]))
    rows.append(dict(what="loop-side I/O per tick, UdpArm (p99)", size=size, dtype="float64", figure=p_io["p99"], unit="us",
                     baseline=p_base["p99"], ratio=p_io["p99"] / p_base["p99"]))
    p_lat, p_bc = percentiles(lat * 1e6), percentiles(base_cmd * 1e6)
    rows.append(dict(what="command latency, sent by the loop -> applied by the bridge (p50)", size=size,
                     dtype="float64", figure=p_lat["p50"], unit="us", baseline=p_bc["p50"],
                     ratio=p_lat["p50"] / p_bc["p50"]))
    rows.append(dict(what="command latency, p99", size=size, dtype="float64", figure=p_lat["p99"], unit="us",
                     baseline=p_bc["p99"], ratio=p_lat["p99"] / p_bc["p99"]))
    p_age = percentiles(age * 1e6)
    rows.append(dict(what="state age when the loop reads it, sent by the bridge -> read() (p50)", size=size,
                     dtype="float64", figure=p_age["p50"], unit="us"))
    p_ia, p_la = percentiles(io_a * 1e6), percentiles(lat_a * 1e6)
    p_iok, p_latk = percentiles(io_ka * 1e6), percentiles(lat_ka * 1e6)
    size2 = f"13 joints, 2 x {n} ticks at {rate:.0f} Hz each, sessions alternating"
    rows.append(dict(what="with a shared key (HMAC-SHA256 tags): loop-side I/O per tick (p50), vs without", size=size2,
                     dtype="float64", figure=p_iok["p50"], unit="us", baseline=p_ia["p50"],
                     ratio=p_iok["p50"] / p_ia["p50"]))
    rows.append(dict(what="with a shared key: command latency (p50), vs without", size=size2, dtype="float64",
                     figure=p_latk["p50"], unit="us", baseline=p_la["p50"], ratio=p_latk["p50"] / p_la["p50"]))
    rows.append(dict(what="CPU time of one tick's packing: a COMMAND packed + a STATE unpacked, with tags vs without",
                     size=f"13 joints, {reps} calls", dtype="float64", figure=cpu_keyed * 1e6, unit="us",
                     baseline=cpu_plain * 1e6, ratio=cpu_keyed / cpu_plain))
    notes.append(f"state age p99 {p_age['p99']:.0f} us (the bridge streams at {rate:.0f} Hz: up to one period "
                 f"old plus delivery); commands lost {lost} of {n} (the key rows: {lost_ka} and {lost_a} of {2 * n} with "
                 f"and without); bridge stats {stats}, with the key {stats_k}. Per-tick I/O on a shared host is "
                 f"mostly the sendto/recv system calls and waking the other process, which drift by tens of us "
                 f"between sessions; the packing row isolates what the tags cost. Baselines: the "
                 f"in-process pair's read() + command_velocity() per tick, and its command_velocity() call for the "
                 f"latency rows (in process a command is applied when the call returns).")
    return {"title": "UDP transport of mrjax.hw (loopback, bridge in another process)", "rows": rows,
            "notes": " ".join(notes)}

"""mrjax.hw's UDP transport: the wire format as its docstring documents it (packed here with ``struct`` directly),
the bridge's safety rules, and the fixed-rate loop driving an arm behind a bridge in another thread and process."""

from __future__ import annotations

import json
import socket
import struct
import subprocess
import sys
import threading
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrjax import hw
from mrjax._errors import InputError

HDR = "<4sBBHId"  # magic, version, kind, n, seq, stamp: the documented header
HELLO, INFO, STATE, COMMAND, STOP = 1, 2, 3, 4, 5


def dgram(kind, n, seq, values=(), tail=b"", magic=b"MRJX", version=1):
    return struct.pack(HDR, magic, version, kind, n, seq, 0.0) + struct.pack(f"<{len(values)}d", *values) + tail


def parse(data):
    magic, version, kind, n, seq, stamp = struct.unpack_from(HDR, data)
    k = (len(data) - 20) // 8
    return kind, n, seq, np.array(struct.unpack_from(f"<{k}d", data, 20)), data[20 + 8 * k:]


class RecArm:
    """A real-time arm that integrates its commanded velocity at each read and records every call."""

    def __init__(self, n=3, q0=(0.1, -0.2, 0.3)):
        self.name, self.n_dof = "rec", n
        self.q_min, self.q_max = -np.full(n, 2.0), np.full(n, 2.0)
        self.qdot_max = np.array([0.5, 1.0, 1.5])[:n]
        self.q, self.qd = np.array(q0, float)[:n], np.zeros(n)
        self.t = time.perf_counter()
        self.commands, self.stops, self.stop_times = [], 0, []
        self.lock = threading.Lock()

    def read(self):
        with self.lock:
            t = time.perf_counter()
            self.q = self.q + self.qd * (t - self.t)
            self.t = t
            return hw.JointState(self.q.copy(), self.qd.copy(), t)

    def command_velocity(self, qdot):
        self.read()
        with self.lock:
            self.qd = np.array(qdot, float)
            self.commands.append(self.qd.copy())

    def stop(self):
        self.read()
        with self.lock:
            self.qd = np.zeros(self.n_dof)
            self.stops += 1
            self.stop_times.append(time.perf_counter())


@pytest.fixture
def bridge():
    """A RecArm served by a UdpArmServer in a thread; yields (server, arm)."""
    arm = RecArm()
    server = hw.UdpArmServer(arm, rate_hz=500.0, command_timeout=0.05)
    th = threading.Thread(target=server.serve, daemon=True)
    th.start()
    yield server, arm
    server.shutdown()
    th.join(5)
    server.close()


def _wait(cond, timeout=2.0):
    t_end = time.perf_counter() + timeout
    while not cond():
        if time.perf_counter() > t_end:
            return False
        time.sleep(0.002)
    return True


def test_udp_arm_gets_the_bridges_arm_bitwise(bridge):
    server, arm = bridge
    with hw.UdpArm(server.address) as ua:
        assert ua.name == "rec" and ua.n_dof == 3
        for a, b in ((ua.q_min, arm.q_min), (ua.q_max, arm.q_max), (ua.qdot_max, arm.qdot_max)):
            assert a.tobytes() == b.tobytes()
        st = ua.read()
        assert st.q.tobytes() == arm.q.tobytes()  # still: the arm has not moved
        assert abs(st.stamp - time.perf_counter()) < 0.1
        cmd = np.array([0.123456789012345, -3.0, 1e-300])  # the second beyond qdot_max: clipped by the bridge
        ua.command_velocity(cmd)
        assert _wait(lambda: len(arm.commands) == 1)
        assert arm.commands[0].tobytes() == np.array([0.123456789012345, -1.0, 1e-300]).tobytes()
        assert server.stats["clipped"] == 1 and server.stats["commands"] == 1
        with pytest.raises(InputError, match="qdot"):
            ua.command_velocity(np.zeros(4))
        with pytest.raises(InputError, match="non-finite"):
            ua.command_velocity([0.0, np.nan, 0.0])
    assert _wait(lambda: arm.stops >= 1)  # close() sent STOP
    assert server.stats["stops"] >= 1


def test_loop_over_udp_delivers_every_command_and_converges():
    """run_fixed_rate with a jitted P controller on an arm behind the bridge: the commands the bridge applied are
    exactly the loop's (bitwise, in order, the final zero included) and q converges to the goal as exp(-K t)."""
    arm = RecArm()
    server = hw.UdpArmServer(arm, rate_hz=1000.0)
    th = threading.Thread(target=server.serve, daemon=True)
    th.start()
    goal, K = jnp.array([0.4, 0.2, -0.1]), 4.0

    @jax.jit
    def ctrl(s, q, qd, t):
        return K * (goal - q), s

    sent = []
    try:
        with hw.UdpArm(server.address) as ua:
            rep = hw.run_fixed_rate(ctrl, ua, config=hw.LoopConfig(rate_hz=100.0, max_ticks=80, stale_periods=20),
                                    on_tick=lambda k, st, cmd, cs: sent.append(np.array(cmd)))
            assert _wait(lambda: len(arm.commands) == len(sent) + 1)
    finally:
        server.shutdown()
        th.join(5)
        server.close()
    assert rep.fault is None and rep.ticks == 80
    got = np.stack(arm.commands)
    assert got[:-1].tobytes() == np.stack(sent).tobytes() and not got[-1].any()
    e0 = np.linalg.norm(np.array([0.1, -0.2, 0.3]) - goal)
    e = np.linalg.norm(arm.read().q - goal)
    assert e < 0.15 * e0  # exp(-4 * 0.8 s) = 0.04 with the state up to a few ms old and the first ticks clamped
    assert server.stats["timeouts"] == 0 and server.stats["malformed"] == 0


def test_bridge_stops_the_arm_when_commands_stop_or_on_stop(bridge):
    server, arm = bridge
    ua = hw.UdpArm(server.address)
    ua.command_velocity([0.1, 0.1, 0.1])
    t_cmd = time.perf_counter()
    assert _wait(lambda: arm.stops == 1)  # the loop went silent: the command timeout stops the arm
    waited = arm.stop_times[0] - t_cmd
    assert 0.05 <= waited < 0.05 + 0.5, waited  # a few 2 ms periods, with room for a loaded CI machine
    assert server.stats["timeouts"] == 1 and not arm.qd.any()
    time.sleep(0.1)
    assert arm.stops == 1  # once, not every period
    ua.command_velocity([0.1, 0.0, 0.0])
    ua.stop(repeats=1)
    assert _wait(lambda: arm.stops == 2)
    assert arm.stop_times[1] - arm.stop_times[0] > 0.1 and server.stats["stops"] == 1
    ua._sock.close()  # no close(): nothing more is sent


def test_watchdog_trips_when_the_bridge_goes_silent(bridge):
    server, arm = bridge

    @jax.jit
    def ctrl(s, q, qd, t):
        return jnp.zeros_like(q), s

    with hw.UdpArm(server.address) as ua:
        rep = hw.run_fixed_rate(ctrl, ua, config=hw.LoopConfig(rate_hz=100.0, max_ticks=200, stale_periods=10),
                                on_tick=lambda k, st, cmd, cs: server.shutdown() if k == 20 else None)
    assert rep.fault is not None and "stale joint state" in rep.fault, rep.fault
    assert 20 < rep.ticks <= 32  # stale after 10 periods without a state (fewer ticks if deadlines were missed)


def test_bridge_drops_bad_datagrams_and_refuses_a_second_controller(bridge):
    server, arm = bridge
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.settimeout(1.0)
    s.sendto(dgram(HELLO, 0, 10), server.address)
    kind, n, _, vals, tail = parse(s.recv(65507))
    assert kind == INFO and n == 3 and tail == b"rec"
    assert np.array_equal(vals, np.concatenate([arm.q_min, arm.q_max, arm.qdot_max]))
    kind, n, _, vals, _ = parse(s.recv(65507))  # the state stream to this client
    assert kind == STATE and n == 3 and vals.shape == (6,)
    bad = [dgram(COMMAND, 3, 11, [0.1, 0.1, 0.1], magic=b"XXXX"),  # another magic
           dgram(COMMAND, 3, 12, [0.1, 0.1, 0.1], version=2),  # another version
           dgram(COMMAND, 3, 13, [0.1, 0.1]),  # size does not match n
           dgram(COMMAND, 2, 14, [0.1, 0.1]),  # the wrong n
           dgram(COMMAND, 3, 15, [0.1, np.nan, 0.1]),  # non-finite
           dgram(9, 3, 16, [0.1, 0.1, 0.1]),  # unknown kind
           dgram(STATE, 3, 17, [0.0] * 6),  # a kind the bridge does not take
           b"MRJX"]  # truncated
    for d in bad:
        s.sendto(d, server.address)
    s.sendto(dgram(COMMAND, 3, 20, [0.2, 0.0, 0.0]), server.address)
    s.sendto(dgram(COMMAND, 3, 19, [0.3, 0.0, 0.0]), server.address)  # older than 20: reordered
    s.sendto(dgram(COMMAND, 3, 20, [0.3, 0.0, 0.0]), server.address)  # a duplicate
    assert _wait(lambda: server.stats["malformed"] + server.stats["stale"] >= len(bad) + 2)
    time.sleep(0.01)
    assert [c.tolist() for c in arm.commands] == [[0.2, 0.0, 0.0]]
    assert server.stats["malformed"] == len(bad) and server.stats["stale"] == 2
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.sendto(dgram(COMMAND, 3, 1000, [0.4, 0.0, 0.0]), server.address)  # not the client
    s.sendto(dgram(COMMAND, 3, 21, [0.2, 0.0, 0.0]), server.address)  # keeps the first controller live
    other.sendto(dgram(HELLO, 0, 1), server.address)  # refused: commands are live
    assert _wait(lambda: server.stats["refused"] == 1 and server.stats["foreign"] == 1)
    assert server.client == s.getsockname() or server.client[1] == s.getsockname()[1]
    assert all(c[0] != 0.4 for c in arm.commands)
    # the serial-number rule across the 32-bit wrap: 2**32 - 1 then 0 is newer
    s.sendto(dgram(HELLO, 0, 2**32 - 2), server.address)
    s.sendto(dgram(COMMAND, 3, 2**32 - 1, [0.01, 0.0, 0.0]), server.address)
    s.sendto(dgram(COMMAND, 3, 0, [0.02, 0.0, 0.0]), server.address)
    assert _wait(lambda: len(arm.commands) >= 4)
    assert [c[0] for c in arm.commands[-2:]] == [0.01, 0.02]
    s.sendto(dgram(STOP, 0, 1), server.address)
    assert _wait(lambda: arm.stops >= 1)
    other.sendto(dgram(HELLO, 0, 1), server.address)  # now it may take over
    other.settimeout(1.0)
    assert parse(other.recv(65507))[0] == INFO and server.client[1] == other.getsockname()[1]
    s.close()
    other.close()


def test_udp_arm_drops_stale_foreign_and_bad_states():
    """A bridge played by a raw socket with the documented format."""
    br = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    br.bind(("127.0.0.1", 0))
    box = {}

    def play():
        data, client = br.recvfrom(65507)
        assert parse(data)[0] == HELLO
        box["client"] = client
        br.sendto(dgram(INFO, 2, 1, [-1.0, -2.0, 1.0, 2.0, 0.5, 0.5], tail="arm é".encode()), client)
        br.sendto(dgram(STATE, 2, 5, [0.1, 0.2, 0.0, 0.0]), client)

    th = threading.Thread(target=play)
    th.start()
    ua = hw.UdpArm(br.getsockname(), timeout=2.0)
    th.join()
    assert ua.name == "arm é" and ua.n_dof == 2 and ua.q_min.tolist() == [-1.0, -2.0]
    assert ua.read().q.tolist() == [0.1, 0.2]
    client = box["client"]
    br.sendto(dgram(STATE, 2, 4, [9.0, 9.0, 0.0, 0.0]), client)  # older
    br.sendto(dgram(STATE, 2, 6, [np.inf, 9.0, 0.0, 0.0]), client)  # non-finite
    br.sendto(dgram(STATE, 3, 7, [9.0] * 6), client)  # the wrong n
    fake = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fake.sendto(dgram(STATE, 2, 50, [9.0, 9.0, 0.0, 0.0]), client)  # not the bridge
    br.sendto(dgram(STATE, 2, 8, [0.3, 0.4, 0.1, 0.0]), client)
    time.sleep(0.05)
    st = ua.read()
    assert st.q.tolist() == [0.3, 0.4] and st.qdot.tolist() == [0.1, 0.0]
    assert ua.stats["stale"] == 1 and ua.stats["malformed"] == 2 and ua.stats["foreign"] == 1
    ua.command_velocity([0.25, -0.5])
    kind, n, seq, vals, _ = parse(br.recv(65507))
    assert (kind, n, vals.tolist()) == (COMMAND, 2, [0.25, -0.5])
    ua.close()
    stops = [parse(br.recv(65507)) for _ in range(3)]
    assert [k for k, *_ in stops] == [STOP] * 3 and [q for _, _, q, _, _ in stops] == [seq + 1, seq + 2, seq + 3]
    ua.stop()  # after close: a no-op
    br.close()
    fake.close()


def test_bad_input_and_no_bridge_are_named():
    with pytest.raises(InputError, match="address"):
        hw.UdpArm("localhost")
    with pytest.raises(InputError, match="address"):
        hw.UdpArm(("localhost", 70000))
    with pytest.raises(InputError, match="timeout"):
        hw.UdpArm(("127.0.0.1", 9), timeout=0)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))  # a port that never answers
    port = s.getsockname()[1]
    t0 = time.perf_counter()
    with pytest.raises(TimeoutError, match=f"127.0.0.1:{port}"):
        hw.UdpArm(("127.0.0.1", port), timeout=0.3)
    assert time.perf_counter() - t0 < 1.0
    s.close()
    with pytest.raises(InputError, match="arm"):
        hw.UdpArmServer(object())
    with pytest.raises(InputError, match="rate_hz"):
        hw.UdpArmServer(RecArm(), rate_hz=0.0)
    with pytest.raises(InputError, match="command_timeout"):
        hw.UdpArmServer(RecArm(), command_timeout=float("nan"))


def test_control_loop_drives_the_simulated_pair_behind_a_bridge_process(tmp_path):
    """``mrjax control bridge`` serves the MuJoCo Jaco + LWR4+ pair in real time in one process; ``mrjax control
    loop --udp`` runs Case A against it from another: every command arrives, and the relative position error stays
    within the dissertation's hardware bound, as in process."""
    br = subprocess.Popen([sys.executable, "-m", "mrjax.cli", "control", "bridge", "--duration", "240"],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = json.loads(br.stdout.readline())
        assert first["n_dof"] == 13
        cmd = [sys.executable, "-m", "mrjax.cli", "control", "loop", "--udp", first["listening"], "--ticks", "100",
               "--stale-periods", "50", "--out", str(tmp_path)]  # the watchdog patient on a loaded CI machine
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr[-2000:]
        res = json.loads((tmp_path / "loop_A.json").read_text())
        assert res["transport"].startswith("udp") and res["fault"] is None and res["ticks"] == 100
        assert res["max_relative_position_error_m"] < 5.1e-3  # Ch. 8.4's hardware bound, as the in-process loop
        assert res["clamped_ticks"] == 0
    finally:
        br.terminate()
        tail, err = br.communicate(timeout=60)
    stats = json.loads(tail.strip().splitlines()[-1])["stats"]
    assert stats["commands"] == 101 and stats["timeouts"] == 0 and stats["stops"] >= 1, (stats, err[-500:])
    assert stats["malformed"] == 0 and stats["stale"] == 0

"""mrjax.hw's UDP transport: the wire format as its docstring documents it (packed here with ``struct`` directly),
the bridge's safety rules, and the fixed-rate loop driving an arm behind a bridge in another thread and process."""

from __future__ import annotations

import hashlib
import hmac
import json
import os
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


def served(key=None):
    """A RecArm behind a UdpArmServer(key=key) in a thread: (server, arm, stop)."""
    arm = RecArm()
    server = hw.UdpArmServer(arm, rate_hz=500.0, command_timeout=0.05, key=key)
    th = threading.Thread(target=server.serve, daemon=True)
    th.start()

    def stop():
        server.shutdown()
        th.join(5)
        server.close()

    return server, arm, stop


@pytest.fixture
def bridge():
    """A RecArm served by an unkeyed UdpArmServer in a thread; yields (server, arm)."""
    server, arm, stop = served()
    yield server, arm
    stop()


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
    t_cmd = time.perf_counter()  # before the send: the bridge may take the command before command_velocity returns
    ua.command_velocity([0.1, 0.1, 0.1])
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


KEY = bytes(range(32))


def tag(key, data, context=b""):
    """The documented tag: the first 16 bytes of HMAC-SHA256 over context + datagram."""
    return hmac.new(key, context + data, hashlib.sha256).digest()[:16]


def test_keyed_session_and_mismatched_keys():
    server, arm, stop = served(KEY)
    try:
        with hw.UdpArm(server.address, key=KEY) as ua:
            assert ua.name == "rec" and ua.q_max.tobytes() == arm.q_max.tobytes()
            assert ua.read().q.tobytes() == arm.q.tobytes()
            ua.command_velocity([0.125, 0.0, -0.25])
            assert _wait(lambda: len(arm.commands) == 1)
            assert arm.commands[0].tolist() == [0.125, 0.0, -0.25]
            assert _wait(lambda: ua.read() is not None and ua.stats["states"] > 3)
            assert ua.stats["unauthenticated"] == 0 and server.stats["sessions"] == 1
        assert _wait(lambda: arm.stops >= 1)
        n_cmd = len(arm.commands)
        with pytest.raises(TimeoutError, match="same key"):  # another key
            hw.UdpArm(server.address, key=bytes(32), timeout=0.3)
        with pytest.raises(TimeoutError, match="same key"):  # no key
            hw.UdpArm(server.address, timeout=0.3)
        assert server.stats["unauthenticated"] >= 2 and len(arm.commands) == n_cmd
    finally:
        stop()
    server, arm, stop = served(None)
    try:
        with pytest.raises(TimeoutError, match="same key"):  # a key the bridge does not have
            hw.UdpArm(server.address, key=KEY, timeout=0.3)
        assert server.stats["malformed"] >= 1 and server.client is None
    finally:
        stop()


def test_keyed_wire_format_as_documented():
    """A loop played by a raw socket, built from the docstring: HELLO with a nonce, INFO's tag over N_loop, the
    session key, tagged COMMAND/STATE; a tag under the wrong key, a replayed HELLO and a stale one are dropped."""
    server, arm, stop = served(KEY)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.settimeout(1.0)

    def recv_kind(kind):
        while True:
            d = s.recv(65507)
            if d[5] == kind:
                return d

    try:
        n_loop = b"\x07" * 16
        hello = struct.pack(HDR, b"MRJX", 2, HELLO, 0, 5, 0.0) + n_loop
        s.sendto(hello + tag(KEY, hello), server.address)
        info = recv_kind(INFO)
        body = info[:-16]
        assert info[-16:] == tag(KEY, body, n_loop) and info[-16:] != tag(KEY, body)
        magic, version, kind, n, _, _ = struct.unpack_from(HDR, body)
        assert (magic, version, kind, n) == (b"MRJX", 2, INFO, 3)
        n_bridge, name = body[20 + 72:20 + 72 + 16], body[20 + 72 + 16:]
        assert name == b"rec" and len(n_bridge) == 16
        k = hmac.new(KEY, b"MRJX session" + n_loop + n_bridge, hashlib.sha256).digest()
        state = recv_kind(STATE)
        assert state[-16:] == tag(k, state[:-16]) and len(state) == 20 + 48 + 16
        cmd = dgram(COMMAND, 3, 6, [0.1, 0.0, 0.0], version=2)
        s.sendto(cmd + tag(KEY, cmd), server.address)  # tagged with the long-term key, not the session's
        s.sendto(dgram(COMMAND, 3, 7, [0.1, 0.0, 0.0]), server.address)  # version 1: unauthenticated
        cmd = dgram(COMMAND, 3, 8, [0.3, 0.0, 0.0], version=2)
        s.sendto(cmd + tag(k, cmd), server.address)
        assert _wait(lambda: len(arm.commands) == 1)
        assert arm.commands[0].tolist() == [0.3, 0.0, 0.0] and server.stats["unauthenticated"] == 2
        s.sendto(hello + tag(KEY, hello), server.address)  # the same session's HELLO, older than 8: stale
        assert _wait(lambda: server.stats["stale"] == 1)
        hello9 = struct.pack(HDR, b"MRJX", 2, HELLO, 0, 9, 0.0) + n_loop
        s.sendto(hello9 + tag(KEY, hello9), server.address)  # newer: answered in the same session
        assert recv_kind(INFO)[20 + 72:20 + 72 + 16] == n_bridge and server.stats["sessions"] == 1
        s.sendto(cmd + tag(k, cmd), server.address)  # seq 8 again: stale even though its tag verifies
        stop_ = struct.pack(HDR, b"MRJX", 2, STOP, 0, 10, 0.0)
        s.sendto(stop_ + tag(k, stop_), server.address)
        assert _wait(lambda: arm.stops == 1) and server.stats["stale"] == 2 and len(arm.commands) == 1
    finally:
        s.close()
        stop()


@pytest.mark.parametrize("key", [None, KEY], ids=["no key", "key"])
def test_a_recorded_session_replayed_moves_the_arm_only_without_a_key(key):
    """A relay between loop and bridge records the loop's datagrams; after that loop and another one have come and
    gone, it replays them all (HELLO first) from the relay's address: without a key the bridge applies the
    recorded commands again; with one the replayed HELLO starts a new session and no command is applied."""
    server, arm, stop = served(key)
    relay = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    relay.bind(("127.0.0.1", 0))
    relay.settimeout(0.05)
    recorded, box, halt = [], {}, threading.Event()

    def forward():
        while not halt.is_set():
            try:
                data, src = relay.recvfrom(65507)
            except (socket.timeout, ConnectionRefusedError):
                continue
            if src == server.address:
                relay.sendto(data, box["loop"])
            else:
                box["loop"] = src
                recorded.append(data)
                relay.sendto(data, server.address)

    th = threading.Thread(target=forward, daemon=True)
    th.start()
    try:
        with hw.UdpArm(relay.getsockname(), key=key) as ua:
            for v in (0.1, 0.2, 0.3):
                ua.command_velocity([v, 0.0, 0.0])
            assert _wait(lambda: len(arm.commands) == 3)
        assert _wait(lambda: arm.stops >= 1)
        halt.set()
        th.join(5)
        with hw.UdpArm(server.address, key=key) as other:  # another loop's session in between
            assert other.read() is not None
        n_cmd = len(arm.commands)
        assert sum(d[5] == COMMAND for d in recorded) == 3
        for d in recorded:
            relay.sendto(d, server.address)
        if key is None:
            assert _wait(lambda: len(arm.commands) == n_cmd + 3)
        else:
            assert _wait(lambda: server.stats["unauthenticated"] >= 3)
            time.sleep(0.05)
            assert len(arm.commands) == n_cmd and server.stats["sessions"] == 3
    finally:
        relay.close()
        stop()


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
    for bad in ("a shared secret!", b"short", 12345):
        with pytest.raises(InputError, match="key"):
            hw.UdpArmServer(RecArm(), key=bad)
        with pytest.raises(InputError, match="key"):
            hw.UdpArm(("127.0.0.1", 9), key=bad)


def test_command_line_names_a_bad_key_file(tmp_path, capsys):
    from mrjax.cli import main

    missing = tmp_path / "no_such_key"
    assert main(["control", "loop", "--udp", "127.0.0.1:9", "--key-file", str(missing), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "mrjax control: error: --key-file" in err and "no_such_key" in err
    assert main(["control", "loop", "--key-file", str(missing), "--out", str(tmp_path)]) == 2  # no --udp
    assert "give --udp" in capsys.readouterr().err
    short = tmp_path / "short_key"
    short.write_bytes(b"12345")
    assert main(["control", "bridge", "--key-file", str(short), "--duration", "1"]) == 2
    assert "key: expected a shared secret of at least 16 bytes" in capsys.readouterr().err


def test_control_loop_drives_the_simulated_pair_behind_a_bridge_process(tmp_path):
    """``mrjax control bridge`` serves the MuJoCo Jaco + LWR4+ pair in real time in one process; ``mrjax control
    loop --udp`` runs Case A against it from another: every command arrives, and the relative position error stays
    within the dissertation's hardware bound, as in process. Both hold a shared secret (``--key-file``)."""
    key = tmp_path / "key"
    key.write_bytes(os.urandom(32))
    br = subprocess.Popen([sys.executable, "-m", "mrjax.cli", "control", "bridge", "--duration", "240",
                           "--key-file", str(key)],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = json.loads(br.stdout.readline())
        assert first["n_dof"] == 13 and first["authenticated"]
        cmd = [sys.executable, "-m", "mrjax.cli", "control", "loop", "--udp", first["listening"], "--ticks", "100",
               "--stale-periods", "50", "--key-file", str(key), "--out", str(tmp_path)]  # the watchdog patient on a loaded CI machine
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
    assert stats["malformed"] == 0 and stats["stale"] == 0 and stats["unauthenticated"] == 0
    assert stats["sessions"] == 1

"""UDP transport of mrjax.hw: the fixed-rate loop in one process, the arm's bridge in another (Ch. 8.4).

The dissertation's loop reached the Jaco and the LWR4+ through a ros_control hardware plugin that spoke to each
arm's native low-level controller at 100 Hz. In mrjax the loop needs only an :class:`~mrjax.hw.ArmInterface`:
:class:`UdpArm` is one that talks over UDP to a *bridge* process beside the robot, and :class:`UdpArmServer` is
that bridge for any ``ArmInterface`` (a vendor SDK's Python binding wrapped as one, or
:class:`~mrjax.hw.SimArmPair` for hardware-in-the-loop runs). The protocol is small enough to implement from this
docstring in a C++ real-time bridge (a KUKA FRI client, a Kortex low-level loop, a ROS 2 node).

Written by hand: ROS 2 and the vendors' SDKs are not installable from PyPI, and a velocity stream needs nothing
beyond ``socket`` and ``struct``; what matters is the safety rules below, which no general messaging library sets.

Wire format: one message per datagram, little-endian; a 20-byte header ``<4sBBHId`` (magic ``b"MRJX"``,
version 1, kind, n, seq, stamp [s, on the sender's clock]) and a float64 payload:

======== ============== ======== ==========================================================
kind      direction      n        payload
======== ============== ======== ==========================================================
HELLO 1   loop → bridge  0        none (sent until INFO comes back)
INFO 2    bridge → loop  joints   q_min, q_max, qdot_max (3n float64), then the name (UTF-8)
STATE 3   bridge → loop  joints   q [rad], qdot [rad/s] (2n float64)
COMMAND 4 loop → bridge  joints   qdot [rad/s] (n float64)
STOP 5    loop → bridge  0        none
======== ============== ======== ==========================================================

Rules:

- A receiver drops a datagram with another magic or version, an unknown kind, a size that does not match ``n``,
  the wrong ``n`` or non-finite values (``stats["malformed"]``), one from an address other than its peer's
  (``stats["foreign"]``), and one whose ``seq`` is not newer than the last it accepted from its peer
  (``stats["stale"]``: UDP may reorder; serial-number arithmetic, so the 32-bit count may wrap).
- Each side numbers its messages from 1; a HELLO starts the bridge's count of that loop's messages afresh.
- The bridge streams STATE at its own rate to the loop that last sent HELLO; it refuses a HELLO from another
  address while the current loop's commands are live (``stats["refused"]``: one controller at a time).
- The bridge applies a COMMAND at once, clipped to ``qdot_max``; it stops the arm (its ``stop()``) on STOP, and
  when no COMMAND has come for ``command_timeout`` seconds (``stats["timeouts"]``): a dead or stalled loop must
  not leave the arm moving at its last speed. The next COMMAND moves it again.
- The loop's :meth:`UdpArm.read` returns the newest STATE, stamped with the time it took it off the socket on the
  loop's clock, so :func:`~mrjax.hw.run_fixed_rate`'s watchdog trips when the stream stops.

Authentication (both sides given the same ``key``, a shared secret of at least 16 bytes; off by default). The rules
above only keep out datagrams that are malformed, from another address or out of order; anyone on the network can
still send a well-formed COMMAND from the loop's address, or replay a recorded session. With a key:

- Every datagram has version 2 and ends in a 16-byte tag, the first 16 bytes of HMAC-SHA256 over ``context +
  datagram`` (the datagram up to the tag). A receiver drops one whose tag does not verify, and any version-1
  datagram (``stats["unauthenticated"]``); an unkeyed receiver drops version 2 as malformed.
- HELLO carries a fresh 16-byte random nonce ``N_loop`` (its payload; ``n`` is 0), tagged with ``key``.
- The bridge answers a HELLO with a new ``N_loop``, or from another address, by starting a session: a fresh random
  ``N_bridge``, the session key ``K = HMAC-SHA256(key, b"MRJX session" + N_loop + N_bridge)`` (32 bytes), the count
  of the loop's messages started afresh, and the arm stopped if commands were live. A HELLO with the current
  ``N_loop`` from the current client (the loop sends HELLO until INFO comes back) is answered in the same session
  and must be newer than the last message, like any other.
- INFO's tail is ``N_bridge``, then the name; its tag uses ``key`` with context ``N_loop``, so a recorded INFO does
  not verify for a later HELLO. STATE, COMMAND and STOP are tagged with ``K`` (empty context).
- A recorded session replayed later, its HELLO included, starts a new session whose ``K`` the recorded commands do
  not carry: none is applied. What this does not give: secrecy (the payload is plain), or protection against
  someone dropping datagrams (the command timeout and the loop's watchdog stop the arm and the loop).
"""

from __future__ import annotations

import hashlib
import hmac
import math
import os
import select
import socket
import struct
from typing import Callable, Optional

import numpy as np

from mrjax._errors import InputError
from mrjax.hw._interface import ArmInterface, JointState
from mrjax.hw._loop import MonotonicClock

HEADER = struct.Struct("<4sBBHId")
MAGIC, VERSION, VERSION_AUTH = b"MRJX", 1, 2
HELLO, INFO, STATE, COMMAND, STOP = 1, 2, 3, 4, 5
TAG_SIZE, NONCE_SIZE = 16, 16
_MAX_DATAGRAM = 65507
_MAX_JOINTS = (_MAX_DATAGRAM - HEADER.size - NONCE_SIZE - TAG_SIZE) // 24


def _check_key(key) -> Optional[bytes]:
    if key is None:
        return None
    if isinstance(key, str):
        raise InputError("key: expected bytes (a shared secret, e.g. os.urandom(32)), got a str; encode it")
    if not isinstance(key, (bytes, bytearray)) or len(key) < 16:
        raise InputError(f"key: expected a shared secret of at least 16 bytes, got "
                         f"{type(key).__name__}{'' if not isinstance(key, (bytes, bytearray)) else f' of {len(key)}'}")
    return bytes(key)


def _tag(key: bytes, data: bytes, context: bytes = b"") -> bytes:
    return hmac.new(key, context + data, hashlib.sha256).digest()[:TAG_SIZE]


def _open(data: bytes, key: Optional[bytes], context: bytes = b"") -> Optional[bytes]:
    """The datagram without its tag if the tag verifies under ``key`` (and ``context``), else None."""
    if key is None or len(data) < HEADER.size + TAG_SIZE:
        return None
    body = data[:-TAG_SIZE]
    return body if hmac.compare_digest(data[-TAG_SIZE:], _tag(key, body, context)) else None


def _session_key(key: bytes, nonce_loop: bytes, nonce_bridge: bytes) -> bytes:
    return hmac.new(key, b"MRJX session" + nonce_loop + nonce_bridge, hashlib.sha256).digest()


def _kind(data: bytes) -> Optional[int]:
    return data[5] if len(data) > 5 else None


def _address(address, name: str) -> tuple[str, int]:
    """``(ip, port)`` from ``(host, port)`` or ``"host:port"`` (IPv4; the host resolved once)."""
    if isinstance(address, str):
        host, sep, port = address.rpartition(":")
        if not sep or not port.isdigit():
            raise InputError(f"{name}: expected (host, port) or 'host:port', got {address!r}")
        address = (host, int(port))
    if (not isinstance(address, tuple) or len(address) != 2 or not isinstance(address[0], str)
            or not isinstance(address[1], (int, np.integer)) or isinstance(address[1], bool)
            or not 0 <= int(address[1]) <= 65535):
        raise InputError(f"{name}: expected (host, port) with a port 0..65535 or 'host:port', got {address!r}")
    try:
        ip = socket.gethostbyname(address[0] or "0.0.0.0")
    except OSError as e:
        raise InputError(f"{name}: cannot resolve host {address[0]!r} ({e})") from None
    return ip, int(address[1])


def _newer(seq: int, last: Optional[int]) -> bool:
    """``seq`` follows ``last`` in serial-number arithmetic (RFC 1982, 32 bits)."""
    return last is None or 0 < (seq - last) % 2**32 < 2**31


def _pack(kind: int, n: int, seq: int, stamp: float, values=None, tail: bytes = b"", key: Optional[bytes] = None,
          context: bytes = b"") -> bytes:
    """A datagram; with ``key``, version 2 and its tag (over ``context`` + the datagram) appended."""
    body = b"" if values is None else np.ascontiguousarray(values, dtype="<f8").tobytes()
    version = VERSION if key is None else VERSION_AUTH
    data = HEADER.pack(MAGIC, version, kind, n, seq % 2**32, float(stamp)) + body + tail
    return data if key is None else data + _tag(key, data, context)


def _unpack(data: bytes, n_expected: Optional[int], version: int = VERSION):
    """``(kind, n, seq, stamp, values, tail)`` of a well-formed datagram (its tag already removed), else None.
    ``n_expected``: the peer's joint count (None: any, for INFO); ``version``: 2 where a key is set (HELLO then
    carries the loop's nonce as its tail)."""
    if len(data) < HEADER.size:
        return None
    magic, ver, kind, n, seq, stamp = HEADER.unpack_from(data)
    if magic != MAGIC or ver != version or not math.isfinite(stamp):
        return None
    rest = data[HEADER.size:]
    if kind in (HELLO, STOP):
        size = NONCE_SIZE if (kind == HELLO and version == VERSION_AUTH) else 0
        return (kind, n, seq, stamp, None, rest) if n == 0 and len(rest) == size else None
    width = {STATE: 2, COMMAND: 1, INFO: 3}.get(kind)
    if width is None or n < 1 or (n_expected is not None and n != n_expected) or len(rest) < 8 * width * n:
        return None
    if kind != INFO and len(rest) != 8 * width * n:
        return None
    values = np.frombuffer(rest[:8 * width * n], dtype="<f8").astype(float)
    if not np.all(np.isfinite(values)):
        return None
    return kind, n, seq, stamp, values, rest[8 * width * n:]


class UdpArm:
    """An :class:`~mrjax.hw.ArmInterface` whose arm is behind a UDP bridge (:class:`UdpArmServer`, or any program
    speaking the protocol of :mod:`mrjax.hw._udp`).

    Connecting sends HELLO until the bridge answers with the arm's name and limits, then waits for the first
    joint state; both within ``timeout``. Use it as a context manager, or call :meth:`close` (which stops the
    arm first).

    Args:
        address: the bridge, ``(host, port)`` or ``"host:port"``.
        timeout: [s] how long connecting may take.
        clock: the loop's clock (an object with ``now()``; default :class:`~mrjax.hw.MonotonicClock`): the states'
            stamps are on it, as :func:`~mrjax.hw.run_fixed_rate`'s watchdog needs.
        bind: the local address (default: any interface, a free port).
        key: the bridge's shared secret (bytes, at least 16): every datagram authenticated and bound to this
            connection (see *Authentication* in :mod:`mrjax.hw._udp`); None (default): unauthenticated.

    Attributes:
        name, n_dof, q_min, q_max, qdot_max: the bridge's arm, as INFO gave them.
        peer_stamp: the newest state's stamp on the bridge's clock (on one host, with both clocks
            ``time.perf_counter``, i.e. CLOCK_MONOTONIC on Linux, ``read().stamp - peer_stamp`` is its age).
        stats: counts of ``states`` taken, ``malformed``, ``stale``, ``foreign`` and (with a key)
            ``unauthenticated`` datagrams dropped, ``commands`` and ``stops`` sent.

    Raises:
        InputError: a bad ``address``, ``bind``, ``timeout`` or ``key``.
        TimeoutError: no INFO, or no first joint state, from the bridge within ``timeout``.
    """

    def __init__(self, address, *, timeout: float = 2.0, clock=None, bind=("0.0.0.0", 0), key: Optional[bytes] = None):
        self.peer = _address(address, "address")
        local = _address(bind, "bind")
        if not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout > 0):
            raise InputError(f"timeout: expected a finite number of seconds > 0, got {timeout!r}")
        self._key = _check_key(key)
        self._nonce = os.urandom(NONCE_SIZE) if self._key is not None else b""
        self._session: Optional[bytes] = None
        self.clock = clock if clock is not None else MonotonicClock()
        self.stats = {"states": 0, "malformed": 0, "stale": 0, "foreign": 0, "unauthenticated": 0, "commands": 0,
                      "stops": 0}
        self._seq, self._peer_seq = 0, None
        self._state: Optional[JointState] = None
        self.peer_stamp = math.nan
        self.n_dof = None
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind(local)
            self._sock.setblocking(False)
            self._connect(float(timeout))
        except BaseException:
            self._sock.close()
            raise

    def _send(self, kind: int, n: int, values=None) -> None:
        self._seq += 1
        # HELLO: the nonce, tagged with the key; the rest with the session key (without a key both are empty/None)
        hello = kind == HELLO
        data = _pack(kind, n, self._seq, self.clock.now(), values, self._nonce if hello else b"",
                     key=self._key if hello else self._session)
        try:
            self._sock.sendto(data, self.peer)
        except OSError:  # the bridge unreachable for now (an ICMP error of an earlier datagram): UDP is lossy by
            pass  # design; the bridge's command timeout and the loop's watchdog decide

    def _connect(self, timeout: float) -> None:
        t_end = self.clock.now() + timeout
        where = f"{self.peer[0]}:{self.peer[1]}"
        while self.n_dof is None:
            left = t_end - self.clock.now()
            if left <= 0:
                raise TimeoutError(f"UdpArm: no INFO from the bridge at {where} within {timeout} s (is it running, "
                                   "not serving another controller, and given the same key, or none if this has "
                                   "none? see mrjax.hw.UdpArmServer)")
            self._send(HELLO, 0)
            if select.select([self._sock], [], [], min(0.05, left))[0]:
                self._drain(info=True)
        while self._state is None:
            left = t_end - self.clock.now()
            if left <= 0:
                raise TimeoutError(f"UdpArm: the bridge at {where} sent its INFO but no joint state within "
                                   f"{timeout} s")
            if select.select([self._sock], [], [], min(0.05, left))[0]:
                self._drain()

    def _drain(self, info: bool = False) -> None:
        while True:
            try:
                data, src = self._sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:  # an ICMP port-unreachable of an earlier send (the bridge not up yet)
                continue
            if src != self.peer:
                self.stats["foreign"] += 1
                continue
            if self._key is not None:
                data = (_open(data, self._key, self._nonce) if _kind(data) == INFO
                        else _open(data, self._session))
                if data is None:
                    self.stats["unauthenticated"] += 1
                    continue
            msg = _unpack(data, None if self.n_dof is None else self.n_dof,
                          VERSION if self._key is None else VERSION_AUTH)
            if msg is None:
                self.stats["malformed"] += 1
                continue
            kind, n, seq, stamp, values, tail = msg
            if kind == INFO and info and self.n_dof is None:
                nonce_bridge = b""
                if self._key is not None:
                    nonce_bridge, tail = tail[:NONCE_SIZE], tail[NONCE_SIZE:]
                    if len(nonce_bridge) != NONCE_SIZE:
                        self.stats["malformed"] += 1
                        continue
                try:
                    name = tail.decode("utf-8")
                except UnicodeDecodeError:
                    self.stats["malformed"] += 1
                    continue
                lo, hi, vmax = values[:n], values[n:2 * n], values[2 * n:]
                if np.any(lo > hi) or np.any(vmax <= 0):
                    self.stats["malformed"] += 1
                    continue
                self.name, self.n_dof, self.q_min, self.q_max, self.qdot_max = name, int(n), lo, hi, vmax
                self._peer_seq = seq
                if self._key is not None:
                    self._session = _session_key(self._key, self._nonce, nonce_bridge)
            elif kind == STATE and self.n_dof is not None:
                if not _newer(seq, self._peer_seq):
                    self.stats["stale"] += 1
                    continue
                self._peer_seq = seq
                self._state = JointState(q=values[:n].copy(), qdot=values[n:].copy(), stamp=self.clock.now())
                self.peer_stamp = stamp
                self.stats["states"] += 1
            elif kind != INFO:
                self.stats["malformed"] += 1

    def read(self) -> JointState:
        """The newest joint state (stamp: when it was taken off the socket, on the loop's clock)."""
        if self._sock.fileno() >= 0:
            self._drain()
        return self._state

    def command_velocity(self, qdot) -> None:
        """Send a joint velocity command ``(n,)`` [rad/s] (the bridge clips it to ``qdot_max``)."""
        qdot = np.asarray(qdot, dtype=float)
        if qdot.shape != (self.n_dof,) or not np.all(np.isfinite(qdot)):
            raise InputError(f"qdot: expected finite joint velocities of shape ({self.n_dof},), got "
                             f"{qdot.shape}{'' if np.all(np.isfinite(qdot)) else ' with non-finite values'}")
        self._send(COMMAND, self.n_dof, qdot)
        self.stats["commands"] += 1

    def stop(self, repeats: int = 3) -> None:
        """Send STOP ``repeats`` times (a datagram may be lost; the bridge's command timeout stops the arm
        anyway); safe to call repeatedly, and after :meth:`close` (then a no-op)."""
        if self._sock.fileno() < 0:
            return
        for _ in range(max(int(repeats), 1)):
            self._send(STOP, 0)
        self.stats["stops"] += 1

    def close(self) -> None:
        """Stop the arm, then close the socket."""
        if self._sock.fileno() >= 0:
            try:
                self.stop()
            finally:
                self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class UdpArmServer:
    """The bridge: serves an :class:`~mrjax.hw.ArmInterface` to one :class:`UdpArm` at a time (the protocol and
    its safety rules: :mod:`mrjax.hw._udp`).

    Args:
        arm: the arm backend beside the robot.
        address: where to listen, ``(host, port)`` or ``"host:port"`` (port 0: a free one; see ``address``).
        rate_hz: how often the joint state is sent (commands are applied as they arrive).
        command_timeout: [s] the arm is stopped when no command has come for this long.
        clock: an object with ``now()`` in real seconds (default :class:`~mrjax.hw.MonotonicClock`).
        on_period: called each period with the seconds since :meth:`serve` began, before the state is read
            (e.g. ``pair.clock.sleep_until`` to advance a :class:`~mrjax.hw.SimArmPair` in real time).
        key: a shared secret (bytes, at least 16) that every loop must hold: datagrams authenticated, each
            connection its own session (see *Authentication* in :mod:`mrjax.hw._udp`); None (default):
            unauthenticated, for a trusted network only.

    Attributes:
        address: the bound ``(ip, port)``.
        client: the loop being served, or None.
        stats: ``states_sent``, ``commands`` applied, ``clipped`` commands, ``stops``, ``timeouts``, ``refused``
            HELLOs, ``sessions`` started (with a key), and dropped ``malformed``, ``stale``, ``foreign`` and
            ``unauthenticated`` datagrams.
    """

    def __init__(self, arm, address=("127.0.0.1", 0), *, rate_hz: float = 500.0, command_timeout: float = 0.05,
                 clock=None, on_period: Optional[Callable[[float], None]] = None, key: Optional[bytes] = None):
        if not isinstance(arm, ArmInterface):
            raise InputError(f"arm: expected an ArmInterface backend, got {type(arm).__name__}")
        for name, v in (("rate_hz", rate_hz), ("command_timeout", command_timeout)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name}: expected a finite value > 0, got {v!r}")
        self.arm, self.n = arm, int(arm.n_dof)
        if not 1 <= self.n <= _MAX_JOINTS:
            raise InputError(f"arm: expected 1..{_MAX_JOINTS} joints, got {self.n}")
        self.limits = [np.asarray(x, dtype=float).reshape(self.n) for x in (arm.q_min, arm.q_max, arm.qdot_max)]
        self.period, self.command_timeout = 1.0 / float(rate_hz), float(command_timeout)
        self.clock = clock if clock is not None else MonotonicClock()
        self.on_period = on_period
        self.client: Optional[tuple[str, int]] = None
        self._key = _check_key(key)
        self._session: Optional[bytes] = None
        self._nonce_loop, self._nonce_bridge = b"", b""
        self.stats = {k: 0 for k in ("states_sent", "commands", "clipped", "stops", "timeouts", "refused",
                                     "sessions", "malformed", "stale", "foreign", "unauthenticated")}
        self._seq, self._client_seq, self._last_command, self._halt = 0, None, None, False
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind(_address(address, "address"))
        except OSError as e:
            self._sock.close()
            raise InputError(f"address: cannot listen on {address!r} ({e})") from None
        self._sock.setblocking(False)
        self.address = self._sock.getsockname()
        self._info = np.concatenate(self.limits)
        self._name = str(getattr(arm, "name", "arm")).encode("utf-8")[
            :_MAX_DATAGRAM - HEADER.size - 24 * self.n - (0 if self._key is None else NONCE_SIZE + TAG_SIZE)]

    def _send(self, kind: int, values, tail: bytes = b"") -> None:
        self._seq += 1
        # INFO: the bridge's nonce first, tagged with the key over the loop's nonce; the rest with the session key
        # (without a key the nonces are empty and both keys None)
        info = kind == INFO
        data = _pack(kind, self.n, self._seq, self.clock.now(), values, (self._nonce_bridge if info else b"") + tail,
                     key=self._key if info else self._session, context=self._nonce_loop if info else b"")
        try:
            self._sock.sendto(data, self.client)
        except OSError:  # the loop's host unreachable for now: UDP is lossy by design, the loop's watchdog decides
            pass

    def _stop_arm(self, key: str) -> None:
        self._last_command = None
        self.stats[key] += 1
        self.arm.stop()

    def _drain(self) -> None:
        while True:
            try:
                data, src = self._sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:
                continue
            if self._key is not None:
                data = _open(data, self._key if _kind(data) == HELLO else self._session)
                if data is None:
                    self.stats["unauthenticated"] += 1
                    continue
            msg = _unpack(data, self.n, VERSION if self._key is None else VERSION_AUTH)
            if msg is None:
                self.stats["malformed" if src == self.client or self.client is None else "foreign"] += 1
                continue
            kind, _, seq, _, values, nonce = msg
            if kind == HELLO:
                if src != self.client and self._last_command is not None:
                    self.stats["refused"] += 1
                    continue
                if self._key is not None and src == self.client and nonce == self._nonce_loop:
                    # the current session's HELLO again (the loop sends it until INFO comes back): same session,
                    # and, like any message of it, newer than the last (a replayed one cannot roll the count back)
                    if not _newer(seq, self._client_seq):
                        self.stats["stale"] += 1
                        continue
                elif self._key is not None:
                    if self._last_command is not None:  # a new session ends the old one's commands
                        self._stop_arm("stops")
                    self._nonce_loop, self._nonce_bridge = nonce, os.urandom(NONCE_SIZE)
                    self._session = _session_key(self._key, self._nonce_loop, self._nonce_bridge)
                    self.stats["sessions"] += 1
                self.client, self._client_seq = src, seq
                self._send(INFO, self._info, self._name)
                continue
            if src != self.client:
                self.stats["foreign"] += 1
                continue
            if kind not in (COMMAND, STOP):
                self.stats["malformed"] += 1
                continue
            if not _newer(seq, self._client_seq):
                self.stats["stale"] += 1
                continue
            self._client_seq = seq
            if kind == STOP:
                self._stop_arm("stops")
                continue
            vmax = self.limits[2]
            qdot = np.clip(values, -vmax, vmax)
            self.stats["clipped"] += int(np.any(qdot != values))
            self.arm.command_velocity(qdot)
            self.stats["commands"] += 1
            self._last_command = self.clock.now()

    def serve(self, *, duration: Optional[float] = None, should_stop: Optional[Callable[[], bool]] = None) -> dict:
        """Serve until :meth:`shutdown`, ``duration`` seconds, or ``should_stop()`` is True (checked each
        period). The arm is stopped on the way out if commands were live. Returns ``stats``."""
        if duration is not None and not (math.isfinite(duration) and duration > 0):
            raise InputError(f"duration: expected a finite number of seconds > 0 or None, got {duration!r}")
        self._halt = False
        t0 = self.clock.now()
        next_t = t0
        try:
            while not self._halt:
                now = self.clock.now()
                if duration is not None and now - t0 >= duration:
                    break
                if select.select([self._sock], [], [], max(0.0, min(next_t - now, self.period)))[0]:
                    self._drain()
                now = self.clock.now()
                if now < next_t:
                    continue
                if self.on_period is not None:
                    self.on_period(now - t0)
                if self._last_command is not None and now - self._last_command > self.command_timeout:
                    self._stop_arm("timeouts")
                if self.client is not None:
                    s = self.arm.read()
                    self._send(STATE, np.concatenate([np.asarray(s.q, float), np.asarray(s.qdot, float)]))
                    self.stats["states_sent"] += 1
                if should_stop is not None and should_stop():
                    break
                next_t += self.period
                if next_t < now:  # re-phase after a stall instead of bursting
                    next_t = now + self.period
        finally:
            if self._last_command is not None:
                self._stop_arm("stops")
        return dict(self.stats)

    def shutdown(self) -> None:
        """Make :meth:`serve` return (from another thread) within a period."""
        self._halt = True

    def close(self) -> None:
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.shutdown()
        self.close()

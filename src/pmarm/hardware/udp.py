"""The UDP transport: one datagram per measurement and per command (docs/hardware.md, "UDP").

Every datagram starts with a 20-byte header, little-endian::

    magic  4s   b"PMC1" (loop -> arm) or b"PMM1" (arm -> loop)
    kind   u8   HELLO 1, COMMAND 2, SAFE 3, RESET 4, BYE 5 | MEASUREMENT 10, WELCOME 11, REFUSED 12
    mode   u8   the arm's mode in a measurement: HOLD 0, RUN 1, SAFE 2 (else 0)
    n      u16  channels (base joints, then PMAs)
    trial  i32  the trial (from 0) the datagram belongs to
    seq    u32  the sender's counter
    m      u16  PMAs with a pressure sensor; then 2 bytes of padding

then float64 values: a COMMAND ``n`` (base torques, then valve pressures or forces); a
MEASUREMENT ``t`` and ``q (n), qd (n), p (m)``; a WELCOME ``dt``; a REFUSED holds its reason as
UTF-8 text. HELLO carries ``dt`` and the actuator (0 forces, 1 valve pressures) beside
``n, m``, so the arm refuses a loop whose channels, PMAs, rate or actuator differ from its own
(it cannot tell two scenarios apart that agree on these). A datagram of another size, or of
another trial, is dropped.
"""

from __future__ import annotations

import gc
import math
import select
import socket
import struct
import time

import numpy as np

from ..experiment.realtime import Measurement, clock
from .twin import HOLD, wait_for
from .twin import SAFE as SAFE_MODE

__all__ = ["UdpDevice", "serve_udp"]

HEADER = struct.Struct("<4sBBHiIH2x")
LOOP, ARM = b"PMC1", b"PMM1"
HELLO, COMMAND, SAFE, RESET, BYE = 1, 2, 3, 4, 5
MEASUREMENT, WELCOME, REFUSED = 10, 11, 12


def _packet(magic: bytes, kind: int, *, mode: int = 0, n: int = 0, trial: int = 0, seq: int = 0,
            m: int = 0, values=()) -> bytes:
    return HEADER.pack(magic, kind, mode, n, trial, seq & 0xFFFFFFFF, m) + np.asarray(
        values, "<f8").tobytes()


def _parse(data: bytes, magic: bytes):
    if len(data) < HEADER.size:
        return None
    head = HEADER.unpack_from(data)
    if head[0] != magic:
        return None
    return head[1:], data[HEADER.size:]


class UdpDevice:
    """An arm (or its twin, :func:`serve_udp`) at ``host:port`` over UDP, for ``scenario``'s
    channels; ``timeout`` (s) for its greeting. The device protocol of
    :mod:`pmarm.experiment.realtime`, with ``reset(trial)``."""

    def __init__(self, host: str, port: int, scenario, *, timeout: float = 2.0):
        self.n, self.m = scenario.n, scenario.n - scenario.n_base
        self.dt = float(scenario.dt)
        self.kind = 1.0 if scenario.actuator.pneumatic else 0.0
        self.timeout = float(scenario.hardware.start_timeout)
        self.address = (host, int(port))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(self.address)
        self.sock.setblocking(False)
        self.trial, self.seq, self.newest = -1, 0, None
        self._greet(float(timeout))

    def _send(self, kind: int, values=()) -> None:
        self.seq += 1
        self.sock.send(_packet(LOOP, kind, n=self.n, trial=self.trial, seq=self.seq,
                               m=self.m, values=values))

    def _packets(self, wait: float = 0.0):
        """The arm's datagrams waiting now (after up to ``wait`` s for the first)."""
        if wait > 0:
            select.select([self.sock], [], [], wait)
        while True:
            try:
                data = self.sock.recv(65536)
            except BlockingIOError:
                return
            got = _parse(data, ARM)
            if got is not None:
                yield got

    def _greet(self, timeout: float) -> None:
        end = clock() + timeout
        while clock() < end:
            try:
                self._send(HELLO, [self.dt, self.kind])
                answers = list(self._packets(0.1))
            except ConnectionRefusedError:  # nothing listens there (yet)
                time.sleep(0.1)
                continue
            for (kind, *_), body in answers:
                if kind == REFUSED:
                    raise ValueError(f"the arm at udp://{self.address[0]}:{self.address[1]} "
                                     f"refused this loop: {body.decode(errors='replace')}")
                if kind == WELCOME:
                    return
        raise ValueError(f"no arm answered at udp://{self.address[0]}:{self.address[1]} within "
                         f"{timeout:g} s (is pmarm serve-arm running there?)")

    def reset(self, trial: int) -> None:
        """Bring the arm to the initial state of trial ``trial``; returns once it holds it."""
        self.trial, self.newest, self._mode = int(trial), None, SAFE_MODE
        end = clock() + self.timeout
        while clock() < end:
            self._send(RESET)
            wait = min(clock() + 0.05, end)
            while clock() < wait:
                select.select([self.sock], [], [], max(wait - clock(), 0.0))
                if self.read() is not None and self._mode == HOLD:
                    return
        raise TimeoutError(f"the arm did not hold trial {trial + 1}'s initial state within "
                           f"start_timeout = {self.timeout:g} s")

    def read(self) -> Measurement | None:
        """The newest measurement of the current trial (``None`` before one came)."""
        for (kind, mode, n, trial, seq, m), body in self._packets():
            if kind != MEASUREMENT or trial != self.trial or n != self.n:
                continue
            if len(body) != 8 * (1 + 2 * n + m):
                continue
            v = np.frombuffer(body, "<f8")
            if self.newest is None or seq > self.newest.seq:
                self.newest = Measurement(float(v[0]), v[1: 1 + n].copy(),
                                          v[1 + n: 1 + 2 * n].copy(),
                                          v[1 + 2 * n:].copy() if m else None, int(seq),
                                          vented=mode == SAFE_MODE)
                self._mode = mode
        return self.newest

    _mode = HOLD  # the arm's mode in the newest measurement

    def write(self, command) -> None:
        self._send(COMMAND, command)

    def safe(self) -> None:
        for _ in range(3):  # a datagram may be lost; SAFE is idempotent
            self._send(SAFE)

    def close(self) -> None:
        try:
            self._send(BYE)
        except OSError:
            pass
        self.sock.close()


def serve_udp(twin, host: str, port: int, *, ready=None, stop=None) -> None:
    """Serve ``twin`` (a :class:`~.twin.Twin`) at ``host:port`` over UDP until ``stop()``;
    ``ready(port)`` once bound (port 0 binds a free one). One loop at a time: the newest that
    greeted. Ticks run on the monotonic clock; a tick that falls behind is caught up at once
    (the arm's time is the wall clock's)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((host, int(port)))
    sock.setblocking(False)
    dt, n, m = twin.dt, twin.n, twin.m
    peer, seq = None, 0
    next_tick = clock() + dt

    def publish() -> None:
        nonlocal seq
        got = twin.measurement()
        if peer is None or got is None:
            return
        t, q, qd, p = got
        seq += 1
        try:
            sock.sendto(_packet(ARM, MEASUREMENT, mode=twin.mode, n=n, trial=twin.trial, seq=seq,
                                m=m if twin.pneumatic else 0,
                                values=np.concatenate(([t], q, qd, p if twin.pneumatic else []))),
                        peer)
        except OSError:  # the loop went away; it greets again when it comes back
            pass

    gc.collect()
    gc.freeze()  # what the twin built stays out of every collection
    if ready is not None:
        ready(sock.getsockname()[1])
    collecting = gc.isenabled()
    gc.disable()  # no collection pause between two ticks: the twin collects on each reset
    try:
        while stop is None or not stop():
            wait_for([sock], next_tick)
            while True:
                try:
                    data, addr = sock.recvfrom(65536)
                except (BlockingIOError, ConnectionRefusedError):
                    break
                got = _parse(data, LOOP)
                if got is None:
                    continue
                (kind, _, pn, trial, _, pm), body = got
                if len(body) % 8:
                    continue
                if kind == HELLO:
                    v = np.frombuffer(body, "<f8")
                    kind_arm = 1.0 if twin.pneumatic else 0.0
                    if (pn, pm) != (n, m) or v.size != 2 or not math.isclose(v[0], dt) or (
                            v[1] != kind_arm):
                        took = ("valve pressures" if twin.pneumatic else "forces")
                        asked = ("?" if v.size != 2 else "valve pressures" if v[1] else "forces")
                        why = (f"this arm has {n} channels, {m} PMAs, dt = {dt:g} s and takes "
                               f"{took}; the loop asked for {pn}, {pm}, dt = "
                               f"{v[0] if v.size else '?'} s and {asked}")
                        sock.sendto(_packet(ARM, REFUSED, values=()) + why.encode(), addr)
                        continue
                    peer = addr
                    sock.sendto(_packet(ARM, WELCOME, n=n, m=m, values=[dt]), addr)
                elif kind == SAFE:  # from anyone: venting is always allowed
                    twin.safe()
                elif addr != peer:
                    continue
                elif kind == RESET:
                    twin.hold(trial)
                    publish()
                elif kind == COMMAND and trial == twin.trial and len(body) == 8 * n:
                    if twin.command(np.frombuffer(body, "<f8")):  # the trial's clock starts
                        next_tick = clock() + dt
                        twin.tick()
                elif kind == BYE:
                    twin.safe()
                    peer = None
            now = clock()
            if now >= next_tick:
                publish()
                twin.tick()
                next_tick += dt
                if now - next_tick > 1.0:  # stopped for a second (a debugger): start afresh
                    next_tick = now + dt
    finally:
        sock.close()
        if collecting:
            gc.enable()

"""The Modbus TCP transport (pymodbus), the protocol of common valve terminals and PLCs
(docs/hardware.md, "Modbus TCP").

The register map is the scenario's ``[hardware]`` table: from input register
``modbus_measurements`` the arm's measurement, from holding register ``modbus_commands`` what
the loop writes, every value an IEEE-754 float32 in two registers, high word first::

    input registers  +0 +1  sample counter (u32, high word first)
                     +2     trial (from 0)          +3  mode: HOLD 0, RUN 1, SAFE 2
                     +4 +5  t (s, float32)
                     +6     n (channels)            +7  PMAs with a pressure (0: forces)
                     +8 +9  dt (s, float32)
                     +10 ...q (n), qd (n), p (PMAs; pneumatic scenarios), float32 each
    holding regs     +0     control word: 0 command, 1 safe, 2 reset to the trial in +1
                     +1     trial (from 0)
                     +2 +3  command counter (u32): a new value is a new command
                     +4 ... the command (n float32: base torques, then valve pressures or forces)

The loop writes the whole holding block in one request (function 16) and reads the input block
in one (function 4), so a step costs two round trips. The loop's side is pymodbus's client;
the twin's side is a Modbus TCP server of its own (functions 3, 4 and 16 over MBAP frames, in
the twin's loop between its ticks).
"""

from __future__ import annotations

import gc
import logging
import socket
import struct
import time

import numpy as np

from ..experiment.realtime import Measurement, clock
from .twin import HOLD, SAFE, wait_for

__all__ = ["ModbusDevice", "serve_modbus", "layout"]

RUN_CMD, SAFE_CMD, RESET_CMD = 0, 1, 2
_HEAD_IN, _HEAD_HOLD = 10, 4
MAX_READ, MAX_WRITE = 125, 123  # registers per request (Modbus application protocol, 6.4, 6.12)


def layout(scenario) -> tuple[int, int]:
    """``(input registers, holding registers)`` of ``scenario``'s map."""
    n, m = scenario.n, scenario.n - scenario.n_base
    p = m if scenario.actuator.pneumatic else 0
    return _HEAD_IN + 2 * (2 * n + p), _HEAD_HOLD + 2 * n


def _to_registers(values) -> list[int]:
    v = np.asarray(values, ">f4")
    return list(np.frombuffer(v.tobytes(), ">u2").astype(int))


def _from_registers(regs) -> np.ndarray:
    return np.frombuffer(np.asarray(regs, ">u2").tobytes(), ">f4").astype(float)


def _words(x: int) -> list[int]:
    return [(x >> 16) & 0xFFFF, x & 0xFFFF]


class ModbusDevice:
    """An arm (or its twin, :func:`serve_modbus`) at ``host:port`` over Modbus TCP, with
    ``scenario``'s register map; the device protocol of :mod:`pmarm.experiment.realtime`,
    with ``reset(trial)``."""

    def __init__(self, host: str, port: int, scenario):
        from pymodbus.client import ModbusTcpClient

        # the loop says itself what failed and when, in one line; pymodbus would log it again
        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)

        hw = scenario.hardware
        self.n, self.nb = scenario.n, scenario.n_base
        self.dt = float(scenario.dt)
        self.pneumatic = scenario.actuator.pneumatic
        self.m = self.n - self.nb if self.pneumatic else 0
        self.unit, self.base_in, self.base_hold = hw.modbus_unit, hw.modbus_measurements, \
            hw.modbus_commands
        self.count_in, self.count_hold = layout(scenario)
        self.url = f"modbus://{host}:{port}"
        if self.count_in > MAX_READ or self.count_hold > MAX_WRITE:
            raise ValueError(f"{self.url}: this scenario's measurement needs {self.count_in} "
                             f"input registers and its command {self.count_hold} holding "
                             f"registers, more than one Modbus request moves ({MAX_READ}, "
                             f"{MAX_WRITE}); use udp://")
        self.timeout = float(hw.start_timeout)
        # a reply later than the stale limit is a stale measurement: the loop stops at once
        self.wait = wait = max(hw.stale_after * scenario.dt, 2e-3)
        self.client = ModbusTcpClient(host, port=int(port), timeout=wait, retries=0)
        if not self.client.connect():
            raise ValueError(f"no arm answered at {self.url} (is pmarm serve-arm --transport "
                             f"modbus running there?)")
        self.trial, self.seq, self.mode, self.newest = 0, 0, HOLD, None
        self._check(scenario)

    def _check(self, scenario) -> None:
        """Refuse an arm whose channels, PMAs or rate are not the scenario's."""
        end = clock() + self.timeout
        while True:
            try:
                r = self.client.read_input_registers(self.base_in, count=_HEAD_IN,
                                                     device_id=self.unit)
            except Exception as exc:  # pymodbus's no-answer: the arm may be starting
                r = exc
            if not isinstance(r, Exception) and not r.isError():
                break
            if clock() > end:
                raise ValueError(f"{self.url} does not answer with this scenario's register "
                                 f"map (unit {self.unit}, input registers from "
                                 f"{self.base_in}): {r}")
            time.sleep(0.05)
        n, m = r.registers[6], r.registers[7]
        dt = float(_from_registers(r.registers[8:10])[0])
        if (n, m) != (self.n, self.m) or abs(dt - self.dt) > 1e-6 * self.dt:
            raise ValueError(f"the arm at {self.url} has {n} channels, {m} PMAs with pressures "
                             f"and dt = {dt:g} s; this scenario has {self.n}, {self.m} and "
                             f"dt = {self.dt:g} s")

    def _request(self, call, *args, **kwargs):
        """One request of the client; no reply within the stale limit is a TimeoutError, a
        connection the arm closed a ConnectionError, each saying so in one line."""
        from pymodbus.exceptions import ConnectionException, ModbusIOException

        try:
            return call(*args, **kwargs)
        except ModbusIOException:
            raise TimeoutError(f"{self.url} sent no reply within {1e3 * self.wait:.2f} ms "
                               f"(hardware.stale_after, at least 2 ms)") from None
        except ConnectionException:  # the arm's end of the connection closed (a dead device)
            raise ConnectionError(f"{self.url} closed the connection") from None

    def _write(self, control: int, values=None) -> None:
        self.seq += 1
        regs = [control, self.trial, *_words(self.seq)]
        regs += _to_registers(np.zeros(self.n) if values is None else values)
        r = self._request(self.client.write_registers, self.base_hold, regs,
                          device_id=self.unit)
        if r.isError():
            raise OSError(f"{self.url} refused the command: {r}")

    def read(self) -> Measurement | None:
        r = self._request(self.client.read_input_registers, self.base_in, count=self.count_in,
                          device_id=self.unit)
        if r.isError():
            raise OSError(f"{self.url} refused the read: {r}")
        regs = r.registers
        seq = (regs[0] << 16) | regs[1]
        if regs[2] != self.trial:
            return self.newest
        t = float(_from_registers(regs[4:6])[0])
        v = _from_registers(regs[_HEAD_IN:])
        n, m = self.n, self.m
        self.mode = regs[3]
        if self.newest is None or seq != self.newest.seq:
            self.newest = Measurement(t, v[:n], v[n: 2 * n], v[2 * n: 2 * n + m] if m else None,
                                      seq, vented=self.mode == SAFE)
        return self.newest

    def reset(self, trial: int) -> None:
        self.trial, self.newest = int(trial), None
        end = clock() + self.timeout
        self._write(RESET_CMD)
        while clock() < end:
            if self.read() is not None and self.mode == HOLD:
                return
            time.sleep(0.005)
        raise TimeoutError(f"the arm did not hold trial {trial + 1}'s initial state within "
                           f"start_timeout = {self.timeout:g} s")

    def write(self, command) -> None:
        self._write(RUN_CMD, command)

    def safe(self) -> None:
        self._write(SAFE_CMD)

    def close(self) -> None:
        self.client.close()


def serve_modbus(twin, host: str, port: int, *, ready=None, stop=None) -> None:
    """Serve ``twin`` at ``host:port`` as a Modbus TCP server (unit ``hardware.modbus_unit``;
    functions 3 and 4, read holding and input registers, and 16, write multiple registers)
    until ``stop()``; ``ready(port)`` once it listens. The server answers in the twin's own
    loop, between its ticks (one thread: no lock between the registers and the arm)."""
    hw = twin.sc.hardware
    n_in, n_hold = layout(twin.sc)
    regs_in, regs_hold = [0] * n_in, [0] * n_hold
    listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    listener.bind((host, int(port)))
    listener.listen(4)
    listener.setblocking(False)
    peers: dict = {}  # socket -> bytes received, not yet a whole request
    dt = twin.dt
    seq, last_cmd, started = 0, None, False

    def answer(frame: bytes) -> bytes:
        tid, _, _, unit, fc = struct.unpack_from(">HHHBB", frame)
        body = frame[8:]

        def reply(pdu: bytes) -> bytes:
            return struct.pack(">HHHB", tid, 0, len(pdu) + 1, unit) + pdu

        def refuse(code: int) -> bytes:
            return reply(struct.pack(">BB", fc | 0x80, code))

        if unit != hw.modbus_unit:
            return refuse(0x0B)  # gateway target failed to respond
        if fc in (3, 4) and len(body) >= 4:
            addr, count = struct.unpack_from(">HH", body)
            base, block = (hw.modbus_commands, regs_hold) if fc == 3 else (
                hw.modbus_measurements, regs_in)
            if not 1 <= count <= 125 or addr < base or addr + count > base + len(block):
                return refuse(0x02)
            words = block[addr - base: addr - base + count]
            return reply(struct.pack(f">BB{count}H", fc, 2 * count, *words))
        if fc == 16 and len(body) >= 5:
            addr, count, nbytes = struct.unpack_from(">HHB", body)
            base = hw.modbus_commands
            if (not 1 <= count <= 123 or nbytes != 2 * count or len(body) < 5 + nbytes
                    or addr < base or addr + count > base + n_hold):
                return refuse(0x02)
            regs_hold[addr - base: addr - base + count] = struct.unpack_from(f">{count}H", body, 5)
            apply()
            return reply(struct.pack(">BHH", fc, addr, count))
        return refuse(0x01)

    def apply() -> None:
        """A write to the holding block: reset, safe or a new command."""
        nonlocal last_cmd, next_tick, started
        control, trial = regs_hold[0], regs_hold[1]
        cseq = (regs_hold[2] << 16) | regs_hold[3]
        if cseq == last_cmd:
            return
        last_cmd = cseq
        if control == RESET_CMD:
            twin.hold(trial)
            publish()
        elif control == SAFE_CMD:
            twin.safe()
        elif control == RUN_CMD and trial == twin.trial:
            if twin.command(_from_registers(regs_hold[_HEAD_HOLD:])):
                next_tick = clock() + dt  # the trial's clock starts on its first command
                started = True

    def publish() -> None:
        nonlocal seq
        got = twin.measurement()
        if got is None:
            return
        t, q, qd, p = got
        seq = (seq + 1) & 0xFFFFFFFF
        vals = np.concatenate((q, qd, p if twin.pneumatic else []))
        regs_in[:] = [*_words(seq), twin.trial, twin.mode, *_to_registers([t]), twin.n,
                      twin.m if twin.pneumatic else 0, *_to_registers([dt]),
                      *_to_registers(vals)]

    def serve(ready_socks) -> None:
        for sock in ready_socks:
            if sock is listener:
                try:
                    conn, _ = listener.accept()
                except BlockingIOError:
                    continue
                conn.setblocking(False)
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                peers[conn] = b""
                continue
            try:
                data = sock.recv(65536)
            except BlockingIOError:
                continue
            except OSError:
                data = b""
            if not data:  # the loop closed its connection
                peers.pop(sock, None)
                sock.close()
                continue
            buf = peers[sock] + data
            out = b""
            while len(buf) >= 8:
                size = 6 + struct.unpack_from(">H", buf, 4)[0]
                if size < 8 or size > 260:  # not a Modbus TCP frame: drop the connection
                    buf = b""
                    peers.pop(sock, None)
                    sock.close()
                    break
                if len(buf) < size:
                    break
                out += answer(buf[:size])
                buf = buf[size:]
            if sock not in peers:  # dropped above
                continue
            peers[sock] = buf
            if out:
                try:
                    sock.sendall(out)
                except OSError:
                    peers.pop(sock, None)
                    sock.close()

    publish()
    gc.collect()
    gc.freeze()
    if ready is not None:
        ready(listener.getsockname()[1])
    collecting = gc.isenabled()
    gc.disable()  # no collection pause between two ticks: the twin collects on each reset
    next_tick = clock() + dt
    try:
        while stop is None or not stop():
            serve(wait_for([listener, *peers], next_tick))
            if started:  # the first command's step, at once
                started = False
                twin.tick()
                continue
            now = clock()
            if now >= next_tick:
                publish()
                twin.tick()
                next_tick += dt
                if now - next_tick > 1.0:
                    next_tick = now + dt
    finally:
        for sock in [listener, *peers]:
            sock.close()
        if collecting:
            gc.enable()

"""The loop against the twin in another process, over the network (pmarm serve-arm): learning
over UDP and Modbus TCP, and the arm made safe when the twin is killed, stalled, sends NaN, or
the run gets Ctrl-C. Timing is measured by benchmarks/bench_realtime.py, not asserted here:
these tests share two cores with the rest of the suite, so they loosen the overrun and
staleness limits except where those are what is tested, and count in control steps.

Trials are 1 s (the reconstruction's 0.5 s and some): the loop's behaviour does not depend on
a trial's length."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import pmarm
from pmarm import Scenario
from pmarm.experiment import realtime
from pmarm.hardware import connect

pytest.importorskip("pymodbus")

T = 1.0


def scenario(dt=1e-3, **hardware) -> Scenario:
    sc = Scenario.paper().replace(name="twin", T=T, dt=dt, physics_dt=5e-4, trials=3)
    sc = sc.replace(actuator=sc.actuator.replace(kind="pma"))
    return sc.replace(hardware=sc.hardware.replace(**{"overrun_streak": 1000,
                                                      "stale_after": 20.0, **hardware}))


class Twin:
    """``pmarm serve-arm`` on a free loopback port, for one test."""

    def __init__(self, tmp_path: Path, sc: Scenario, *args: str):
        self.file = tmp_path / f"twin_{time.monotonic_ns()}.toml"
        self.file.write_text(sc.toml())
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "pmarm.cli", "serve-arm", "--scenario", str(self.file),
             "--port", "0", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()
        if " is at " not in line:
            self.proc.kill()
            raise AssertionError(f"serve-arm did not start: {line}{self.proc.stderr.read()}")
        self.url = line.split(" is at ")[1].strip()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGCONT)
            self.proc.kill()
        self.proc.wait(10)


@pytest.fixture
def twins(tmp_path):
    made = []

    def make(sc, *args):
        made.append(Twin(tmp_path, sc, *args))
        return made[-1]

    yield make
    for t in made:
        t.close()


def test_learning_over_udp_in_real_time(tmp_path, twins):
    """Eight real-time trials of the default learner on the twin: none aborted, the RMS PMA
    error down >= 5x (the acceptance's ten 5-s trials are benchmarks/bench_realtime.py's:
    20.6-21.9x; 1-s trials learn as fast, 10x by trial 5 in simulation), and the results read
    back like a simulated run's, with every step's lateness."""
    sc = scenario()
    twin = twins(sc)
    res = pmarm.run(tmp_path / "hw", sc, controllers=["ilbc_practical"], trials=8,
                    device=twin.url, pause=0.0, figures=False)
    assert res.statuses["ilbc_practical"] == ("ok",) * 8, res.statuses
    rms = res.metrics()["ilbc_practical"]["rms_s1_pma"].values
    assert rms[0] / rms[-1] >= 5, rms
    ds = pmarm.load(res.paths["ilbc_practical"])
    assert ds["lateness"].shape == (8, len(ds.time)) and "p" in ds
    late = (ds["lateness"].values > sc.hardware.late * sc.dt) & ds["valid"].values
    np.testing.assert_array_equal(ds["late_steps"].values, late.sum(axis=1))


def test_learning_over_modbus(tmp_path, twins):
    """The same over Modbus TCP (pymodbus's client, the twin's server), at 500 Hz."""
    sc = scenario(dt=2e-3)
    twin = twins(sc, "--transport", "modbus")
    assert twin.url.startswith("modbus://")
    res = pmarm.run(tmp_path / "hw", sc, controllers=["ilbc_practical"], trials=2,
                    device=twin.url, pause=0.0, figures=False)
    assert res.statuses["ilbc_practical"] == ("ok", "ok"), res.statuses
    rms = res.metrics()["ilbc_practical"]["rms_s1_pma"].values
    assert rms[1] < rms[0]


def _faulted(tmp_path, twins, sc, transport, how):
    """Two trials of ``pmarm.run`` on a twin; in trial 2, once the twin's time passes 0.3 s,
    the loop's read sends it SIGKILL or SIGSTOP. Returns (the run's folder, its stop record,
    the loop's step when the twin went silent, the clock at the fault, the progress lines).
    The twin goes silent with the last sample the loop read (a signal is delivered while the
    twin runs on: one more sample may come after it was sent). A run the loop stopped before
    the fault -- a stall of this loaded machine longer than stale_after, which the benchmark
    measures -- is run again on a fresh twin (three tries)."""
    for attempt in range(3):
        twin = twins(sc, "--transport", transport)
        fault = (twin.proc.kill if how == "kill" else
                 lambda twin=twin: twin.proc.send_signal(signal.SIGSTOP))
        dev = connect(twin.url, sc)
        read, when, lines = dev.read, {}, []

        def faulty(read=read, when=when, dev=dev, fault=fault):
            m = read()
            if m is not None and m.t >= 0.3 and dev.trial == 1 and not when:
                when["at"] = when["last"] = realtime.clock()
                when["seq"] = m.seq
                fault()
            elif when and m is not None and m.seq > when["seq"]:
                when["last"], when["seq"] = realtime.clock(), m.seq
            return m

        dev.read = faulty
        out = tmp_path / f"hw{attempt}"
        try:
            res = pmarm.run(out, sc, controllers=["ilbc_practical"], trials=2, device=dev,
                            pause=0.0, figures=False, progress=lines.append)
        finally:
            with contextlib.suppress(Exception):
                dev.close()
        assert res.interrupted, res.statuses
        stop = json.loads((out / "ilbc_practical_stopped.json").read_text())
        if when:
            return out, stop, int((when["last"] - stop["t0"]) / sc.dt), when["at"], lines
    raise AssertionError(f"three runs stopped before the fault: {stop['reason']}")


@pytest.mark.parametrize("transport", ["udp", "modbus"])
@pytest.mark.parametrize("how", ["kill", "stall"])
def test_a_dead_or_stalled_twin_stops_the_arm(tmp_path, twins, transport, how):
    """SIGKILL or SIGSTOP in trial 2: nothing comes any more. The arm is made safe once the
    newest sample is stale_after steps old -- over Modbus a reply later than that is the
    same. With stale_after = 2 that is within two of the loop's steps from the twin's last
    sample (the default 3 adds one: docs/hardware.md, "Safety"); trial 1 is kept, one line
    says why."""
    sc = scenario(dt=2e-3 if transport == "modbus" else 1e-3, stale_after=2.0)
    out, stop, k, at, lines = _faulted(tmp_path, twins, sc, transport, how)
    assert stop["trial"] == 2 and not stop["interrupted"], stop
    # over Modbus: the request in flight times out, or the dead twin's socket is closed
    assert ("no new measurement" in stop["reason"] if transport == "udp" else
            "sent no reply within 4.00 ms" in stop["reason"]
            or (how == "kill" and "closed the connection" in stop["reason"])), stop
    assert stop["step"] - k <= 2, (stop, k)
    assert stop["safe_at"] >= at  # safe() came after the fault, not from something before it
    said = [line for line in lines if "the arm was made safe" in line]
    assert len(said) == 1 and "\n" not in said[0] and stop["reason"] in said[0], lines
    ds = pmarm.load(out / "ilbc_practical.nc")
    assert ds.sizes["trial"] == 1 and str(ds["status"].values[0]) == "ok"


def test_nan_from_the_twin_stops_the_arm(tmp_path, twins):
    """NaN lengths from 0.3 s of trial 2: safe() within two steps of the bad sample, trial 1
    kept, one line saying why."""
    sc = scenario()
    twin = twins(sc, "--fault", "nan", "--fault-at", "0.3", "--fault-trial", "2")
    lines = []
    res = pmarm.run(tmp_path / "hw", sc, controllers=["ilbc_practical"], device=twin.url,
                    pause=0.0, figures=False, progress=lines.append)
    assert res.interrupted
    stop = json.loads((tmp_path / "hw" / "ilbc_practical_stopped.json").read_text())
    assert stop["trial"] == 2 and "not finite" in stop["reason"], stop
    assert 300 <= stop["step"] <= 302, stop
    assert any("stopped at t=0.3" in line and "the arm was made safe" in line for line in lines)
    ds = pmarm.load(tmp_path / "hw" / "ilbc_practical.nc")
    assert ds.sizes["trial"] == 1 and str(ds["status"].values[0]) == "ok"


def test_ctrl_c_on_the_command_line(tmp_path, twins):
    """SIGINT to ``pmarm hw run`` in trial 2: safe() within two steps, trial 1 kept, exit 130,
    one line saying why and how to go on."""
    sc = scenario()
    twin = twins(sc)
    out = tmp_path / "hw"
    proc = subprocess.Popen(
        [sys.executable, "-m", "pmarm.cli", "hw", "run", "--device", twin.url, "--scenario",
         str(twin.file), "--controllers", "ilbc_practical", "--out", str(out), "--no-prompt",
         "--pause", "0", "--no-figures"], stderr=subprocess.PIPE, stdout=subprocess.PIPE,
        text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if "trial 1/3: ok" in line:
            break
    time.sleep(0.5)  # well inside trial 2
    before = realtime.clock()  # CLOCK_MONOTONIC: the child's clock too
    proc.send_signal(signal.SIGINT)
    # the signal is pending in the child once send_signal returns (this process, under the
    # normal scheduler beside the real-time loop and twin, may be held back before it sends)
    sent = realtime.clock()
    out_text, err = proc.communicate(timeout=60)
    err = "".join(lines) + err
    assert proc.returncode == 130, err
    stop = json.loads((out / "ilbc_practical_stopped.json").read_text())
    assert stop["interrupted"] and stop["trial"] == 2
    # in the loop's steps, not on the clock (this machine may be loaded): the step that saw
    # the signal is at most two after the one running when it was sent
    assert stop["step"] - int((sent - stop["t0"]) / sc.dt) <= 2, stop
    assert stop["safe_at"] >= before
    assert "making the arm safe now" in err
    assert f"pmarm hw run --device {twin.url} --resume" in err
    ds = pmarm.load(out / "ilbc_practical.nc")
    assert ds.sizes["trial"] == 1 and str(ds["status"].values[0]) == "ok"
    np.testing.assert_array_less(0, ds["n_valid"].values)


def test_nothing_listening_and_a_port_taken(tmp_path, twins):
    """No arm at the URL: one line naming it; a second twin on a port in use: one line,
    exit 2."""
    sc = scenario()
    with pytest.raises(ValueError, match="no arm answered at udp://127.0.0.1:9 within"):
        connect("udp://127.0.0.1:9", sc.replace(hardware=sc.hardware.replace(
            start_timeout=0.3)))
    twin = twins(sc)
    port = twin.url.rsplit(":", 1)[1]
    r = subprocess.run([sys.executable, "-m", "pmarm.cli", "serve-arm", "--scenario",
                        str(twin.file), "--port", port], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "cannot listen on udp://127.0.0.1:" in r.stderr
    assert r.stderr.strip().count("\n") == 0


def test_a_loop_of_another_kind_is_refused(twins):
    """The twin takes valve pressures; a loop that would send forces is refused at its
    greeting, over UDP and over Modbus."""
    sc = scenario()
    ideal = sc.replace(actuator=sc.actuator.replace(kind="ideal"))
    twin = twins(sc)
    with pytest.raises(ValueError, match="refused this loop: .* takes valve pressures"):
        connect(twin.url, ideal)
    mb = twins(sc, "--transport", "modbus")
    with pytest.raises(ValueError, match="has 10 channels, 8 PMAs with pressures"):
        connect(mb.url, ideal)


def test_serve_arm_refuses_other_addresses():
    r = subprocess.run([sys.executable, "-m", "pmarm.cli", "serve-arm", "--scenario", "paper",
                        "--host", "0.0.0.0"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "--allow-remote" in r.stderr


@pytest.mark.parametrize("args, words", [
    (["--port", "70000"], "--port must be 0..65535"),
    (["--fault", "nan", "--fault-at", "-1"], "--fault-at must be a trial time >= 0 s, got -1.0"),
    (["--fault", "nan", "--fault-at", "nan"], "--fault-at must be a trial time >= 0 s, got nan"),
    (["--fault", "silent", "--fault-trial", "0"],
     "--fault-trial must be a trial number >= 1, got 0"),
    (["--fault-trial", "2"], "--fault-trial 2 needs --fault (nan or silent)"),
    (["--fault-at", "0.3"], "--fault-at 0.3 needs --fault (nan or silent)"),
])
def test_serve_arm_bad_values_one_line_exit_2(args, words):
    r = subprocess.run([sys.executable, "-m", "pmarm.cli", "serve-arm", "--scenario", "paper",
                        "--port", "0", *args], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and words in r.stderr, r.stderr
    assert r.stderr.strip().count("\n") == 0


def test_the_twin_vents_by_itself_when_no_command_comes():
    """Its watchdog: a running trial without a command for 50 ms vents (a loop that died);
    its measurements then say so. A command within the time keeps it running."""
    from pmarm.hardware.twin import RUN, SAFE, WATCHDOG
    from pmarm.hardware.twin import Twin as ArmTwin

    sc = scenario(stale_after=3.0)
    twin = ArmTwin(sc)
    twin.reset(0)
    u = np.zeros(sc.n)
    assert twin.command(u) and twin.mode == RUN
    ticks = round(WATCHDOG / sc.dt)
    assert twin.watchdog == ticks
    for _ in range(ticks):
        twin.tick()
    assert twin.mode == RUN
    twin.command(u)  # the loop is alive: the count starts again
    for _ in range(ticks):
        twin.tick()
    assert twin.mode == RUN
    twin.tick()
    assert twin.mode == SAFE and not twin.command(np.ones(sc.n))  # vented, and stays so

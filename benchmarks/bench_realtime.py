"""The real-time loop against the twin on loopback: what each transport holds at 1 kHz, and ten
real-time trials of the default learner beside the same trials simulated (docs/hardware.md).

Run: ``python benchmarks/bench_realtime.py [--trials 10] [--transports udp modbus]`` on an
otherwise idle machine (prints markdown tables; nothing is asserted -- tests/hardware/ assert
what the loop does, not how fast). Each transport gets a fresh ``pmarm serve-arm`` process on
a free loopback port; the loop runs in this process.

* Timing, per transport: ``--timing-trials`` (default 3) real-time trials of
  ``ilbc_practical`` on ``examples/pneumatic.toml`` (the paper arm, extensor PMAs through 20 ms
  chambers, 1 kHz, 5 s), the loop's lateness per step (how long after ``t0 + k dt`` a step
  started): steps late by more than half a step, the 99th percentile and the worst.
* Faults (``--faults N``): the twin killed (SIGKILL) or stalled (SIGSTOP) mid-trial, N times
  each per transport and ``stale_after`` (2, 3): how many steps after the fault ``safe()``
  came, on the clock, and how many of the loop's steps after the twin's last sample.
* Learning (UDP): ``--trials`` (default 10) real-time trials of the same, with the RMS PMA error
  per trial beside the simulation of the same scenario (``pmarm.run_trials``) and beside the
  simulation with the sensor one control step later (``sensor.delay += dt``): the twin applies
  a command at its next tick, so the real loop has one step more delay than the simulated one.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import pmarm
from pmarm import Scenario

ROOT = Path(__file__).resolve().parents[1]


def serve(scenario_file: Path, transport: str) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "pmarm.cli", "serve-arm", "--scenario",
                             str(scenario_file), "--port", "0", "--transport", transport],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    if " is at " not in line:
        proc.kill()
        raise SystemExit(f"serve-arm did not start: {line}{proc.stderr.read()}")
    return proc, line.split(" is at ")[1].strip()


def real_time(sc: Scenario, transport: str, trials: int, out: Path):
    file = out / f"{transport}.toml"
    file.write_text(sc.toml())
    proc, url = serve(file, transport)
    try:
        t = time.perf_counter()
        res = pmarm.run(out / transport, sc, controllers=["ilbc_practical"], trials=trials,
                        device=url, pause=0.5, figures=False)
        wall = time.perf_counter() - t
    finally:
        proc.kill()
        proc.wait()
    return res, wall


class OneStepLate:
    """The twin in this process, stepped in lock step with the loop but each command applied
    one tick late, as the twin over the network applies it (the first command over two
    ticks): the real loop's timing without its jitter."""

    def __init__(self, sc: Scenario):
        from pmarm.hardware.twin import Twin

        self.twin, self.held = Twin(sc), None

    def reset(self, trial):
        self.twin.reset(trial)
        self.held = None

    def read(self):
        from pmarm.experiment.realtime import Measurement

        t, q, qd, p = self.twin.measurement()
        return Measurement(t, q, qd, p if self.twin.pneumatic else None, self.twin.k)

    def write(self, command):
        if self.held is None:  # the first command starts the trial and acts over two ticks
            self.twin.command(command)
            self.twin.tick()
        else:
            self.twin.command(self.held)
            self.twin.tick()
        self.held = np.array(command, float)

    def safe(self):
        self.twin.safe()

    def close(self):
        pass


def timing_row(transport: str, res, sc: Scenario) -> str:
    stop = res.out / "ilbc_practical_stopped.json"
    if "ilbc_practical" not in res.paths:  # trial 1 was stopped: nothing kept
        return f"| {transport} | - | - | - | - | trial 1 stopped: {stop.read_text()} |"
    ds = pmarm.load(res.paths["ilbc_practical"])
    valid = ds["valid"].values
    late = ds["lateness"].values[valid]
    n = late.size
    over = int(np.count_nonzero(late > 0.5 * sc.dt))
    stat = ", ".join(sorted(set(res.statuses["ilbc_practical"])))
    if stop.is_file():
        stat += f"; stopped: {stop.read_text()}"
    return (f"| {transport} | {n} | {over} ({100 * over / n:.2f} %) | "
            f"{1e3 * np.percentile(late, 99):.3f} | {1e3 * late.max():.3f} | {stat} |")


def fault_once(sc: Scenario, transport: str, how: str, out: Path):
    """One trial on a fresh twin, SIGKILL or SIGSTOP sent from the loop's read of the first
    sample at or after 0.3 s: (steps from the fault to safe() on the clock, the loop's steps
    from its last sample to the stop, the stop's reason)."""
    import signal

    from pmarm.control import make_controller
    from pmarm.control.base import Memory
    from pmarm.experiment import realtime
    from pmarm.experiment.reference import build_reference
    from pmarm.hardware import connect

    file = out / f"fault_{transport}.toml"
    file.write_text(sc.toml())
    proc, url = serve(file, transport)
    dev = connect(url, sc)
    read, when = dev.read, {}

    def faulty():
        m = read()
        if m is not None and m.t >= 0.3 and not when:
            when.update(at=realtime.clock(), last=realtime.clock(), seq=m.seq)
            proc.kill() if how == "kill" else proc.send_signal(signal.SIGSTOP)
        elif when and m is not None and m.seq > when["seq"]:
            when.update(last=realtime.clock(), seq=m.seq)
        return m

    dev.read = faulty
    try:
        realtime.device_trial(dev, make_controller("ilbc_practical", sc), Memory(),
                              build_reference(sc), sc)
        return None
    except realtime.DeviceStopped as why:
        if not when:
            return None  # stopped before the fault: this host held the twin back
        return ((why.safe_at - when["at"]) / sc.dt, why.k - int((when["last"] - why.t0) / sc.dt),
                why.reason)
    finally:
        dev.close()
        proc.send_signal(signal.SIGCONT)
        proc.kill()
        proc.wait()


def _why(reason: str) -> str:
    return ("no new measurement" if "no new measurement" in reason else
            "no reply within the stale limit" if "sent no reply" in reason else reason)


def faults(reps: int) -> None:
    """The twin killed or stalled mid-trial, per transport and stale limit (tests/hardware/
    test_twin.py asserts the steps; this measures the time)."""
    base = Scenario.paper().replace(name="faults", T=1.0, physics_dt=5e-4)
    base = base.replace(actuator=base.actuator.replace(kind="pma"))
    print("| transport | dt (ms) | stale_after | fault | fault to safe() (steps) | loop steps "
          "from the last sample | reason |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        for transport, dt in (("udp", 1e-3), ("modbus", 2e-3)):
            for stale in (2.0, 3.0):
                sc = base.replace(dt=dt, hardware=base.hardware.replace(stale_after=stale))
                for how in ("kill", "stall"):
                    got = [r for r in (fault_once(sc, transport, how, Path(d))
                                       for _ in range(reps)) if r is not None]
                    if not got:
                        print(f"| {transport} | {1e3 * dt:g} | {stale:g} | {how} | - | - | "
                              f"every trial stopped before the fault |")
                        continue
                    t = [g[0] for g in got]
                    k = [g[1] for g in got]
                    print(f"| {transport} | {1e3 * dt:g} | {stale:g} | {how} | {min(t):.2f}-"
                          f"{max(t):.2f} | {min(k)}-{max(k)} | {_why(got[0][2])} "
                          f"({len(got)} of {reps}) |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--timing-trials", type=int, default=3)
    ap.add_argument("--transports", nargs="+", default=["udp", "modbus"])
    ap.add_argument("--faults", type=int, metavar="N", default=0,
                    help="instead: N kills and N stalls of the twin per transport and stale "
                         "limit, and how soon the arm was made safe")
    ap.add_argument("--rate", type=float, default=None, metavar="HZ",
                    help="the control rate (default: the scenario's, 1 kHz)")
    args = ap.parse_args()
    if args.faults:
        faults(args.faults)
        return
    sc = Scenario.from_toml(ROOT / "examples" / "pneumatic.toml")
    if args.rate:
        sc = sc.replace(dt=1.0 / args.rate)
    with tempfile.TemporaryDirectory() as d:
        out = Path(d)
        print(f"## Timing at {1 / sc.dt:.0f} Hz ({args.timing_trials} trials of "
              f"{sc.T:g} s per transport)\n")
        print("| transport | steps | late > half a step | p99 lateness (ms) | worst (ms) | "
              "statuses |")
        print("|---|---|---|---|---|---|")
        learned = None
        for transport in args.transports:
            n = args.trials if transport == "udp" else args.timing_trials
            res, wall = real_time(sc, transport, n, out)
            print(timing_row(transport, res, sc) + f"  <!-- {n} trials, {wall:.0f} s -->")
            if transport == "udp":
                learned = res
        if learned is None:
            return
        hw = pmarm.metrics(learned.datasets["ilbc_practical"])["rms_s1_pma"].values
        k = len(hw)
        sim = pmarm.metrics(pmarm.run_trials(sc, "ilbc_practical", trials=k))["rms_s1_pma"].values
        later = sc.replace(sensor=sc.sensor.replace(delay=sc.sensor.delay + sc.dt))
        sim1 = pmarm.metrics(pmarm.run_trials(later, "ilbc_practical",
                                              trials=k))["rms_s1_pma"].values
        late = pmarm.run(out / "late", sc, controllers=["ilbc_practical"], trials=k,
                         device=OneStepLate(sc), figures=False)
        lock = pmarm.metrics(late.datasets["ilbc_practical"])["rms_s1_pma"].values
        print(f"\n## Learning: {k} real-time trials (UDP) beside the simulation\n")
        print("| trial | real time, RMS PMA (mm) | simulated (mm) | simulated, sensor + 1 step "
              "(mm) | lock step, command 1 step late (mm) |")
        print("|---|---|---|---|---|")
        for i in range(k):
            print(f"| {i + 1} | {1e3 * hw[i]:.4f} | {1e3 * sim[i]:.4f} | {1e3 * sim1[i]:.4f} | "
                  f"{1e3 * lock[i]:.4f} |")
        print(f"| reduction 1 -> {k} | {hw[0] / hw[-1]:.1f}x | {sim[0] / sim[-1]:.1f}x | "
              f"{sim1[0] / sim1[-1]:.1f}x | {lock[0] / lock[-1]:.1f}x |")
        for label, ref in (("the simulation as it is", sim),
                           ("the simulation with the sensor one step later", sim1),
                           ("the lock-step twin with the command one step late", lock)):
            rel = np.abs(hw - ref) / ref
            print(f"real time against {label}: RMS within {100 * rel.max():.1f} % per trial "
                  f"(median {100 * np.median(rel):.1f} %)")


if __name__ == "__main__":
    main()

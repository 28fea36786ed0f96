"""The real-time loop (pmarm.experiment.realtime) against devices in this process: the twin
stepped in lock step is the simulation's loop split at the device, bit for bit; every reason
to stop the arm calls safe() at once and keeps the finished trials; bad input is refused.

These trials run on the wall clock (0.6 s each at 1 kHz): what they check holds at any
length, so they are as short as the reconstruction (rho = 0.5 s) allows."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import pmarm
from pmarm import Scenario
from pmarm.control import make_controller
from pmarm.control.base import Memory
from pmarm.experiment import realtime
from pmarm.experiment.realtime import DeviceStopped, Measurement, device_trial
from pmarm.experiment.reference import build_reference
from pmarm.experiment.simulate import simulate_trial
from pmarm.experiment.trials import make_plant
from pmarm.hardware.twin import Twin
from pmarm.sensors import noise_generator

T = 0.6  # s: the reconstruction's 0.5 s and some


def pneumatic(**hardware) -> Scenario:
    """The paper arm through extensor PMAs at 1 kHz; no overrun stop unless a test asks for
    one (these tests share two cores with the rest of the suite: a host that holds the loop
    back for 20 steps is the benchmark's business, not theirs)."""
    sc = Scenario.paper().replace(name="rt", T=T, dt=1e-3, physics_dt=5e-4, trials=3)
    sc = sc.replace(actuator=sc.actuator.replace(kind="pma"))
    return sc.replace(hardware=sc.hardware.replace(**{"overrun_streak": 1000, **hardware}))


class Lockstep:
    """The twin as a device whose arm steps when it is written to: measurement k, command k,
    then the arm moves over [t_k, t_k+1) -- the simulated loop's order, without transport."""

    def __init__(self, sc: Scenario, **faults):
        self.twin = Twin(sc)
        self.faults = faults
        self.safe_calls, self.writes, self.closed = 0, 0, False
        self.reads, self.resets = 0, 0
        self.reads_slowed = False

    def reset(self, trial: int) -> None:
        self.resets += 1
        self.twin.reset(trial)

    def read(self):
        self.reads += 1
        t, q, qd, p = self.twin.measurement()
        k = self.twin.k
        f = self.faults
        if "nan_at" in f and k >= f["nan_at"]:
            q = np.full_like(q, math.nan)
        if "stale_at" in f and k >= f["stale_at"]:
            t = f["stale_at"] * self.twin.dt  # the same sample for ever
        if "fail_at" in f and k >= f["fail_at"]:
            raise ConnectionRefusedError("the device went away")
        if "interrupt_at" in f and k >= f["interrupt_at"]:
            raise KeyboardInterrupt
        if "none_at" in f and k >= f["none_at"]:
            return None
        if k == f.get("slow_read_at") and not self.reads_slowed:  # the loop held back once
            self.reads_slowed = True
            realtime.sleep_until(realtime.clock() + 0.7 * self.twin.dt)
        return Measurement(t, q, None if f.get("no_velocity") else qd,
                           p if self.twin.pneumatic and not f.get("no_pressure") else None, k,
                           vented=k >= f.get("vented_at", math.inf))

    def write(self, command) -> None:
        self.writes += 1
        if "slow" in self.faults:
            realtime.sleep_until(realtime.clock() + self.faults["slow"])
        if "stale_at" in self.faults and self.twin.k >= self.faults["stale_at"]:
            return
        self.twin.command(command)
        self.twin.tick()

    def safe(self) -> None:
        self.safe_calls += 1
        self.twin.safe()

    def close(self) -> None:
        self.closed = True


def _sim(sc, name="ilbc_practical", trials=1):
    """The simulated trials of ``sc`` in the reference loop, as run_trials makes them."""
    ctrl, mem, rng = make_controller(name, sc), Memory(), np.random.default_rng(sc.seed)
    ref = build_reference(sc)
    out = []
    for k in range(trials):
        rec, mem = simulate_trial(make_plant(sc, rng, k), ctrl, mem, ref, sc, engine="reference",
                                  rng=noise_generator(sc.seed, k))
        out.append(rec)
    return out


def _hw(sc, device, name="ilbc_practical", trials=1, **kw):
    ctrl, mem, ref = make_controller(name, sc), Memory(), build_reference(sc)
    out = []
    for k in range(trials):
        rec, mem = device_trial(device, ctrl, mem, ref, sc, trial=k, **kw)
        out.append(rec)
    return out


def test_lockstep_twin_is_the_simulation_bit_for_bit():
    """Two learning trials on the pneumatic paper arm: the loop and the twin split the
    simulated loop at the device (driver on one side, chambers and plant on the other), so
    with nothing between them every array is the simulation's; a sign flipped in the driver
    or the chambers, a lost command or a wrong trial's plant breaks it."""
    sc = pneumatic()
    sims = _sim(sc, trials=2)
    dev = Lockstep(sc)
    hws = _hw(sc, dev, trials=2)
    for sim, hw in zip(sims, hws, strict=True):
        assert hw.status == sim.status == "ok"
        assert hw.n_valid == sim.n_valid
        for name in ("q", "qd", "u", "x_ref", "blf", "p_cmd", "saturated"):
            np.testing.assert_array_equal(getattr(hw, name), getattr(sim, name), err_msg=name)
        # the chambers as measured: vented while the arm is held at sample 0 (the simulated
        # stage records them at the first command's pressure, where both start), then equal
        np.testing.assert_array_equal(hw.p[1:], sim.p[1:])
        assert not hw.p[0].any()
        np.testing.assert_array_equal(sim.p[0], hw.p_cmd[0])
        assert hw.lateness.shape == (sim.n_valid,)
    assert dev.safe_calls == 2  # the arm vented after every trial


def test_lockstep_with_a_real_sensor_and_the_ideal_actuator():
    """The twin applies the scenario's sensor stage (3 ms late, noisy, differentiated) and the
    loop sees what the simulation's controller sees; the ideal actuator takes forces."""
    sc = Scenario.paper().replace(T=T, dt=1e-3, physics_dt=5e-4)
    sc = sc.replace(sensor=sc.sensor.replace(delay=0.003, position_noise=1e-4,
                                             velocity="differentiated"))
    sim, = _sim(sc)
    hw, = _hw(sc, Lockstep(sc))
    np.testing.assert_array_equal(hw.q, sim.q_meas)
    np.testing.assert_array_equal(hw.u, sim.u)
    assert hw.p is None and sim.p is None


def test_lockstep_with_a_force_limit_is_the_simulation():
    """The ideal actuator's [actuator] force_limit: the loop clips what it writes as the
    simulated stage clips what acts on the plant (actuators.saturate, both), and counts it."""
    sc = pneumatic().replace(actuator=Scenario.paper().actuator.replace(force_limit=(10.0,) * 10))
    sim, = _sim(sc)
    hw, = _hw(sc, Lockstep(sc))
    assert sim.saturated.any()
    for name in ("q", "u", "saturated"):
        np.testing.assert_array_equal(getattr(hw, name), getattr(sim, name), err_msg=name)


def test_a_device_without_velocities_is_differentiated():
    sc = Scenario.paper().replace(T=T, dt=1e-3, physics_dt=5e-4)
    hw, = _hw(sc, Lockstep(sc, no_velocity=True))
    diff = sc.replace(sensor=sc.sensor.replace(velocity="differentiated"))
    sim, = _sim(diff)
    np.testing.assert_array_equal(hw.qd, sim.qd_meas)
    assert hw.status == "ok"


def test_a_device_without_pressure_sensors_drives_on_its_model():
    """Without measured pressures the driver's lag inversion runs on its own model of the
    chambers (the twin's are that model here): the valve commands stay off the supply's ends
    (on measured zeros they would sit at 0 or p_max) and the trial learns as with sensors."""
    sc = pneumatic()
    with_p, = _hw(sc, Lockstep(sc))
    without, = _hw(sc, Lockstep(sc, no_pressure=True))
    assert without.status == "ok"
    p_max = sc.actuator.p_max
    ends = np.mean((without.p_cmd[:-1] <= 0) | (without.p_cmd[:-1] >= p_max))
    assert ends < 0.01, ends
    np.testing.assert_allclose(without.p[1:], with_p.p[1:], rtol=1e-9)
    np.testing.assert_allclose(without.u, with_p.u, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("fault, at, words", [
    ("vented_at", 200, "the device vented the muscles itself"),
    ("nan_at", 200, "not finite"),
    ("stale_at", 200, "no new measurement"),
    ("none_at", 200, "no new measurement"),
    ("fail_at", 200, "the device failed: ConnectionRefusedError"),
    ("interrupt_at", 200, "interrupted (Ctrl-C)"),
])
def test_every_stop_calls_safe_at_once(fault, at, words):
    """Each reason to stop the arm: safe() within two control steps of the step where the
    reason could first be seen (a stale measurement: once it is stale_after steps old), the
    trial not kept, the reason in one line."""
    sc = pneumatic()
    dev = Lockstep(sc, **{fault: at})
    with pytest.raises(DeviceStopped) as info:
        _hw(sc, dev)
    why = info.value
    assert words in why.reason and "\n" not in why.reason
    stale = fault in ("stale_at", "none_at")  # the same sample again, or none at all
    # the newest sample: that of step `at` (stale_at), the one before it (none_at)
    seen = at - (fault == "none_at") + (math.ceil(sc.hardware.stale_after) if stale else 0)
    assert seen <= why.k <= seen + 2, (why.k, seen)
    if stale:  # counted in steps too: the stale_after-th step without a sample
        assert why.k == seen and f"{math.ceil(sc.hardware.stale_after)} steps" in why.reason
    assert dev.safe_calls == 1
    assert dev.writes == why.k  # commands of the steps before it; none once it was seen
    assert why.interrupted == (fault == "interrupt_at")
    assert why.record.status.startswith(f"stopped at t={why.t:.4f} s: ")
    s = why.summary()
    assert s["trial"] == 1 and s["step"] == why.k and s["t0"] <= s["detected"] <= s["safe_at"]


def test_a_stale_device_is_stopped_in_steps_when_the_loop_ran_late():
    """The last sample taken late in its step (the loop held back 0.7 of a step after it
    came): the arm is still stopped at the stale_after-th step without a new sample, not a
    step later when its age on the clock reaches the limit."""
    sc = pneumatic(stale_after=2.0)
    dev = Lockstep(sc, stale_at=200, slow_read_at=200)
    with pytest.raises(DeviceStopped) as info:
        _hw(sc, dev)
    assert info.value.k == 202 and "2 steps" in info.value.reason, info.value.reason
    assert dev.safe_calls == 1 and dev.writes == 202


def test_the_clock_stops_a_stale_device_before_the_step_count_does():
    """stale_after = 1.5 steps with a long wait: the newest sample is 1.5 steps old inside the
    next step's wait, and the arm is stopped there (the count of steps alone would say 2)."""
    sc = pneumatic(stale_after=1.5, wait=0.9)
    dev = Lockstep(sc, stale_at=200)
    with pytest.raises(DeviceStopped) as info:
        _hw(sc, dev)
    assert info.value.k == 201 and "1 steps" in info.value.reason, info.value.reason


class FakeClock:
    """The loop's clock, advanced by its own calls (1 us each) and by its sleeps: the loop's
    timing without this machine's."""

    def __init__(self):
        self.now = 100.0

    def clock(self):
        self.now += 1e-6
        return self.now

    def sleep_until(self, target):
        self.now = max(self.now, target)
        return self.now

    def sleep(self, seconds):
        self.now += seconds


def test_a_step_stops_waiting_when_the_newest_sample_becomes_stale(monkeypatch):
    """On a fake clock: stale_after = 1.5, wait = 0.9. Step 201 would wait for its sample
    until 1.9 steps after the last one came; the arm is stopped when that one is 1.5 steps
    old, not when the wait ends."""
    import types

    fake = FakeClock()
    monkeypatch.setattr(realtime, "clock", fake.clock)
    monkeypatch.setattr(realtime, "sleep_until", fake.sleep_until)
    monkeypatch.setattr(realtime, "time", types.SimpleNamespace(sleep=fake.sleep))
    sc = pneumatic(stale_after=1.5, wait=0.9, priority=0)
    dev = Lockstep(sc, stale_at=200)
    with pytest.raises(DeviceStopped) as info:
        _hw(sc, dev)
    why = info.value
    age = float(why.reason.split("no new measurement for ")[1].split(" ms")[0])
    assert why.k == 201 and 1.5 <= age < 1.6, why.reason


class OwnClock(Lockstep):
    """The lock-step twin with a sample counter on the clock, as a device that samples on its
    own: a new sample every ``dt`` whether or not the loop keeps up; ``hold_at`` holds the
    loop back once, in that step's write, for ``hold`` steps."""

    def __init__(self, sc, hold_at, hold):
        super().__init__(sc)
        self.hold_at, self.hold, self.start = hold_at, hold, None

    def read(self):
        m = super().read()
        if self.start is None:
            self.start = realtime.clock()
        return m._replace(seq=int((realtime.clock() - self.start) / self.twin.dt))

    def write(self, command):
        if self.twin.k == self.hold_at:
            realtime.sleep_until(realtime.clock() + self.hold * self.twin.dt)
        super().write(command)


@pytest.mark.parametrize("stale_after", [2.0, 3.0])
def test_a_loop_held_back_does_not_stop_a_healthy_device(stale_after):
    """The loop held back ceil(stale_after) + 2 steps once: the steps it then runs back to back
    to catch up find no newer sample of a device that samples every dt, and are not counted as
    missed; the trial runs to its end (counted in steps: no stop at all)."""
    sc = pneumatic(stale_after=stale_after)
    dev = OwnClock(sc, hold_at=300, hold=math.ceil(stale_after) + 2)
    (rec,) = _hw(sc, dev)
    assert rec.n_valid == rec.q.shape[0] and dev.safe_calls == 1
    assert np.count_nonzero(rec.lateness > 0.5 * sc.dt) >= 2  # it did fall behind


def test_stop_asked_every_step():
    """``stop()`` (the CLI's Ctrl-C) is asked at every step, not between trials."""
    sc = pneumatic()
    dev = Lockstep(sc)
    with pytest.raises(DeviceStopped) as info:
        _hw(sc, dev, stop=lambda: dev.twin.k >= 150)
    assert info.value.k == 150 and info.value.interrupted and dev.safe_calls == 1


def test_an_overrun_streak_stops_the_arm():
    sc = pneumatic(overrun_streak=5)
    dev = Lockstep(sc, slow=2.5e-3)  # every step 1.5 ms over its budget
    with pytest.raises(DeviceStopped) as info:
        _hw(sc, dev)
    assert "5 control steps in a row started more than 0.5 of a step late" in info.value.reason
    assert info.value.k <= 6 and dev.safe_calls == 1


def test_psi_ends_the_trial_safely_and_is_kept():
    """The barrier reached on the arm: the trial ends as a simulated one does (kept, the
    learning goes on) and the arm is vented."""
    sc = pneumatic()
    sc = sc.replace(barrier=sc.barrier.replace(psi0=0.01, psi_inf=2e-4, rate=2.0))
    dev = Lockstep(sc)
    rec, = _hw(sc, dev)
    assert rec.status.startswith("psi reached") and dev.safe_calls == 1
    assert rec.n_valid < len(build_reference(sc).t)


def test_a_device_that_never_answers():
    sc = pneumatic(start_timeout=0.05)

    class Mute(Lockstep):
        def read(self):
            return None

    dev = Mute(sc)
    with pytest.raises(DeviceStopped, match="no measurement from the device within "
                                            "start_timeout = 0.05 s"):
        _hw(sc, dev)
    assert dev.safe_calls == 1


def test_bad_devices_and_scenarios_are_refused():
    sc = pneumatic()
    with pytest.raises(ValueError, match="device must implement the device protocol .* has no "
                                         "safe"):
        realtime.check_device(type("Half", (), {"read": lambda s: 0, "write": lambda s: 0,
                                                "close": lambda s: 0})())
    with pytest.raises(ValueError, match="contact"):
        _hw(Scenario.contact_analytic().replace(T=T), Lockstep(pneumatic()))
    for key, value in (("stale_after", 0.0), ("overrun_streak", 0), ("late", -1.0),
                       ("stale_after", 0.5), ("wait", 1.0), ("priority", 100),
                       ("modbus_unit", 248), ("modbus_commands", 65536)):
        with pytest.raises(ValueError, match=key):
            sc.replace(hardware=sc.hardware.replace(**{key: value}))


def test_run_on_a_device_saves_a_run_like_a_simulated_one(tmp_path):
    """pmarm.run(device=...): results, tables, page; each step's lateness in the file; the
    trials in the same file layout as a simulation's, read by pmarm.load."""
    sc = pneumatic()
    dev = Lockstep(sc)
    res = pmarm.run(tmp_path / "hw", sc, controllers=["ilbc_practical"], trials=2, device=dev,
                    pause=0.0, figures=False)
    assert not res.interrupted and res.statuses["ilbc_practical"] == ("ok", "ok")
    ds = pmarm.load(res.paths["ilbc_practical"])
    assert ds["lateness"].attrs["units"] == "s" and ds["lateness"].shape == (2, len(ds.time))
    late = (ds["lateness"].values > sc.hardware.late * sc.dt) & ds["valid"].values
    np.testing.assert_array_equal(ds["late_steps"].values, late.sum(axis=1))
    assert "worst late" in res.report
    sims = _sim(sc, trials=2)
    np.testing.assert_array_equal(ds["u"].values[1], sims[1].u)
    assert dev.closed is False  # a device the caller opened is the caller's to close


def test_a_stopped_run_keeps_its_trials_and_resumes(tmp_path):
    """The arm stopped in trial 2: trial 1 kept, why in <controller>_stopped.json, and a
    resumed run runs trial 2 again from trial 1's memory, as if never stopped."""
    sc = pneumatic()
    out = tmp_path / "hw"

    class StopsInTrial2(Lockstep):
        def read(self):
            if self.twin.trial == 1 and self.twin.k >= 100:
                raise ConnectionRefusedError("link down")
            return super().read()

    lines = []
    res = pmarm.run(out, sc, controllers=["ilbc_practical"], trials=2, device=StopsInTrial2(sc),
                    figures=False, progress=lines.append)
    assert res.interrupted and res.statuses["ilbc_practical"] == ("ok",)
    stop = json.loads((out / "ilbc_practical_stopped.json").read_text())
    assert stop["trial"] == 2 and "link down" in stop["reason"]
    assert any("trial 2/2 stopped at t=" in line and "the arm was made safe" in line
               for line in lines)
    assert "pmarm hw run --device URL --resume" in res.report
    with pytest.raises(ValueError, match="ran on a device; continue it with --device"):
        pmarm.run(out, resume=True, figures=False)
    again = pmarm.run(out, resume=True, device=Lockstep(sc), figures=False)
    assert not again.interrupted
    assert not (out / "ilbc_practical_stopped.json").exists()  # the stop is over
    ds = pmarm.load(again.paths["ilbc_practical"])
    sims = _sim(sc, trials=2)
    np.testing.assert_array_equal(ds["u"].values[1], sims[1].u)


def test_between_trials_the_pause_and_the_prompt(tmp_path):
    sc = pneumatic()
    asked = []
    pmarm.run(tmp_path / "a", sc, controllers=["pd"], trials=3, device=Lockstep(sc),
              pause=0.01, prompt=lambda k, n: asked.append((k, n)), figures=False)
    assert asked == [(2, 3), (3, 3)]
    asked.clear()
    pmarm.run(tmp_path / "two", sc, controllers=["pd", "iilsmc"], trials=2, device=Lockstep(sc),
              pause=0.0, prompt=lambda k, n: asked.append((k, n)), figures=False)
    assert asked == [(2, 2), (1, 2), (2, 2)]  # every trial of the run but its first
    with pytest.raises(ValueError, match="--pause must be a number of seconds >= 0"):
        pmarm.run(tmp_path / "b", sc, device=Lockstep(sc), pause=-1)
    with pytest.raises(ValueError, match="--plant is for a simulated run"):
        pmarm.run(tmp_path / "c", sc, device=Lockstep(sc), plant="analytic")


def test_a_controller_error_makes_the_arm_safe_and_is_raised():
    sc = pneumatic()

    class Breaks:
        name = "breaks"
        uses_barrier = False

        def __init__(self):
            self.inner = make_controller("pd", sc)

        def start(self, memory, n_samples, dt):
            return self.inner.start(memory, n_samples, dt)

        def step(self, k, t, x1, x2, ref, st):
            if k == 100:
                raise RuntimeError("a bug of the law")
            return self.inner.step(k, t, x1, x2, ref, st)

        def finish(self, memory, st):
            return self.inner.finish(memory, st)

    dev = Lockstep(sc)
    with pytest.raises(RuntimeError, match="a bug of the law"):
        device_trial(dev, Breaks(), Memory(), build_reference(sc), sc)
    assert dev.safe_calls == 1


def test_ctrl_c_before_the_arm_moves_and_between_trials(tmp_path):
    """Ctrl-C before a trial's reset: the arm is not brought to q0; during the pause between
    two trials: no further trial starts, the finished one is kept, no stop is recorded."""
    sc = pneumatic()
    dev = Lockstep(sc)
    with pytest.raises(DeviceStopped) as info:
        _hw(sc, dev, stop=lambda: True)
    assert info.value.k == 0 and info.value.interrupted and dev.resets == 0
    dev, asked = Lockstep(sc), []

    def prompt(k, n):
        asked.append(k)

    res = pmarm.run(tmp_path / "p", sc, controllers=["ilbc_practical"], trials=3, device=dev,
                    pause=0.0, prompt=prompt, stop=lambda: bool(asked), figures=False)
    assert res.interrupted and res.statuses["ilbc_practical"] == ("ok",) and dev.resets == 1
    assert not (tmp_path / "p" / "ilbc_practical_stopped.json").exists()


def test_the_real_time_figure(tmp_path):
    """A run on a device draws real_time.png (lateness over the last trial and its histogram,
    the limit dashed) and the page shows it; a simulated run draws none."""
    from pmarm.report.figures import _drawn, real_time

    sc = pneumatic()
    res = pmarm.run(tmp_path / "hw", sc, controllers=["ilbc_practical"], trials=2,
                    device=Lockstep(sc), pause=0.0)
    assert (tmp_path / "hw" / "real_time.png").is_file()
    assert "real_time.png" in (tmp_path / "hw" / "index.html").read_text()
    ds = res.datasets["ilbc_practical"]
    assert ds["lateness"].attrs["late_beyond"] == sc.hardware.late * sc.dt
    fig = real_time({"ilbc_practical": ds})
    assert [line.get_ydata()[0] for line in fig.axes[0].get_lines()][-1] == pytest.approx(
        1e3 * sc.hardware.late * sc.dt)
    assert not _drawn("real_time", {"pd": pmarm.run_trials(sc, "pd", trials=1)})

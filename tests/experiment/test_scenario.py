"""Scenario: the paper's values, TOML round trip, validation of every kind of bad input."""

import math
import re

import numpy as np
import pytest

from pmarm import Scenario
from pmarm.experiment.results import load, save
from pmarm.experiment.scenario import tomllib


def test_paper_values_table_2():
    sc = Scenario.paper()
    assert (sc.rho, sc.T, sc.trials) == (0.5, 5.0, 10)
    c = sc.ilbc
    assert (c.varsigma, c.gamma, c.k1, c.k2, c.k3, c.Q1) == (0.5, 0.2, 10.0, 20.0, 0.5, 2.0)
    assert (sc.barrier.psi0, sc.barrier.rate, sc.barrier.psi_inf) == (1.01, 2.0, 0.01)
    d = sc.disturbance
    assert (d.offset, d.slope, d.amplitude, d.frequency) == (2.0, 0.1, 0.1, 0.1)
    r = sc.reference
    assert (r.K, r.B, r.H, r.F_id) == (100.0, 15.0, 0.22, 3.0)  # Sec. 5
    assert r.offset[2:] == (0.215,) * 8 and r.amplitude[2:] == (-0.05,) * 8  # Eq. (96)
    assert r.omega[2] == pytest.approx(math.pi / 25) and r.omega[4] == pytest.approx(math.pi / 50)
    assert sc.pd.P[0] == 1e-4 and sc.pd.D[2] == 1e-1  # Eq. (97)


def test_toml_round_trip(tmp_path):
    sc = Scenario.paper().replace(T=2.0, ilbc=Scenario.paper().ilbc.replace(k1=12.0))
    path = tmp_path / "s.toml"
    sc.to_toml(path)
    assert Scenario.from_toml(path) == sc


def test_partial_toml_takes_the_paper_defaults(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("T = 2.0\n[ilbc]\nk2 = 25.0\n")
    sc = Scenario.from_toml(path)
    assert sc.T == 2.0 and sc.ilbc.k2 == 25.0 and sc.ilbc.k1 == 10.0


@pytest.mark.parametrize(
    "toml, match",
    [
        ("Tend = 2.0", "unknown setting Tend"),
        ("[ilbc]\nkk = 1", r"unknown setting ilbc\.kk"),
        ("[ilbc]\nk1 = -1.0", r"ilbc\.k1 must be a finite number > 0, got -1\.0"),
        ("[ilbc]\nk2 = 'big'", r"ilbc\.k2 must be a number \(N s/m on a PMA, N m s/rad on a base "
                                r"joint\), got 'big'"),
        ("dt = 0.0007", "dt must divide T"),
        ("physics_dt = 0.0003", "dt must be an integer multiple of physics_dt"),
        ("rho = 6.0", "rho must be smaller than T"),
        ("[ilbc]\nQ1 = 1.0", r"ilbc\.Q1 must be >= sup\|psi'/psi\| = 1\.98"),
        ("trials = 0", "trials must be a whole number >= 1, got 0"),
        ("trials = 2.5", "trials must be a whole number, got 2.5"),
        ("q0 = [0.0, 0.0]", "q0 must have 10 entries"),
        ("q0 = [0, 0, 0.3, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2]", r"q0\[2\] \(PMA 1, section 1\) must lie in"),
        ("[ilbc]\nvariant = 'new'", r"ilbc\.variant must be one of 'corrected', 'as_printed'"),
        ("reconstruction = 'linear'", "reconstruction must be one of"),
        ("[arm]\nl_min = 0.3", r"arm\.l_max must be greater than l_min"),
        ("T = [1, 2]", "T must be a number"),
        ("[force]\ndirection = [0, 0, 0]", r"force\.direction must be a non-zero vector"),
        ("T = ", "is not valid TOML"),
    ],
)
def test_bad_scenarios_name_the_field(tmp_path, toml, match):
    path = tmp_path / "bad.toml"
    path.write_text(toml + "\n")
    with pytest.raises(ValueError, match=match):
        Scenario.from_toml(path)


@pytest.mark.parametrize("toml, match", [
    ("[ilbc]\nK1 = 3.0", r"^ilbc\.K1: did you mean k1\? allowed keys here are Q1, "),  # case
    ("[sensor]\ndelya = 0.003", r"^sensor\.delya: did you mean delay\? allowed"),  # spelling
    ("[ilbc]\nzzz = 1", r"^ilbc\.zzz: allowed keys here are"),  # nothing close: no guess
])
def test_an_unknown_key_suggests_the_key_it_is_close_to(toml, match):
    with pytest.raises(ValueError, match="unknown setting") as info:
        Scenario.from_toml_text(toml)
    assert re.search(match, str(info.value).removeprefix("unknown setting "))


@pytest.mark.parametrize("toml, line", [
    ("T = 2.0\n[sensor]\ndelay = 3", "sensor.delay = 3 s must be shorter than the trial "
     "(expected 0 <= delay < T = 2 s; delays are in seconds: 3 ms is 0.003 s)"),
    ("[sensor]\ndelay = -0.5", "sensor.delay must be a finite number >= 0, got -0.5 s"),
    ("[ilbc]\nk1 = -3.0", "ilbc.k1 must be a finite number > 0, got -3.0 1/(m^2 s)"),
    ("q0 = [0, 0, -0.1, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2]\n[barrier]\npsi0 = -1",
     "barrier.psi0 must be a finite number > 0, got -1.0 (m on a PMA, rad on a base joint)"),
    ("trials = 'ten'", "trials must be a whole number, got 'ten'"),
])
def test_range_and_type_errors_give_the_key_s_unit(toml, line):
    with pytest.raises(ValueError) as info:
        Scenario.from_toml_text(toml)
    assert str(info.value) == line


def test_a_dumped_file_given_a_third_section_names_every_list_that_no_longer_fits():
    """One error for all of them, with the way out, instead of one key per try."""
    data = tomllib.loads(Scenario.paper().toml())  # pmarm scenario --dump paper
    data["arm"]["sections"].append(dict(data["arm"]["sections"][0]))
    data["arm"]["connectors"].append(0.05)
    data["practical"]["L"] = [7.5] * 4  # another wrong length: named with its own count
    with pytest.raises(ValueError) as info:
        Scenario.from_dict(data)
    msg = str(info.value)
    assert msg.startswith("13 per-channel settings must have 14 entries each (2 SCARA joints + "
                          "4 PMAs x 3 sections), got 10: q0, qd0, reference.offset, ")
    assert "; got 4: practical.L;" in msg and "\n" not in msg
    assert msg.endswith("leave them out (or []) to follow the arm")
    from pmarm.experiment.channels import CHANNEL_DEFAULTS

    assert all(path in msg for path, _, _ in CHANNEL_DEFAULTS)
    for path, _, _ in CHANNEL_DEFAULTS:  # left out, every one follows the arm
        head, _, leaf = path.rpartition(".")
        (data[head] if head else data).pop(leaf)
    assert Scenario.from_dict(data).n == 14


def test_missing_file_and_unknown_name():
    with pytest.raises(ValueError, match="cannot be read"):
        Scenario.from_toml("/nonexistent/s.toml")
    with pytest.raises(ValueError, match="unknown scenario 'nope'; known: paper"):
        Scenario.named("nope")


def test_results_round_trip_through_netcdf(tmp_path):
    from pmarm import run_trials

    ds = run_trials(Scenario.paper().replace(T=0.6, trials=2), "pd")
    path = save(ds, tmp_path / "pd.nc")
    back = load(path)
    assert list(back["status"].values) == list(ds["status"].values)
    assert back.attrs["controller"] == "pd"
    import numpy as np

    np.testing.assert_array_equal(load(path, mask=False)["q"].values, ds["q"].values)
    from pmarm.experiment.results import masked  # what load gives: NaN after a trial's end

    np.testing.assert_array_equal(back["q"].values, masked(ds)["q"].values)
    assert Scenario.from_toml_text(back.attrs["scenario"]) == Scenario.paper().replace(T=0.6,
                                                                                     trials=2)


def test_public_entry_points_reject_bad_arguments(tmp_path):
    from pmarm import AnalyticPlant, Memory, run_trials

    sc = Scenario.paper().replace(T=0.6, trials=1)
    with pytest.raises(ValueError, match="unknown setting Tend of Scenario"):
        sc.replace(Tend=1.0)
    with pytest.raises(ValueError, match="scenario must be a pmarm.Scenario"):
        run_trials({"T": 1.0})
    with pytest.raises(ValueError, match="has no start"):
        run_trials(sc, controller=object())
    with pytest.raises(ValueError, match="memory must be a pmarm Memory"):
        run_trials(sc, "ilbc", memory={"zeta": 0})
    with pytest.raises(ValueError, match="plant.n must be 10"):
        run_trials(sc, "ilbc", plant=type("P", (), {"n": 4, "reset": lambda *a: None,
                                                     "step": lambda *a: None,
                                                     "state": lambda *a: None})())
    with pytest.raises(ValueError, match="params must be a pmarm AnalyticParams"):
        AnalyticPlant(params={"gravity": 9.81})
    with pytest.raises(ValueError, match="memory file .* cannot be read"):
        Memory.load(tmp_path / "none.npz")
    with pytest.raises(ValueError, match="resume=True needs a checkpoint folder"):
        run_trials(sc, "ilbc", resume=True)
    with pytest.raises(ValueError, match="results file .* does not exist"):
        load(tmp_path / "none.nc")


def test_results_functions_reject_other_objects(tmp_path):
    from pmarm import metrics

    with pytest.raises(ValueError, match="ds must be a results dataset"):
        metrics({"q": 1})
    with pytest.raises(ValueError, match="ds must be a results dataset"):
        save([1, 2], tmp_path / "x.nc")


def test_a_small_psi0_is_accepted_because_reconstruction_starts_s1_at_zero():
    """||x_c(0) - q0|| = 0.064 on the paper's start, yet s1(0) = x_g(0) - x1(0) = 0 (Eq. (50)):
    psi0 = 0.05 runs, and tighter than the paper's 0.3 (smaller barrier, smaller error)."""
    from pmarm import metrics, run_trials

    sc = Scenario.paper().replace(barrier=Scenario.paper().barrier.replace(psi0=0.05))
    e0 = np.linalg.norm(np.asarray(sc.reference.offset) - np.asarray(sc.q0))
    assert e0 > 0.05
    ds = run_trials(sc, "ilbc", trials=1)
    assert str(ds["status"].values[0]) == "ok"
    np.testing.assert_array_equal(ds["x_ref"].values[0, 0], ds["q"].values[0, 0])
    wide = run_trials(Scenario.paper(), "ilbc", trials=1)
    assert float(metrics(ds)["max_s1_pma"][0]) < 0.5 * float(metrics(wide)["max_s1_pma"][0])


def test_a_memory_loads_only_into_the_controller_and_channels_that_wrote_it(tmp_path):
    from pmarm import run_trials
    from pmarm.control.base import Memory

    sc = Scenario.paper().replace(T=0.6, rho=0.2)
    mem = run_trials(sc, "ilbc", trials=1).attrs["memory"]
    assert mem.owner == "controller 'ilbc' on 10 channels (2 base joints)"
    mem.save(tmp_path / "ilbc.npz")
    loaded = Memory.load(tmp_path / "ilbc.npz")
    assert loaded.owner == mem.owner and set(loaded.arrays) == set(mem.arrays)
    run_trials(sc, "ilbc", trials=1, memory=loaded)  # its own controller takes it
    with pytest.raises(ValueError, match=r"^memory was written by controller 'ilbc' on 10 "
                                         r"channels \(2 base joints\); this run is controller "
                                         r"'iilsmc' on 10 channels") as info:
        run_trials(sc, "iilsmc", trials=1, memory=loaded)
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match="this run is controller 'ilbc' on 14 channels"):
        run_trials(sc.with_sections(3), "ilbc", trials=1, memory=loaded)
    run_trials(sc, "iilsmc", trials=1, memory=Memory())  # a fresh memory has no owner


def test_a_run_leaves_the_owner_of_the_memory_it_was_given_alone():
    from pmarm import run_trials
    from pmarm.control.base import Memory

    sc = Scenario.paper().replace(T=0.6, rho=0.2)
    mine = Memory()
    out = run_trials(sc, "pd", trials=1, memory=mine).attrs["memory"]
    assert mine.owner == "" and out.owner.startswith("controller 'pd'")
    run_trials(sc, "ilbc", trials=1, memory=mine)  # still nobody's


def test_the_scenarios_controller_tables_are_its_own():
    sc = Scenario.paper().replace(controllers={"m:C": {"gain": 1.0}})
    d = sc.to_dict()
    d["controllers"]["m:C"]["gain"] = 5.0
    assert sc.controllers["m:C"]["gain"] == 1.0
    assert Scenario.from_toml_text(sc.toml()) == sc

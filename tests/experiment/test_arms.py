"""Arms other than the paper's: 1-4 sections of any geometry, on a SCARA or a fixed base, from
scenario files; every per-channel default follows the arm."""

from pathlib import Path

import numpy as np
import pytest

from pmarm import Scenario, metrics, run_trials
from pmarm.cli import main
from pmarm.experiment.scenario import ArmConfig, BaseConfig, SectionConfig, channel_defaults

ARMS = Path(__file__).resolve().parents[2] / "examples" / "arms"
FILES = sorted(ARMS.glob("*.toml"))


def test_the_example_arms_are_there():
    names = {f.stem for f in FILES}
    for n in ("one_section", "three_sections", "four_sections"):
        assert {f"{n}_scara", f"{n}_fixed"} <= names


def test_a_file_that_only_describes_the_arm_and_the_base_runs(tmp_path):
    """The first thing a user tries: [arm] n_sections = 3 (the shorthand for identical
    sections) on either base, nothing else."""
    for base, n in (("scara", 14), ("fixed", 12)):
        f = tmp_path / f"{base}.toml"
        f.write_text(f'T = 1.0\ntrials = 1\n[base]\nkind = "{base}"\n[arm]\nn_sections = 3\n')
        sc = Scenario.from_toml(f)
        assert sc.n == n and sc.n_base == (2 if base == "scara" else 0)
        assert sc.arm.connectors == (0.05, 0.05)
        assert run_trials(sc, "ilbc_practical").status.values.tolist() == ["ok"]


def test_defaults_follow_each_sections_range():
    """The same fractions of each section's range as the paper's: q0 a quarter up, the
    reference about mid-range with half the range as amplitude (0.215 -+ 0.05 m on
    [0.165, 0.265] m); gains repeat per section; nothing on the base joints of a fixed base."""
    sc = Scenario.from_toml(ARMS / "three_sections_fixed.toml")
    assert sc.n_base == 0 and sc.n == 12
    for i, s in enumerate(sc.arm.sections):
        span = s.l_max - s.l_min
        pmas = slice(4 * i, 4 * i + 4)
        np.testing.assert_allclose(sc.q0[pmas], s.l_min + 0.25 * span, atol=1e-12)
        np.testing.assert_allclose(sc.reference.offset[pmas], s.l_min + 0.5 * span, atol=1e-12)
        np.testing.assert_allclose(sc.reference.amplitude[pmas], -0.5 * span, atol=1e-12)
    assert sc.practical.L == (7.5,) * 12 and sc.iilsmc.gamma == (100.0,) * 12
    assert sc.practical.damping[0] > sc.practical.damping[4] > sc.practical.damping[8] > 0
    assert sc.arm_model().sections[2].l_rest == pytest.approx(0.14 + 0.25 * 0.08)
    paper = Scenario.paper()
    assert channel_defaults(paper.arm, 2)["q0"] == (0.0, 0.0) + (0.19,) * 8
    assert channel_defaults(paper.arm, 2)["reference.offset"] == (0.0, 0.0) + (0.215,) * 8


def test_changing_the_arm_or_the_base_moves_the_defaults_and_keeps_what_was_given():
    sc = Scenario.paper()
    fixed = sc.replace(base=sc.base.replace(kind="fixed"))
    assert fixed.n == 8 and fixed.q0 == (0.19,) * 8 and fixed.practical.L == (7.5,) * 8
    tapered = ArmConfig(sections=(SectionConfig(d=0.04, l_min=0.2, l_max=0.3),) * 3)
    moved = sc.replace(arm=tapered)
    assert moved.n == 14 and moved.q0[2:] == (0.225,) * 12 and moved.arm.connectors == (0.05,) * 2
    custom = sc.replace(q0=(0.1, 0.0) + (0.2,) * 8)
    with pytest.raises(ValueError, match=r"q0 must have 14 entries \(2 SCARA joints \+ 4 PMAs x "
                                         r"3 sections\), got 10"):
        custom.replace(arm=tapered)


def test_toml_round_trip_of_a_tapered_arm_on_a_fixed_base():
    sc = Scenario.from_toml(ARMS / "four_sections_fixed.toml")
    again = Scenario.from_toml_text(sc.toml())
    assert again == sc


@pytest.mark.parametrize("toml, match", [
    ("[arm]\nn_sections = 3\n[practical]\nL = [5.0, 5.0, 5.0, 5.0]",
     r"practical\.L must have 14 entries \(2 SCARA joints \+ 4 PMAs x 3 sections\), got 4"),
    ("[base]\nkind = 'fixed'\n[pd]\nP = [1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, "
     "1e-3]", r"pd\.P must have 8 entries \(4 PMAs x 2 sections on a fixed base\), got 10"),
    ("[[arm.sections]]\nd = 0.03\n[[arm.sections]]\nl_min = 0.3\nl_max = 0.2",
     r"arm\.sections\[1\] \(section 2\): l_max must be greater than l_min"),
    ("[[arm.sections]]\nd = 0.03\n[[arm.sections]]\nl_min = 0.2\nl_max = 0.2",
     r"arm\.sections\[1\] \(section 2\): l_max must be greater than l_min"),
    ("[arm]\nconnectors = [-0.01]", r"arm\.connectors\[0\] must be a finite number >= 0"),
    ("[arm]\nconnectors = [0.05, 0.05]", r"arm\.connectors must have 1 entries"),
    ("[[arm.sections]]\nd = 0.0\n[[arm.sections]]\nd = 0.03",
     r"arm\.sections\[0\] \(section 1\): d must be a finite number > 0, got 0\.0"),
    ("[[arm.sections]]\nd = 0.03\n[[arm.sections]]\nd = -0.03",
     r"arm\.sections\[1\] \(section 2\): d must be a finite number > 0"),
    ("[base]\nkind = 'tripod'", r"base\.kind must be one of 'scara', 'fixed', got 'tripod'"),
    ("[arm]\nn_sections = 3\n[[arm.sections]]\nd = 0.03",
     r"arm\.n_sections belongs to the shorthand for identical sections"),
    ("[arm]\nconnector = 0.1\n[[arm.sections]]\nd = 0.03",
     r"with \[\[arm\.sections\]\] give each section's values in its table and the connector "
     r"lengths as arm\.connectors"),
    ("[[arm.sections]]\nl_rest = 5.0\n[[arm.sections]]\nd = 0.03",
     r"arm\.sections\[0\] \(section 1\): l_rest must lie in \[l_min, l_max\] = \[0\.165, "
     r"0\.265\] m"),
    ("[arm]\nn_sections = 2\nfoo = 1", r"unknown setting arm\.foo: .*; or the shorthand for "
                                       r"identical sections: n_sections, d"),
    ("base = 'fixed'", r"^base must be a table of settings, got 'fixed'"),
    ("[[arm.sections]]\nl_min = 0.165\nl_max = 0.265\n[[arm.sections]]\nl_min = 0.12\n"
     "l_max = 0.2\n[reference]\noffset = [0, 0, 0.215, 0.215, 0.215, 0.215, 0.215, 0.215, "
     "0.215, 0.215]",
     r"reference\.offset\[6\] \+- reference\.amplitude\[6\] \(PMA 5, section 2\) spans "
     r"\[0\.175, 0\.255\] m, outside the section's range \[l_min, l_max\] = \[0\.12, 0\.2\] m"),
])
def test_bad_arms_name_the_field_and_the_section(tmp_path, toml, match):
    f = tmp_path / "bad.toml"
    f.write_text(toml + "\n")
    with pytest.raises(ValueError, match=match) as info:
        Scenario.from_toml(f)
    assert "\n" not in str(info.value)
    assert main(["run", "--scenario", str(f), "--controllers", "ilbc_practical"]) == 2


def _learned(ds):
    """The acceptance figures of one run (21 trials unless told): first over last trial."""
    m = metrics(ds)
    e = m["max_s1_pma"].values
    u = np.fmax(m["max_u_pma"].values, np.nan_to_num(m["max_u_scara"].values, nan=0.0))
    return e[0] / e[-1], int(m["psi_violations"].sum()), list(ds["status"].values), u[-1] / u[1]


def assert_learns(sc, trials=21):
    """The acceptance of a long run: ``trials`` (21) trials all ``ok``, no sample at psi,
    >= 10x from the first to the last, max|u| of the last trial <= 1.5x trial 2's."""
    factor, at_psi, status, growth = _learned(run_trials(sc, "ilbc_practical", trials=trials))
    assert status == ["ok"] * trials
    assert at_psi == 0
    assert factor >= 10.0
    assert growth <= 1.5


@pytest.mark.parametrize("path", FILES, ids=[f.stem for f in FILES])
def test_default_learning_converges_on_every_example_arm(path):
    """``ilbc_practical`` with default settings at the 1 kHz control step, 21 trials on the
    analytic plant: >= 10x lower PMA error at trial 21 than trial 1, no sample at psi, no
    aborted trial, max|u| at trial 21 <= 1.5x trial 2's."""
    sc = Scenario.from_toml(path)
    assert sc.dt == 1e-3 and sc.physics_dt == 5e-4
    assert_learns(sc)


@pytest.mark.parametrize("base", ["scara", "fixed"])
def test_default_learning_converges_on_three_sections_on_mujoco(base):
    """The same acceptance on the MuJoCo engine, over 11 trials: measured on both bases, 10.2x
    at trial 5, 19.4x at trial 11 (44x at trial 21, shrinking every trial), max|u| 1.13x trial
    2's at trial 11 and 1.14x at trial 21, none at psi. 11 trials keep a margin of about 2x on
    the 10x and the input has settled by then; the 21-trial runs of the same arm files are
    test_default_learning_converges_on_every_example_arm (analytic plant)."""
    pytest.importorskip("mujoco")
    sc = Scenario.from_toml(ARMS / f"three_sections_{base}.toml").replace(plant="mujoco")
    assert_learns(sc, trials=11)


@pytest.mark.parametrize("arm", ["paper x4", "long x4"])
def test_default_learning_converges_on_long_uniform_arms(arm):
    """Four paper sections on the SCARA (1.01 m), and four of 0.25-0.35 m on a fixed base
    (1.35 m): the damping's geometric gain ``c (R / d)^1.5`` holds them (one gain of
    1000 N s/m on every PMA learned 7.4x and 3.5x)."""
    if arm == "paper x4":
        sc = Scenario.paper_1khz().with_sections(4)
    else:
        sc = Scenario.paper_1khz().replace(
            arm=ArmConfig.uniform(4, l_min=0.25, l_max=0.35), base=BaseConfig(kind="fixed"))
    assert_learns(sc)


def test_the_damping_gain_follows_the_lever_of_each_section():
    """``19.7 (R_1 / d_1)^1.5`` on the first section (the long arm's whirl), ``13.8 (R_i /
    d_i)^1.5`` on the outer ones (whose faster modes a late measurement destabilises)."""
    sc = Scenario.paper()
    R = (0.215 * 2 + 0.05, 0.215)
    expected = [c * (r / 0.035) ** 1.5 for c, r in zip((19.7, 13.8), R, strict=True)]
    np.testing.assert_allclose(sc.practical.damping[2::4], expected, rtol=1e-6)
    assert sc.practical.damping[:2] == (0.0, 0.0)
    four = Scenario.paper().with_sections(4).practical.damping[2::4]
    assert list(four) == sorted(four, reverse=True) and four[-1] == sc.practical.damping[-1]


def test_without_the_low_frequency_damping_four_sections_do_not_learn():
    """The measured cause the damping removes (docs/learning.md): on four sections the
    closed-loop bending modes are undamped without it (linearised at psi_inf under the peak tip
    load: a slow pole outside the unit circle, damping ratio -0.49 at 0.23 Hz), and learning
    stalls."""
    sc = Scenario.paper_1khz().with_sections(4)
    off = sc.replace(practical=sc.practical.replace(damping=(0.0,) * sc.n))
    factor, _, _, _ = _learned(run_trials(off, "ilbc_practical", trials=21))
    assert factor < 10.0


def test_fk_and_ik_take_any_arm_from_a_scenario_file(capsys):
    f = str(ARMS / "three_sections_fixed.toml")
    assert main(["fk", "--scenario", f, "--json"]) == 0
    import json

    out = json.loads(capsys.readouterr().out)
    assert len(out["lengths"]) == 12 and len(out["sections"]) == 3
    assert out["tip_pose"][2][3] == pytest.approx(0.24 + 0.215 + 0.18 + 0.05 + 0.04)
    assert main(["ik", "--scenario", f, "--position", "0.05", "0", "0.7", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["lengths"]) == 12 and out["position_error"] < 1e-9
    assert main(["fk", "--scenario", f, "0.2", "0.2"]) == 2
    assert "12 PMA lengths" in capsys.readouterr().err


def test_old_files_with_one_rest_length_still_load(tmp_path):
    f = tmp_path / "old.toml"
    f.write_text("[analytic]\npma_rest_length = 0.2\n[arm]\nn_sections = 2\n")
    assert [s.l_rest for s in Scenario.from_toml(f).arm.sections] == [0.2, 0.2]
    f.write_text("[analytic]\npma_rest_length = 0.2\n[[arm.sections]]\nl_rest = 0.21\n"
                 "[[arm.sections]]\nd = 0.03\n")
    assert [s.l_rest for s in Scenario.from_toml(f).arm.sections] == [0.21, 0.2]


@pytest.mark.parametrize("mode", ["cartesian", "contact"])
def test_the_outer_loops_run_on_a_fixed_base(mode):
    sc = Scenario.paper().replace(T=1.0, trials=1, base=Scenario.paper().base.replace(kind="fixed"))
    if mode == "cartesian":
        sc = sc.replace(reference=sc.reference.replace(mode="cartesian"))
    else:
        pytest.importorskip("mujoco")
        c = Scenario.contact_demo()  # its zero amplitudes are explicit: give them for 8 PMAs
        sc = c.replace(T=1.0, trials=1, base=c.base.replace(kind="fixed"),
                       reference=c.reference.replace(offset=(), omega=(), amplitude=(0.0,) * 8))
    ds = run_trials(sc, "ilbc_practical")
    assert ds.sizes["channel"] == 8 and list(ds["status"].values) == ["ok"]


def test_the_scara_disturbance_factor_never_touches_pmas():
    from pmarm.plants import Disturbance

    v = Disturbance(scara_scale=0.0).values(8, n_base=0)
    assert np.all(v[0] == 2.0)
    v = Disturbance(scara_scale=0.0).values(10)
    assert np.all(v[0, :2] == 0.0) and np.all(v[0, 2:] == 2.0)


def test_a_sweep_sets_one_geometry_value_on_every_section():
    from pmarm.experiment.sweep import apply_settings

    sc = apply_settings(Scenario.from_toml(ARMS / "three_sections_fixed.toml"),
                        {"arm.d": 0.03, "arm.connector": 0.02})
    assert [s.d for s in sc.arm.sections] == [0.03] * 3 and sc.arm.connectors == (0.02, 0.02)
    with pytest.raises(ValueError, match=r"setting 'arm\.l_min'"):
        apply_settings(sc, {"arm.l_min": 0.5})


def test_fk_names_what_a_scenario_argument_may_be(capsys):
    assert main(["fk", "--scenario", "bogus"]) == 2
    from pmarm.experiment import SCENARIOS

    assert (f"neither a scenario file nor a registered scenario ({', '.join(SCENARIOS)})"
            in capsys.readouterr().err)


@pytest.mark.parametrize("base, panels13", [("scara", 4), ("fixed", 3)])
def test_the_figures_lay_out_every_sections_pmas(base, panels13):
    from pmarm.report.figures import fig13_errors, fig16_inputs

    sc = Scenario.paper().with_sections(3).replace(T=1.0, trials=1)
    sc = sc.replace(base=sc.base.replace(kind=base))
    results = {"ilbc": run_trials(sc, "ilbc")}
    for fig, n, first in ((fig13_errors(results), panels13, "(a)"), (fig16_inputs(results), 3, "(a)")):
        axes = [ax for ax in fig.axes if ax.get_visible()]
        assert len(axes) == n and axes[0].get_title().startswith(first)
        labels = [line.get_label() for ax in axes for line in ax.get_lines()]
        assert all(f"pma{j}" in labels for j in range(1, 13))
        assert axes[-1].get_title().startswith(f"({chr(96 + n)}) PMA 9-12")

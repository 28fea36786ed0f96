"""The figures: drawn without touching the user's matplotlib state, saying what they show."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest


def test_figures_leave_the_users_backend_and_open_figures_alone(tmp_path):
    """A notebook user's backend stays theirs after importing and drawing pmarm's figures,
    and pmarm's figures are not left in pyplot's list of open figures."""
    code = textwrap.dedent(f"""
        import matplotlib
        matplotlib.use("svg")
        import matplotlib.pyplot as plt
        from pmarm import Scenario, run_trials
        from pmarm.report.figures import write_all
        ds = run_trials(Scenario.paper().replace(T=0.6, trials=1), "ilbc")
        paths = write_all({{"ilbc": ds}}, {str(tmp_path)!r}, jobs=1)
        assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
        assert plt.get_fignums() == [], plt.get_fignums()
        print(len(paths))
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout.strip()) >= 7
    assert (tmp_path / "fig13_errors.png").stat().st_size > 10_000


def test_figures_name_the_controller_and_trial_and_say_what_is_missing():
    from pmarm import Scenario, run_trials
    from pmarm.report.figures import fig13_errors, fig16_inputs, learning_curve

    sc = Scenario.paper().replace(T=0.6, trials=2)  # PD diverges at 0.44 s, before rho = 0.5 s
    results = {"ilbc": run_trials(sc, "ilbc"), "pd": run_trials(sc, "pd")}
    for fig in (fig13_errors(results), fig16_inputs(results)):
        assert "proposed (ILBC), trial 2" in fig._suptitle.get_text()
    only_pd = fig13_errors({"pd": results["pd"]})._suptitle.get_text()
    assert "impedance PD, trial 2" in only_pd and "ended early: diverged" in only_pd
    legend = [t.get_text() for t in learning_curve(results).axes[0].get_legend().get_texts()]
    assert "impedance PD: no trial reached rho (nothing to draw)" in legend
    ticks = learning_curve(results).axes[0].get_xticks()
    assert np.allclose(ticks, np.round(ticks))  # whole trials


def test_plot_arm_draws_measured_beside_reference_and_refuses_bad_times(tmp_path, capsys):
    from pmarm import Scenario, run_trials, save
    from pmarm.cli import main
    from pmarm.report.arm_view import plot_arm

    ds = run_trials(Scenario.paper().replace(T=0.6, trials=2), "ilbc")
    fig = plot_arm(ds, trial=1, times=[0.0, 0.3])
    ax = fig.axes[0]
    drawn = [line for line in ax.get_lines() if len(line.get_xdata())]
    assert len(drawn) == 4  # 2 times x (measured, reference)
    assert {line.get_linestyle() for line in drawn} == {"-", "--"}
    assert "trial 1" in fig._suptitle.get_text()
    # the drawn tip is the forward kinematics of the measured lengths
    arm = Scenario.paper().arm_model()
    tip = arm.forward(ds["q"].values[0, 0, 2:])[:3, 3]
    x, y, z = drawn[0].get_data_3d()
    np.testing.assert_allclose([x[-1], y[-1], z[-1]], tip, atol=1e-12)
    with pytest.raises(ValueError, match=r"times must lie in the samples the trial ran"):
        plot_arm(ds, times=[2.0])
    with pytest.raises(ValueError, match=r"trial must be a trial number of the run, 1..2"):
        plot_arm(ds, trial=0)
    path = save(ds, tmp_path / "ilbc.nc")
    assert main(["plot-arm", str(path), "--times", "0", "0.5", "--out", str(tmp_path / "a.png")]) == 0
    assert (tmp_path / "a.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["plot-arm", str(path), "--fps", "5", "--out", str(tmp_path / "a.gif")]) == 0
    assert (tmp_path / "a.gif").read_bytes()[:3] == b"GIF"
    assert main(["plot-arm", str(tmp_path / "a.png")]) == 2
    assert "cannot be read as netCDF" in capsys.readouterr().err


def test_plot_arm_on_thinned_results_draws_the_kept_samples_the_trial_ran(tmp_path):
    """``record.every = 4`` and a trial that ends early: the times drawn are samples it ran,
    at the kept step, and the GIF's frames too."""
    from pmarm import Scenario, run_trials
    from pmarm.report.arm_view import _samples, animate_arm, plot_arm

    sc = Scenario.paper().replace(T=0.6, trials=1, divergence_bound=0.02)
    sc = sc.replace(record=sc.record.replace(every=4))
    ds = run_trials(sc, "pd")  # diverges early
    n_valid = int(ds["n_valid"][0])
    assert n_valid < 0.5 * sc.n_steps
    from pmarm.experiment.results import masked

    d = masked(ds).isel(trial=0)
    idx, t = _samples(d, None)
    ended = (n_valid - 1) * sc.dt
    assert t[-1] <= ended + 1e-12 and t[-1] > ended - 4 * sc.dt  # the last kept sample it ran
    np.testing.assert_allclose(t, ds["time"].values[idx])
    plot_arm(ds)
    gif = animate_arm(ds, tmp_path / "a.gif", fps=100.0)
    assert gif.read_bytes()[:3] == b"GIF"


def test_one_pool_draws_every_folders_figures_as_each_alone(tmp_path, monkeypatch):
    """write_many hands the figures of several folders to one pool of processes; each folder
    gets its own figures, the same files (byte for byte) as write_all of that folder alone,
    the pressure figure only where the run has pneumatic actuators. (Three of the figures, the
    pressure one among them: the pool hands out names, whatever each figure draws.)"""
    from pmarm import Scenario, run_trials
    from pmarm.report import figures
    from pmarm.report.figures import write_all, write_many

    keep = ("fig11_reconstruction", "fig14_force", "fig16_pressures")
    monkeypatch.setattr(figures, "FIGURES", {k: figures.FIGURES[k] for k in keep})

    sc = Scenario.paper().replace(T=0.6, trials=1)
    runs = {"ideal": {"ilbc": run_trials(sc, "ilbc")},
            "pma": {"ilbc_practical": run_trials(sc.replace(
                actuator=sc.actuator.replace(kind="pma")), "ilbc_practical")}}
    together = write_many([(res, tmp_path / "many" / k) for k, res in runs.items()], jobs=2)
    for (k, res), paths in zip(runs.items(), together, strict=True):
        alone = write_all(res, tmp_path / "alone" / k, jobs=1)
        assert [p.name for p in paths] == [p.name for p in alone]
        assert all(p.parent == tmp_path / "many" / k for p in paths)
        for a, b in zip(paths, alone, strict=True):
            assert a.read_bytes() == b.read_bytes(), a.name
    names = [{p.stem for p in paths} for paths in together]
    assert "fig16_pressures" in names[1] and "fig16_pressures" not in names[0]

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
    legend = [t.get_text() for t in learning_curve(results).legends[0].get_texts()]
    assert any(t.startswith("impedance PD: no trial reached rho (nothing to draw; ended early: "
                            "diverged at t=") for t in legend), legend
    ticks = learning_curve(results).axes[0].get_xticks()
    assert np.allclose(ticks, np.round(ticks))  # whole trials


def test_plot_arm_draws_measured_beside_reference_and_refuses_bad_times(tmp_path, capsys):
    from pmarm import Scenario, run_trials, save
    from pmarm.cli import main
    from pmarm.report.arm_view import plot_arm

    ds = run_trials(Scenario.paper().replace(T=0.6, trials=2), "ilbc")
    fig = plot_arm(ds, trial=1, times=[0.0, 0.3])
    ax = fig.axes[0]
    drawn = [line for line in ax.get_lines() if line.get_gid() == "backbone"]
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

    keep = ("fig11_reconstruction", "fig14_force", "pma_pressures")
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
    assert "pma_pressures" in names[1] and "pma_pressures" not in names[0]


# --- what each figure draws, read from the Figure objects -------------------------------------

@pytest.fixture(scope="module")
def paper():
    """Short paper trials: ``ilbc`` runs to T, ``pd`` diverges at 0.44 s (before rho)."""
    from pmarm import Scenario, run_trials

    sc = Scenario.paper().replace(T=0.6, trials=2)
    return {"ilbc": run_trials(sc, "ilbc"), "pd": run_trials(sc, "pd")}


@pytest.fixture(scope="module")
def three_sections():
    from pmarm import Scenario, run_trials

    sc = Scenario.paper().with_sections(3).replace(T=0.6, trials=1)
    return {"ilbc": run_trials(sc, "ilbc")}


@pytest.fixture(scope="module")
def pneumatic():
    from pmarm import Scenario, run_trials

    sc = Scenario.paper().replace(T=0.6, trials=2)
    return {"ilbc_practical": run_trials(sc.replace(actuator=sc.actuator.replace(kind="pma")),
                                         "ilbc_practical")}


def _visible(fig):
    return [ax for ax in fig.axes if ax.get_visible()]


def _texts(fig):
    return [t.get_text() for ax in fig.axes for t in ax.texts]


def test_fig15_of_a_contact_run_draws_the_x_r_the_controller_followed():
    """In a contact run the impedance loop is closed on the measured force: Fig. 15 draws the
    ``x_r_measured`` the controller followed (last trial), not the ``x_r`` of the prescribed
    ``[force]`` sinusoid, which the run does not apply, and says so."""
    from pmarm import Scenario, run_trials
    from pmarm.experiment.results import masked
    from pmarm.report.figures import fig15_impedance

    ds = run_trials(Scenario.contact_analytic().replace(T=0.6, trials=1), "ilbc_practical")
    fig = fig15_impedance({"ilbc_practical": ds})
    ax = fig.axes[0]
    followed = masked(ds)["x_r_measured"].values[-1]
    lines = {line.get_label(): line.get_ydata() for line in ax.get_lines()}
    xr_line = [y for label, y in lines.items() if label.startswith("desired $x_r")]
    assert len(xr_line) == 1
    np.testing.assert_array_equal(xr_line[0], followed)
    assert not np.allclose(xr_line[0], ds["x_r"].values)  # the prescribed one is another curve
    assert "measured" in next(k for k in lines if k.startswith("desired $x_r"))
    assert "is not applied" in ax.get_title() and "measured contact force" in ax.get_title()


def test_fig15_without_contact_draws_the_x_r_of_the_prescribed_force(paper):
    from pmarm.report.figures import fig15_impedance

    ax = fig15_impedance(paper).axes[0]
    np.testing.assert_array_equal(ax.get_lines()[1].get_ydata(), paper["ilbc"]["x_r"].values)


@pytest.mark.parametrize("name", ["fig11_reconstruction", "fig12_tracking"])
def test_figs_11_and_12_show_the_scara_and_one_pma_of_every_section(name, three_sections, paper):
    """A panel for the SCARA joints, then one per section, base to tip (PMA 1, 5, 9), each
    with its own legend."""
    from pmarm.report.figures import FIGURES

    axes = _visible(FIGURES[name](three_sections))
    assert [ax.get_title() for ax in axes] == [
        "(a) SCARA joints", "(b) section 1: PMA 1", "(c) section 2: PMA 5",
        "(d) section 3: PMA 9 (tip)"]
    assert all(ax.get_legend() is not None for ax in axes)
    labels = [line.get_label() for line in axes[0].get_lines()]
    assert any(label.startswith("scara1") for label in labels)
    assert any(label.startswith("scara2") for label in labels)
    # the paper's arm: SCARA, PMA 1 (section 1), PMA 5 (section 2, the tip)
    assert len(_visible(FIGURES[name](paper))) == 3


def test_fig13_names_s1_on_its_y_axes(paper):
    from pmarm.report.figures import fig13_errors

    labels = [ax.get_ylabel() for ax in _visible(fig13_errors(paper))]
    assert labels == ["$s_1 = x_g - x_1$ (rad)", "$s_1 = x_g - x_1$ (m)", "$s_1 = x_g - x_1$ (m)"]


def test_fig17_shows_every_section_in_one_colour_per_controller(paper, three_sections):
    from pmarm.report.figures import colour, fig17_comparison, learning_curve

    axes = _visible(fig17_comparison(three_sections))
    assert [ax.get_title() for ax in axes] == [
        "(a) section 1: PMA 1, last trial", "(b) section 2: PMA 5, last trial",
        "(c) section 3: PMA 9 (tip), last trial"]

    def colours(fig):
        return {line.get_label().split(" (ended")[0]: line.get_color()
                for line in fig.axes[0].get_lines() if not line.get_label().startswith("_")}

    both = colours(fig17_comparison(paper))
    alone = colours(fig17_comparison({"pd": paper["pd"]}))
    swapped = colours(fig17_comparison({"pd": paper["pd"], "ilbc": paper["ilbc"]}))
    assert both["impedance PD"] == alone["impedance PD"] == swapped["impedance PD"] == colour("pd")
    assert both["proposed (ILBC)"] == swapped["proposed (ILBC)"] == colour("ilbc")
    assert colour("pd") != colour("ilbc")
    curve = learning_curve({"pd": paper["pd"], "ilbc": paper["ilbc"]})
    drawn = {line.get_label(): line.get_color() for line in curve.axes[0].get_lines()}
    assert drawn["proposed (ILBC)"] == colour("ilbc")
    # a controller of one's own: the same colour every time, whatever else ran
    assert colour("my.module:Law") == colour("my.module:Law")


def test_a_trial_that_ended_early_is_marked_with_its_status(paper):
    """PD diverges at 0.44 s: Fig. 17 ends its line in an X and says why (legend and text
    beside it); the one-trial figures draw where it ended, with the reason."""
    from pmarm.report.figures import FIGURES

    fig = FIGURES["fig17_comparison"](paper)
    ax = fig.axes[0]
    pd_line = next(line for line in ax.get_lines() if line.get_label().startswith("impedance PD"))
    assert "ended: diverged at t=0.4" in pd_line.get_label()
    marks = [line for line in ax.get_lines() if line.get_marker() == "X"]
    assert len(marks) == 1 and marks[0].get_color() == pd_line.get_color()
    t_end = marks[0].get_xdata()[0]
    assert 0.43 < t_end < 0.45
    assert "diverged" in [t.get_text() for t in ax.texts]
    for name in ("fig11_reconstruction", "fig12_tracking", "fig13_errors", "fig16_inputs"):
        fig = FIGURES[name]({"pd": paper["pd"]})
        for ax in _visible(fig):
            texts = [t.get_text() for t in ax.texts]
            assert any(t.startswith("ended: diverged at t=0.4") and "SCARA joint" in t
                       for t in texts), (name, texts)
    # a trial that ran to T is not marked
    assert not _texts(FIGURES["fig12_tracking"]({"ilbc": paper["ilbc"]}))


def test_fig16_draws_a_running_mean_and_the_chattering_as_a_band(paper):
    from scipy.ndimage import uniform_filter1d

    from pmarm.report.figures import INPUT_WINDOW, fig16_inputs

    fig = fig16_inputs(paper)
    ax = fig.axes[0]
    lines = [line for line in ax.get_lines() if line.get_label().startswith("pma")]
    assert len({line.get_linestyle() for line in lines}) == 4  # overlapping PMAs stay visible
    ds = paper["ilbc"]
    n = round(INPUT_WINDOW / float(ds["time"][1] - ds["time"][0]))
    u = ds["u"].sel(channel="pma1").values[-1]
    np.testing.assert_allclose(lines[0].get_ydata(), uniform_filter1d(u, n, mode="nearest"))
    assert len(ax.collections) == 4  # a band per PMA
    assert ax.get_ylabel() == "u (N)"  # ideal actuators: u is what acts


def test_the_pneumatic_stage_names_commanded_force_and_draws_p_cmd(pneumatic):
    from pmarm.report.figures import FIGURES

    fig = FIGURES["fig16_inputs"](pneumatic)
    assert all(ax.get_ylabel() == "commanded force u (N)" for ax in _visible(fig))
    assert "the PMAs deliver the force of their chamber pressure" in fig._suptitle.get_text()
    fig = FIGURES["pma_pressures"](pneumatic)
    cmd = [line for ax in fig.axes for line in ax.get_lines() if line.get_gid() == "p_cmd"]
    assert len(cmd) == 8  # every PMA's valve command, beside its pressure
    assert any("$p_{cmd}$" in ax.get_ylabel() for ax in fig.axes)
    assert any("chamber pressure $p$" in ax.get_ylabel() for ax in fig.axes)


def test_the_figure_files_have_distinct_names(tmp_path, pneumatic):
    """One file per figure of the paper (``figNN``); the pressure figure, not one of the
    paper's, is not a second Fig. 16."""
    from pmarm.report.figures import write_all

    stems = [p.stem for p in write_all(pneumatic, tmp_path, jobs=1)]
    numbers = [s.split("_")[0] for s in stems if s.startswith("fig")]
    assert len(numbers) == len(set(numbers)) and "pma_pressures" in stems


def test_the_learning_curve_keeps_its_legend_off_the_curves_and_splits_the_step(pneumatic):
    from pmarm.report.figures import learning_curve

    fig = learning_curve(pneumatic)
    axes = _visible(fig)
    assert [ax.get_title() for ax in axes] == [
        "PMA", "SCARA", "elongation stiffness identified", "learning step of the update"]
    assert axes[0].get_legend() is None and axes[1].get_legend() is None
    assert len(fig.legends) == 1  # below the panels, over no curve
    fig.draw_without_rendering()
    legend_box = fig.legends[0].get_window_extent()
    for ax in axes:
        assert not legend_box.overlaps(ax.get_window_extent())
    assert axes[2].get_ylabel() == "N/m per PMA" and axes[3].get_ylabel() == "learning step"


def test_one_trial_gets_no_learning_curve(tmp_path):
    from pmarm import Scenario, run_trials
    from pmarm.report.figures import has_learning_curve, write_all

    one = {"ilbc": run_trials(Scenario.paper().replace(T=0.3, rho=0.1, trials=1), "ilbc")}
    assert not has_learning_curve(one)
    stems = {p.stem for p in write_all(one, tmp_path, jobs=1)}
    assert "learning_curve" not in stems and "fig17_comparison" in stems


def test_plot_arm_draws_plates_base_and_scara_in_the_arm_base_frame(paper):
    """Every drawn time: 2 plates per section (rim of radius d, the 4 PMA ends on it), the
    SCARA's links; the arm's base once; the axes and title name B_0, the frame of pmarm fk."""
    from pmarm import Scenario
    from pmarm.report.arm_view import plot_arm, scara_links

    ds = paper["ilbc"]
    fig = plot_arm(ds, trial=2, times=[0.0, 0.3])
    ax = fig.axes[0]
    by_gid = {}
    for line in ax.get_lines():
        by_gid.setdefault(line.get_gid(), []).append(line)
    assert len(by_gid["plate"]) == 2 * 2 * 2  # 2 times x 2 sections x (base, top)
    assert len(by_gid["pma_end"]) == 8 and len(by_gid["base"]) == 1
    assert len(by_gid["scara"]) == 4  # 2 times x (links, joints)
    arm = Scenario.paper().arm_model()
    q = ds["q"].values[1, 0]
    tip = arm.forward(q[2:])
    x, y, z = by_gid["pma_end"][3].get_data_3d()  # time 0: the tip plate's PMA ends
    ends = np.stack([x, y, z], -1)
    np.testing.assert_allclose(np.linalg.norm(ends - tip[:3, 3], axis=1), arm.sections[1].d)
    np.testing.assert_allclose((ends - tip[:3, 3]) @ tip[:3, 2], 0.0, atol=1e-12)  # in the plate
    x, y, z = by_gid["scara"][0].get_data_3d()
    np.testing.assert_allclose(np.stack([x, y, z], -1),
                               scara_links(Scenario.paper().analytic.scara_link_lengths, q[:2]))
    assert "B_0" in ax.get_xlabel() and "B_0" in ax.get_zlabel()
    assert "arm base frame B0 (pmarm fk" in fig._suptitle.get_text()


def test_a_legend_goes_where_no_line_or_patch_is_and_a_given_place_is_kept():
    """The legend's corner: away from the data, from a horizontal reference line (drawn in
    axes units along x) and from bars; ``loc`` given is used as it is."""
    from matplotlib.figure import Figure

    from pmarm.report.figures import _legend

    def placed(draw, **kw):
        ax = Figure(figsize=(4, 3)).subplots()
        draw(ax)
        return _legend(ax, **kw)._loc

    codes = {"upper right": 1, "upper left": 2, "lower left": 3, "lower right": 4}
    t = np.linspace(0.0, 1.0, 2000)

    def rising(ax):  # through the lower left and the upper right
        ax.plot(t, t, label="data")

    assert placed(rising) not in (codes["upper right"], codes["lower left"])

    def with_reference(ax):  # the data low, a reference line across the top
        ax.plot(t, 0.1 * np.sin(6 * t), label="data")
        ax.axhline(0.9, color="k", label="limit")
        ax.set_ylim(-0.2, 1.0)

    assert placed(with_reference) not in (codes["upper right"], codes["upper left"])

    def bars(ax):  # tall bars on the right half, nothing on the left
        ax.bar([0.6, 0.7, 0.8, 0.9], [1.0, 1.0, 1.0, 1.0], width=0.1, label="bars")
        ax.set_xlim(0.0, 1.0)

    assert placed(bars) in (codes["upper left"], codes["lower left"], 6)  # 6: center left
    assert placed(rising, loc="lower left") == codes["lower left"]

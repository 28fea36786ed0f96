"""The ILC family (``ilc_pd``, ``ilc_norm_optimal``, ``ilc_gradient``; docs/ilc.md): each law
learns on a short paper scenario at 1 kHz, and stops learning when its learning gain is 0 or
its sign is flipped; bad settings are one-line errors (the compiled loop against the Python
``step()``: tests/experiment/test_compiled.py, every registered law)."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from pmarm import Scenario, metrics, run_trials
from pmarm.control import make_controller


@pytest.fixture(scope="module")
def short():
    """The paper's scenario at 1 kHz, 1 s per trial (the error on [rho, T] = [0.5, 1] s)."""
    return Scenario.paper_1khz().replace(T=1.0)


def controller(name, sc, **scaled):
    """Controller ``name`` with some of its settings multiplied (``gain=-1``: sign flipped; a
    mutated law, past the settings' own checks)."""
    ctrl = make_controller(name, sc)
    cfg = copy.copy(ctrl.cfg)
    for key, factor in scaled.items():
        object.__setattr__(cfg, key, factor * getattr(cfg, key))
    ctrl.cfg = cfg
    return ctrl


def rms(ds, trials=None):
    r = metrics(ds)["rms_s1_pma"].values
    return r if trials is None else r[trials]


# ---------------------------------------------------------------------------- ilc_pd
def test_ilc_pd_learns(short):
    ds = run_trials(short, "ilc_pd", trials=4)
    r = rms(ds)
    assert list(ds["status"].values) == ["ok"] * 4
    assert r[-1] < r[0] / 4, r  # 4.93 -> 1.03 mm measured
    assert np.all(np.diff(r) < 0), r


@pytest.mark.parametrize("factor", [0.0, -1.0])
def test_ilc_pd_gain_off_or_flipped_does_not_learn(short, factor):
    ds = run_trials(short, controller("ilc_pd", short, gain_p=factor), trials=3)
    r = rms(ds)
    assert r[-1] > 0.95 * r[0], r  # 0: unchanged; flipped: grows (4.9 -> 9.7 mm)


# ---------------------------------------------------------------------------- ilc_norm_optimal
def test_norm_optimal_identifies_and_learns(short):
    ds = run_trials(short, "ilc_norm_optimal", trials=4)
    r = rms(ds)
    assert list(ds["role"].values) == ["nominal", "excitation", "nominal", "nominal"]
    assert list(ds["status"].values) == ["ok"] * 4
    assert r[3] < r[0] / 10, r  # 4.93 -> 0.19 mm measured (trial 2 is the excitation)
    assert r[2] < r[0] / 3, r


@pytest.mark.parametrize("factor", [0.0, -1.0])
def test_norm_optimal_gain_off_or_flipped_does_not_learn(short, factor):
    ds = run_trials(short, controller("ilc_norm_optimal", short, gain=factor), trials=3)
    r = rms(ds)
    assert r[2] > 0.95 * r[0], r


def test_norm_optimal_takes_a_given_model(short, tmp_path):
    """A model passed as ``M, C, K`` (here the one a run identified): no excitation trial."""
    from pmarm.control.ilc import fit_model, moving_directions

    A = run_trials(short, "ilc_norm_optimal", trials=2).attrs["memory"].arrays
    V = moving_directions(A["ident_A"], short.n)
    assert V.shape == (10, 10)  # the analytic arm moves in every PMA-length direction
    M, C, K = (V @ X @ V.T for X in fit_model(A["ident_A"], A["ident_B"], short.n, V))
    path = tmp_path / "arm.npz"
    np.savez(path, M=M, C=C, K=K)
    sc = short.replace(ilc_norm_optimal=short.ilc_norm_optimal.replace(model=str(path)))
    ds = run_trials(sc, "ilc_norm_optimal", trials=2)
    assert list(ds["role"].values) == ["nominal", "nominal"]
    r = rms(ds)
    assert r[1] < r[0] / 3, r
    np.savez(path, M=M[:3], C=C, K=K)
    with pytest.raises(ValueError, match="M must be a finite 10 x 10 matrix"):
        make_controller("ilc_norm_optimal", sc)


# ---------------------------------------------------------------------------- ilc_gradient
def nominal(ds):
    return rms(ds)[ds["role"].values == "nominal"]


def test_gradient_marks_roles_and_learns(short):
    ds = run_trials(short, "ilc_gradient", trials=7)
    assert list(ds["role"].values) == ["nominal", "perturbed+", "perturbed-"] * 2 + ["nominal"]
    assert list(ds["iteration"].values) == [1, 1, 1, 2, 2, 2, 3]  # numbered from 1, as trials
    assert list(ds["status"].values) == ["ok"] * 7
    r = nominal(ds)
    assert r[2] < r[0] / 4, r
    from pmarm.report.table import comparison_table, learning_table

    text = learning_table({"ilc_gradient": ds})
    assert "| ilc_gradient | 3 nominal (iterations) |" in text
    assert f"| {r[0] * 1e3:.3f} | {r[-1] * 1e3:.4f} |" in text  # the last *nominal* trial
    assert f"| ilc_gradient | {r[-1] * 1e3:.3f} |" in comparison_table({"ilc_gradient": ds})


@pytest.mark.parametrize("factor", [0.0, -1.0])
def test_gradient_gain_off_or_flipped_does_not_learn(short, factor):
    ds = run_trials(short, controller("ilc_gradient", short, gain=factor), trials=4)
    r = nominal(ds)
    assert r[1] > 0.95 * r[0], r


# ---------------------------------------------------------------------------- other plants
class OwnPlant:
    """A plant of one's own behind the protocol (the Python trial loop runs it): the analytic
    arm with PMAs twice as stiff, which no default of the family was tuned on."""

    def __init__(self, sc):
        from pmarm.experiment.trials import make_plant

        self.inner = make_plant(sc.replace(analytic=sc.analytic.replace(
            pma_stiffness=2 * sc.analytic.pma_stiffness)))
        self.n = self.inner.n

    def reset(self, q0, qd0):
        self.inner.reset(q0, qd0)

    def step(self, u, dt):
        self.inner.step(u, dt)

    def state(self):
        return self.inner.state()


# the family's delay-tolerant feedback (kp 1500 N/m) learns about 0.7x per update on this stiffer
# arm: ilc_pd 9.2 -> 2.1 mm in 4 updates, ilc_gradient 9.2 -> 2.5 mm in 3 iterations (measured)
@pytest.mark.parametrize("name, trials, factor", [("ilc_pd", 5, 3.0),
                                                  ("ilc_norm_optimal", 4, 5.0),
                                                  ("ilc_gradient", 10, 3.0)])
def test_each_law_learns_on_a_plant_behind_the_protocol(short, name, trials, factor):
    ds = run_trials(short, name, plant=OwnPlant(short), trials=trials)
    assert list(ds["status"].values) == ["ok"] * trials
    r = nominal(ds)
    assert r[-1] < r[0] / factor, r


@pytest.mark.parametrize("name, trials", [("ilc_pd", 3), ("ilc_norm_optimal", 3),
                                          ("ilc_gradient", 4)])
def test_each_law_learns_on_mujoco(short, name, trials):
    pytest.importorskip("mujoco")
    ds = run_trials(short, name, plant="mujoco", trials=trials)
    assert list(ds["status"].values) == ["ok"] * trials
    r = nominal(ds)
    assert r[-1] < r[0] / 1.5, r


# ---------------------------------------------------------------------------- the lifted model
def test_lifted_model_adjoint_and_time_reversal():
    """``<G u, y> = <u, G^T y>`` for the FFT products; and where every Markov parameter is
    symmetric (a collocated loop, what ilc_gradient relies on) ``rev G rev = G^T``."""
    from pmarm.control.ilc import LiftedModel

    rng = np.random.default_rng(0)
    N, n = 300, 3
    H = rng.standard_normal((N, n, n)) * np.exp(-np.arange(N) / 30.0)[:, None, None]
    G = LiftedModel(H)
    u, y = rng.standard_normal((N, n)), rng.standard_normal((N, n))
    assert np.isclose(np.sum(G.apply(u) * y), np.sum(u * G.adjoint(y)), rtol=1e-10)
    S = LiftedModel(H + H.transpose(0, 2, 1))
    np.testing.assert_allclose(S.apply(y[::-1])[::-1], S.adjoint(y), atol=1e-10)
    assert not np.allclose(G.apply(y[::-1])[::-1], G.adjoint(y), atol=1e-3)


def test_an_unstable_model_is_refused():
    from pmarm.control.ilc import closed_loop_impulse, feedback_gains

    sc = Scenario.paper_1khz()
    g = feedback_gains(sc, sc.ilc_feedback)
    n = sc.n
    with pytest.raises(ValueError, match="closed loop is unstable"):
        closed_loop_impulse(np.eye(n), np.eye(n), -1e4 * np.eye(n), g, 2, 0.006, 1e-3, 10)
    H = closed_loop_impulse(np.eye(n), np.eye(n), 500 * np.eye(n), g, 2, 0.006, 1e-3, 4000)
    assert np.abs(H[-1]).max() < 1e-4 * np.abs(H).max()  # stable: the response dies out


# ---------------------------------------------------------------------------- settings
@pytest.mark.parametrize("field, value, match", [
    ("ilc_pd", {"cutoff": 600.0}, "ilc_pd.cutoff must be below the Nyquist"),
    ("ilc_pd", {"gain_p": -0.5}, "gain_p must be a finite number >= 0"),
    ("ilc_feedback", {"kp_pma": float("nan")}, "kp_pma must be a finite number >= 0"),
    ("ilc_norm_optimal", {"weight": 0.0}, "weight must be a finite number > 0"),
    ("ilc_gradient", {"alpha": 0.0}, "alpha must be a finite number > 0"),
    ("ilc_norm_optimal", {"f_excitation": 500.0}, "f_excitation must be below the Nyquist"),
])
def test_bad_settings_are_one_line_errors(field, value, match):
    sc = Scenario.paper_1khz()
    with pytest.raises(ValueError, match=match) as err:
        sc.replace(**{field: getattr(sc, field).replace(**value)})
    assert "\n" not in str(err.value)

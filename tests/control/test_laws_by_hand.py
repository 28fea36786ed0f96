"""Each control law against an independent transcription of its equations, at random states,
through the Python step() and the compiled kernel; and the guards and the reconstruction of the
trial loop in closed loop. A gain set to 0, a sign flipped or a term removed fails here."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pmarm import Scenario, run_trials
from pmarm.control import make_controller
from pmarm.control._kernels import control_step
from pmarm.control.base import Memory, RefSample
from pmarm.experiment.reference import build_reference

SC = Scenario.paper()
N = SC.n
RNG = np.random.default_rng(7)


def _state():
    x1 = np.r_[0.1, -0.2, RNG.uniform(0.18, 0.24, N - 2)]
    x2 = RNG.normal(0, 0.05, N)
    xg = x1 + RNG.normal(0, 0.01, N)
    ref = RefSample(xg, RNG.normal(0, 0.05, N), RNG.normal(0, 0.5, N), 0.08, -0.05)
    return x1, x2, ref


def _both(ctrl, memory, k, x1, x2, ref, n_samples=6, prime=None):
    """``u`` at sample ``k`` from step() and from the kernel, each from a fresh state (``prime``
    earlier samples first, same inputs)."""
    out = []
    for engine in ("step", "kernel"):
        st = ctrl.start(memory.copy(), n_samples, SC.dt)
        for j in range(prime or 0):
            if engine == "step":
                ctrl.step(j, j * SC.dt, x1, x2, ref, st)
            else:
                control_step(*_args(ctrl, st, j, x1, x2, ref))
        if engine == "step":
            u, st = ctrl.step(k, k * SC.dt, x1, x2, ref, st)
        else:
            args = _args(ctrl, st, k, x1, x2, ref)
            control_step(*args)
            u = args[-1]
        out.append((u, st))
    return out


def _args(ctrl, st, k, x1, x2, ref):
    kind, laws, states = ctrl.kernel(st)
    return (kind, laws, states, k, x1, x2, ref.xg, ref.xgd, ref.xgdd, ref.psi, ref.psid, SC.dt,
            np.zeros(N))


def _zeta_memory(n_samples=6):
    return Memory({"zeta": RNG.normal(0, 0.3, (n_samples, 2 * N + 1, N)),
                   "dhat": RNG.normal(0, 0.5, N)})


def _ilbc_by_hand(c, x1, x2, ref, zeta_prev, dhat, sQ):
    """Eqs. (56)-(58), (63)-(65) with ERRATA C1 (``sQ = +Q1``), as printed in the paper."""
    s1 = ref.xg - x1
    D = ref.psi**2 - s1 @ s1
    z1 = ref.xgd + (c.k1 * D + sQ) * s1
    s2 = z1 - x2
    s1d = ref.xgd - x2
    Dd = 2 * ref.psi * ref.psid - 2 * s1 @ s1d
    z1d = ref.xgdd + c.k1 * (Dd * s1 + D * s1d) + sQ * s1d
    phi = np.concatenate([z1d, z1, [1.0]])
    zeta = zeta_prev + c.varsigma * np.outer(phi, s2)                         # (65)
    u = zeta.T @ phi + dhat + s1 / D + c.k2 * s2 + c.k3 * np.tanh(s2 / c.eps)  # (64)
    return u, zeta, dhat + SC.dt * c.gamma * s2, phi, s2                     # (66)


@pytest.mark.parametrize("variant", ["corrected", "as_printed"])
def test_ilbc_is_eqs_56_to_66(variant):
    cfg = SC.ilbc.replace(variant=variant)
    ctrl = make_controller("ilbc", SC.replace(ilbc=cfg))
    mem = _zeta_memory()
    x1, x2, ref = _state()
    k = 3
    sQ = cfg.Q1 if variant == "corrected" else -cfg.Q1
    u_hand, zeta, dhat, _, _ = _ilbc_by_hand(cfg, x1, x2, ref, mem.arrays["zeta"][k],
                                             mem.arrays["dhat"], sQ)
    for u, st in _both(ctrl, mem, k, x1, x2, ref):
        np.testing.assert_allclose(u, u_hand, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(st.zeta[k], zeta, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(st.dhat, dhat, rtol=1e-12, atol=1e-12)
    assert np.abs(u_hand - _ilbc_by_hand(cfg, x1, x2, ref, mem.arrays["zeta"][k],
                                         mem.arrays["dhat"], -sQ)[0]).max() > 1e-3


def test_ilbc_with_lead_updates_the_previous_sample_with_this_ones_error():
    """ERRATA C6: with ``lead`` the parameter at t_{n-1} learns from s2(t_n), and u(t_n) uses
    the previous trial's zeta(t_n)."""
    cfg = SC.ilbc.replace(lead=True)
    ctrl = make_controller("ilbc", SC.replace(ilbc=cfg))
    mem = _zeta_memory()
    x1, x2, ref = _state()
    Zp = mem.arrays["zeta"]
    _, _, _, phi, s2 = _ilbc_by_hand(cfg, x1, x2, ref, Zp[2], mem.arrays["dhat"], cfg.Q1)
    for u, st in _both(ctrl, mem, 3, x1, x2, ref, prime=3):
        np.testing.assert_allclose(st.zeta[2], Zp[2] + cfg.varsigma * np.outer(phi, s2),
                                   rtol=1e-12, atol=1e-12)
        s1 = ref.xg - x1
        D = ref.psi**2 - s1 @ s1
        dhat = mem.arrays["dhat"] + 3 * SC.dt * cfg.gamma * s2
        want = Zp[3].T @ phi + dhat + s1 / D + cfg.k2 * s2 + cfg.k3 * np.tanh(s2 / cfg.eps)
        np.testing.assert_allclose(u, want, rtol=1e-10, atol=1e-10)


def test_iilsmc_is_eq_98():
    cfg = SC.iilsmc
    ctrl = make_controller("iilsmc", SC)
    mem = _zeta_memory()
    x1, x2, ref = _state()
    k = 2
    c1, k1, gamma = (np.asarray(v, float) for v in (cfg.c1, cfg.k1, cfg.gamma))
    e1, e2 = ref.xg - x1, ref.xgd - x2
    s = c1 * e1 + e2
    phi = np.concatenate([c1 * e2 + ref.xgdd, c1 * e1 + ref.xgd, [1.0]])
    zeta = mem.arrays["zeta"][k] + cfg.q * np.outer(phi, s)
    want = zeta.T @ phi + mem.arrays["dhat"] + k1 * s + cfg.k2 * np.tanh(s / cfg.eps)
    for u, st in _both(ctrl, mem, k, x1, x2, ref):
        np.testing.assert_allclose(u, want, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(st.dhat, mem.arrays["dhat"] + SC.dt * gamma * s, rtol=1e-12)


def test_pd_is_eq_97():
    ctrl = make_controller("pd", SC)
    x1, x2, ref = _state()
    want = np.asarray(SC.pd.P) * (ref.xg - x1) + np.asarray(SC.pd.D) * (ref.xgd - x2)
    assert np.abs(want).min() > 0
    for u, _ in _both(ctrl, Memory(), 0, x1, x2, ref):
        np.testing.assert_allclose(u, want, rtol=1e-12)


def test_the_practical_update_learns_from_the_error_one_sample_later():
    """ilbc_practical's update uses s2(t_{n+1}) at sample n (the hold's relative degree):
    an error impulse at sample 300 moves the feedforward most at sample 299."""
    sc = Scenario.paper_1khz()
    cfg = sc.practical.replace(beta=0.0, stiffness="fixed", k_axial=0.0)
    ctrl = make_controller("ilbc_practical", sc.replace(practical=cfg))
    n_samples = 601
    st = ctrl.start(Memory(), n_samples, sc.dt)
    st.rec[1, 300, 2:] = 1e-3  # s2
    st.steps = n_samples - 1
    new = ctrl.finish(Memory(), st)
    delta = new.arrays["u_ff"]
    assert np.all(np.argmax(delta[:, 2:], axis=0) == 299)
    assert delta[299, 2] > 0  # the learning gain L pushes along s2


def test_reconstruction_starts_at_the_measured_state_and_meets_the_reference_at_rho():
    """Eq. (50): x_g(0) = x1(0), x_g'(0) = x2(0), x_g = x_c from rho on, in both loops."""
    sc = Scenario.paper_1khz().replace(T=1.0, rho=0.3)
    ref = build_reference(sc)
    for engine in ("compiled", "reference"):
        ds = run_trials(sc, "ilbc_practical", trials=1, engine=engine)
        np.testing.assert_array_equal(ds["x_ref"].values[0, 0], ds["q"].values[0, 0])
        np.testing.assert_allclose(ds["x_ref_d"].values[0, 0], ds["qd"].values[0, 0], atol=1e-12)
        after = ref.t >= 0.3
        np.testing.assert_allclose(ds["x_ref"].values[0][after], ref.xc[after], atol=1e-12)
        assert np.abs(ds["x_ref"].values[0, 0] - ref.xc[0]).max() > 0.01


@pytest.mark.parametrize("engine", ["compiled", "reference"])
def test_a_barrier_law_stops_where_the_error_reaches_psi(engine):
    """A bound the law cannot hold (psi from 10 mm to 0.3 mm) ends the trial at the first sample
    with ||s1|| >= psi (t = 1.112 s), in both loops, with nothing recorded after it."""
    sc = Scenario.paper().replace(T=1.5, barrier=Scenario.paper().barrier.replace(
        psi0=0.01, psi_inf=3e-4))
    ds = run_trials(sc, "ilbc", trials=1, engine=engine)
    status = str(ds["status"].values[0])
    assert status.startswith("psi reached at t=")
    n = int(ds["n_valid"][0])
    s1 = (ds["x_ref"] - ds["q"]).values[0]
    norm = np.sqrt((s1 * s1).sum(axis=1))
    psi = ds["psi"].values
    assert norm[n - 1] >= psi[n - 1] and np.all(norm[: n - 1] < psi[: n - 1])
    assert np.all(ds["q"].values[0, n:] == 0)
    t = float(status.split("t=")[1].split(" ")[0])
    assert math.isclose(t, ds["time"].values[n - 1], abs_tol=1e-9)


def test_psum_is_numpys_pairwise_sum_bit_for_bit():
    """The laws and guards sum s1^T s1 and zeta^T Phi with psum: numpy's pairwise order, on both
    sides of its 8-term blocks, its 128-term leaves and the splits above them."""
    from pmarm._pairwise import psum

    rng = np.random.default_rng(11)
    for n in (*range(0, 300), 1000, 1024, 1025, 4099):
        a = rng.standard_normal(n + 3) * 10.0 ** rng.uniform(-4, 4, n + 3)
        assert psum(a, 3, n) == np.sum(a[3:]), n

"""The named records of the compiled laws and stages against their builders: each record is
built from a configuration whose values are all distinct, and every field is checked by name
against the configuration key it came from. A builder that fills a field from the wrong key, or
a record whose field order disagrees with the builder's, fails here."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pmarm import Scenario
from pmarm.actuators import ExtensorMcKibben, PMAParams, StageParams, stage_params
from pmarm.control import Memory, make_controller
from pmarm.control import _kernels as K
from pmarm.experiment.sample import Guards, guards
from pmarm.sensors import Sensor, SensorParams

SC = Scenario.paper()
N = SC.n
_APPROX = type(pytest.approx(1.0))


def _distinct(values):
    """The numbers among ``values`` are pairwise different (so a swap of two is seen)."""
    flat = [float(v) for v in values if isinstance(v, float)]
    assert len(set(flat)) == len(flat), flat


def _check(record, want: dict) -> None:
    """Every field of ``record`` by name, and no field without an expectation."""
    assert set(record._fields) == set(want), (record._fields, sorted(want))
    for name, value in want.items():
        got = getattr(record, name)
        if isinstance(value, np.ndarray):
            assert isinstance(got, np.ndarray) and got.flags.c_contiguous and got.flags.writeable
            np.testing.assert_array_equal(got, value, err_msg=name)
        elif isinstance(value, _APPROX):
            assert type(got) is float and got == value, (name, got, value)
        else:
            assert type(got) is type(value) and got == value, (name, got, value)


def test_ilbc_gains_name_their_keys():
    cfg = SC.ilbc.replace(k1=1.5, Q1=2.25, k2=3.125, k3=0.625, eps=0.0125, varsigma=0.375,
                          gamma=0.1875, lead=True, switching="sign")
    _distinct([cfg.k1, cfg.Q1, cfg.k2, cfg.k3, cfg.eps, cfg.varsigma, cfg.gamma])
    _check(K.ilbc_gains(cfg, N), dict(k1=1.5, sQ=2.25, k2=3.125, k3=0.625, eps=0.0125, sign=True,
                                      varsigma=0.375, lead=True, gamma=np.full(N, 0.1875)))
    printed = K.ilbc_gains(cfg.replace(variant="as_printed", switching="tanh", lead=False), N)
    assert printed.sQ == -2.25 and printed.sign is False and printed.lead is False  # ERRATA C1


def test_iilsmc_gains_name_their_keys():
    c1, k1, gamma = (tuple(float(base + j / 64) for j in range(N)) for base in (3, 5, 7))
    cfg = SC.iilsmc.replace(c1=c1, k1=k1, gamma=gamma, k2=2.5, eps=0.0625, q=0.75, lead=True)
    _distinct([cfg.k2, cfg.eps, cfg.q, *c1, *k1, *gamma])
    _check(K.iilsmc_gains(cfg, N), dict(c1=np.array(c1), k1=np.array(k1), k2=2.5, eps=0.0625,
                                        sign=cfg.switching == "sign", q=0.75, lead=True,
                                        gamma=np.array(gamma)))


def test_pd_gains_name_their_keys():
    P, D = (tuple(float(base + j / 64) for j in range(N)) for base in (11, 13))
    _check(K.pd_gains(SC.pd.replace(P=P, D=D), N), dict(P=np.array(P), D=np.array(D)))


def test_practical_gains_name_their_keys():
    sc = Scenario.paper_1khz()
    n = sc.n
    damping, cap = (tuple(float(base + j / 64) for j in range(n)) for base in (17, 19))
    cfg = sc.practical.replace(k1=10.5, Q1=2.75, k2=5.25, k3=0.4375, eps=0.046875, gamma=99.5,
                               ki_elongation=1999.0, ki_bending=499.0, barrier_stiffness=301.0,
                               damping=damping, bending_stiffness=cap, f_damping=1.25)
    dt = sc.dt
    a = 1.0 - math.exp(-2.0 * math.pi * 1.25 * dt)
    _distinct([cfg.k1, cfg.Q1, cfg.k2, cfg.k3, cfg.eps, cfg.gamma, cfg.ki_elongation,
               cfg.ki_bending, cfg.barrier_stiffness, a])
    g = K.practical_gains(cfg, n, 2, dt)
    _check(g, dict(k1=10.5, Q1=2.75, k2=5.25, k3=0.4375, eps=0.046875, gamma=99.5,
                   a_damping=pytest.approx(a, rel=1e-14), barrier_stiffness=301.0, n_base=2,
                   ki_elongation=1999.0, ki_bending=499.0, damping=np.array(damping),
                   bending_cap=np.array(cap), pneumatic=False, pma=PMAParams(*(0.0,) * 8),
                   limit=np.zeros(0)))
    limited = K.practical_gains(cfg, n, 2, dt, limit=np.arange(1.0, n + 1.0))
    np.testing.assert_array_equal(limited.limit, np.arange(1.0, n + 1.0))
    pma = ExtensorMcKibben(p_max=5e5)
    g = K.practical_gains(cfg, n, 2, dt, pma)
    assert g.pneumatic is True and g.pma == pma.kernel_params()
    # the controller builds the same record at its trial's dt
    ctrl = make_controller("ilbc_practical", sc.replace(practical=cfg))
    assert ctrl.start(Memory(), 11, dt).gains.k2 == 5.25


def test_ilc_gains_name_their_keys():
    sc = Scenario.paper_1khz()
    fb = sc.ilc_feedback.replace(kp_pma=2001.0, kd_pma=21.0, kp_base=201.0, kd_base=19.0,
                                 f_damping=1.5)
    ctrl = make_controller("ilc_pd", sc.replace(ilc_feedback=fb))
    g = ctrl.start(Memory(), 11, sc.dt).gains
    nb = sc.n_base
    _check(g, dict(kp=np.r_[np.full(nb, 201.0), np.full(sc.n - nb, 2001.0)],
                   kd=np.r_[np.full(nb, 19.0), np.full(sc.n - nb, 21.0)],
                   damping=ctrl.gains[2],
                   a_damping=pytest.approx(1.0 - math.exp(-2.0 * math.pi * 1.5 * sc.dt), rel=1e-14),
                   n_base=nb, pneumatic=False, pma=PMAParams(*(0.0,) * 8), limit=np.zeros(0)))
    assert np.abs(g.damping[nb:]).min() > 0
    # the actuators the command stays inside: an ideal actuator's told limit, the PMA model
    lim = (7.0, 8.0) + tuple(np.arange(1.0, 9.0))
    limited = make_controller("ilc_pd", sc.replace(actuator=sc.actuator.replace(force_limit=lim)))
    np.testing.assert_array_equal(limited.start(Memory(), 11, sc.dt).gains.limit, lim)
    pneumatic = sc.replace(actuator=sc.actuator.replace(kind="pma", p_max=5e5))
    g = make_controller("ilc_pd", pneumatic).start(Memory(), 11, sc.dt).gains
    assert g.pneumatic is True and g.pma == pneumatic.actuator.model(sc.arm).kernel_params()


def test_pma_params_name_the_model():
    m = ExtensorMcKibben(thread_length=0.55, turns=7.0, p_max=5.5e5, length_range=(0.16, 0.27),
                         rubber_stiffness=120.0, rubber_rest=0.17, end_length=0.01)
    _check(m.kernel_params(), dict(c=1.0 / (4.0 * math.pi * 7.0**2), b2=0.55**2, end=0.01,
                                   kr=120.0, lr=0.17, p_max=5.5e5, l_lo=0.16, l_hi=0.27))
    # the numpy force and the compiled stage's formula read the same fields
    l = np.array([0.18, 0.22])  # noqa: E741 (a PMA length)
    a = l - 0.01
    want = 2e5 * (0.55**2 - 3 * a * a) / (4 * math.pi * 49.0) - 120.0 * (l - 0.17)
    np.testing.assert_allclose(m.force(2e5, l), want, rtol=1e-14)


def test_stage_params_name_their_keys():
    m = ExtensorMcKibben()
    prm = stage_params(m, 2, 1e-3, 0.02, slew=4e6, tau_model=0.025)
    _check(prm, dict(pneumatic=True, n_base=2, pma=m.kernel_params(), tau=0.02, slew=4e6,
                     dt=1e-3, a_model=pytest.approx(1.0 - math.exp(-1e-3 / 0.025), rel=1e-14),
                     limit=np.zeros(0)))
    ideal = stage_params(None, 2, 1e-3, 0.02)
    assert isinstance(ideal, StageParams) and ideal.pneumatic is False and ideal.a_model == 1.0
    capped = stage_params(None, 2, 1e-3, 0.02, limit=(5.0, np.inf, 1.0))
    np.testing.assert_array_equal(capped.limit, [5.0, np.inf, 1.0])
    # the scenario's stage is built by the same function
    sc = Scenario.from_toml("examples/pneumatic.toml")
    stage = sc.actuator.stage(sc.arm, sc.n, sc.n_base, 5, sc.dt)
    same = stage_params(sc.actuator.model(sc.arm), sc.n_base, sc.dt, sc.actuator.tau,
                        sc.actuator.slew, sc.actuator.driver_lag())
    assert stage.prm[:-1] == same[:-1] and stage.prm.limit.size == same.limit.size == 0


def test_sensor_params_name_their_keys():
    cfg = SC.sensor.replace(delay=3 * SC.dt, velocity="differentiated", velocity_cutoff=90.0,
                            quantum=1e-5, position_noise=1e-4, velocity_noise=2e-3)
    s = Sensor(cfg, N, 20, SC.dt, np.random.default_rng(3))
    p = s.prm
    assert isinstance(p, SensorParams)
    _check(p, dict(delay=3, differentiated=True,
                   a=pytest.approx(1.0 - math.exp(-2.0 * math.pi * 90.0 * SC.dt), rel=1e-14),
                   quantum=1e-5, noise_q=p.noise_q, noise_v=p.noise_v))
    rng = np.random.default_rng(3)
    np.testing.assert_array_equal(p.noise_q, 1e-4 * rng.standard_normal((20, N)))
    np.testing.assert_array_equal(p.noise_v, 2e-3 * rng.standard_normal((20, N)))
    assert s.st.buf.shape == (4, 2, N) and s.st.last.shape == s.st.velocity.shape == (N,)


def test_guards_name_their_keys():
    sc = SC.replace(divergence_bound=0.75, u_max=1234.0)
    g = guards(sc, make_controller("ilbc", sc))
    _check(g, dict(divergence_bound=0.75, u_max=1234.0, barrier=True, measured_barrier=False))
    noisy = sc.replace(sensor=sc.sensor.replace(position_noise=1e-4))
    assert guards(noisy, make_controller("ilbc", noisy)).measured_barrier is True
    # a law with a floor on D stays defined past psi: no measured barrier
    assert guards(noisy, make_controller("ilbc_practical", noisy)).measured_barrier is False
    assert isinstance(g, Guards)


def test_every_controller_takes_the_same_record_types():
    """One compiled trial loop serves every controller: the (kind, laws, states) of each have
    the same numba types."""
    from numba import typeof

    types = set()
    for name in ("pd", "ilbc", "iilsmc", "ilbc_practical", "ilc_pd"):
        sc = Scenario.paper_1khz() if name.startswith(("ilbc_p", "ilc")) else SC
        ctrl = make_controller(name, sc)
        kind, laws, states = ctrl.kernel(ctrl.start(Memory(), 11, sc.dt))
        types.add((typeof(laws), typeof(states)))
    assert len(types) == 1, types

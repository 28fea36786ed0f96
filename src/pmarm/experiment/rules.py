"""The checks of a scenario that span its fields, each a function of the scenario whose
docstring is the rule in words (the list "Checked across keys" of docs/scenario.md is written
from them; :func:`pmarm._config.rule`). :data:`RULES` is their order: the order
:class:`~pmarm.experiment.scenario.Scenario` runs them in, once every field has passed its own
check and every empty per-channel setting has its default.
"""

from __future__ import annotations

from .._config import rule
from ..actuators import stage_params
from ..sensors import delay_steps
from .channels import BELOW_NYQUIST, CHANNEL_DEFAULTS, channel_setting

__all__ = ["RULES"]


def _keys(paths) -> str:
    return ", ".join(f"`{path}`" for path in paths)


@rule(paths=_keys(path for path, _, _ in CHANNEL_DEFAULTS))
def channels_fit_the_arm(sc) -> None:
    """every per-channel setting ({paths}) has one entry per channel: the base joints (2 with
    `base.kind = "scara"`, none with `"fixed"`), then 4 per section."""
    wrong: dict[int, list[str]] = {}  # every mis-sized setting at once, by its length
    for name, _, _ in CHANNEL_DEFAULTS:
        value = channel_setting(sc, name)
        if len(value) != sc.n:
            wrong.setdefault(len(value), []).append(name)
    if not wrong:
        return
    names = [name for group in wrong.values() for name in group]
    hint = f"leave {'it' if len(names) == 1 else 'them'} out (or []) to follow the arm"
    if len(names) == 1:
        raise ValueError(f"{names[0]} must have {sc.n} entries ({sc._layout()}), got "
                         f"{next(iter(wrong))}; {hint}")
    got = "; ".join(f"got {m}: {', '.join(group)}" for m, group in wrong.items())
    raise ValueError(f"{len(names)} per-channel settings must have {sc.n} entries each "
                     f"({sc._layout()}), {got}; {hint}")


@rule
def variations_fit_the_arm(sc) -> None:
    """`variations.stiffness_scale` and `variations.rest_offset` are empty or hold 4 entries per
    section; `variations.hardening` is 0 with `plant = "mujoco"` (MuJoCo's tendon springs are
    linear); with a random tip force `variations.tip_force_bandwidth` < 1 / (2 `physics_dt`);
    every PMA's rest length with its `variations.rest_offset` +- `variations.rest_spread` lies in
    its section's [`l_min`, `l_max`] widened by a quarter of its width at each end."""
    v, n = sc.variations, 4 * sc.arm.n_sections
    wrong = [f"variations.{name} has {len(getattr(v, name))}" for name in ("stiffness_scale",
                                                                         "rest_offset")
             if len(getattr(v, name)) not in (0, n)]
    if wrong:
        raise ValueError(f"{' and '.join(wrong)} entries; each takes {n} (4 per section, PMA 1.."
                         f"{n}), or leave it out for the same on every PMA")
    if v.hardening and sc.plant == "mujoco":
        raise ValueError(f"variations.hardening = {v.hardening!r} needs plant = \"analytic\" "
                         f"(MuJoCo's tendon springs are linear)")
    nyquist = 0.5 / sc.physics_dt
    if any(v.tip_force_std) and not v.tip_force_bandwidth < nyquist:
        raise ValueError(f"variations.tip_force_bandwidth = {v.tip_force_bandwidth:g} Hz must be "
                         f"below the plant's Nyquist frequency 1 / (2 physics_dt) = "
                         f"{nyquist:g} Hz")
    if v.rest_offset or v.rest_spread:
        arm = sc.arm_model()
        offset = v.rest_offset or (0.0,) * n
        for j in range(n):
            sec = arm.sections[j // 4]
            lo, hi = (sec.l_rest + offset[j] - v.rest_spread, sec.l_rest + offset[j]
                      + v.rest_spread)
            slack = 0.25 * (sec.l_max - sec.l_min)  # a rest just past an end is a real PMA's
            if lo < sec.l_min - slack or hi > sec.l_max + slack:
                raise ValueError(f"PMA {j + 1}'s rest length {sec.l_rest:g} m + "
                                 f"variations.rest_offset[{j}] ({offset[j]:g}) +- "
                                 f"variations.rest_spread ({v.rest_spread:g}) leaves its "
                                 f"section's range [{sec.l_min:g}, {sec.l_max:g}] m by more "
                                 f"than a quarter of it")


@rule
def dt_divides_the_trial(sc) -> None:
    """`dt` divides `T`: `T / dt` is a whole number of control steps."""
    steps = sc.T / sc.dt
    if abs(steps - round(steps)) > 1e-9 * steps:
        raise ValueError(f"dt must divide T: T / dt = {sc.T} / {sc.dt} = {steps:.6g} is "
                         f"not a whole number of control steps")


@rule
def physics_steps_divide_dt(sc) -> None:
    """`dt` is a whole multiple (1 or more) of `physics_dt`."""
    sub = sc.dt / sc.physics_dt
    if round(sub) < 1 or abs(sub - round(sub)) > 1e-9 * max(sub, 1.0):
        raise ValueError(f"dt must be an integer multiple of physics_dt: dt / physics_dt = "
                         f"{sc.dt} / {sc.physics_dt} = {sub:.6g}")


@rule
def reconstruction_inside_the_trial(sc) -> None:
    """`rho` < `T` (the reconstruction ends inside the trial) and `rho` >= 2 `dt`."""
    if not sc.rho < sc.T:
        raise ValueError(f"rho must be smaller than T (reconstruction ends inside the trial), "
                         f"got rho={sc.rho}, T={sc.T}")
    if not sc.rho >= 2 * sc.dt:
        raise ValueError(f"rho must span at least two control steps, got rho={sc.rho}, "
                         f"dt={sc.dt}")


@rule
def lengths_in_range(sc) -> None:
    """`q0` of every PMA lies in its section's [`l_min`, `l_max`]; with `reference.mode =
    "joint"` so does every PMA's `reference.offset` +- `reference.amplitude` (the amplitude
    counts where `reference.omega` > 0)."""
    # no check of psi0 against ||x_c(0) - q0||: the barrier acts on s1 = x_g - x1, and the
    # reconstruction (Eq. (50), every variant) starts x_g at the measured x1(0), s1(0) = 0
    nb = sc.n_base
    r = sc.reference
    for j in range(4 * sc.arm.n_sections):
        c = nb + j
        sec = sc.arm.sections[j // 4]
        lo, hi = sec.l_min, sec.l_max
        where = f"(PMA {j + 1}, section {j // 4 + 1})"
        tol = 1e-9 * hi
        if not lo - tol <= sc.q0[c] <= hi + tol:
            raise ValueError(f"q0[{c}] {where} must lie in the section's range [l_min, "
                             f"l_max] = [{lo:g}, {hi:g}] m, got {sc.q0[c]:g}")
        if r.mode != "joint":
            continue
        swing = abs(r.amplitude[c]) if r.omega[c] > 0 else 0.0
        a, b = r.offset[c] - swing, r.offset[c] + swing
        if not (lo - tol <= a and b <= hi + tol):
            raise ValueError(
                f"reference.offset[{c}] +- reference.amplitude[{c}] {where} spans "
                f"[{a:g}, {b:g}] m, outside the section's range [l_min, l_max] = "
                f"[{lo:g}, {hi:g}] m"
            )


@rule
def barrier_holds(sc) -> None:
    """`ilbc.Q1` (with `ilbc.variant = "corrected"`) and `practical.Q1` >= sup|psi'/psi| =
    `barrier.rate` (`barrier.psi0` - `barrier.psi_inf`) / `barrier.psi0` (ERRATA C2; 1.98 for
    Table 2)."""
    sup = sc.barrier.build().sup_log_rate()
    for name, cfg in (("ilbc", sc.ilbc), ("practical", sc.practical)):
        if getattr(cfg, "variant", "corrected") == "corrected" and cfg.Q1 < sup * (1 - 1e-12):
            raise ValueError(
                f"{name}.Q1 must be >= sup|psi'/psi| = {sup:.4g} for the barrier to hold "
                f"(ERRATA C2), got {cfg.Q1}"
            )


@rule
def actuator_stage_fits(sc) -> None:
    """`actuator.force_limit` is empty or holds one entry per channel with `actuator.kind =
    "ideal"`; with `actuator.kind = "pma"`: `actuator.end_length` < the arm's shortest `l_min`, and
    the braid extends over the whole length range, `actuator.thread_length` (or its default) >
    sqrt(3) (the longest `l_max` - `actuator.end_length`); with `actuator.compensation =
    "inverse"` the lag the driver inverts (`tau_model`, 0: `tau`) is not too long for the
    chamber's: a(`tau`) / a(`tau_model`) <= 1.5, a(x) = 1 - exp(-`dt` / x), a(0) = 1."""
    lim = sc.actuator.force_limit
    if lim and (len(lim) != sc.n or sc.actuator.pneumatic):
        raise ValueError(f"actuator.force_limit has {len(lim)} entries; it takes {sc.n} "
                         f"({sc._layout()}) with actuator.kind = \"ideal\" (the pneumatic "
                         f"stage is limited by its pressures), or leave it out")
    if sc.actuator.pneumatic:  # the stage's own checks: the braid, the chamber, the driver
        a = sc.actuator
        model = a.model(sc.arm)
        try:
            stage_params(model, sc.n_base, sc.dt, a.tau, a.slew, a.driver_lag())
        except ValueError as exc:
            raise ValueError(f"actuator.{exc}") from None


@rule
def sensor_delay_fits(sc) -> None:
    """`sensor.delay` is a whole number of control steps and shorter than `T`."""
    delay_steps(sc.sensor.delay, sc.dt)
    d = sc.sensor.delay
    if not d < sc.T:
        ms = f"; delays are in seconds: {d:g} ms is {d / 1000:g} s" if d >= 1 else ""
        raise ValueError(f"sensor.delay = {d:g} s must be shorter than the trial (expected 0 <= "
                         f"delay < T = {sc.T:g} s{ms})")


@rule
def kept_samples_end_at_T(sc) -> None:
    """`record.every` divides the trial's control steps `T / dt` (the kept samples end at
    `T`)."""
    if sc.n_steps % sc.record.every:
        raise ValueError(f"record.every must divide the trial's {sc.n_steps} control "
                         f"steps (T / dt), so that the recorded samples end at T, got "
                         f"{sc.record.every}")


@rule(paths=_keys(BELOW_NYQUIST))
def below_nyquist(sc) -> None:
    """{paths} are below the Nyquist frequency 1 / (2 `dt`)."""
    nyquist = 0.5 / sc.dt
    for path in BELOW_NYQUIST:
        head, _, leaf = path.partition(".")
        f = getattr(getattr(sc, head), leaf)
        if not f < nyquist:
            raise ValueError(f"{path} must be below the Nyquist frequency 1/(2 dt) = "
                             f"{nyquist:g} Hz, got {f:g}")


#: the rules, in the order they run (and are listed)
RULES = (channels_fit_the_arm, variations_fit_the_arm, dt_divides_the_trial, kept_samples_end_at_T,
         physics_steps_divide_dt, reconstruction_inside_the_trial, lengths_in_range,
         barrier_holds, actuator_stage_fits, sensor_delay_fits, below_nyquist)

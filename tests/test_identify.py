"""Identification (Section VII, Appendix A): quick mass, friction/damping fits, nominal parameters.

The issue's acceptance, each with the number it was measured at:
- property: the quick estimate is <= the true mass on every one of >= 200
  seeded randomised plants and within 15 % below it (measured: worst -3.9 % on
  x, -4.0 % on y, -6.5 % on phi over 200 plants each);
- the damping/friction fits contain the simulated truth in their own 95 %
  bounds in >= 90 of 100 seeded repetitions (measured 91-99);
- a 500 kg load: the procedure finishes, reports travel and duration, and the
  compliant controller with the identified parameters coasts to rest;
- procedures that cannot succeed stop with zero force and a clear reason.
"""

import json
import math
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from conftest import DT

from ropod.control.controller import ControllerConfig
from ropod.identify import friction as fr
from ropod.identify import quick_mass as qm
from ropod.identify.batch import quick_mass_batch, tracking_batch
from ropod.identify.common import IdentificationError, Status, drive
from ropod.identify.procedures import (
    identify_nominal,
    measure_friction,
    measure_inertia,
    proportional_desired,
    quick_mass,
)
from ropod.params import (
    AXES,
    TABLE_I,
    TABLE_IV,
    AxisParams,
    ParameterError,
    RobotParams,
)
from ropod.plant.decoupled import FrictionCurve, bristled
from ropod.plant.sensors import DEFAULT_RESOLUTION, Encoders
from ropod.sim import operator as op
from ropod.sim.base import BLOCK_POSITIVE, LoadModel, SimulatedBase, loaded
from ropod.sim.closed_loop import simulate

REAL = TABLE_I.value
NOISE = tuple(0.5 * np.array(DEFAULT_RESOLUTION))  # half a count, as the reproduction uses
N_PLANTS = 200


def random_plant(seed):
    """One randomised robot (everything drawn from ``default_rng(seed)``).

    Total mass log-uniform in 36.5-500 kg (the TURTLE plus a centred load);
    the base's damping and Coulomb friction within +-20 % of Table I; static
    friction 1.0-1.3 x Coulomb with a Stribeck decay over 5-50 mm/s (Fig. 17);
    the load adds rolling resistance 0.5-1.5 % and 0-0.004 s/m of damping per
    newton of its weight (LoadModel: friction and damping grow with the
    normal force), static ratio 1.0-1.3, radius of gyration 0.1-0.35 m;
    encoder noise 0-1 count.
    """
    rng = np.random.default_rng(seed)
    total = float(np.exp(rng.uniform(np.log(36.5), np.log(500.0))))
    base = RobotParams(*(AxisParams(a.mass, a.damping * rng.uniform(0.8, 1.2),
                                    a.coulomb * rng.uniform(0.8, 1.2)) for a in REAL))
    ratio = rng.uniform(1.0, 1.3)
    v_s = rng.uniform(0.005, 0.05)
    friction = {a: FrictionCurve(static=ratio * base.axis(a).coulomb, stribeck_velocity=v_s)
                for a in AXES}
    load = LoadModel(mass=total - 36.5, radius_of_gyration=rng.uniform(0.1, 0.35),
                     rolling_resistance=rng.uniform(0.005, 0.015),
                     damping_per_newton=rng.uniform(0.0, 0.004), static_ratio=rng.uniform(1.0, 1.3))
    encoders = Encoders(noise_std=tuple(rng.uniform(0.0, 1.0) * np.array(DEFAULT_RESOLUTION)),
                        seed=seed)
    real, curves = loaded(base, friction, load)
    return {"base": base, "friction": friction, "load": load, "encoders": encoders,
            "real": real, "curves": curves}


@pytest.fixture(scope="module")
def plants():
    return [random_plant(seed) for seed in range(N_PLANTS)]


# --------------------------------------------------------------------------
# the quick mass procedure: the guarantee as a property
# --------------------------------------------------------------------------

# largest underestimate measured over the 200 plants with the default
# procedure (x 3.9 %, y 4.0 %, phi 6.5 %); asserted with a little headroom
# so that a regression of the tightening fails, far inside the 15 %
TIGHTNESS = {"x": 0.05, "y": 0.05, "phi": 0.08}


@pytest.mark.slow  # a sweep of plants per axis
@pytest.mark.parametrize("axis", AXES)
def test_quick_estimate_never_exceeds_the_mass(plants, axis):
    # Issue acceptance: estimate <= true mass on every plant, within 15 % below.
    results = quick_mass_batch([p["real"] for p in plants], axis,
                               frictions=[p["curves"] for p in plants],
                               encoders=[p["encoders"] for p in plants])
    masses = np.array([p["real"].axis(axis).mass for p in plants])
    assert all(r.ok for r in results), [r.reason for r in results if not r.ok]
    ratio = np.array([r.mass for r in results]) / masses
    assert np.all(ratio <= 1.0), ratio.max()
    assert np.all(ratio >= 0.85), ratio.min()
    assert ratio.min() >= 1.0 - TIGHTNESS[axis]
    if axis != "phi":  # the plants span the mass range
        assert masses.min() < 40.0 and masses.max() > 450.0
    # every result reports the space and time used
    assert all(0.0 < r.travel < 0.5 and 5.0 < r.duration < 30.0 for r in results)


@pytest.mark.slow  # the batch kernel's own compile (12-13 s); its users (100 repetitions, reproduce) are slow too
def test_batch_runs_the_same_procedure_as_the_protocol(plants):
    # The property test runs the kernels in a compiled batch; the same robots
    # behind SimulatedBase through the protocol give the same numbers bit for bit.
    chosen = [plants[i] for i in (0, 7, 42)]
    for axis in ("x", "phi"):
        batch = quick_mass_batch([p["real"] for p in chosen], axis,
                                 frictions=[p["curves"] for p in chosen],
                                 encoders=[p["encoders"] for p in chosen])
        for p, b in zip(chosen, batch):
            single = quick_mass(SimulatedBase(p["base"], p["friction"], p["load"], p["encoders"]), axis)
            assert (single.mass, single.travel, single.duration) == (b.mass, b.travel, b.duration)
            assert single.breakaway == b.breakaway


def test_static_friction_estimate_is_at_least_the_static_friction(plants):
    # Step 1 of Section VII-A: the force at detection is >= breakaway (it kept
    # rising while the robot moved the threshold), so F_s_hat >= F_s: the
    # condition of the guarantee. Measured overshoot 1-13 %.
    results = quick_mass_batch([p["real"] for p in plants[:50]], "x",
                               frictions=[p["curves"] for p in plants[:50]],
                               encoders=[p["encoders"] for p in plants[:50]])
    for p, r in zip(plants[:50], results):
        static = p["curves"]["x"].static
        assert static <= r.static_friction <= 1.2 * static
        assert len(r.breakaway) == 1 + qm.DEFAULT_CONFIG["x"].n_ramps


@pytest.mark.parametrize("stiffness, ratio, load", [(1e5, 1.0, 0.0), (1e6, 1.0, 0.0), (1e5, 0.1, 100.0),
                                                    (1e5, 1.0, 500.0)])
def test_quick_estimate_stays_below_the_mass_on_a_base_with_presliding(stiffness, ratio, load):
    # On drive trains that deflect before they slide (LuGre bristles) the guarantee still has to
    # hold: the first case read 50.7 kg for 36.5 kg, certified, while the bristle damper acted in
    # full through every velocity reversal (up to 3 x the static level: ropod.plant.presliding,
    # L4); the third refused, its ramps' detections taken at 10 N of bristle deflection for a
    # 36.7 N static level (the hold at a detection, module docstring "Pre-sliding"). The
    # estimate may fall well below the mass there (the bristle spring is a negative mass at the
    # excitation, up to sigma0 / w^2 = 158 kg at 1e5 N/m and 4 Hz while it holds): measured
    # 4-38 % below on these bases, so the bound asserted is the guarantee's, <= the mass.
    real = TABLE_I.value
    friction = bristled(real, stiffness, ratio)
    base = SimulatedBase(real, friction, load=LoadModel(load) if load else None)
    r = qm.quick_mass(base, "x")
    assert r.ok, r.reason
    assert r.mass <= real.x.mass + load, r


def _run_kernel(base, axis, P):
    S = qm.quick_mass_state()
    n, _ = drive(base, axis, qm.quick_mass_step, P, S, int(P["max_steps"][0]) + 1)
    return qm.result_from_state(axis, qm.DEFAULT_CONFIG[axis], S, n, base.dt)


def test_feedforward_below_static_friction_breaks_the_guarantee():
    # Why the condition is enforced: with the feed-forward at 60 % of the
    # static friction and the certificate switched off, the estimate of a
    # heavy Stribeck plant exceeds its mass (measured +10 %). With the
    # certificate on, the same first pass is rejected (its measured bias is
    # negative) and the raised second pass is back below the mass.
    friction = {"x": FrictionCurve(static=1.25 * 26.87, stribeck_velocity=0.02)}
    load = LoadModel(mass=300.0, rolling_resistance=0.015, static_ratio=1.25)
    truth = loaded(REAL, friction, load)[0].x.mass
    P = qm.DEFAULT_CONFIG["x"].kernel_params(DT)
    P["feedforward_scale"] = 0.6
    P["n_passes"] = 1
    P["certify_margin"] = -np.inf
    unsafe = _run_kernel(SimulatedBase(REAL, friction, load, Encoders(noise_std=NOISE, seed=1)), "x", P)
    assert unsafe.ok and unsafe.mass > truth
    P["n_passes"] = 3
    P["certify_margin"] = qm.DEFAULT_CONFIG["x"].certify_margin
    safe = _run_kernel(SimulatedBase(REAL, friction, load, Encoders(noise_std=NOISE, seed=1)), "x", P)
    assert safe.ok and not safe.passes[0].certified and safe.passes[0].predicted_bias < 0
    assert safe.passes[-1].feedforward > safe.passes[0].feedforward
    assert safe.mass <= truth


def test_feedforward_scale_below_one_is_rejected():
    with pytest.raises(ParameterError, match="feedforward_scale") as err:
        qm.QuickMassConfig(feedforward_scale=0.9)
    assert "guarantee" in str(err.value)


def test_certificate_catches_damping_the_ramps_cannot_see():
    # Plain Coulomb friction (static = Coulomb) and a large damping: the ramps
    # measure F_s_hat = F_c + overshoot, which does not cover D |v| (here
    # 200 N s/m x ~0.13 m/s = 26 N): under-compensated at the fundamental. The
    # certificate sees it (first pass not certified), the raised pass is.
    real = REAL.replace_axis("x", AxisParams(36.5, 200.0, 26.87))
    result = quick_mass(SimulatedBase(real, encoders=Encoders(noise_std=NOISE, seed=2)), "x")
    assert result.ok
    assert not result.passes[0].certified and result.passes[0].mass > 36.5
    assert result.passes[-1].certified
    assert 0.85 * 36.5 <= result.mass <= 36.5


def test_in_phase_mass_is_exact_when_the_residual_is_along_the_velocity():
    # The certificate's foundation: with no friction the residual is the
    # damping alone, exactly along v, so Re((U + C) conj(a)) / |a|^2 = M even
    # with a feed-forward (here 10 N) that over-compensates (M_hat < M). One
    # sine pass of the kernel on a frictionless plant, ideal encoders (a
    # frictionless robot never comes to rest, so the pass is started directly).
    # Tolerance 1e-5: what the fade-in transient leaves (D/M = 0.05 /s decays
    # it slowly; measured 2e-7).
    real = REAL.replace_axis("x", AxisParams(36.5, 1.852, 0.0))
    base = SimulatedBase(real, encoders=Encoders(resolution=0.0))
    config = qm.DEFAULT_CONFIG["x"]
    P = config.kernel_params(DT)
    S = qm.quick_mass_state()
    qm._start_sine(S[0], 60.0, 10.0, 0.0)
    base.enable()
    force = np.zeros(3)
    for _ in range(config.sine_periods() * config.period_steps(DT)):
        force[0] = qm.quick_mass_step(P, S, base.read()[1][0])
        base.write(force)
    first = S["passes"][0, 0]
    assert first["in_phase_mass"] == pytest.approx(36.5, rel=1e-5)
    assert first["mass"] < 36.5 and first["certified"]


def test_measured_velocity_sign_compensation_runs_away():
    # The module's reason for timing the feed-forward to the ideal velocity:
    # F_ff sign(v_measured) with F_ff above the friction is a negative friction,
    # and the robot drifts off (measured 0.55 m in 8 s, and accelerating); the
    # same compensation timed to the ideal motion keeps it within a centimetre.
    friction = {"x": FrictionCurve(static=1.1 * 26.87, stribeck_velocity=0.02)}
    w, amplitude, feedforward = 2 * math.pi * 4.0, 90.0, 1.12 * 26.87
    travel = {}
    for mode in ("measured", "ideal"):
        base = SimulatedBase(friction=friction, encoders=Encoders(noise_std=NOISE, seed=1))
        base.enable()
        v_filtered, x_prev, force = 0.0, 0.0, np.zeros(3)
        for k in range(8000):
            x = base.read()[1][0]
            v_filtered = 0.88 * v_filtered + 0.12 * (x - x_prev) / DT
            x_prev = x
            tau = (k + 0.5) * DT
            sign = np.sign(v_filtered) if mode == "measured" else np.sign(np.sin(w * tau))
            force[0] = amplitude * np.cos(w * tau) + feedforward * sign
            base.write(force)
        travel[mode] = abs(base.read()[1][0])
    assert travel["measured"] > 0.3
    assert travel["ideal"] < 0.01


def test_quick_mass_reports_travel_duration_and_passes():
    result = quick_mass(SimulatedBase(encoders=Encoders(noise_std=NOISE, seed=5)), "x")
    assert result.ok and result.reason == "ok"
    assert 0.0 < result.travel < 0.05  # m, peak to peak over the whole procedure
    assert 5.0 < result.duration < 20.0  # s
    d = result.as_dict()
    assert d["mass"] == result.mass and d["passes"][0]["certified"]


PYTHON_PATH_SCRIPT = """
import json
from ropod.identify.friction import measure_friction
from ropod.identify.quick_mass import quick_mass
from ropod.plant.sensors import Encoders
from ropod.sim.base import SimulatedBase
q = quick_mass(SimulatedBase(encoders=Encoders(noise_std=2e-5, seed=5)), "y")
f = measure_friction(SimulatedBase(encoders=Encoders(noise_std=2e-5, seed=7)), "x", [0.2, 0.5, 0.8])
print(json.dumps([q.mass, q.static_friction, q.travel, *q.breakaway, *f.forces, *f.speeds]))
"""


@pytest.mark.slow  # end-to-end: two interpreters, one of them pure Python
def test_python_path_equals_compiled_path():
    # The kernels on records are one source: with NUMBA_DISABLE_JIT=1 they run as plain
    # Python on the same record arrays and must give the compiled numbers (measured equal
    # bit for bit; 1e-9 relative allows the few ulps an FMA contraction by LLVM could add).
    out = {}
    for flag in ("0", "1"):
        env = dict(os.environ, NUMBA_DISABLE_JIT=flag)
        proc = subprocess.run([sys.executable, "-c", PYTHON_PATH_SCRIPT], env=env, capture_output=True,
                              text=True, check=True)
        out[flag] = json.loads(proc.stdout)
    np.testing.assert_allclose(out["0"], out["1"], rtol=1e-9, atol=0.0)


# --------------------------------------------------------------------------
# friction, damping and inertia (Appendix A-C)
# --------------------------------------------------------------------------

@pytest.mark.slow  # 100 repetitions per axis
@pytest.mark.parametrize("axis", AXES)
def test_fits_contain_the_truth_in_90_of_100_repetitions(axis):
    # Issue acceptance: the line fit's own 95 % t-bounds contain the simulated
    # damping and Coulomb friction in >= 90 of 100 seeded repetitions (Table I
    # plant, half a count of noise; only the noise seed changes). A correct
    # interval covers 95 % on average; measured 91-99 with these seeds.
    config = fr.DEFAULT_TRACKING[axis]
    runs = fr.speed_runs(fr.SPEEDS[axis], config)
    out = tracking_batch([REAL] * 100, axis, runs,
                         encoders=[Encoders(noise_std=NOISE, seed=s) for s in range(100)])
    truth = REAL.axis(axis)
    hits_d = hits_c = 0
    for P, S, _ in out:
        assert S["status"][0] == Status.DONE
        f = fr.friction_from_windows(axis, fr.window_stats(P, S, DT), True, "ok", 0.0, 0.0)
        hits_d += f.damping.contains(truth.damping)
        hits_c += f.coulomb.contains(truth.coulomb)
    assert hits_d >= 90 and hits_c >= 90, (hits_d, hits_c)


@pytest.mark.slow  # the batch kernel's own compile (12-13 s); its users (100 repetitions, reproduce) are slow too
def test_tracking_batch_equals_the_protocol_run():
    config = fr.DEFAULT_TRACKING["y"]
    speeds = [0.2, 0.5, 0.8]
    enc = Encoders(noise_std=NOISE, seed=9)
    P, S, periods = tracking_batch([REAL], "y", fr.speed_runs(speeds, config), encoders=[enc])[0]
    single = measure_friction(SimulatedBase(encoders=enc), "y", speeds)
    stats = fr.window_stats(P, S, DT)
    assert np.array_equal(single.forces, [w.direction * w.force for w in stats])
    assert single.duration == periods * DT


@pytest.mark.parametrize("axis", AXES)
def test_inertia_from_constant_acceleration(axis):
    # Appendix A-C: force minus the fitted damping and friction, over the
    # acceleration. Table I plant with noise: the slope is within 0.5 % of the
    # simulated mass (measured <= 0.1 %); its 95 % interval is narrower than
    # Table I's printed +-0.06 kg m^2 on phi.
    base = SimulatedBase(encoders=Encoders(noise_std=NOISE, seed=4))
    fit = measure_friction(base, axis)
    inertia = measure_inertia(base, axis, fit.damping.value, fit.coulomb.value)
    truth = REAL.axis(axis).mass
    assert inertia.ok
    assert inertia.mass.value == pytest.approx(truth, rel=5e-3)
    assert inertia.ratio == pytest.approx(truth, rel=5e-3)
    assert inertia.mass.half_width < 0.01 * truth


def test_line_fit_needs_three_speeds():
    with pytest.raises(ParameterError, match="speeds"):
        measure_friction(SimulatedBase(), "x", speeds=[0.5, 1.0])


# --------------------------------------------------------------------------
# from identification to control
# --------------------------------------------------------------------------

FRICTION = {a: FrictionCurve(static=1.1 * REAL.axis(a).coulomb) for a in AXES}
LOAD_500 = LoadModel(mass=500.0, static_ratio=1.1)


@pytest.fixture(scope="module")
def identified_500():
    base = SimulatedBase(friction=FRICTION, load=LOAD_500, encoders=Encoders(noise_std=NOISE, seed=7))
    return identify_nominal(base)


def test_500_kg_load_finishes_and_reports(identified_500):
    # Issue acceptance: a 500 kg load. Every axis finishes with a certified
    # estimate below the truth, and reports its travel and duration (measured:
    # 1.7 mm and 8.7 mrad, 13-14 s per axis).
    real, _ = loaded(REAL, FRICTION, LOAD_500)
    for axis in AXES:
        q = identified_500.quick[axis]
        assert q.ok
        assert 0.85 * real.axis(axis).mass <= identified_500.nominal.axis(axis).mass <= real.axis(axis).mass
        assert 0.0 < q.travel < (0.01 if axis != "phi" else 0.05)
        assert 0.0 < q.duration < 30.0
    # damping and Coulomb from the unloaded lower bounds (Section VII-A)
    for axis in AXES:
        assert identified_500.nominal.axis(axis).damping == TABLE_I.lower.axis(axis).damping
        assert identified_500.nominal.axis(axis).coulomb == TABLE_I.lower.axis(axis).coulomb
    assert isinstance(identified_500.config, ControllerConfig)
    d = identified_500.as_dict()
    assert d["x"]["travel_m"] == identified_500.quick["x"].travel
    assert d["phi"]["travel_rad"] == identified_500.quick["phi"].travel


# push (N or N m) held 1 s: above the loaded robot's static friction (83.5 N,
# 16 N m), small enough to stay below the controller's 5 m/s and 15 rad/s
# encoder-jump limits
PUSHES = {"x": 100.0, "y": 100.0, "phi": 25.0}


def at_rest(r, last=5.0):
    """Every axis still over the last ``last`` s: |v| < 1 mm/s (mrad/s), < 0.1 mm (mrad) moved.

    Not exactly zero: with 530 kg the observer's standstill noise grows with
    the nominal mass, and on phi its torque peaks (measured 17.4 N m) just
    above the static friction (16 N m), so the base twitches by micro-radians
    (|v| <= 5e-5 rad/s).
    """
    n = int(round(last / DT))
    moved = np.abs(r.position[-1] - r.position[-n])
    return bool(np.all(np.abs(r.velocity[-n:]) < 1e-3) and np.all(moved < 1e-4))


@pytest.mark.parametrize("axis", AXES)
def test_controller_with_identified_parameters_coasts_to_rest(identified_500, axis):
    # Issue acceptance: stable with the identified parameters. Nominal <= real
    # on every parameter (Section VI), so the pushed robot coasts to rest
    # (at_rest over the last 5 s of 20 s), with no fault.
    # Desired dynamics with the thesis's ratio M_n/M_d (Table III/IV): with
    # Table IV's 18 kg on 530 kg the observer's encoder noise is amplified 28x
    # (proportional_desired's docstring), see the next test.
    real, curves = loaded(REAL, FRICTION, LOAD_500)
    config = ControllerConfig(nominal=identified_500.nominal,
                              desired=proportional_desired(identified_500.nominal))
    r = simulate(real, op.free_push(op.step(axis, PUSHES[axis], 0.5, 1.5)), 20.0, config,
                 friction=curves, encoders=Encoders(noise_std=NOISE, seed=3))
    i = AXES.index(axis)
    assert np.abs(r.velocity[:, i]).max() > 0.05  # it was pushed into motion
    assert at_rest(r)
    assert r.first_fault == 0 and np.all(np.isfinite(r.force))


PHI_LIMIT_CYCLE = pytest.mark.xfail(
    strict=True, reason="known, controller side, without the encoder play: Table IV's 0.3 kg m^2 on a "
    "31 kg m^2 nominal (k = M_n/M_d = 104) sustains a bounded stick-slip limit cycle on phi (measured "
    "+-0.01 rad/s, 56.6 N m peaks, ideal encoders); 1 kg m^2 (k = 31) comes to rest, and so does the "
    "default play's (4 counts, 0.92 mrad wide: the cycle's motion is inside it). ControllerConfig "
    "accepts the design (eqs. 20/34 and the inner-loop pole hold).")


@pytest.mark.parametrize("axis, play", [("x", None), ("y", None), ("phi", None),
                                        pytest.param("phi", 0.0, marks=PHI_LIMIT_CYCLE)])
def test_table_iv_desired_on_the_loaded_robot_coasts_to_rest_without_noise(identified_500, axis, play):
    # ControllerConfig(nominal=identified) with Table IV's desired dynamics
    # (k = 29 on x, y): stable (ideal encoders: the loop itself, without noise
    # amplification): exactly at rest over the last 2 s. play: the default encoder play (None)
    # or none (0).
    real, curves = loaded(REAL, FRICTION, LOAD_500)
    config = identified_500.config if play is None else replace(identified_500.config, encoder_play=play)
    r = simulate(real, op.free_push(op.step(axis, PUSHES[axis], 0.5, 1.5)), 20.0,
                 config, friction=curves, encoders=Encoders(resolution=0.0))
    assert identified_500.config.desired == TABLE_IV
    assert np.abs(r.velocity[:, AXES.index(axis)]).max() > 0.05
    assert np.all(r.velocity[-2000:] == 0.0) and r.first_fault == 0


def test_unloaded_robot_identified_and_controlled():
    # The thesis's case: the unloaded TURTLE, Table IV desired, noisy encoders.
    base = SimulatedBase(friction=FRICTION, encoders=Encoders(noise_std=NOISE, seed=8))
    ident = identify_nominal(base)
    assert all(0.85 * REAL.axis(a).mass <= ident.nominal.axis(a).mass <= REAL.axis(a).mass for a in AXES)
    r = simulate(REAL, op.free_push(op.step("x", 60.0, 0.5, 2.0)), 20.0, ident.config,
                 friction=FRICTION, encoders=Encoders(noise_std=NOISE, seed=3))
    assert np.abs(r.velocity[:, 0]).max() > 0.05
    assert np.all(r.velocity[-2000:] == 0.0) and r.first_fault == 0


# --------------------------------------------------------------------------
# procedures that cannot succeed stop safely
# --------------------------------------------------------------------------

def _stopped(base):
    """Zero force on the last period and the drives off."""
    return np.all(base.applied_force == 0.0) and not base.enabled


def test_blocked_axis_stops_at_the_force_limit():
    base = SimulatedBase(encoders=Encoders(noise_std=NOISE, seed=1))
    base.block("x")
    result = quick_mass(base, "x")
    assert not result.ok and math.isnan(result.mass)
    assert "force limit 309 reached before breakaway" in result.reason
    assert "blocked" in result.reason
    assert _stopped(base)
    assert result.duration < 10.0  # the scout ramp reaches 309 N in 7.7 s


def test_wall_ahead_stops_the_first_ramp():
    # Against a wall ahead (+y): the first ramp pushes into it and reaches the
    # limit; the reason names the direction. (A wall behind is harmless: the
    # robot has moved away from it before a ramp pushes back.)
    base = SimulatedBase()
    base.block("y", BLOCK_POSITIVE)
    result = quick_mass(base, "y")
    assert not result.ok and "+ direction (ramp 1 of 5)" in result.reason
    assert _stopped(base)


def test_static_friction_above_the_force_limit():
    base = SimulatedBase()
    result = quick_mass(base, "x", qm.QuickMassConfig(max_force=20.0))  # F_s = 26.87 N
    assert not result.ok and "force limit 20 reached before breakaway" in result.reason
    assert _stopped(base)


def test_force_limit_leaves_no_sine_amplitude():
    # Breakaway at ~27-30 N succeeds under a 40 N limit, but the sine plus the
    # feed-forward may use only 0.95 x 40 = 38 N: < 1 x static friction left.
    base = SimulatedBase()
    result = quick_mass(base, "x", qm.QuickMassConfig(max_force=40.0))
    assert not result.ok and result.reason.startswith("force limit: static friction")
    assert _stopped(base)


class BlockWhenSineStarts:
    """A base that hits a wall when the sine begins (after the 5 breakaway ramps)."""

    def __init__(self, base, axis):
        self.base, self.axis, self.i = base, axis, AXES.index(axis)
        self.dt = base.dt
        self.pushes, self.pushing = 0, False

    def read(self):
        return self.base.read()

    def write(self, force):
        on = force[self.i] != 0.0
        if on and not self.pushing:
            self.pushes += 1
            if self.pushes == 6:
                self.base.block(self.axis)
        self.pushing = on
        self.base.write(force)

    def enable(self):
        self.base.enable()

    def disable(self):
        self.base.disable()


def test_no_motion_measured():
    base = SimulatedBase(encoders=Encoders(noise_std=NOISE, seed=3))
    result = quick_mass(BlockWhenSineStarts(base, "x"), "x")
    assert not result.ok and result.code == Status.NO_MOTION
    assert result.reason.startswith("no motion measured at 4 Hz")
    assert result.static_friction > 26.87  # the ramps had worked
    assert _stopped(base)


def test_blocked_tracking_stops_with_a_reason():
    base = SimulatedBase()
    base.block("phi")
    result = measure_friction(base, "phi")
    assert not result.ok and result.reason.startswith("tracking lost in run 1")
    assert _stopped(base)
    with pytest.raises(IdentificationError, match="phi: tracking lost"):
        measure_friction(base, "phi", raise_on_failure=True)


def test_identify_nominal_raises_and_stops():
    base = SimulatedBase()
    base.block("phi")
    with pytest.raises(IdentificationError) as err:
        identify_nominal(base)
    assert err.value.axis == "phi" and "force limit" in err.value.reason
    assert _stopped(base)


class FailingBase(SimulatedBase):
    """Its encoder read fails after ``n`` periods (a lost connection)."""

    def __init__(self, n, **kw):
        super().__init__(**kw)
        self.n = n

    def read(self):
        t, p = super().read()
        if t >= self.n * self.dt:
            raise ConnectionError("encoder link lost")
        return t, p


def test_an_exception_in_the_base_still_stops_it():
    base = FailingBase(1500)  # during the scout ramp (about 30 N after 0.75 s)
    with pytest.raises(ConnectionError):
        quick_mass(base, "x")
    assert _stopped(base)


def test_identify_only_some_axes():
    base = SimulatedBase(encoders=Encoders(noise_std=NOISE, seed=2))
    ident = identify_nominal(base, axes=("x",))
    assert set(ident.quick) == {"x"}
    assert ident.nominal.y == TABLE_I.lower.y and ident.nominal.phi == TABLE_I.lower.phi
    with pytest.raises(ParameterError, match="theta"):
        identify_nominal(base, axes=("theta",))


def test_proportional_desired_keeps_the_thesis_gain():
    nominal = RobotParams(AxisParams(330.0, 1.0, 20.0), AxisParams(66.0, 1.0, 20.0),
                          AxisParams(6.69, 0.1, 4.0))
    desired = proportional_desired(nominal)
    # Table III/IV: 33 kg -> 18 kg, 0.669 -> 0.3 kg m^2
    assert desired.x.mass == pytest.approx(180.0, rel=1e-12)
    assert desired.phi.mass == pytest.approx(3.0, rel=1e-12)
    assert (desired.x.damping, desired.x.coulomb) == (TABLE_IV.x.damping, TABLE_IV.x.coulomb)


class _SpringSlider:
    """A base that is a spring (``stiffness`` N/m) in series with a slider that moves only above
    ``breakaway`` N (at (|F| - F_b) / ``damping`` m/s): a pre-sliding deflection, then a slide. Its
    encoder reads the x position to the default count (m); y and phi stay at zero."""

    dt = 1e-3

    def __init__(self, stiffness=1e5, breakaway=30.0, damping=20.0, count=4.6e-5):
        self.k, self.f_b, self.d, self.q = stiffness, breakaway, damping, count
        self.force, self.slide, self.t, self.on = 0.0, 0.0, 0.0, False

    def read(self):
        x = self.slide + self.force / self.k
        return self.t, np.array([self.q * np.floor(x / self.q + 0.5), 0.0, 0.0])

    def write(self, force):
        self.force = float(force[0]) if self.on else 0.0
        excess = abs(self.force) - self.f_b
        if excess > 0.0:
            self.slide += self.dt * np.sign(self.force) * excess / self.d
        self.t += self.dt

    def enable(self):
        self.on = True

    def disable(self):
        self.on = False


def test_a_held_deflection_is_no_breakaway():
    # the ramp's detection comes inside the spring's deflection; held there, the deflection does
    # not grow (no creep on a pure spring), so the ramp rises on (detecting again at twice the
    # deflection), and the breakaway it records is where the slider moves: 30 N, plus what the
    # ramp adds while the slip reaches a detection (measured 30.36, 30.08 and 30.10 N; 5 %
    # allowed). The procedure before the hold took a detection inside the deflection for the
    # breakaway: 16.1 N on every ramp (measured on that tree). (The sine passes that follow leave
    # this synthetic base's travel; only the ramps are judged.)
    result = quick_mass(_SpringSlider(), "x")
    assert result.breakaway and all(30.0 <= b <= 31.5 for b in result.breakaway), result.breakaway

"""Gravity compensation on a slope: the person feels the level, the base holds, the IMU is judged.

References are independent of the code under test: the floor's gravity from its geometry
(``M g sin(theta)`` along the descent), the felt dynamics of the same walk on the level
floor, and eq. (28)'s expectation with the residual a wrong nominal mass leaves,
``(M_r - M_n) g sin(theta)``, as a known extra push.
"""

import math

import numpy as np
import pytest

from ropod.analysis.felt import fit_felt_run
from ropod.control import CompliantController, ControllerConfig
from ropod.control.faults import Fault
from ropod.control.gravity import SlopeCompensation
from ropod.params import STANDARD_GRAVITY, TABLE_I, TABLE_III, ParameterError
from ropod.plant.floor import Floor
from ropod.plant.imu import Imu
from ropod.sim.base import LoadModel, loaded
from ropod.sim.incline import FAULTS, level_calibrated, simulate_on_floor
from ropod.sim.operator import Operator, piecewise

G = STANDARD_GRAVITY
DT = 1e-3
REAL = TABLE_I.value
RAMP = math.radians(4.8)  # 1:12, the steepest most building codes allow
STEEP = math.radians(6.0)
IMU = Imu(seed=3)  # the ICM-42688-P with its seeded turn-on offsets, noise and bias walk


def _calibrated() -> SlopeCompensation:
    """The level-floor calibration: one second of the part's readings at rest on the level."""
    return level_calibrated(IMU, DT)


def _drift(run) -> float:
    pose = run.response.world_pose
    return float(np.hypot(*(pose[-1, :2] - pose[0, :2])))


def test_without_compensation_gravity_is_a_push_and_the_base_runs_downhill():
    # the thesis's conclusion: the observer takes gravity for the person. On 6 deg the Table I
    # base feels M g sin = 37.4 N, above its 26.9 N friction: it slides even unaided, and the
    # controller, reading 37 N of push, helps it
    run = simulate_on_floor(REAL, Operator(), 3.0, Floor(STEEP, downhill=0.0), ControllerConfig(), imu=IMU)
    x = run.response.world_pose[:, 0]
    # unaided it would slide (37.4 - 26.87) / 36.5 = 0.29 m/s^2: 1.3 m in 3 s; aided, further
    assert x[-1] > 1.3 and abs(run.response.world_pose[-1, 1]) < 1e-3, run.response.world_pose[-1]


@pytest.mark.parametrize("downhill, heading", [(0.0, 0.0), (math.radians(135), 0.0),
                                               (math.radians(-60), math.radians(30)), (math.pi, -2.0)])
def test_the_base_holds_at_rest_on_6_deg_in_any_direction(downhill, heading):
    # gravity on 6 deg (37.4 N) is more than the base's friction (26.9 N): without compensation it
    # slides (above). Compensated with the Table III nominal mass, 33 kg of the real 36.5, what is
    # left is (36.5 - 33) g sin(6 deg) = 3.6 N, well inside the friction: the exact stick-slip plant
    # does not move at all but for the first period, before the first estimate is applied
    # (0.29 m/s^2 for 1 ms: 0.15 um); 1 mm leaves the margin of the estimate's noise. 4 s are 27
    # time constants of the estimate's filter: a drift would have shown
    config = ControllerConfig(slope=_calibrated())
    run = simulate_on_floor(REAL, Operator(), 4.0, Floor(STEEP, downhill=downhill), config, heading=heading,
                            imu=IMU)
    assert run.response.first_fault == Fault.NONE, run.response.reason
    assert _drift(run) < 1e-3, _drift(run)
    # what the motors hold: the nominal mass times gravity's in-plane part, within the estimate's
    # error (0.1 deg of slope: 33 g sin(0.1 deg) = 0.56 N)
    psi = downhill - heading
    expected = TABLE_III.x.mass * G * math.sin(STEEP) * np.array([math.cos(psi), math.sin(psi)])
    assert np.allclose(run.gravity_hat[-1, :2], expected, atol=0.56), (run.gravity_hat[-1], expected)
    assert abs(run.slope_estimate[-1] - STEEP) < math.radians(0.1)


def test_a_load_is_held_with_its_identified_mass():
    # 100 kg on the base (the load model of ropod.sim.base: friction and damping grow with the
    # normal force): gravity 140 N on 6 deg, the loaded friction 36.7 N per axis. The nominal
    # model is the quick ID's (the loaded masses); the residual is the estimate's error alone
    # (136.5 g sin(0.1 deg) = 2.3 N at most): held, the motors' wrench -G_hat within the wheels'
    # limits (the descent at 45 deg: 99 N on x and y)
    real, friction = loaded(REAL, load=LoadModel(100.0))
    config = ControllerConfig(nominal=real, slope=_calibrated())
    run = simulate_on_floor(real, Operator(), 4.0, Floor(STEEP, downhill=math.radians(45)), config,
                            friction=friction, imu=IMU)
    assert run.response.first_fault == Fault.NONE and _drift(run) < 1e-3, _drift(run)
    assert np.allclose(run.response.force[-1, :2], -run.gravity[-1, :2], atol=real.x.mass * G * math.radians(0.1))


def test_where_the_wheels_cannot_hold_the_base_brakes():
    # 250 kg on 6 deg: 294 N of gravity, more than the three wheels' 103 N give along a 45 deg
    # descent (the allocation scales the wrench to about 160 N); the unheld 130 N exceed the
    # nominal friction for hold_time (50 ms): the safe state, braked. Until the brake holds
    # (50 ms more) the base accelerates at most at (294 - 160 - 51) / 286.5 = 0.29 m/s^2 for
    # 0.1 s: 1.5 mm; the braked tyres (0.6 of the normal force, 1680 N) then hold it
    real, friction = loaded(REAL, load=LoadModel(250.0))
    config = ControllerConfig(nominal=real, slope=_calibrated())
    run = simulate_on_floor(real, Operator(), 3.0, Floor(STEEP, downhill=math.radians(45)), config,
                            friction=friction, imu=IMU)
    assert run.response.first_fault == Fault.SLOPE_TOO_STEEP and run.braked[-1]
    assert _drift(run) < 0.02 and run.rolled < 2e-3, (_drift(run), run.rolled)
    # asked for after the 50 periods of hold_time, holding 50 ms later: from about period 100 on
    braked_from = np.argmax(run.braked)
    assert 95 <= braked_from <= 105, braked_from


@pytest.mark.parametrize("kind", FAULTS)
def test_every_fault_on_a_slope_ends_braked(kind):
    # the safe state on a slope is braked, not free wheels: at rest on 6 deg, each fault from 0.5 s
    # on. The motors drop to zero at once; until the brake holds (engage_time 50 ms, plus up to
    # 20 periods for a frozen IMU to be noticed) the base slides at (37.4 - 26.9) / 36.5 =
    # 0.29 m/s^2: under 0.7 mm (the requirement: under 5 cm)
    config = ControllerConfig(slope=_calibrated())
    run = simulate_on_floor(REAL, Operator(), 1.5, Floor(STEEP, downhill=0.5), config, imu=IMU, fault=(kind, 0.5))
    assert run.response.first_fault != Fault.NONE and run.braked[-1], run.response.reason
    assert 0.0 < run.rolled < 7e-4, run.rolled
    expected = {"imu_nan": Fault.IMU_NONFINITE, "imu_frozen": Fault.IMU_FROZEN, "imu_saturated": Fault.IMU_SATURATED,
                "imu_lost": Fault.IMU_MISSING, "encoder_nan": Fault.POSITION_NONFINITE, "stale": Fault.STALE}
    assert run.response.first_fault == expected[kind]


def test_a_fault_on_the_level_leaves_the_wheels_free():
    # below brake_slope (1 deg) the thesis's safe state holds: zero force on free wheels, so a
    # person can push the base away
    config = ControllerConfig(slope=_calibrated())
    run = simulate_on_floor(REAL, Operator(), 1.0, Floor(math.radians(0.5)), config, imu=IMU, fault=("imu_nan", 0.5))
    assert run.response.first_fault == Fault.IMU_NONFINITE and not run.braked.any()


def _walk() -> tuple[Operator, list]:
    """A hand walking the base along x: 0.1 m/s, up to 0.7 m/s at 0.3 m/s^2, held, back down."""
    times = [0.0, 1.0, 3.0, 5.0, 7.0, 9.0]
    return Operator(target_velocity=piecewise("x", times, [0.0, 0.1, 0.1, 0.7, 0.7, 0.1])), times


def _felt(run, times, extra_push: float) -> np.ndarray:
    """Section VIII's least squares (M, D, F_c) of push + extra over the walk's settled samples."""
    r = run.response
    fit = fit_felt_run(r.timepts, r.velocity, r.push + [extra_push, 0.0, 0.0], "x", breaks=times)
    return np.array([fit.mass, fit.damping, fit.coulomb])


def test_pushed_up_and_down_a_ramp_the_base_feels_as_on_the_level():
    # the same walk on the level and down and up a 4.8 deg ramp (descent along +x, and the base
    # turned round); the thesis's controller without the safety features, so that the felt
    # dynamics are eq. (28)'s. On the ramp, the Table III nominal mass leaves
    # (M_r - M_n) g sin(theta) = 2.87 N of gravity unheld, which the person feels as a push
    # downhill: the fit counts it with the hand's. Mass and damping then agree with the level's
    # within 1 % (the estimate's noise is white and filtered; its 0.1 deg bias is a constant force,
    # which only the Coulomb term takes, within 33 g sin(0.1 deg) = 0.56 N)
    hand, times = _walk()
    config = ControllerConfig(slope=_calibrated()).without_safety()
    level = _felt(simulate_on_floor(REAL, hand, 9.0, Floor(), config, imu=IMU), times, 0.0)
    # eq. (28): M_e = M_d + M_r - M_n = 21.5 kg, D_e = 1.5 + 0.472 = 1.97 N s/m; the discrete
    # observer and the fit's skipped settling leave about 1 % on the mass
    assert level[0] == pytest.approx(18.0 + REAL.x.mass - TABLE_III.x.mass, rel=0.02)
    assert level[1] == pytest.approx(1.5 + REAL.x.damping - TABLE_III.x.damping, rel=0.02)
    residual = (REAL.x.mass - TABLE_III.x.mass) * G * math.sin(RAMP)
    for heading, along in ((0.0, 1.0), (math.pi, -1.0)):  # pushed downhill, pushed uphill
        run = simulate_on_floor(REAL, hand, 9.0, Floor(RAMP, downhill=0.0), config, heading=heading, imu=IMU)
        felt = _felt(run, times, along * residual)
        assert felt[:2] == pytest.approx(level[:2], rel=0.01), (heading, felt, level)
        assert felt[2] == pytest.approx(level[2], abs=0.56), (heading, felt, level)


def test_a_wrong_nominal_mass_is_felt_as_a_steady_push_of_its_error():
    # +-20 % on the nominal mass: the motors hold 0.8 or 1.2 of the gravity; the rest, 0.2 M_r g
    # sin(theta) = 6.0 N along the descent, is felt as a push of that size, no more: counted as
    # one, the walk on the ramp gives eq. (28)'s felt dynamics of that controller, as on the level
    # (within 2 %, the level walk's own agreement with eq. 28 in the test above)
    hand, times = _walk()
    for scale in (0.8, 1.2):
        x = TABLE_III.x.__class__(scale * REAL.x.mass, TABLE_III.x.damping, TABLE_III.x.coulomb)
        config = ControllerConfig(nominal=TABLE_III.__class__(x=x, y=TABLE_III.y, phi=TABLE_III.phi),
                                  slope=_calibrated()).without_safety()
        run = simulate_on_floor(REAL, hand, 9.0, Floor(RAMP), config, imu=IMU)
        error = (1.0 - scale) * REAL.x.mass * G * math.sin(RAMP)
        felt = _felt(run, times, error)
        expected = (18.0 + (1.0 - scale) * REAL.x.mass, 1.5 + REAL.x.damping - TABLE_III.x.damping)
        assert felt[:2] == pytest.approx(expected, rel=0.02), (scale, felt, expected)
        assert felt[2] == pytest.approx(5.0 + REAL.x.coulomb - TABLE_III.x.coulomb, abs=0.56), (scale, felt)
        # no runaway: the hand walks the base no faster than its 0.7 m/s (within its tracking)
        assert run.response.velocity[:, 0].max() < 0.75


def _controller(**settings) -> CompliantController:
    controller = CompliantController(ControllerConfig(slope=SlopeCompensation(**settings)))
    controller.activate()
    return controller


def _imu_reading(k: int) -> np.ndarray:
    # a live part at rest on the level: a few counts of noise on every channel
    rng = np.random.default_rng(k)
    return np.array([0.0, 0.0, G, 0.0]) + 0.02 * rng.standard_normal(4)


@pytest.mark.parametrize("bad, fault", [
    (np.array([np.nan, 0.0, G, 0.0]), Fault.IMU_NONFINITE),
    (np.array([0.0, 4.0 * G, G, 0.0]), Fault.IMU_SATURATED),      # at the +-4 g full scale
    (np.array([0.0, 0.0, G, math.radians(250.0)]), Fault.IMU_SATURATED),
    (None, Fault.IMU_MISSING),
])
def test_a_bad_or_missing_imu_reading_enters_the_safe_state_with_its_reason(bad, fault):
    controller = _controller()
    for k in range(50):
        out = controller.update(k * DT, np.zeros(3), imu=_imu_reading(k))
    assert controller.fault == Fault.NONE
    out = controller.update(50 * DT, np.zeros(3), imu=bad)
    assert controller.fault == fault and controller.reason == fault.reason and not out.any()
    # latched: a good reading does not leave it
    controller.update(51 * DT, np.zeros(3), imu=_imu_reading(51))
    assert controller.fault == fault


def test_a_frozen_imu_enters_the_safe_state_after_its_periods():
    controller = _controller(frozen_periods=20)
    frozen = _imu_reading(0)
    for k in range(19):  # 19 identical samples: not yet
        controller.update(k * DT, np.zeros(3), imu=frozen)
    assert controller.fault == Fault.NONE
    controller.update(19 * DT, np.zeros(3), imu=frozen)
    assert controller.fault == Fault.IMU_FROZEN
    # a live part never trips it: 2000 periods of noise
    live = _controller()
    for k in range(2000):
        live.update(k * DT, np.zeros(3), imu=_imu_reading(k))
    assert live.fault == Fault.NONE


def test_bad_settings_and_a_live_change_are_refused():
    with pytest.raises(ParameterError, match="accel_offset"):
        SlopeCompensation(accel_offset=(0.0, 0.0))
    with pytest.raises(ParameterError, match="frozen_periods"):
        SlopeCompensation(frozen_periods=1)
    with pytest.raises(ParameterError, match="tau"):
        SlopeCompensation(tau=0.0)
    with pytest.raises(ParameterError, match="slope"):
        ControllerConfig(slope="on")
    controller = _controller()
    with pytest.raises(ParameterError, match="slope"):
        controller.set_config(ControllerConfig())
    # the compiled closed loop has no floor and no IMU: refused, not silently uncompensated
    from ropod.sim.closed_loop import simulate
    with pytest.raises(ParameterError, match="config.slope.*simulate_on_floor"):
        simulate(REAL, Operator(), 1.0, ControllerConfig(slope=SlopeCompensation()))
    controller.update(0.0, np.zeros(3), imu=np.zeros(3))  # three numbers, not four
    assert controller.fault == Fault.INPUT_SHAPE


# --- through the runtime: the omni-wheel base with its IMU and brake behind the drive protocol ---

def _runtime(floor, imu_fails_at=None, duration=2.0, config=None, faults=()):
    """The Runner on a simulated omni base (Table I fitted, even wheels) standing on ``floor``;
    ``faults``: :class:`ropod.sim.faults.Fault` injections on its wheel samples."""
    from ropod.analysis.coupling import coupled_base
    from ropod.plant.brake import Brake
    from ropod.runtime.runner import Runner, VirtualClock
    from ropod.sim.faults import FaultyBase
    from ropod.sim.wheel_base import SimulatedWheelBase

    base = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), floor=floor, imu=IMU, brake=Brake())
    if imu_fails_at is not None:  # the IMU stops answering from this period on
        reads = {"n": 0}
        live = base.read_imu

        def failing():
            reads["n"] += 1
            if reads["n"] > imu_fails_at:
                raise OSError("IMU bus timeout")
            return live()
        base.read_imu = failing
    controller = CompliantController(config or ControllerConfig(slope=_calibrated()))
    start = base.truth.world_pose
    result = Runner(FaultyBase(base, faults) if faults else base, controller, clock=VirtualClock()).run(duration)
    return base, controller, result, float(np.hypot(*(base.truth.world_pose[:2] - start[:2])))


def test_the_runtime_holds_the_omni_base_on_6_deg_and_brakes_it_at_the_end():
    # the omni base (wheel friction fitted to Table I) on 6 deg feels 37.4 N of gravity, more than its
    # friction: unheld, it rolls (the passive omni base of tests/test_floor.py). The runner feeds the
    # base's IMU to the controller every period; the motors hold the nominal share, the rest (3.6 N)
    # the friction: at rest. When the run ends the drives go off and the brake holds first
    base, controller, result, drift = _runtime(Floor(STEEP, downhill=math.radians(30)))
    assert result.first_fault == Fault.NONE and drift < 1e-3, (result.reason, drift)
    assert base.brake_requested and not base.braked  # asked for before the drives were switched off


def test_the_imu_lost_in_the_runtime_ends_braked_within_millimetres():
    # the IMU stops answering after 1 s: the controller's safe state, the brake asked for at once and
    # holding 50 ms later; meanwhile the base slides at most (37.4 - 26.9) / 36.5 m/s^2: 0.4 mm
    base, controller, result, drift = _runtime(Floor(STEEP), imu_fails_at=1000)
    assert result.first_fault == Fault.IMU_MISSING and base.braked and controller.brake
    assert drift < 1e-3, drift


@pytest.mark.parametrize("kind, code", [("nan", Fault.POSITION_NONFINITE), ("duplicate", Fault.STALE),
                                         ("drop", Fault.BASE)], ids=["encoder_nan", "stale", "drives_lost"])
def test_every_runtime_fault_on_a_slope_ends_braked(kind, code):
    # at rest on 6 deg through the runtime, a wheel sample goes bad for good after 1 s: NaN, the same
    # sample again (stale), none at all (the drives lost: the run ends at the trip). The brake is
    # asked for at the trip, on its own line; the world goes on for 0.3 s after the run. Until the
    # trip (at once for NaN; a stale or lost sample after the drive timeout, 20 ms, with the last
    # command held) the base stays put; from the trip the motors give nothing until the brake holds
    # 50 ms later, so the base slides at (37.4 - 26.9) / 36.5 = 0.29 m/s^2 for 50 ms plus a period or
    # two of the brake's engagement: under 0.7 mm (measured 0.52 mm in each case; the requirement:
    # under 5 cm before the brake holds)
    from ropod.sim.faults import Fault as Injected

    wheel = 1 if kind == "nan" else 0
    base, controller, result, _ = _runtime(Floor(STEEP, downhill=math.radians(30)),
                                           faults=[Injected(kind, 1000, None, wheel=wheel)])
    for _ in range(300):  # the drives off, the world going on
        base.write(np.zeros(3))
    at_fault = result.record.truth_world_pose[999]  # the base's pose at the last good sample
    rolled = float(np.hypot(*(base.truth.world_pose[:2] - at_fault[:2])))
    assert result.first_fault == code and controller.brake, result.reason
    assert base.braked and rolled < 7e-4, rolled


def test_a_base_without_an_imu_refuses_slope_compensation_by_name():
    from ropod.analysis.coupling import coupled_base
    from ropod.runtime.runner import Runner
    from ropod.sim.wheel_base import SimulatedWheelBase

    with pytest.raises(ParameterError, match="slope.*read_imu"):
        Runner(SimulatedWheelBase(coupled_base()), CompliantController(ControllerConfig(slope=_calibrated())))


def test_the_runner_says_at_configure_what_it_does_about_a_slope():
    # a base without an IMU still runs, with the compensation off, and says so; with an IMU and no
    # brake it says the safe state on a slope is free wheels
    from ropod.analysis.coupling import coupled_base
    from ropod.plant.brake import Brake
    from ropod.runtime.runner import Runner, VirtualClock
    from ropod.sim.wheel_base import SimulatedWheelBase

    plain = Runner(SimulatedWheelBase(coupled_base()), CompliantController(ControllerConfig()), clock=VirtualClock())
    assert plain.slope.startswith("off (this base has no IMU") and "free wheels" in plain.slope
    assert plain.run(0.01).summary()["slope_compensation"] == plain.slope
    no_brake = Runner(SimulatedWheelBase(coupled_base(), imu=IMU), CompliantController(ControllerConfig(slope=_calibrated())))
    assert no_brake.slope.startswith("on") and "no brake" in no_brake.slope
    full = Runner(SimulatedWheelBase(coupled_base(), imu=IMU, brake=Brake()),
                  CompliantController(ControllerConfig(slope=_calibrated())))
    assert full.slope.endswith("the safe state is braked")


# --- identification: only on the level --------------------------------------------------

def _sloped_base(slope, counts=0.5):
    """The Table I base (decoupled, ``counts`` of encoder noise) with the IMU, on ``slope`` (rad)."""
    from ropod.plant.sensors import DEFAULT_RESOLUTION, Encoders
    from ropod.sim.base import SimulatedBase

    noise = tuple(counts * np.array(DEFAULT_RESOLUTION))
    return SimulatedBase(REAL, encoders=Encoders(noise_std=noise, seed=5), floor=Floor(slope, downhill=0.7), imu=IMU)


@pytest.mark.parametrize("procedure", ["quick_mass", "friction", "wheels"])
def test_identification_refuses_off_the_level_naming_the_slope(procedure):
    # on 3 deg gravity pushes the 36.5 kg base with 18.7 N (70 % of its 26.9 N x Coulomb friction): the
    # procedures would fit it as friction. The level check reads the IMU at rest first and refuses
    # before anything moves, with the slope it measured (the estimate's accuracy after the level
    # calibration is 0.5 deg, so the printed figure is within 0.5 deg of the 3.00 deg floor)
    from ropod.identify.common import IdentificationError, Status
    from ropod.identify.friction import measure_friction
    from ropod.identify.quick_mass import quick_mass
    from ropod.identify.wheels import identify_wheels_on

    if procedure == "wheels":
        from ropod.analysis.coupling import coupled_base
        from ropod.sim.wheel_base import SimulatedWheelBase
        base = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), floor=Floor(math.radians(3.0)), imu=IMU)
        run = lambda: identify_wheels_on(base, level=_calibrated())  # noqa: E731
    else:
        base = _sloped_base(math.radians(3.0), counts=0.0)  # ideal counts: a move shows as a count
        run = {"quick_mass": lambda: quick_mass(base, "x", level=_calibrated()),
               "friction": lambda: measure_friction(base, "x", level=_calibrated())}[procedure]
    before = base.read()[1]
    with pytest.raises(IdentificationError, match=r"not level: the IMU measures a slope of (2\.[5-9]|3\.[0-4])\d deg") as err:
        run()
    assert err.value.code == Status.NOT_LEVEL and not base.enabled
    assert np.array_equal(base.read()[1], before)  # 18.7 N < the 25.7 N it sticks at: nothing moved


def test_below_the_level_tolerance_quick_mass_is_unchanged_within_its_bound():
    # 0.3 deg (inside the 0.5 deg tolerance) adds a constant 1.85 N along the descent; the quick
    # procedure's Hann-windowed DFT at the excitation frequency does not see a constant force, so its
    # estimate stays the level's and below the true mass (its guarantee) within its own 15 % band
    from ropod.identify.quick_mass import quick_mass

    level = quick_mass(_sloped_base(0.0), "x", level=_calibrated())
    tilted = quick_mass(_sloped_base(math.radians(0.3)), "x", level=_calibrated())
    assert level.ok and tilted.ok, (level.reason, tilted.reason)
    true_mass = REAL.x.mass
    assert 0.85 * true_mass <= tilted.mass <= true_mass
    assert abs(tilted.mass - level.mass) <= 0.02 * true_mass, (tilted.mass, level.mass)

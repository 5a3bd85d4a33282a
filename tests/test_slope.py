"""The IMU model and the slope estimate: gravity told apart from the base's own acceleration.

References are built independently of the code under test: the floor's gravity
from its geometry, the sensor statistics from the noise model's definitions, the
estimate's settling time from the Erlang-3 step response (scipy's regularised
incomplete gamma function), the motion from closed-form trajectories.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import gammainc

from ropod.control.slope import DEFAULT_TIME_CONSTANT, SlopeEstimator, level_calibration
from ropod.params import STANDARD_GRAVITY, ParameterError
from ropod.plant.imu import ICM_42688_P, Imu, ImuSpec, floor_gravity, specific_force
from ropod.plant.sensors import DEFAULT_RESOLUTION

DT = 1e-3
G = STANDARD_GRAVITY
RAMP = math.radians(4.8)  # a 1:12 ramp, the steepest most building codes allow
# an IMU without errors: no noise or offsets, 32-bit words (one count 1.8e-8 m/s^2)
IDEAL_IMU = ImuSpec(accel_noise_density=0.0, accel_bias_std=0.0, accel_bias_walk=0.0, accel_range=4 * G,
                    gyro_noise_density=0.0, gyro_bias_std=0.0, gyro_bias_walk=0.0, gyro_range=4.0, bits=32)


def test_floor_gravity_closed_forms():
    assert np.allclose(floor_gravity(0.0, 1.0, 2.0), [0.0, 0.0, -G], atol=1e-12)
    # a wall-steep floor whose descent is straight ahead: all of g along +x
    assert np.allclose(floor_gravity(math.pi / 2, 0.3, 0.3), [G, 0.0, 0.0], atol=1e-12)
    # the base facing 90 deg left of the descent: the descent is on its right, body -y
    assert np.allclose(floor_gravity(math.pi / 2, 0.0, math.pi / 2), [0.0, -G, 0.0], atol=1e-12)
    slopes = np.linspace(0, 0.5, 7)
    assert np.allclose(np.linalg.norm(floor_gravity(slopes, 0.7, -1.2), axis=-1), G, rtol=1e-14)


def _motion(n, turning=0.3):
    """A closed-form drive: body velocity, its derivative, the body positions the encoders integrate.

    vx = 0.5 sin(2 t) m/s (peak acceleration 1 m/s^2), vy = 0.3 sin(3 t), yaw rate ``turning``
    (rad/s) from t = 1 s (the first second at rest). Body positions are the exact integrals.
    """
    t = np.arange(n) * DT
    tm = np.maximum(t - 1.0, 0.0)
    moving = t >= 1.0
    v = np.stack([0.5 * np.sin(2 * tm), 0.3 * np.sin(3 * tm), np.where(moving, turning, 0.0)], axis=-1)
    a = np.stack([np.cos(2 * tm) * moving, 0.9 * np.cos(3 * tm) * moving, np.zeros(n)], axis=-1)
    x = np.stack([0.25 * (1 - np.cos(2 * tm)), 0.1 * (1 - np.cos(3 * tm)), turning * tm], axis=-1)
    return t, v, a, x


def test_static_slope_and_direction_exactly_with_ideal_sensors():
    # at rest, ideal sensors: after 20 time constants Q_s has settled to 1e-6 of the step
    downhill, heading = math.radians(30), 0.0
    n = 1000
    gravity = floor_gravity(RAMP, downhill, heading) * np.ones((n, 1))
    accel, gyro = Imu(IDEAL_IMU).sample(-gravity, np.zeros((n, 3)), DT)
    out = SlopeEstimator().run(np.zeros((n, 3)), accel, gyro[:, 2], DT)
    assert out[-1, 3] == pytest.approx(RAMP, abs=1e-7)
    assert out[-1, 4] == pytest.approx(downhill - heading, abs=1e-7)
    assert np.allclose(out[-1, :3], gravity[-1], atol=1e-6)


def test_a_ramp_entered_at_once_is_read_when_the_erlang_step_says():
    # floor steps from level to 4.8 deg at sample 0+ (filters start level); the estimate's planar
    # and normal gravity follow C(t) = P(3, t/tau), the Erlang-3 step response, so the angle is
    # atan2(C g sin(th), g (1 - C) + C g cos(th)); it is within 0.5 deg of the ramp at t*:
    tau = DEFAULT_TIME_CONSTANT

    def angle(time):
        c = gammainc(3, time / tau)
        return math.atan2(c * math.sin(RAMP), (1 - c) + c * math.cos(RAMP))

    t_star = brentq(lambda time: angle(time) - (RAMP - math.radians(0.5)), 1e-4, 1.0)
    assert t_star < 0.5  # the requirement: a ramp is read within 0.5 s
    n = 1000
    gravity = np.vstack([floor_gravity(0.0, 0.0, 0.0)[None], floor_gravity(RAMP, 0.0, 0.0) * np.ones((n - 1, 1))])
    accel, gyro = Imu(IDEAL_IMU).sample(-gravity, np.zeros((n, 3)), DT)
    out = SlopeEstimator(tau).run(np.zeros((n, 3)), accel, gyro[:, 2], DT)
    reached = np.argmax(out[:, 3] >= RAMP - math.radians(0.5)) * DT
    # the stages are exact for a held input (a = exp(-dt/tau)); sampling moves the crossing by
    # at most a period or two (the first stage sees the step one sample late)
    assert reached == pytest.approx(t_star, abs=2.5 * DT)


@pytest.mark.parametrize("slope, downhill", [(0.0, 0.0), (RAMP, 0.0), (RAMP, 2.2), (math.radians(6), -1.0)])
def test_slope_within_half_a_degree_while_the_base_accelerates_and_turns(slope, downhill):
    # the real part (ICM-42688-P, seeded offsets and noise) and quantised encoders; the first 2 s
    # at rest on the level calibrate the offsets; then the floor is the one given (from 2 s on the
    # base drives with up to 1 m/s^2 and 0.3 rad/s; motion starts at 1 s, during the calibration,
    # so the calibration must be done at rest: the first second only).
    n = 12000
    t, v, a, x = _motion(n)
    slope_t = np.where(t >= 2.0, slope, 0.0)
    gravity = floor_gravity(slope_t, downhill, x[:, 2])
    accel, gyro = Imu(ICM_42688_P, seed=7).sample(specific_force(v, a, gravity), v * [0, 0, 1], DT)
    res = np.array(DEFAULT_RESOLUTION)
    positions = res * np.floor(x / res + 0.5)
    offsets = level_calibration(accel[:1000], gyro[:1000])
    out = SlopeEstimator(accel_offset=offsets[0], gyro_offset=offsets[1]).run(positions, accel, gyro[:, 2], DT)
    after = t >= 2.5  # 0.5 s after the floor changed
    error = np.abs(out[after, 3] - slope)
    assert error.max() < math.radians(0.5), math.degrees(error.max())
    # what the accelerometer alone would call the slope (its tilt): the base's own acceleration
    # reads as degrees of slope, which is why the encoders' acceleration is subtracted
    tilt = np.arctan2(np.hypot(accel[:, 0] - offsets[0][0], accel[:, 1] - offsets[0][1]), accel[:, 2])
    assert np.abs(tilt[after] - slope).max() > math.radians(3)
    if slope > 0:  # the descent's direction in the body frame, wrapped
        wrap = np.angle(np.exp(1j * (out[after, 4] - (downhill - x[after, 2]))))
        assert np.abs(wrap).max() < math.radians(10)


def test_imu_white_noise_is_the_density_over_root_dt():
    # sigma_d = N / sqrt(dt); n = 200000 samples estimate a std to 1/sqrt(2n) = 0.16 % (1 sigma);
    # one 16-bit count adds lsb^2/12, 3e-4 of the variance: 1 % is 6 sigma plus that
    spec = ImuSpec(accel_noise_density=ICM_42688_P.accel_noise_density, accel_bias_std=0.0,
                   accel_bias_walk=0.0, accel_range=4 * G, gyro_noise_density=ICM_42688_P.gyro_noise_density,
                   gyro_bias_std=0.0, gyro_bias_walk=0.0, gyro_range=ICM_42688_P.gyro_range)
    n = 200_000
    accel, gyro = Imu(spec, seed=3).sample(np.zeros((n, 3)) + [0, 0, G], np.zeros((n, 3)), DT)
    assert np.std(accel, axis=0) == pytest.approx(70e-6 * G / math.sqrt(DT), rel=0.01)
    assert np.std(gyro, axis=0) == pytest.approx(math.radians(0.0028) / math.sqrt(DT), rel=0.01)


def test_imu_bias_walk_and_turn_on_offset():
    # the walk's increments have std B sqrt(dt) (no white noise here): 1e5 increments, 1 % is
    # 4.5 sigma; quantisation adds 2 lsb^2/12 to their variance, 2e-4 of it
    walk = 1.0  # m/s^2/sqrt(s), large so that one count is small beside an increment
    spec = ImuSpec(accel_noise_density=0.0, accel_bias_std=0.0, accel_bias_walk=walk, accel_range=16 * G,
                   gyro_noise_density=0.0, gyro_bias_std=0.0, gyro_bias_walk=0.0, gyro_range=4.0)
    n = 100_000
    accel, _ = Imu(spec, seed=5).sample(np.zeros((n, 3)), np.zeros((n, 3)), DT)
    assert np.std(np.diff(accel, axis=0), axis=0) == pytest.approx(walk * math.sqrt(DT), rel=0.01)
    # turn-on offset: one draw per run; 2000 seeded runs x 3 axes estimate its std to 1.3 %; 6 %
    # (the first sample's bias: the offset plus one step of the walk, 1e-4 sqrt(dt) = 3e-6 m/s^2)
    firsts = np.array([Imu(ICM_42688_P, seed).errors(1, DT)[0][0] for seed in range(2000)])
    assert np.std(firsts) == pytest.approx(20e-3 * G, rel=0.06)


def test_imu_saturates_at_full_scale():
    f = np.array([[10 * G, -10 * G, G]])
    accel, gyro = Imu(IDEAL_IMU).sample(f, np.array([[0.0, 0.0, 9.0]]), DT)
    assert accel[0].tolist() == pytest.approx([4 * G, -4 * G, G])
    assert gyro[0, 2] == pytest.approx(4.0)


@pytest.mark.parametrize("kwargs, field", [
    (dict(accel_noise_density=-1.0), "accel_noise_density"),
    (dict(gyro_bias_walk=float("nan")), "gyro_bias_walk"),
    (dict(accel_range=9.0), "accel_range"),
    (dict(bits=True), "bits"),
])
def test_imu_spec_refuses_bad_figures(kwargs, field):
    base = dict(accel_noise_density=0.0, accel_bias_std=0.0, accel_bias_walk=0.0, accel_range=4 * G,
                gyro_noise_density=0.0, gyro_bias_std=0.0, gyro_bias_walk=0.0, gyro_range=4.0)
    with pytest.raises(ParameterError) as err:
        ImuSpec(**{**base, **kwargs})
    assert err.value.field == field


def test_bad_inputs_are_named():
    with pytest.raises(ParameterError, match="specific_force"):
        Imu().sample(np.zeros((4, 2)), np.zeros((4, 2)), DT)
    with pytest.raises(ParameterError, match="must be finite"):
        Imu().sample(np.full((4, 3), np.nan), np.zeros((4, 3)), DT)
    with pytest.raises(ParameterError, match="tau"):
        SlopeEstimator(tau=0.0)
    with pytest.raises(ParameterError, match="accel_offset"):
        SlopeEstimator(accel_offset=(0.0, 1.0))
    with pytest.raises(ParameterError, match="positions"):
        SlopeEstimator().run(np.zeros((5, 3)), np.zeros((4, 3)), np.zeros(4), DT)
    # a calibration on readings that are not at rest on the level (the base tilted by 20 deg is
    # still |f| = g: only the norm can be checked, so a base being accelerated hard is what fails)
    with pytest.raises(ParameterError, match="within 5 %"):
        level_calibration(np.tile([5.0, 0.0, G], (200, 1)), np.zeros((200, 3)))
    with pytest.raises(ParameterError, match="n >= 100"):
        level_calibration(np.zeros((10, 3)), np.zeros((10, 3)))

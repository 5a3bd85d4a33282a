"""SimulatedBase: the decoupled plant behind the hardware protocol, loads and walls."""

import math

import numpy as np
import pytest
from conftest import DT

from ropod.interface import Base
from ropod.params import AXES, TABLE_I, AxisParams, ParameterError
from ropod.plant.decoupled import DecoupledPlant, FrictionCurve
from ropod.plant.sensors import DEFAULT_RESOLUTION, Encoders, quantise
from ropod.sim.base import (
    BLOCK_NEGATIVE,
    BLOCK_POSITIVE,
    MAX_BODY_FORCE,
    LoadModel,
    SimulatedBase,
    loaded,
)

REAL = TABLE_I.value
NOISY = Encoders(noise_std=tuple(0.5 * np.array(DEFAULT_RESOLUTION)), seed=11)


def push(base, force, n):
    """Write ``force`` for ``n`` periods; return the encoder readings (n + 1, 3) and times."""
    readings, times = [], []
    for _ in range(n):
        t, p = base.read()
        readings.append(p)
        times.append(t)
        base.write(np.asarray(force, dtype=float))
    t, p = base.read()
    readings.append(p)
    times.append(t)
    return np.array(readings), np.array(times)


def test_implements_the_protocol():
    base = SimulatedBase()
    assert isinstance(base, Base)
    assert base.dt == DT


def test_equals_plant_seen_through_the_encoders():
    # The base is exactly DecoupledPlant + Encoders: same force sequence, same
    # readings bit for bit, including the seeded noise (drawn in blocks of 4096
    # periods: 5000 periods cross a block boundary).
    n = 5000
    forces = np.zeros((n, 3))
    forces[:, 0] = 40.0 * np.sin(np.arange(n) * 0.004)
    forces[:, 2] = 6.0
    base = SimulatedBase(encoders=NOISY)
    base.enable()
    plant = DecoupledPlant(REAL, dt=DT)
    noise = NOISY.noise(n + 1)
    res = NOISY.resolution_array()
    for k in range(n):
        t, p = base.read()
        expected = [quantise(plant.position[i] + noise[k, i], res[i]) for i in range(3)]
        assert t == k * DT
        assert np.array_equal(p, expected)
        base.write(forces[k])
        plant.step(forces[k])


def test_read_is_one_sample_per_period():
    base = SimulatedBase(encoders=NOISY)
    base.enable()
    t0, p0 = base.read()
    t1, p1 = base.read()  # no write in between: the same sample
    assert t0 == t1 and np.array_equal(p0, p1)
    base.write(np.zeros(3))
    t2, _ = base.read()
    assert t2 == pytest.approx(DT, abs=1e-15)
    p1[0] = 99.0  # readings are copies
    assert base.read()[1][0] != 99.0


def test_readings_are_on_the_encoder_grid():
    base = SimulatedBase()
    base.enable()
    readings, _ = push(base, (60.0, 60.0, 8.0), 500)
    for i, r in enumerate(DEFAULT_RESOLUTION):
        counts = readings[:, i] / r
        assert np.allclose(counts, np.round(counts), atol=1e-6)
    assert readings[-1, 0] > 1e-3  # it moved (60 N > 26.9 N static friction)


def test_disabled_base_applies_no_force():
    # A base starts disabled: writes are ignored (zero force), time still runs.
    base = SimulatedBase()
    readings, times = push(base, (200.0, 200.0, 40.0), 200)
    assert np.all(readings == 0.0)
    assert times[-1] == pytest.approx(200 * DT)
    base.enable()
    push(base, (200.0, 0.0, 0.0), 10)
    assert np.any(base.applied_force != 0.0)
    base.disable()
    assert np.all(base.applied_force == 0.0)


def test_force_is_clipped_to_the_actuator_limits():
    base = SimulatedBase()
    base.enable()
    base.read()
    base.write(np.array([1e4, -1e4, 1e3]))
    # Section VII-B: 103 N per wheel, three wheels (and 0.2 m lever on phi)
    assert np.array_equal(base.applied_force, [309.0, -309.0, 3 * 103.0 * 0.2])
    assert MAX_BODY_FORCE[2] == pytest.approx(61.8, abs=1e-12)


@pytest.mark.parametrize("bad", [[np.nan, 0, 0], [0, np.inf, 0], [1.0, 2.0]])
def test_bad_force_is_rejected(bad):
    base = SimulatedBase()
    base.enable()
    with pytest.raises(ParameterError, match="force"):
        base.write(bad)


def test_wall_blocks_both_directions():
    base = SimulatedBase()
    base.enable()
    push(base, (60.0, 0.0, 0.0), 300)
    base.block("x")
    x_wall = base.read()[1][0]
    readings, _ = push(base, (300.0, 0.0, 0.0), 500)
    assert np.all(readings[:, 0] == x_wall)
    readings, _ = push(base, (-300.0, 0.0, 0.0), 500)
    assert np.all(readings[:, 0] == x_wall)
    base.unblock("x")
    readings, _ = push(base, (-300.0, 0.0, 0.0), 100)
    assert readings[-1, 0] < x_wall


@pytest.mark.parametrize("direction, sign", [(BLOCK_POSITIVE, 1.0), (BLOCK_NEGATIVE, -1.0)])
def test_wall_on_one_side(direction, sign):
    base = SimulatedBase()
    base.enable()
    base.block("y", direction)
    readings, _ = push(base, (0.0, sign * 100.0, 0.0), 500)
    assert np.all(readings[:, 1] == 0.0)  # pushed into the wall: no motion
    readings, _ = push(base, (0.0, -sign * 100.0, 0.0), 500)
    assert sign * readings[-1, 1] < -1e-3  # away from the wall: free


def test_wall_parameters_checked():
    base = SimulatedBase()
    with pytest.raises(ParameterError, match="axis"):
        base.block("theta")
    with pytest.raises(ParameterError, match="direction"):
        base.block("x", 3)


def test_protocol_reveals_no_parameters():
    # Only dt, read, write, enable, disable are the protocol; read returns a time
    # and three encoder positions, write returns nothing. The simulator's extra
    # controls (walls, applied force) do not carry mass, damping or friction.
    base = SimulatedBase(load=LoadModel(mass=123.0))
    public = {n for n in dir(base) if not n.startswith("_")}
    assert public == {"dt", "read", "write", "enable", "disable", "enabled", "applied_force",
                      "block", "unblock"}
    t, p = base.read()
    assert isinstance(t, float) and p.shape == (3,)
    assert base.write(np.zeros(3)) is None


def test_load_grows_mass_friction_and_damping_with_normal_force():
    # LoadModel: linear in the added normal force N = m g.
    load = LoadModel(mass=100.0, radius_of_gyration=0.3, rolling_resistance=0.01,
                     damping_per_newton=0.002, static_ratio=1.2, lever=0.2, gravity=9.81)
    friction = {"x": FrictionCurve(static=30.0, stribeck_velocity=0.01)}
    real, curves = loaded(REAL, friction, load)
    n = 100.0 * 9.81
    # hand-computed: dM = 100 kg, dF_c = 0.01 N, dD = 0.002 N; phi: m r^2, lever, lever^2
    assert real.x == AxisParams(36.5 + 100.0, 1.852 + 0.002 * n, 26.87 + 0.01 * n)
    assert real.phi.mass == pytest.approx(0.73 + 100.0 * 0.09, rel=1e-15)
    assert real.phi.coulomb == pytest.approx(4.686 + 0.01 * n * 0.2, rel=1e-15)
    assert real.phi.damping == pytest.approx(0.119 + 0.002 * n * 0.04, rel=1e-15)
    assert curves["x"].static == pytest.approx(30.0 + 1.2 * 0.01 * n, rel=1e-15)
    assert curves["x"].stribeck_velocity == 0.01
    assert curves["y"].static == pytest.approx(26.167 + 1.2 * 0.01 * n, rel=1e-15)


def test_no_load_is_the_base_itself():
    real, curves = loaded(REAL)
    assert real == REAL
    assert all(curves[a].static == REAL.axis(a).coulomb for a in AXES)


def test_load_makes_the_base_heavier_through_the_protocol():
    # Same 200 N for 0.5 s: from rest the distance ratio is the ratio of net
    # accelerations (F - F_c)/M (damping changes it by < 1 % here).
    light, heavy = SimulatedBase(), SimulatedBase(load=LoadModel(mass=200.0))
    for b in (light, heavy):
        b.enable()
    d_light = push(light, (200.0, 0, 0), 500)[0][-1, 0]
    d_heavy = push(heavy, (200.0, 0, 0), 500)[0][-1, 0]
    real, _ = loaded(REAL, load=LoadModel(mass=200.0))
    expected = ((200.0 - real.x.coulomb) / real.x.mass) / ((200.0 - 26.87) / 36.5)
    assert d_heavy / d_light == pytest.approx(expected, rel=0.02)


@pytest.mark.parametrize("field, value, rule", [
    ("mass", -1.0, ">= 0"), ("static_ratio", 0.9, ">= 1"), ("lever", 0.0, "> 0"),
    ("rolling_resistance", math.nan, "finite")])
def test_load_model_validated(field, value, rule):
    with pytest.raises(ParameterError, match=field) as err:
        LoadModel(**{field: value})
    assert rule in str(err.value)

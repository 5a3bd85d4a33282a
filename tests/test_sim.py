"""Closed loop: standstill, coasting to rest, batch = single, compiled = Python."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from ropod.control import ControllerConfig
from ropod.control.wheel_nominal import WheelNominal
from ropod.params import AXES, AxisParams, ObserverParams, ParameterError
from ropod.plant.decoupled import FrictionCurve, plant_params
from ropod.plant.presliding import Bristles
from ropod.plant.sensors import DEFAULT_RESOLUTION, Encoders
from ropod.sim import operator as op
from ropod.sim.closed_loop import simulate, simulate_batch


def test_no_push_no_motion_with_encoder_noise(real):
    # Issue acceptance: < 1 mm in 60 s with encoder noise on. Noise of half a
    # count (seeded) makes the encoder flicker by one count; the controller's
    # answer to that (measured <= 20 N) stays below the static friction
    # (26.2-26.9 N, 4.7 N m), so the exact stick-slip plant never moves.
    enc = Encoders(noise_std=tuple(0.5 * np.array(DEFAULT_RESOLUTION)), seed=3)
    r = simulate(real, op.Operator(), 60.0, encoders=enc)
    assert np.abs(r.position).max() < 1e-3
    assert np.abs(r.force).max() > 0.0  # the noise really reached the controller
    assert r.first_fault == 0


# push size (N, N m) and duration (s) per axis: above static friction (26.9 N,
# 4.7 N m) but short enough that the compliant base stays below the
# encoder-jump speed limit (15 rad/s on phi)
PUSH = {"x": (60.0, 1.5), "y": (60.0, 1.5), "phi": (6.0, 0.4)}
SCENARIOS = {
    "step": lambda ax, f, d: op.free_push(op.step(ax, f, 0.5, 0.5 + d)),
    "ramp": lambda ax, f, d: op.free_push(op.ramp(ax, 1.5 * f / d, 0.5, 0.5 + d)),
    "sine": lambda ax, f, d: op.free_push(op.sine(ax, 1.5 * f, 0.5 / d, 0.5, 0.5 + 3 * d)),
    "walk": lambda ax, f, d: op.walk(ax, 1.0 if ax != "phi" else 2.0, hold=2.0),
}


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
@pytest.mark.parametrize("axis", AXES)
def test_coasts_to_rest_after_the_push(real, scenario, axis):
    # With felt friction F_c,e > 0 and felt damping > 0 (eq. 28) a released
    # robot decelerates at >= F_c,e / M_e (about 0.26 m/s^2 on x) and stops;
    # 40 s is enough from the fastest scenario here (about 5 m/s).
    r = simulate(real, SCENARIOS[scenario](axis, *PUSH[axis]), 40.0, encoders=Encoders(seed=1))
    i = AXES.index(axis)
    assert np.abs(r.velocity[:, i]).max() > 0.05  # it was pushed into motion
    assert np.all(r.velocity[-1000:] == 0.0)  # at rest for the last second, every axis
    assert np.all(np.isfinite(r.force)) and r.first_fault == 0


def test_batch_matches_single(real):
    reals = [real, real.replace_axis("x", real.x.scaled(3.0))]
    operator = op.free_push(op.step("x", 60.0, 0.1, 1.0))
    # (the default config: the batch kernel of the "default" structure below and of test_pinned's batch)
    batch = simulate_batch(reals, operator, 3.0, ControllerConfig())
    assert np.all(batch.fault == 0)
    assert batch.position[1, 0] < batch.position[0, 0]  # the heavier base moved less


# Kernel structures a batch compiles for (controller.kernel_structure: laws, observer
# order, per-wheel model, fades, limits, allocation; plant_structure: Stribeck, sub-steps,
# bristles). Each distinct one is a cold compile of about 45-55 s, so the two specialised
# structures are complements: every bit is compiled in one and pruned in the other (bits as
# kernel_structure gives them):
#   impedance, translation fade, yaw-rate fade, acceleration limits (planar, yaw), wheel
#   allocation, Stribeck (static > Coulomb), bristles, sub-steps:
#                         compiled in "default" (x bristled, y and yaw rigid through the same
#                         compiled code); pruned in "admittance and ..."
#   admittance, force feedback, off (yaw not compliant), per-wheel nominal, order 2:
#                         compiled in "admittance and ..."; pruned in "default"
#   mixed observer orders: GENERIC, every choice read at run time
# "default" is also the structure of test_presliding's bristle batch, of test_pinned's batch
# and of test_batch_matches_single above: none of them compiles anew here. (The benchmark's
# structure, the default without safety features, is the impedance law of "default" with
# the pruning of "admittance and ...".)
STRUCTURES = {
    "default (fades, limits, wheels), Stribeck and bristles on x": (
        ControllerConfig(), {"x": FrictionCurve(static=35.0, stribeck_velocity=0.02, bristles=Bristles())}),
    "admittance and force feedback, order 2, x and y, per-wheel nominal, no safety features": (
        [ControllerConfig(law=law, observer=ObserverParams(order=2), compliant_axes=("x", "y"),
                          wheel_nominal=WheelNominal(coulomb=10.0, damping=1.0)).without_safety()
         for law in ("admittance", "force-feedback")], None),
    "mixed orders (generic kernel)": (
        [ControllerConfig(), ControllerConfig(law="force-feedback", observer=ObserverParams(order=2))], None),
}


# each structure is a cold compile of its own (17 s with Stribeck and bristles, about 55 s for the
# second controller structure, 13-78 s generic; the pinned batch and test_batch_matches_single are
# the default structure's): -m slow
@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(STRUCTURES))
def test_batch_equals_single_bit_for_bit(real, name):
    # A batch's kernel is compiled for its structure (the code of the laws, fades,
    # limits and friction it has, nothing else); simulate() runs the generic one,
    # which reads every choice at run time. Every pruned path is a no-op where it is
    # pruned (an inf limit, an unused law), so both must give the same floats: any
    # difference is a pruning that changed behaviour. The single run records the
    # state before each period, so its sample n is the state after n periods.
    configs, friction = STRUCTURES[name]
    configs = configs if isinstance(configs, list) else [configs, configs]
    reals = [real, real.replace_axis("x", AxisParams(3.0 * real.x.mass, real.x.damping, real.x.coulomb))]
    operator = op.walk("x", 1.0, accel=2.0, hold=0.3, start=0.1)  # into the speed fade (0.75-1.25 m/s)
    packed = np.stack([plant_params(r, friction) for r in reals])
    batch = simulate_batch(packed, operator, 1.5, configs)
    for b, (rp, config) in enumerate(zip(reals, configs)):
        single = simulate(rp, operator, 1.5 + config.dt, config, friction=friction)
        assert batch.fault[b] == single.first_fault == 0
        assert np.abs(single.velocity[:, 0]).max() > 0.3  # it moved
        np.testing.assert_array_equal(batch.position[b], single.position[-1])
        np.testing.assert_array_equal(batch.velocity[b], single.velocity[-1])



def test_batch_refuses_an_array_that_is_not_plant_records(real):
    # the packed plants are named records (ropod.plant.decoupled.PLANT): a flat float array
    # (the (B, 3, 15) layout before the records) is refused at the door, naming reals
    packed = np.stack([plant_params(real), plant_params(real)])
    flat = np.zeros((2, 3, 15))
    operator = op.walk("x", 0.5)
    with pytest.raises(ParameterError, match="reals: an array must be"):
        simulate_batch(flat, operator, 0.1)
    with pytest.raises(ParameterError, match=r"\(B, 3\) PLANT records"):
        simulate_batch(packed[0], operator, 0.1)

SCRIPT = """
import json, numpy as np
from ropod.params import TABLE_I
from ropod.sim import operator as op
from ropod.plant.sensors import Encoders
from ropod.sim.closed_loop import simulate
r = simulate(TABLE_I.value, op.walk("x", 0.8, hold=0.5), 2.0,
             encoders=Encoders(noise_std=1e-5, seed=2))
print(json.dumps({"v": r.velocity[:, 0].tolist(), "f": r.force[:, 0].tolist()}))
"""


@pytest.mark.slow  # end-to-end: two interpreters, one of them pure Python
def test_python_path_equals_compiled_path():
    # The kernels are one source: run with NUMBA_DISABLE_JIT=1 they must give
    # the compiled numbers. LLVM may contract a*b+c into FMA, so allow a few
    # ulps of drift grown over 2000 steps (1e-9 relative).
    out = {}
    for flag in ("0", "1"):
        env = dict(os.environ, NUMBA_DISABLE_JIT=flag)
        proc = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                              text=True, check=True)
        out[flag] = json.loads(proc.stdout)
    for key in ("v", "f"):
        np.testing.assert_allclose(out["0"][key], out["1"][key], rtol=1e-9, atol=1e-9)


def test_walk_towards_ramps_the_hands_speed_along_its_heading():
    import math

    from ropod.params import ParameterError
    from ropod.sim.operator import walk_towards
    person = walk_towards(math.radians(30.0), speed=0.5, start=0.5, ramp=1.0)
    _, target = person.sample(np.array([0.25, 1.0, 1.5, 3.0]))
    u = np.array([math.cos(math.radians(30.0)), math.sin(math.radians(30.0)), 0.0])
    np.testing.assert_allclose(target, np.outer([0.0, 0.25, 0.5, 0.5], u), atol=1e-15)  # at rest, half, whole
    for bad in ({"heading": math.nan}, {"heading": 0.0, "speed": 0.0}, {"heading": 0.0, "ramp": -1.0}):
        with pytest.raises(ParameterError):
            walk_towards(**bad)

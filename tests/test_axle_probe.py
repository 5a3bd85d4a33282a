"""The axle probe (C3): an undeclared cart's fixed axle found from the base's response to a probe.

References built independently of the code under test: scipy's Butterworth design for the
lock-in's high-pass; the axle's line written out from its centre and heading; numpy's
symmetric eigensolver for the judgement's closed form; the same run without the probe for
the base at rest; the cart's true axle (the contact plant's fixed wheels) for what it finds.
"""

import dataclasses
import math

import numpy as np
import pytest

from ropod.analysis.castor import castor_config
from ropod.control import CompliantController, ControllerConfig
from ropod.control.axle_probe import AxleProbe, axle_from_row
from ropod.control.constraint import FixedAxle
from ropod.params import TABLE_I, ParameterError
from ropod.plant.castor import CastorBase
from ropod.plant.omni import fit_wheels
from ropod.sim.docked import DockedBase, simulate_docked, slab_cart
from ropod.sim.operator import Operator, held_wrench, walk_towards

OWN = fit_wheels(TABLE_I.value).equivalent  # the base's own model: the cart is not declared
PROBED = ControllerConfig(nominal=OWN, axle_probe=AxleProbe())
PUSH_START = 0.5  # s


def _walked(direction_deg: float, speed: float = 0.5) -> Operator:
    """A person's hand walking the base to ``speed`` m/s along ``direction_deg`` (body frame) over 1 s."""
    return walk_towards(math.radians(direction_deg), speed, PUSH_START)


def test_the_lock_in_high_pass_is_scipys_butterworth():
    signal = pytest.importorskip("scipy.signal", reason="scipy designs the reference filter")
    probe, dt = AxleProbe(highpass_hz=1.3), 1e-3
    b, a = signal.butter(2, 1.3, "high", fs=1.0 / dt)
    np.testing.assert_allclose(probe.highpass(dt), [b[0], b[1], b[2], a[1], a[2]], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("centre, heading", [((-0.55, 0.0), 0.0), ((-0.4, 0.2), 0.3), ((0.3, -0.6), 2.0),
                                             ((0.0, 0.5), -1.2)])
def test_the_axle_from_its_row_is_the_same_line(centre, heading):
    found = axle_from_row(-2.5 * FixedAxle(centre, heading).blocked)  # any scale, either sign
    n = np.array([-math.sin(heading), math.cos(heading)])  # the axle's line runs along n through centre
    nearest = np.asarray(centre) - (np.asarray(centre) @ n) * n
    np.testing.assert_allclose(found.centre, nearest, atol=1e-12)
    # the rolling direction up to a half turn
    assert abs(math.sin(found.heading - heading)) < 1e-12 and abs(math.cos(found.heading - heading)) > 1 - 1e-12


@pytest.mark.parametrize("make, field", [
    (lambda: AxleProbe(amplitude=(6.0, 6.0)), "amplitude"),
    (lambda: AxleProbe(amplitude=(6.0, -1.0, 0.9)), "amplitude.y"),
    (lambda: AxleProbe(frequencies_hz=3.0), "frequencies_hz"),  # one for all: not distinct
    (lambda: AxleProbe(frequencies_hz=(3.0, 3.0, 4.0)), "frequencies_hz"),
    (lambda: AxleProbe(ratio=1.2), "ratio"),
    (lambda: AxleProbe(highpass_hz=3.5), "highpass_hz"),
    (lambda: AxleProbe(settle=math.nan), "settle"),
    (lambda: ControllerConfig(axle=FixedAxle(), axle_probe=AxleProbe()), "axle_probe"),
    (lambda: ControllerConfig(geometry=None, axle_probe=AxleProbe()), "axle_probe"),
    # castor drives: the castors hold the base sideways at 3-4 Hz like an axle (docs/theory.md, C3)
    (lambda: dataclasses.replace(castor_config(CastorBase()), axle_probe=AxleProbe()), "axle_probe"),
    (lambda: ControllerConfig(axle_probe=AxleProbe(frequencies_hz=(300.0, 350.0, 400.0))),
     "axle_probe.frequencies_hz"),
    (lambda: axle_from_row((0.0, 0.0, 1.0)), "row"),
])
def test_a_bad_probe_is_refused_by_name(make, field):
    with pytest.raises(ParameterError) as err:
        make()
    assert field in str(err.value)


def test_at_rest_the_probe_is_silent():
    """Encoder noise at rest never starts the probe: the wrench is the one without it, bit for bit."""
    runs = [simulate_docked(None, held_wrench((0.0, 0.0, 0.0)), 5.0, config, noise_counts=0.5, seed=3)
            for config in (PROBED, ControllerConfig(nominal=OWN))]
    np.testing.assert_array_equal(runs[0].response.force, runs[1].response.force)
    assert np.all(np.isnan(runs[0].probe_ratio)) and math.isnan(runs[0].axle_time)


def test_the_lock_in_reads_no_motion_the_probe_does_not_cause():
    """Encoders reading a walk far from the origin (5 m out; 0.3 m/s^2 to 0.4 m/s along x and y,
    whatever the wrench): the high-pass starts on the motion and the lock-in reads only the walk's
    change of acceleration (1.8e-5 m); from zero states it reads the 5 m as a step (1.0e-2 m,
    measured without the kernel's start). The bound: half the probe's own response on the free
    base (0.2 mm)."""
    controller = CompliantController(PROBED)
    controller.activate()
    for k in range(2500):
        t = k * PROBED.dt
        ramp = 0.15 * t ** 2 if t < 4.0 / 3.0 else 0.4 * t - 0.8 / 3.0  # m: 0.3 m/s^2 to 0.4 m/s
        controller.update(t, np.array([5.0 + ramp, -5.0 + ramp, 0.0]))
    s = controller.kernel_state[0]
    assert s["probe_envelope"] == 1.0  # it ran
    assert np.abs(s["probe_lock_x"]).max() < 1e-4
    assert np.abs(s["probe_lock_p"]).max() > 0.1  # and saw its own probe (N)


def test_the_judgement_is_the_ratio_of_the_extreme_eigenvalues():
    """Mid-walk on the free base, the kernel's closed-form eigenvalues of H against numpy's."""
    base = DockedBase(None)
    base.enable()
    controller = CompliantController(PROBED)
    controller.activate()
    judged = 0
    for k in range(1500):
        t, position = base.read()
        out = controller.update(t, position)
        base.push[:] = (0.0, 60.0, 0.0) if 100 <= k < 600 else 0.0
        base.write(out)
        s = controller.kernel_state[0]
        if math.isfinite(s["probe_ratio"]):
            judged += 1
            eigenvalues, vectors = np.linalg.eigh(s["probe_h"])
            assert s["probe_ratio"] == pytest.approx(math.sqrt(max(eigenvalues[0], 0.0) / eigenvalues[2]),
                                                     rel=1e-9, abs=1e-12)
            assert abs(vectors[:, 0] @ s["probe_vec"]) == pytest.approx(1.0, abs=1e-9)
    assert judged > 100, "the walk was never judged: every rim must turn for it"


@pytest.mark.parametrize("direction", [20.0, 90.0, 150.0, 250.0])
def test_the_free_base_walked_finds_no_axle(direction):
    """Walked by a person at 0.5 m/s, judged for most of the walk, never near a finding."""
    run = simulate_docked(None, _walked(direction), 3.0, PROBED, noise_counts=0.5, seed=1)
    assert math.isnan(run.axle_time) and run.found_axle is None
    judged = run.probe_ratio[np.isfinite(run.probe_ratio)]
    assert judged.size > 500
    # the ratio dips to about the threshold on the free base, not in one direction for long:
    # such runs lasted 0.15 s at most in 60 walks (0.3 to 0.8 m/s), a finding takes 0.3 s
    assert run.probe_run.max() < 0.5 * AxleProbe().persist


@pytest.mark.parametrize("direction", [0.0, 60.0])
def test_a_wheel_at_rest_is_not_judged(direction):
    """Walked along 0 or 60 deg, one wheel's rim stands still and the probe reverses it: its static
    friction holds the base like an axle (the ratio reads 0.01 and less), so the probe never judges."""
    run = simulate_docked(None, _walked(direction), 3.0, PROBED, noise_counts=0.5, seed=1)
    assert np.all(np.isnan(run.probe_ratio)) and run.found_axle is None
    assert np.abs(run.response.force).max() > 0.0  # it was walked, with the aid


@pytest.mark.parametrize("mass, axle, direction", [(56.0, 0.55, 217.0), (290.0, 0.4, 200.0), (90.0, 0.75, 100.0)])
def test_an_undeclared_cart_is_found_within_two_seconds_and_then_not_pushed_against(mass, axle, direction):
    cart = slab_cart(mass, axle, (-0.1, 0.02))
    run = simulate_docked(cart, _walked(direction), 3.5, PROBED, noise_counts=0.5, seed=2)
    assert run.axle_time - PUSH_START <= 2.0
    found = run.found_axle  # the cart's wheels roll along x
    # the axle's line: the cart's fixed wheels at x = -axle; its distance within 0.1 m (a fifth
    # of the carts' axle spread) and the heading within 0.2 rad, up to a half turn: the least
    # responsive direction is not the axle's alone (the castors, which cannot swivel at the
    # probe's 3-4 Hz, and the hand respond little too); measured 0.18 rad on the 0.75 m axle
    # here, up to 0.28 rad among the benchmark's 40 carts; the point nearest the base's centre
    # moves sideways by the axle's distance times that lean. What the drives then push into
    # the axle, the consequence, is bounded below
    assert abs(found.centre[0] + axle) < 0.1
    assert abs(math.sin(found.heading)) < 0.2 and abs(found.centre[1]) < 0.2 * axle
    # the switch is bumpless: its own step (the period before it to the two after) within 5 N,
    # and no step in the 0.1 s after it above 5 N or above the largest single-period step of
    # the same walk with the axle declared from the start: the constrained pair's own chatter
    # (encoder counts through the observer), 5.9 N on the light cart, which is no switch's doing
    k = int(round(run.axle_time / PROBED.dt))
    steps = np.abs(np.diff(run.response.force[:, :2], axis=0)).max(axis=1)
    assert steps[k - 1:k + 1].max() <= 5.0
    declared = ControllerConfig(nominal=OWN, axle=FixedAxle(*cart.axle))
    own = simulate_docked(cart, _walked(direction), 3.5, declared, noise_counts=0.5, seed=2)
    chatter = np.abs(np.diff(own.response.force[:, :2], axis=0)).max(axis=1)[k:].max()
    assert steps[k:k + 100].max() <= max(5.0, chatter)
    # from 0.5 s after it, what the drives push into the axle is the projection's remainder on
    # the nominal masses (the pair's centre of mass is not known to it): within 3 N RMS
    after = run.held[k + 500:]
    assert np.sqrt(np.mean(after ** 2)) < 3.0
    assert not run.sliding.any()


def test_a_config_file_sets_the_probe():
    from ropod.config import parse_setup
    setup = parse_setup({"axle_probe": {"ratio": 0.04, "frequencies_hz": [3.0, 3.6, 4.2]}})
    assert setup.controller.axle_probe == AxleProbe(ratio=0.04, frequencies_hz=(3.0, 3.6, 4.2))
    assert parse_setup({}).controller.axle_probe is None  # off unless asked for

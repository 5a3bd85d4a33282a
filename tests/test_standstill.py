"""The standstill aid (ropod.control.standstill): a push from rest on a base with pre-sliding.

The plant is the decoupled base of eq. (1) with Table I's parameters and LuGre bristles
(ropod.plant.presliding) at the default stiffness 1e5 N/m, damping ratio 0.1 (light) and
1 (critical), or rigid (exact stick-slip); encoders 4.6e-5 m per count. The controller's
identified parameters are the plant's own, sigma0 off by 3 % (the identification's test
tolerance, tests/test_identify_presliding.py) in the direction that raises the aid's loop gain.
The true push and motion are the simulator's; the controller sees encoders only.

Targets are the push-from-rest requirements (docs/theory.md, "The standstill aid"): each
test is a cheap version (a few runs of <= 60 s, about 10 ms each once compiled); the
long one (100 seeds x 60 s of encoder noise) is marked slow.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from ropod.control import ControllerConfig, StandstillAid
from ropod.params import AXES, ParameterError, TABLE_I, TABLE_IV
from ropod.plant.decoupled import FrictionCurve
from ropod.plant.presliding import Bristles
from ropod.plant.sensors import DEFAULT_RESOLUTION, Encoders
from ropod.sim.closed_loop import simulate
from ropod.sim.operator import Operator

REAL = TABLE_I.value
STIFFNESS = 1e5
# yaw bristles with the same breakaway in counts as x (as benchmarks/breakaway.py)
YAW_SCALE = (REAL.phi.coulomb / DEFAULT_RESOLUTION[2]) / (REAL.x.coulomb / DEFAULT_RESOLUTION[0])
NOISE = tuple(0.5 * q for q in DEFAULT_RESOLUTION)  # half a count, the `ropod simulate` default
REST = 1.0  # s at rest before any push: the aid takes its rest position (stop + settle 0.4 s)
X = np.array([1.0, 0.0, 0.0])


def bristles(ratio):
    return {a: FrictionCurve(bristles=Bristles.with_damping_ratio(
        STIFFNESS * (YAW_SCALE if a == "phi" else 1.0), ratio, REAL.axis(a).mass)) for a in AXES}


PLANTS = {"rigid": None, "zeta 0.1": bristles(0.1), "zeta 1": bristles(1.0)}


def config(stiffness_error=1.03, noise=NOISE):
    k = STIFFNESS * stiffness_error
    aid = StandstillAid(stiffness=(k, k, k * YAW_SCALE), breakaway=tuple(REAL.axis(a).coulomb for a in AXES),
                        resolution=DEFAULT_RESOLUTION, noise_std=noise)
    return ControllerConfig(standstill=aid)


def push_x(profile):
    return Operator(push=lambda t: profile(t)[:, None] * X[None, :])


def force_rms(res, start):
    late = res.timepts >= start
    return float(np.sqrt(np.mean(np.sum(res.force[late, :2] ** 2, axis=1))))


def test_default_is_off_and_bad_settings_name_their_field():
    assert ControllerConfig().standstill is None and not ControllerConfig().kernel_params()["standstill"][0]
    with pytest.raises(ParameterError, match="standstill.stiffness.y"):
        StandstillAid(stiffness=(1e5, -1.0, 1e3), breakaway=26.0, resolution=4.6e-5)
    with pytest.raises(ParameterError, match="standstill.rate"):
        StandstillAid(stiffness=1e5, breakaway=26.0, resolution=4.6e-5, rate=0.0)
    # a felt breakaway of 0.5 % of F_b needs a share c = 0.995: above the loop-gain bound
    tiny = StandstillAid(stiffness=1e5, breakaway=(26.87, 26.17, 4.686), resolution=DEFAULT_RESOLUTION,
                         felt_ratio=0.005 * 26.87 / TABLE_IV.x.coulomb)
    with pytest.raises(ParameterError, match="felt_ratio"):
        ControllerConfig(standstill=tiny)


def test_design_figures():
    """(S3) c = 1 - r F_c,d / F_b and x_engage = max(q/2, 4 sigma_f), by hand."""
    aid = config().standstill
    assert aid.share(5.0, 0) == pytest.approx(1.0 - 5.0 / 26.870, rel=1e-12)
    a = math.exp(-1e-3 / 0.05)
    sigma_f = NOISE[0] * math.sqrt((1 - a) / (1 + a))  # 0.05 count: white noise through the low-pass
    assert aid.engage(0, 1e-3) == pytest.approx(max(0.5 * DEFAULT_RESOLUTION[0], 4 * sigma_f), rel=1e-12)
    assert aid.engage(0, 1e-3) == 0.5 * DEFAULT_RESOLUTION[0]  # half a count dominates here


@pytest.mark.parametrize("plant", ["zeta 0.1", "zeta 1"])
def test_felt_breakaway_and_a_smooth_aid(plant):
    """A 5 N/s ramp from rest along x: the base moves 5 mm at <= 10 N (today 22-28 N), but not
    below the felt Coulomb friction (5 N, Table IV); while the push grows towards breakaway
    (until the base has slid beyond the pre-sliding range, 3 F_b / sigma0) no period's
    commanded force changes by more than 5 N."""
    res = simulate(REAL, push_x(lambda t: 5.0 * np.maximum(t - REST, 0.0)), REST + 6.0, config(),
                   friction=PLANTS[plant], encoders=Encoders())
    moved = np.nonzero(res.position[:, 0] > 5e-3)[0]
    assert len(moved)
    start = res.push[moved[0], 0]
    assert TABLE_IV.x.coulomb < start <= 10.0, start
    sliding = np.nonzero(res.position[:, 0] > 3 * REAL.x.coulomb / STIFFNESS)[0][0]
    assert np.abs(np.diff(res.force[:sliding, 0])).max() <= 5.0


@pytest.mark.parametrize("plant", list(PLANTS))
def test_quiet_at_rest_with_noise(plant):
    """60 s without a push, half a count of encoder noise (three seeds): travel < 2 mm (no
    creep, no false start) and commanded force <= 1 N RMS (today 8.4 N RMS on every plant)."""
    for seed in range(3):
        res = simulate(REAL, Operator(), 60.0, config(), friction=PLANTS[plant],
                       encoders=Encoders(noise_std=NOISE, seed=seed))
        assert np.linalg.norm(res.position[:, :2], axis=1).max() < 2e-3
        assert force_rms(res, 0.0) <= 1.0


@pytest.mark.parametrize("law", ["admittance", "force-feedback"])
def test_every_law_with_the_aid_is_quiet_and_does_not_creep(law):
    """The aid under the other two laws (impedance: the tests around this one), lightly damped
    bristles: 60 s without a push and half a count of noise, travel < 2 mm and <= 1 N RMS; half
    the felt Coulomb force held 10 s, < 2 mm; and the push from rest starts the base (1 mm/s)
    below 10 N (measured 5.5 N for both, today's 9.5 and 22.6 N)."""
    c = replace(config(), law=law)
    res = simulate(REAL, Operator(), 60.0, c, friction=PLANTS["zeta 0.1"], encoders=Encoders(noise_std=NOISE, seed=0))
    assert np.linalg.norm(res.position[:, :2], axis=1).max() < 2e-3
    assert force_rms(res, 0.0) <= 1.0
    res = simulate(REAL, push_x(lambda t: np.where(t > REST, 2.5, 0.0)), REST + 10.0, c, friction=PLANTS["zeta 0.1"])
    assert np.abs(res.position[:, 0]).max() < 2e-3
    res = simulate(REAL, push_x(lambda t: 5.0 * np.maximum(t - REST, 0.0)), REST + 4.0, c, friction=PLANTS["zeta 0.1"])
    started = np.nonzero(res.velocity[:, 0] > 1e-3)[0]
    assert len(started) and res.push[started[0], 0] <= 10.0


@pytest.mark.parametrize("plant", list(PLANTS))
def test_half_the_felt_coulomb_held_does_not_move_it(plant):
    """2.5 N (half of Table IV's 5 N) held 10 s along x: the base moves < 2 mm (today 37 mm on
    lightly damped bristles): only the pre-sliding deflection, 2.5 N F_b / F_t / sigma0."""
    res = simulate(REAL, push_x(lambda t: np.where(t > REST, 2.5, 0.0)), REST + 10.0, config(),
                   friction=PLANTS[plant])
    assert np.abs(res.position[:, 0]).max() < 2e-3


@pytest.mark.parametrize("plant", list(PLANTS))
def test_a_tap_leaves_no_limit_cycle(plant):
    """40 N for 0.2 s along x from rest: commanded force <= 1 N RMS from 1 s after the tap to
    60 s (today 16-21 N RMS on lightly damped bristles)."""
    res = simulate(REAL, push_x(lambda t: np.where((t > REST) & (t < REST + 0.2), 40.0, 0.0)), 60.0,
                   config(), friction=PLANTS[plant])
    assert res.position[-1, 0] > 5e-3  # the tap did move the base
    assert force_rms(res, REST + 1.2) <= 1.0


@pytest.mark.parametrize("plant", ["zeta 0.1", "zeta 1"])
def test_a_push_released_mid_way_leaves_the_base_at_rest(plant):
    """A push ramped at 5 N/s to 4 N (below the felt breakaway) and released: from 1 s after the
    release the base is at rest (|v| < 1 mm/s, the benchmark's "starts to move") and has not
    moved beyond its pre-sliding range."""
    res = simulate(REAL, push_x(lambda t: np.where((t > REST) & (t < REST + 0.8), 5.0 * (t - REST), 0.0)),
                   REST + 4.0, config(), friction=PLANTS[plant])
    after = res.timepts >= REST + 1.8
    assert np.abs(res.velocity[after, 0]).max() < 1e-3
    assert np.abs(res.position[:, 0]).max() < 3 * REAL.x.coulomb / STIFFNESS


@pytest.mark.slow
def test_no_false_start_over_100_seeds():
    """100 seeds x 60 s of half a count of encoder noise on the lightly damped bristles: no
    motion > 5 mm (the requirement), commanded force <= 1 N RMS."""
    for seed in range(100):
        res = simulate(REAL, Operator(), 60.0, config(), friction=PLANTS["zeta 0.1"],
                       encoders=Encoders(noise_std=NOISE, seed=seed))
        assert np.linalg.norm(res.position[:, :2], axis=1).max() < 5e-3
        assert force_rms(res, 0.0) <= 1.0


def test_only_a_slide_out_of_rest_arms_the_handover():
    """(S4): the handover (the bristle force fed to the observer in the deadband, the aid giving
    way to the laws) belongs to a start from rest. A 40 N tap from rest, and a second one the
    moment the base has stopped (still settling): the base enters the moving phase out of rest
    and out of settling. Out of rest the start's count of periods out of the deadband begins at
    0 or 1; out of settling it is already full (the start is over: the nominal friction at
    once), and so it is in the zeroed state the controller starts in."""
    from ropod.control import CompliantController
    from ropod.control.standstill import Phase
    from ropod.sim.base import SimulatedBase

    c = config()
    controller = CompliantController(c)
    controller.activate()
    base = SimulatedBase(REAL, PLANTS["zeta 0.1"])
    base.enable()
    full = int(round(c.standstill.stop_time / c.dt))
    entries = {Phase.REST: [], Phase.SETTLING: []}
    last, second = Phase.MOVING, None
    for k in range(int(6.0 / c.dt)):
        t, position = base.read()
        force = controller.update(t, position).copy()
        if k == 1:  # (the first update only takes the first sample)
            assert int(controller.state["standstill_sliding"][0]) == full  # zeroed state: no start
        phase = Phase(int(controller.state["standstill_phase"][0]))
        if second is None and t > REST + 0.2 and phase == Phase.SETTLING:
            second = t  # the base has just stopped: push again
        tapped = REST < t < REST + 0.2 or (second is not None and second <= t < second + 0.2)
        base.write(force + np.array([40.0 if tapped else 0.0, 0.0, 0.0]))
        if phase == Phase.MOVING and last != Phase.MOVING:
            entries[last].append(int(controller.state["standstill_sliding"][0]))
        last = phase
    assert entries[Phase.REST] and entries[Phase.SETTLING], entries  # both kinds of entry happened
    assert all(n <= 1 for n in entries[Phase.REST]), entries
    assert all(n == full for n in entries[Phase.SETTLING]), entries


def push_along(degrees, profile):
    u = np.array([math.cos(math.radians(degrees)), math.sin(math.radians(degrees)), 0.0])
    return Operator(push=lambda t: profile(t)[:, None] * u[None, :]), u


def start_along(c, degrees, plant):
    """The push (N) at which the speed along a 5 N/s ramp's direction first exceeds 1 mm/s."""
    operator, u = push_along(degrees, lambda t: 5.0 * np.maximum(t - REST, 0.0))
    res = simulate(REAL, operator, REST + 4.0, c, friction=PLANTS[plant])
    started = np.nonzero(res.velocity @ u > 1e-3)[0]
    assert len(started), degrees
    return float(np.linalg.norm(res.push[started[0]]))


@pytest.mark.parametrize("plant", ["zeta 0.1", "zeta 1"])
def test_with_the_felt_friction_along_the_motion_the_breakaway_is_too(plant):
    """(S5): with ``planar_friction`` the shares of x and y follow the push's direction, so that
    both axes of the decoupled plant (a box of static friction) reach breakaway at the push
    ``r F_c,d`` whatever its direction; per axis a diagonal push needs each axis' felt breakaway
    over cos 45 deg. Along an axis the two are the same (u = (1, 0): the per-axis share); off the
    axes the planar start is never later, and at 45 deg earlier by 0.24 N (light) and 0.73 N
    (critical bristle damping) as measured, halved for the bounds. What is left off the axes
    is each axis' engagement offset ``c sigma0 x_engage`` (about 2 N, half a count), which adds
    along the diagonal (benchmarks/README.md)."""
    per_axis, planar = config(), replace(config(), planar_friction=True)
    degrees = (0.0, 22.5, 45.0, 67.5, 90.0)
    before = np.array([start_along(per_axis, deg, plant) for deg in degrees])
    after = np.array([start_along(planar, deg, plant) for deg in degrees])
    assert after[[0, -1]] == pytest.approx(before[[0, -1]], abs=1e-9)  # along x and y: the per-axis aid
    assert np.all(after <= before + 1e-9), (before, after)
    assert before[2] - after[2] >= {"zeta 0.1": 0.12, "zeta 1": 0.36}[plant], (before, after)


@pytest.mark.parametrize("plant", ["zeta 0.1", "zeta 1"])
def test_the_planar_shares_are_as_safe_at_rest(plant):
    """(S5) raises the shares off the axes (up to SHARE_LIMIT): at 45 deg, half the felt Coulomb
    force held 10 s moves the base < 2 mm; a push ramped to 4 N and released leaves it at rest
    (< 1 mm/s from 1 s after); a 40 N tap leaves <= 1 N RMS from 1 s after it; 60 s without a push
    with half a count of noise: < 2 mm, <= 1 N RMS."""
    c = replace(config(), planar_friction=True)
    held, u = push_along(45.0, lambda t: np.where(t > REST, 0.5 * TABLE_IV.x.coulomb, 0.0))
    res = simulate(REAL, held, REST + 10.0, c, friction=PLANTS[plant])
    assert np.linalg.norm(res.position[:, :2], axis=1).max() < 2e-3
    released, _ = push_along(45.0, lambda t: np.where((t > REST) & (t < REST + 0.8), 5.0 * (t - REST), 0.0))
    res = simulate(REAL, released, REST + 4.0, c, friction=PLANTS[plant])
    assert np.abs(res.velocity[res.timepts >= REST + 1.8, :2]).max() < 1e-3
    tap, _ = push_along(45.0, lambda t: np.where((t > REST) & (t < REST + 0.2), 40.0, 0.0))
    res = simulate(REAL, tap, 30.0, c, friction=PLANTS[plant])
    assert np.linalg.norm(res.position[-1, :2]) > 5e-3 and force_rms(res, REST + 1.2) <= 1.0
    res = simulate(REAL, Operator(), 60.0, c, friction=PLANTS[plant], encoders=Encoders(noise_std=NOISE, seed=1))
    assert np.linalg.norm(res.position[:, :2], axis=1).max() < 2e-3 and force_rms(res, 0.0) <= 1.0

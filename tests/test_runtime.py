"""The fixed-rate runtime: same loop as the simulator, and every fault of docs/safety.md injected.

Runs use the in-process simulated wheel base and a virtual clock (exact
periods, as fast as the machine goes), so each reaction is deterministic; the
loopback (a real second process over UDP, real clock) is in test_loopback.py.
"""

import math

import numpy as np
import pytest

from ropod.analysis.coupling import coupled_base
from ropod.analysis.felt import expected_felt, fit_felt_run
from ropod.control.allocation import WheelLimits
from ropod.control import CompliantController, ControllerConfig
from ropod.control.faults import (
    FAULT_BASE,
    FAULT_DEADLINE,
    FAULT_ENCODER_JUMP,
    FAULT_NONE,
    FAULT_POSITION_NONFINITE,
    FAULT_STALE,
    FAULT_TIME_NOT_INCREASING,
)
from ropod.interface import CurrentDrive, WheelBase
from ropod.params import TABLE_III, TABLE_IV, ParameterError
from ropod.plant.sensors import Encoders
from ropod.runtime.runner import (
    F_MISSED,
    F_READ_FAILED,
    F_REPEATED,
    F_SKIPPED,
    Runner,
    RunnerConfig,
    VirtualClock,
)
from ropod.runtime.scenarios import world
from ropod.sim.base import LoadModel
from ropod.sim.closed_loop import simulate
from ropod.sim.faults import Fault, FaultyBase
from ropod.sim.operator import Operator, step, walk
from ropod.sim.wheel_base import SimulatedWheelBase

DT = 1e-3
WALK = walk("x", 0.5, accel=0.5, hold=2.0, start=0.5)  # moving at 0.5 m/s from 1.5 s to 3.5 s
K_FAULT = 2000  # inject at t = 2 s, mid-walk
DRIVE_TIMEOUT_PERIODS = round(RunnerConfig().drive_timeout / DT)  # 20
MAX_WHEEL_FORCE = WheelLimits().max_force  # 103 N, Section VII-B


def run(faults=(), operator=WALK, duration=6.0, setup=None, events=(), config=None, plant=None):
    """Runner + simulated base (+ injected faults) on a virtual clock; returns (result, sim base)."""
    clock = VirtualClock()
    sim = SimulatedWheelBase(plant or coupled_base((1.0, 1.0, 1.0)), operator)
    if setup:
        setup(sim)
    base = FaultyBase(sim, faults, clock=clock)
    runner = Runner(base, CompliantController(config or ControllerConfig()),
                    RunnerConfig(callback_every=1) if events else None, clock=clock)

    def hook(k, rec):
        for at, action in events:
            if k == at:
                action(sim)
    return runner.run(duration, on_period=hook if events else None), sim


def assert_commands_safe(result):
    """No command is ever non-finite or above the drives' limit (the issue's blanket rule)."""
    w = result.record.wheel_force
    assert np.all(np.isfinite(w))
    # the allocation scales to exactly 103 N at most; 1e-9 N is rounding of the scale
    assert np.max(np.abs(w)) <= MAX_WHEEL_FORCE + 1e-9


def assert_at_rest_at_end(result, window=100):
    """The robot has come to rest: true twist exactly zero over the last 0.1 s (exact stick-slip)."""
    v = result.record.truth_velocity[-window:]
    assert np.max(np.abs(v)) == 0.0, np.max(np.abs(v), axis=0)


# --- the runtime is the simulator's loop ------------------------------------------------

def test_runtime_loop_equals_in_process_closed_loop():
    # Same base, person and controller, ideal encoders: the runner (wheel angles ->
    # body positions -> update -> allocated wheel forces -> J^T f) must reproduce
    # simulate() (body positions -> update -> applied wrench). The only differences
    # are rounding in J^-1 J and in J^T J (J^T J)^-1 J^T (1e-16 relative per step);
    # 1e-9 N and m/s leave 1e6 of headroom over what is measured (1e-11 N).
    # Compliant on x only: with y and phi compliant too, a pure x walk on even omni
    # wheels is marginal (wheel 1 is held at exactly zero force by symmetry) and
    # the 1e-16 differences grow into a 0.4 rad/s yaw in both loops alike: the
    # three-axis coupling of issue 6 (docs/theory.md), not a runtime difference.
    cfg = ControllerConfig(compliant_axes=("x",))
    r = simulate(None, WALK, 4.0, cfg, plant=coupled_base((1.0, 1.0, 1.0)),
                 encoders=Encoders(resolution=0.0))
    sim = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), WALK, angle_resolution=0.0)
    res = Runner(sim, CompliantController(cfg), clock=VirtualClock()).run(4.0)
    q = res.record
    assert res.first_fault == FAULT_NONE
    # the record holds the truth of each sample: the velocity at t_k, the push of period k - 1
    np.testing.assert_allclose(q.truth_velocity, r.velocity, rtol=0, atol=1e-9)
    np.testing.assert_allclose(q.force, r.force, rtol=0, atol=1e-9)
    np.testing.assert_allclose(q.truth_push[1:], r.push[:-1], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(q.t_hw, r.timepts)
    assert np.max(r.velocity[:, 0]) > 0.45  # it did walk


# --- the fault matrix (docs/safety.md): one injection each ------------------------------

@pytest.mark.parametrize("fault, code", [
    (Fault("nan", K_FAULT, K_FAULT + 1, wheel=1), FAULT_POSITION_NONFINITE),
    (Fault("nan", K_FAULT, K_FAULT + 1, wheel=2, value=math.inf), FAULT_POSITION_NONFINITE),
    (Fault("jump", K_FAULT, None, wheel=0, value=2 * math.pi), FAULT_ENCODER_JUMP),   # a wrap
    (Fault("jump", K_FAULT, K_FAULT + 1, wheel=2, value=0.5), FAULT_ENCODER_JUMP),    # a glitch
    (Fault("time_back", K_FAULT, None, value=0.01), FAULT_TIME_NOT_INCREASING),
    (Fault("duplicate", K_FAULT, K_FAULT + 30), FAULT_STALE),   # 30 ms without a new sample > 20 ms
    (Fault("drop", K_FAULT, K_FAULT + 30), FAULT_BASE),         # 30 ms without any answer
], ids=["nan", "inf", "wrap", "glitch", "time_back", "duplicate-long", "drop-long"])
def test_untrustworthy_sample_gives_latched_safe_state(fault, code):
    res, _ = run([fault])
    q = res.record
    assert res.first_fault == code, res.reason
    k_trip = int(np.argmax(q.fault != FAULT_NONE))
    # tripped at the injection, or, for stale/lost samples, at the first period more than
    # the drive timeout (20 ms) after the last good one: within drive timeout + 2 periods
    assert K_FAULT <= k_trip <= K_FAULT + DRIVE_TIMEOUT_PERIODS + 1
    assert_commands_safe(res)
    if code == FAULT_BASE:  # nobody to command: the run ended at the trip
        assert res.periods == k_trip + 1 and q.wheel_force[k_trip].tolist() == [0.0, 0.0, 0.0]
        return
    # latched: zero wheel force from the trip to the end, although good samples came back
    assert np.all(q.wheel_force[k_trip:] == 0.0)
    assert np.all(q.fault[k_trip:] == code)
    assert np.max(np.abs(q.force[k_trip:])) == 0.0
    assert_commands_safe(res)
    assert_at_rest_at_end(res)  # the person stops it; nothing drives it


@pytest.mark.parametrize("fault, counter, n", [
    (Fault("drop", K_FAULT, K_FAULT + 3), "read_failures", 3),
    (Fault("duplicate", K_FAULT, K_FAULT + 3), "repeated_samples", 3),
    (Fault("drop", K_FAULT, K_FAULT + 19), "read_failures", 19),
], ids=["drop", "duplicate", "drop-19"])
def test_short_loss_is_counted_and_ridden_through(fault, counter, n):
    # n lost/duplicated samples span n + 1 ms <= the 20 ms drive timeout: the command is
    # held (what the drives do anyway), the next fresh sample carries dt = n + 1 ms.
    res, _ = run([fault])
    assert res.first_fault == FAULT_NONE, res.reason
    assert getattr(res, counter) == n
    assert res.unseen_samples == n  # the hardware went on: n samples stepped across
    flag = F_READ_FAILED if counter == "read_failures" else F_REPEATED
    held = res.record.flags[K_FAULT:K_FAULT + n] & flag
    assert np.all(held)
    np.testing.assert_array_equal(res.record.wheel_force[K_FAULT:K_FAULT + n],
                                  np.repeat(res.record.wheel_force[K_FAULT - 1:K_FAULT], n, axis=0))
    assert_commands_safe(res)


@pytest.mark.slow  # end-to-end: two 40 s felt walks through the runtime
def test_lost_periods_keep_the_felt_dynamics():
    # The felt walk (two speeds, ramps at 0.1-0.3 m/s^2) through the runtime with the
    # default (safety on) configuration on the even-wheel base, clean and with lost
    # periods: 1 % of the periods lost at random (seeded) plus a burst of 5 every 2 s.
    # The clean run matches eq. (28) with the base's own x parameters to the core
    # issue's 5 % (the fit's own residual is the observer-lag term of docs/theory.md,
    # +0.55 % here); the lossy one must feel the same to 1 % (the acceptance), every
    # loss counted and none a fault.
    duration = 40.0
    n = int(duration / DT)
    rng = np.random.default_rng(15)
    singles = rng.choice(np.arange(100, n - 100), size=n // 100, replace=False)
    bursts = np.arange(1000, n - 100, 2000)
    faults = [Fault("lost", int(k), int(k) + 1) for k in singles if np.all(np.abs(bursts - k) > 1)]
    faults += [Fault("lost", int(k), int(k) + 1, value=5.0) for k in bursts]
    lost = sum(1 if math.isnan(f.value) else int(f.value) for f in faults)
    fits = {}
    for name, injected in (("clean", ()), ("lossy", faults)):
        sim = world("felt", duration)
        base = FaultyBase(sim, injected)
        res = Runner(base, CompliantController(ControllerConfig()), clock=VirtualClock()).run(duration)
        assert res.first_fault == FAULT_NONE, (name, res.reason)
        # every injected loss reached the controller as a gap and was counted
        assert res.unseen_samples == (lost if injected else 0)
        q = res.record
        fits[name] = fit_felt_run(q.t_hw, q.truth_velocity, q.truth_push, "x")
    real_x = sim.params.equivalent_decoupled().x
    expected = expected_felt(real_x, TABLE_III.x, TABLE_IV.x)
    assert fits["clean"].mass == pytest.approx(expected.mass, rel=0.05)
    for quantity in ("mass", "damping", "coulomb"):
        assert getattr(fits["lossy"], quantity) == pytest.approx(getattr(fits["clean"], quantity),
                                                                 rel=0.01), quantity


def test_controller_steps_across_a_gap_with_the_real_elapsed_time():
    # Through the public CompliantController API: a base accelerating at a constant
    # (0.2, -0.1, 0.3) m/s^2 (rad/s^2), sampled every 1 ms, once with 4 samples missing.
    # After the 5 ms gap the velocity is the backward difference over the real 5 ms,
    # which for x = a t^2 / 2 is exactly a (t_k + t_prev) / 2 (rounding: 1e-12 m/s); a
    # one-period step would have made it 5 times too fast. The force stays within
    # 0.2 N of the clean run's: the filters hold their one-period step through the gap,
    # which misses 4 updates of the 1 Hz Q stage, b (v - v_f) each with b = 1 - e^(-2 pi
    # 1e-3) and a lag v - v_f = a / (2 pi 1 Hz): 8e-4 m/s, times c = 2 pi 1 Hz and
    # M_n (k - 1) = 33 kg x 0.83 gives 0.14 N. That difference decays with Q: after
    # 1.5 s by e^(-2 pi 1.5) = 8e-5, below 1e-3 N.
    acc = np.array([0.2, -0.1, 0.3])
    gap = range(1500, 1504)

    def run(skip):
        ctl = CompliantController(ControllerConfig(max_dt=0.02, geometry=None))
        ctl.activate()
        out = {}
        for k in range(3000):
            if k not in skip:
                out[k] = (ctl.update(k * DT, 0.5 * acc * (k * DT) ** 2).copy(), ctl.velocity, ctl.fault)
        return out
    clean, lossy = run(()), run(gap)
    assert all(fault == FAULT_NONE for _, _, fault in lossy.values())
    np.testing.assert_allclose(lossy[1504][1], acc * (1.504 + 1.499) / 2, rtol=0, atol=1e-12)
    for k in range(1504, 1700):
        np.testing.assert_allclose(lossy[k][0], clean[k][0], rtol=0, atol=0.2)
    np.testing.assert_allclose(lossy[2999][0], clean[2999][0], rtol=0, atol=1e-3)


def test_a_gap_beyond_the_drive_timeout_is_stale():
    # One sample 25 periods after the last (the drives' clock jumped: 24 lost periods
    # in one): more than the 20 ms drive timeout, so the controller's own max_dt check
    # (set by the runner to the drive timeout) trips at that very sample.
    res, _ = run([Fault("lost", K_FAULT, K_FAULT + 1, value=24.0)])
    assert res.first_fault == FAULT_STALE, res.reason
    assert int(np.argmax(res.record.fault != FAULT_NONE)) == K_FAULT
    assert_commands_safe(res)


def test_the_loop_allocates_nothing_that_stays():
    # tracemalloc over 10 000 periods of the runtime on the in-process base: the memory
    # traced after period 1000 (the record, caches and the first noise/push blocks are
    # there by then) and after period 10 000 must be the same. A leak of a single small
    # object (>= 16 bytes) per period would add >= 144 kB; 16 kB of slack is for blocks
    # that are reallocated at the same size (the operator's push every 1000 periods).
    import tracemalloc

    sim = world("walk", 10.0)
    runner = Runner(sim, CompliantController(ControllerConfig()), RunnerConfig(callback_every=1000),
                    clock=VirtualClock())
    traced = {}

    def probe(k, rec):
        if k in (1000, 10_000):
            traced[k] = tracemalloc.get_traced_memory()[0]
    tracemalloc.start()
    try:
        res = runner.run(10.0, on_period=probe)
    finally:
        tracemalloc.stop()
    assert res.first_fault == FAULT_NONE and res.periods == 10_000
    assert traced[10_000] - traced[1000] < 16_384, traced


def test_stuck_encoder_fades_the_aid_then_the_release_trips():
    # A frozen encoder while walking looks like a sudden standstill: the observer
    # sees no motion, so eq. (5)'s terms in v and F_hat vanish and the aid decays
    # with Q (1 Hz: below 1 N after 1 s, 6 time constants of 0.16 s). When it
    # unfreezes, the position has jumped by the distance travelled: encoder jump.
    res, _ = run([Fault("stuck", K_FAULT, K_FAULT + 1500)])
    q = res.record
    assert np.max(np.abs(q.force[K_FAULT + 1000:K_FAULT + 1500])) < 1.0
    assert res.first_fault == FAULT_ENCODER_JUMP
    assert int(np.argmax(q.fault != FAULT_NONE)) == K_FAULT + 1500
    assert_commands_safe(res)


def test_run_of_missed_deadlines_trips_safe_state():
    # Each read takes 1.2 ms (> the 1 ms period): every period finishes late, and the
    # lateness grows into lost periods (skipped, never run in a burst). The drives are
    # still fed, late; once no period has finished on time for more than the 20 ms
    # drive timeout, the loop cannot keep its rate: FAULT_DEADLINE.
    res, _ = run([Fault("slow", K_FAULT, K_FAULT + 60, value=1.2e-3)])
    assert res.first_fault == FAULT_DEADLINE, res.reason
    q = res.record
    k_trip = int(np.argmax(q.fault != FAULT_NONE))
    assert np.all(q.flags[K_FAULT:k_trip] & (F_MISSED | F_SKIPPED))  # nothing on time since
    on_time_end = q.done[K_FAULT - 1]
    ran = np.flatnonzero((q.flags[:k_trip + 1] & F_SKIPPED) == 0)
    # the trip is the first period that woke more than the drive timeout after it
    over = ran[q.wake[ran] - on_time_end > RunnerConfig().drive_timeout]
    assert over[0] == k_trip
    assert res.lost_periods > 0
    assert_commands_safe(res)


def test_single_missed_deadline_is_counted_only():
    # One read of 2.5 ms: that period ends 1.5 ms late, the next one is lost
    # (skipped), the one after is on time again: no trip.
    res, _ = run([Fault("slow", K_FAULT, K_FAULT + 1, value=2.5e-3)])
    assert res.first_fault == FAULT_NONE
    assert res.deadline_misses == 1 and res.lost_periods == 1
    assert res.record.flags[K_FAULT + 1] == F_SKIPPED and res.record.flags[K_FAULT + 2] == 0


def test_activate_recovers_after_a_latched_fault():
    # Recovery rule: only a deliberate activate() (a new run) leaves the safe state.
    clock = VirtualClock()
    sim = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), WALK)
    ctl = CompliantController(ControllerConfig())
    faulty = FaultyBase(sim, [Fault("nan", 1000, 1001)], clock=clock)
    first = Runner(faulty, ctl, clock=clock).run(2.0)
    assert first.first_fault == FAULT_POSITION_NONFINITE and ctl.in_safe_state
    second = Runner(sim, ctl, clock=clock).run(2.0)  # activate() at the start of run
    assert second.first_fault == FAULT_NONE
    assert np.max(np.abs(second.record.force[:, 0])) > 10.0  # aid is back (walk at 0.5 m/s)


# --- faults of the world: the reaction is a bounded loop, no trip -----------------------

def test_ignored_wheel_motor_fault_stays_bounded_and_comes_to_rest():
    # Without drive status the controller cannot see a dead motor: the missing
    # wheel force looks like a push and is partly aided. Measured: the walk still
    # happens, the base turns a little (|yaw rate| < 0.5 rad/s) and coasts to rest.
    for wheel, axis in ((0, "x"), (2, "y")):
        res, _ = run(operator=walk(axis, 0.5, accel=0.5, hold=2.0, start=0.5), duration=10.0,
                     setup=lambda s, w=wheel: s.ignore_wheel(w))
        assert res.first_fault == FAULT_NONE
        assert np.max(np.abs(res.record.truth_velocity[:, 2])) < 1.0
        assert_commands_safe(res)
        assert_at_rest_at_end(res)


def test_sudden_load_36_to_500_kg():
    # 464 kg put on the walking base (LoadModel: 1 % rolling resistance): real >> nominal
    # keeps eq. (20)'s rule, the base just feels heavier; momentum kept at the pick-up.
    res, sim = run(duration=12.0, events=[(K_FAULT, lambda s: s.carry(LoadModel(mass=464.0)))])
    assert sim.params.mass == pytest.approx(500.5)
    assert res.first_fault == FAULT_NONE
    v = res.record.truth_velocity[:, 0]
    assert v[K_FAULT] == pytest.approx(v[K_FAULT - 1] * 36.5 / 500.5, rel=0.05)
    assert_commands_safe(res)
    assert_at_rest_at_end(res)


def test_wall_collision_is_bounded_and_settles():
    # Walked into a stiff wall 1 m ahead (1e5 N/m): the wall's reaction enters the
    # observer like a push and is aided, but the person keeps pushing into it.
    # Penetration bound: an undamped impact at 0.5 m/s of 36.5 kg on 1e5 N/m
    # compresses v sqrt(m / k) = 9.6 mm; the contact damping only lowers it.
    res, _ = run(duration=10.0, operator=walk("x", 0.5, accel=0.5, hold=4.0, start=0.5),
                 setup=lambda s: s.add_wall(offset=-1.0))
    pose = res.record.truth_world_pose
    assert res.first_fault == FAULT_NONE
    assert np.max(pose[:, 0]) < 1.0 + 0.5 * math.sqrt(36.5 / 1e5)
    assert np.min(res.record.truth_push[:, 0]) < -50.0  # it did hit the wall
    assert_commands_safe(res)
    assert_at_rest_at_end(res)


def test_500_newton_shove_fades_the_aid():
    # 500 N for 0.2 s: 2.7 m/s, above the speed fade's upper end (1.25 m/s), so the
    # aid is zero (Section IX-A) while the controller's speed is above it (the
    # fade acts on the controller's filtered speed); then it coasts to rest.
    res, _ = run(operator=Operator(push=step("x", 500.0, 0.5, 0.7)), duration=14.0)
    q = res.record
    assert np.max(q.truth_velocity[:, 0]) > 2.5
    fast = np.hypot(q.velocity[:, 0], q.velocity[:, 1]) > 1.25
    assert fast.sum() > 500
    assert np.all(q.aid_factor[fast, 0] == 0.0)
    assert res.first_fault == FAULT_NONE
    assert_commands_safe(res)
    assert_at_rest_at_end(res)


# --- protocol pieces ---------------------------------------------------------------------

def test_simulated_wheel_base_implements_the_protocol():
    sim = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)))
    assert isinstance(sim, WheelBase)
    with pytest.raises(ParameterError, match="wheel_force"):
        sim.write([0.0, math.nan, 0.0])
    with pytest.raises(ParameterError, match="wheel_force"):
        sim.write([0.0, 0.0])


def test_current_drive_divides_by_the_force_constant():
    written = []

    class Drive:
        dt = DT
        geometry = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0))).geometry

        def write(self, current):
            written.append(np.array(current))

    drive = CurrentDrive(Drive(), (2.0, 4.0, 8.0))
    drive.write(np.array([8.0, 8.0, 8.0]))
    np.testing.assert_array_equal(written[0], [4.0, 2.0, 1.0])
    with pytest.raises(ParameterError, match="force_constant"):
        CurrentDrive(Drive(), 0.0)


def test_runner_rejects_bad_configuration():
    sim = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)))
    with pytest.raises(ParameterError, match="dt"):
        Runner(sim, CompliantController(ControllerConfig(dt=2e-3)))
    with pytest.raises(ParameterError, match="drive_timeout"):
        RunnerConfig(drive_timeout=0.0)
    with pytest.raises(ParameterError, match="drive_timeout"):
        Runner(sim, CompliantController(ControllerConfig()), RunnerConfig(drive_timeout=0.5e-3))
    with pytest.raises(ParameterError, match="priority"):
        RunnerConfig(priority=100)
    with pytest.raises(ParameterError, match="deadline"):
        RunnerConfig(deadline=1.5)
    with pytest.raises(ParameterError, match="kind"):
        Fault("melt", 0)


@pytest.mark.slow  # end-to-end: identification and two felt walks through the runtime
def test_encoder_noise_couples_the_decoupled_controller_not_the_wheel_model():
    # Half a count of encoder noise on the even omni base, all three axes compliant,
    # the felt walk along x through the runtime. The decoupled controller answers the
    # noise on y and phi (up to 19 N, below static friction at rest) and, while x moves,
    # that broke the rear wheel (held at zero force by symmetry) free: measured felt
    # mass 19.29 kg (-10 % from eq. (28)'s 21.5) and a 0.43 rad/s yaw, before the safety
    # layer and fitted per sample. The per-wheel nominal, identified through the drive
    # protocol, models the wheels the noise moves: 21.62 kg, yaw below 0.01 rad/s. Bounds: the core issue's 5 %, and
    # 0.05 rad/s (5x the wheel model's, 1/8 of the decoupled one's).
    import dataclasses

    from ropod.identify.wheels import identify_wheels_on

    duration = 40.0
    nominal = identify_wheels_on(SimulatedWheelBase(world("felt", duration).params)).nominal()
    fits, yaw = {}, {}
    for name, cfg in (("decoupled", ControllerConfig()),
                      ("wheel", dataclasses.replace(ControllerConfig(), wheel_nominal=nominal))):
        q = Runner(world("felt", duration, noise_counts=0.5), CompliantController(cfg),
                   clock=VirtualClock()).run(duration).record
        fits[name] = fit_felt_run(q.t_hw, q.truth_velocity, q.truth_push, "x")
        yaw[name] = np.max(np.abs(q.truth_velocity[:, 2]))
    assert fits["wheel"].mass == pytest.approx(21.5, rel=0.05)
    assert yaw["wheel"] < 0.05
    # the decoupled controller's problem was real (19.29 kg, 0.43 rad/s); the safety layer's
    # friction along the twist and sustain rule (docs/safety.md) remove it: measured 21.61 kg
    assert fits["decoupled"].mass == pytest.approx(21.5, rel=0.05)


def test_a_ring_record_is_the_tail_of_the_whole_one():
    # the same run kept whole and as a ring of 700 periods (history, what a run without an end
    # keeps): the ring holds the whole record's last 700 rows, in order; a slow read at read
    # 1397 loses the periods after it, across the ring's wrap at period 1400
    def go(**kwargs):
        clock = VirtualClock()
        sim = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), WALK)
        base = FaultyBase(sim, [Fault("slow", 1397, 1398, value=5.5e-3)], clock=clock)
        return Runner(base, CompliantController(ControllerConfig()), clock=clock).run(2.0, **kwargs)
    whole, ring = go(), go(history=700)
    assert ring.periods == whole.periods == 2000
    skipped = np.flatnonzero(whole.record.flags & F_SKIPPED)
    assert skipped.size and skipped.min() < 1400 <= skipped.max(), skipped  # across the wrap
    for name in ("timepts", "wake", "t_hw", "position", "f_ext_hat", "wheel_force", "flags", "fault"):
        np.testing.assert_array_equal(getattr(ring.record, name), getattr(whole.record, name)[-700:],
                                      err_msg=name)
    assert ring.lost_periods == np.count_nonzero(whole.record.flags[-700:] & F_SKIPPED)


def test_on_period_ends_a_run_without_an_end():
    clock = VirtualClock()
    sim = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), WALK)
    runner = Runner(sim, CompliantController(ControllerConfig()), RunnerConfig(callback_every=10), clock=clock)
    result = runner.run(math.inf, on_period=lambda k, rec: k >= 1230, history=500)
    assert result.periods == 1230 and result.record.timepts.shape == (500,)
    assert result.record.timepts[-1] == pytest.approx(1.230, abs=1e-12) and not sim.enabled
    with pytest.raises(ParameterError, match="duration"):
        runner.run(math.inf)  # without a ring an endless run has no record to keep

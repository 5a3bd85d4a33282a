"""The loopback base: the simulated base in a second process, over UDP, on the real clock.

These runs take real time (seconds) and depend on the machine's scheduling,
so they assert what must hold on any machine that keeps a 1 kHz loop at all;
the 60 s jitter and felt-mass figures are measured with ``ropod run
--loopback`` and reported in docs/runtime.md.
"""

import time

import numpy as np
import pytest

from ropod.control.controller import FAULT_BASE, FAULT_DEADLINE, FAULT_NONE, CompliantController, ControllerConfig
from ropod.interface import WheelBase
from ropod.params import ParameterError
from ropod.runtime.loopback import LoopbackBase
from ropod.runtime.runner import Runner, RunnerConfig
from ropod.runtime.scenarios import factory

# CI shares two cores between pytest, the server and whatever else runs: a
# scheduling stall of a few ms must not fail a test of the transport, so these
# runs accept 20 ms gaps (max_dt) and 20 late periods in a row; the default
# limits (5 ms, 3) are tested deterministically in test_runtime.py.
TOLERANT = ControllerConfig(max_dt=0.02)
TOLERANT_RUNNER = RunnerConfig(max_missed=20)


def test_loopback_walk_runs_at_rate_and_moves_the_robot():
    duration = 3.0
    with LoopbackBase(factory("walk", duration)) as base:
        assert isinstance(base, WheelBase)
        res = Runner(base, CompliantController(TOLERANT), TOLERANT_RUNNER).run(duration)
    q = res.record
    assert res.first_fault == FAULT_NONE, (res.reason, res.summary())
    assert res.periods == 3000
    # the walk reaches 0.5 m/s at 1.5 s (0.5 m/s^2 from 0.5 s): the hand holds it within
    # a few % (the same operator in-process holds 0.499-0.526 m/s)
    v = q.truth_velocity[2000:2900, 0]
    assert np.nanmin(v) > 0.45 and np.nanmax(v) < 0.56
    # every sample arrived with its own hardware time (ticks of 1 ms)
    fresh = np.isfinite(q.t_hw)
    assert np.allclose(np.round(q.t_hw[fresh] / 1e-3), q.t_hw[fresh] / 1e-3, atol=1e-9)
    # the estimate is the push the person gives (within the observer's bias, 10 N)
    assert abs(np.nanmean(q.f_ext_hat[2000:2900, 0] - q.truth_push[2000:2900, 0])) < 10.0


def test_lost_replies_are_counted_and_ridden_through():
    # 2 % of the server's replies dropped (seeded): about 40 of 2000 reads fail
    # (binomial, 99.99 % within 15..75); 5 in a row (the stale limit) has odds 1e-5.
    duration = 2.0
    with LoopbackBase(factory("walk", duration), drop=0.02, seed=3) as base:
        res = Runner(base, CompliantController(TOLERANT), TOLERANT_RUNNER).run(duration)
    assert res.first_fault == FAULT_NONE, res.reason
    assert 15 <= res.read_failures <= 75


def test_server_watchdog_zeroes_forces_when_commands_stop():
    # One command of 60 N along x (wheel forces J (J^T J)^-1 F), then only reads:
    # the drives hold it for the 20 ms watchdog, then apply zero. 60 N - 26.9 N of
    # static/Coulomb friction on 36.5 kg for 20 ms is 0.018 m/s; without the
    # watchdog it would reach 0.9 m/s in 1 s. It must come back to rest.
    with LoopbackBase(factory("idle", 5.0), timeout=0.1) as base:  # patient reads: no runner here
        base.enable()
        base.write(base.geometry.wheel_forces([60.0, 0.0, 0.0]))
        speeds = []
        for _ in range(400):
            base.read()
            speeds.append(base.truth.velocity[0])
            time.sleep(0.002)
        base.disable()
    assert 0.005 < max(speeds) < 0.05
    assert speeds[-1] == 0.0


def test_corrupt_command_gives_zero_force_not_the_last_one():
    # 60 N along x would break the base away (static 26.9 N) and reach 0.013 m/s in
    # 15 ms; a NaN command right after it must leave the drives at zero. At most
    # the tick the good command landed in acts: 1 ms of 33 N net is 0.9 mm/s.
    with LoopbackBase(factory("idle", 5.0), timeout=0.1) as base:
        base.enable()
        base.write(base.geometry.wheel_forces([60.0, 0.0, 0.0]))
        base.write(np.full(3, np.nan))
        speeds = []
        for _ in range(30):
            base.read()
            speeds.append(abs(base.truth.velocity[0]))
            time.sleep(0.001)
        base.disable()
    assert max(speeds) < 0.002


def test_dead_server_trips_the_base_fault():
    # The server process dies at 0.1 s: reads time out (or the socket reports the
    # port unreachable); after max_dt (5 ms) without an answer: FAULT_BASE, zero
    # commands, and the run still ends cleanly (its final zero write and disable
    # cannot reach anyone, which the runner reports instead of raising). Under
    # load the half-period read timeouts can make 3 periods in a row late first:
    # then the verdict is FAULT_DEADLINE, as safe and as documented.
    with LoopbackBase(factory("walk", 5.0)) as base:
        def kill(k, rec):
            if k == 100:
                base._proc.kill()  # SIGKILL, asynchronous: no join inside the period
        res = Runner(base, CompliantController(ControllerConfig()),
                     RunnerConfig(callback_every=1)).run(0.3, on_period=kill)
    assert res.first_fault in (FAULT_BASE, FAULT_DEADLINE), res.reason
    # within max_dt (5 ms) of the kill, plus up to 25 ms of a CI scheduling stall
    assert 0.1 < res.fault_time < 0.13, res.summary()
    # every period after the kill failed its read or was skipped (a few replies may
    # have been in flight when the process died)
    assert res.read_failures + res.skipped_periods >= 190, res.summary()
    k_trip = int(np.argmax(res.record.fault != FAULT_NONE))
    assert np.all(res.record.wheel_force[k_trip:] == 0.0)


def test_factory_must_build_a_simulated_wheel_base():
    with pytest.raises(ParameterError, match="SimulatedWheelBase"):
        LoopbackBase(dict)

"""Benchmark: ropod's real-time update, 60 s closed loop and 10^4-robot batch.

One command, ``python benchmarks/bench.py`` (``--quick`` for a shorter run,
``--json PATH`` to write the numbers). Every figure is measured in this run
next to a baseline measured in the same run, and printed with its target,
pass/fail and the speed-up (baseline time / ropod time):

(a) one ``CompliantController.update(t, position)`` call (three axes), p50 and
    p99 in us; target p99 <= 2 us. Baseline: one controller period of the
    python-control model, ``updfcn`` + ``outfcn`` of its discrete ``nlsys``.
(b) wall time of 60 s of closed loop at 1 kHz for one robot,
    ``simulate(TABLE_I.value, walk("x", 0.8), 60.0)``, first call (JIT
    compile or cache load) excluded; target <= 0.02 s. Baseline:
    ``control.input_output_response`` on the interconnected ``nlsys`` closed
    loop, timed over a shorter horizon and scaled linearly to 60 s.
(d) a stability map of 10^6 designs (real mass 36-500 kg x nominal/real 0.5-1.5
    x observer bandwidth 0.1-10 Hz, impedance), ``ropod.analysis.maps``; target
    <= 1 s. Baseline: the poles of the python-control
    closed loop (``analysis.loops.closed_loop(...).poles()``) per point, timed
    on a few points and scaled to 10^6.
(c) ``simulate_batch`` of 10^4 robots with random real masses, cost per
    axis-step in ns = wall / (robots * 3 * steps); target <= 6 ns. Baseline:
    the same loop vectorised with numpy over the batch (one Python iteration
    per period, every operation on (robots, 3) arrays) -- what one writes for
    a sweep; running 10^4 ``nlsys`` loops instead would cost 10^4 times (b).

The baseline is the same closed loop written the way a python-control user
would: a discrete-time (``dt = 0.001``) ``nlsys`` for the controller (encoder
velocity, its 20 Hz low-pass L, the observer with first-order Q at 1 Hz,
eq. (5)), one for the plant (eq. (1), forward Euler with stick at rest) and
one for the person's hand, joined by ``control.interconnect``. Its equations
are checked against ``ropod.sim.closed_loop.simulate`` before any timing is
trusted: the velocity trajectories for a 40 N step push (ideal encoders) and
for the timed walk, and the final velocities of the batch, must agree to
within a few percent (5 %) of the peak speed.

The benchmark reports; it does not gate: the exit code is 0 unless it crashes.
"""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import control as ct
import numpy as np
import typer
from rich.console import Console
from rich.table import Table

import ropod
from ropod._jit import JIT
from ropod.control import CompliantController, ControllerConfig
from ropod.params import AXES, SAMPLE_TIME, TABLE_I, AxisParams, RobotParams
from ropod.plant.decoupled import plant_params
from ropod.plant.sensors import IDEAL, Encoders
from ropod.sim.closed_loop import simulate, simulate_batch
from ropod.sim.operator import Operator, free_push, step, walk

DT = SAMPLE_TIME               # control period (s), the TURTLE's 1 kHz
HORIZON = 60.0                 # (b) simulated time (s)
BATCH_MASS_RANGE = (36.0, 500.0)  # (c) real mass on x and y (kg), uniform
SEED = 0

TARGET_UPDATE_P99_US = 2.0     # (a) the second speed step's (the first's: 5 us)
TARGET_SIMULATE_S = 0.02       # (b) (the first's: 0.1 s)
TARGET_BATCH_NS = 6.0          # (c) N = 10^4, 2 threads (the first's: 20 ns)
TARGET_MAP_S = 1.0             # (d) 10^6 points (the first's: 10 s)
MAP_GRID = 100                 # (d) points per dimension: 100^3 = 10^6
AGREEMENT_TOLERANCE = 0.05     # baseline vs ropod: max |dv| / peak |v|, "a few percent"
# The baseline writes the thesis's loop (observer + eq. 5), so ropod runs the same
# controller here: without its safety features (speed fade, acceleration and wheel
# limits), which the baseline does not have.
CONFIG = ControllerConfig().without_safety()


@dataclass(frozen=True)
class RunSize:
    """How long each measurement runs.

    update_calls: timed calls of (a) after ``update_warmup`` untimed ones.
    simulate_repeats: timed repeats of (b) (median reported).
    baseline_horizon: simulated time (s) of the timed nlsys run, scaled to 60 s.
    step_horizon: simulated time (s) of the 40 N step agreement check.
    batch_robots: robots in (c); batch_horizon: its simulated time (s), ropod
        and numpy baseline alike; batch_repeats: timed repeats (median reported).
    """

    update_calls: int
    update_warmup: int
    simulate_repeats: int
    baseline_horizon: float
    step_horizon: float
    batch_robots: int
    batch_horizon: float
    batch_repeats: int


FULL = RunSize(30_000, 5_000, 7, 2.0, 3.0, 10_000, 1.0, 3)
QUICK = RunSize(20_000, 2_000, 3, 1.0, 2.0, 10_000, 1.0, 1)
# numba off (NUMBA_DISABLE_JIT=1): the kernels run as Python, about 100x slower
NO_JIT = RunSize(20_000, 2_000, 1, 1.0, 2.0, 100, 1.0, 1)


# --- the baseline: the same loop in numpy, shaped (..., 3) over x, y, phi --------------


@dataclass(frozen=True)
class BaselineParams:
    """Constants of the baseline loop; per-axis arrays broadcast against (..., 3).

    Controller (from :class:`ControllerConfig`, impedance on all axes, x_ref = 0):
    mass_nominal (kg, kg m^2), damping_nominal (N s/m, N m s/rad),
    coulomb_nominal (N, N m); gain k = M_n / M_d (1); damping_law = D_n - k D_d
    (N s/m, N m s/rad); coulomb_law = F_c,n - k F_c,d (N, N m); pole_q
    a = exp(-g T) of Q (1); gain_acc c = (1 - a) / (a T) (1/s); pole_v a_v of
    the velocity low-pass L (1); deadband of sign(v) (m/s, rad/s).
    Plant (eq. 1): mass_real, damping_real, coulomb_real, shape (3,) or (B, 3);
    resolution: encoder count (m, m, rad), 0 for ideal.
    Hand: tracking (bool), kp (N s/m), ki (N/m), max_force (N, N m). dt (s).
    """

    mass_nominal: np.ndarray
    damping_nominal: np.ndarray
    coulomb_nominal: np.ndarray
    gain: np.ndarray
    damping_law: np.ndarray
    coulomb_law: np.ndarray
    pole_q: float
    gain_acc: float
    pole_v: float
    deadband: np.ndarray
    mass_real: np.ndarray
    damping_real: np.ndarray
    coulomb_real: np.ndarray
    resolution: np.ndarray
    tracking: bool
    kp: np.ndarray
    ki: np.ndarray
    max_force: np.ndarray
    dt: float


def axis_values(robot: RobotParams, field: str) -> np.ndarray:
    """One parameter (``mass``, ``damping`` or ``coulomb``) of x, y, phi as (3,)."""
    return np.array([getattr(robot.axis(a), field) for a in AXES])


def baseline_params(config: ControllerConfig, reals: list[RobotParams], operator: Operator,
                    encoders: Encoders) -> BaselineParams:
    """Pack the baseline's constants; one robot gives (3,) plant arrays, B robots (B, 3)."""
    if config.law != "impedance" or tuple(config.compliant_axes) != AXES or config.observer.order != 1:
        raise ValueError("the baseline implements impedance on all axes with first-order Q only")
    resolution = encoders.resolution_array()
    if resolution.any() and not resolution.all():
        raise ValueError("the baseline quantises either all axes or none")

    def real(field: str) -> np.ndarray:
        values = np.array([axis_values(r, field) for r in reals])
        return values[0] if len(reals) == 1 else values

    mass_nominal = axis_values(config.nominal, "mass")
    gain = mass_nominal / axis_values(config.desired, "mass")
    # Q_1(z) = (1 - a) z / (z - a), a = exp(-g T), g = 2 pi 1 Hz (observer.py)
    pole_q = float(np.exp(-2.0 * np.pi * config.observer.bandwidth_hz * config.dt))
    pole_v = 0.0 if np.isinf(config.velocity_cutoff_hz) else float(
        np.exp(-2.0 * np.pi * config.velocity_cutoff_hz * config.dt))
    return BaselineParams(
        mass_nominal=mass_nominal,
        damping_nominal=axis_values(config.nominal, "damping"),
        coulomb_nominal=axis_values(config.nominal, "coulomb"),
        gain=gain,
        damping_law=axis_values(config.nominal, "damping") - gain * axis_values(config.desired, "damping"),
        coulomb_law=axis_values(config.nominal, "coulomb") - gain * axis_values(config.desired, "coulomb"),
        pole_q=pole_q,
        gain_acc=(1.0 - pole_q) / (pole_q * config.dt),
        pole_v=pole_v,
        deadband=np.array(tuple(config.friction_deadband)),
        mass_real=real("mass"),
        damping_real=real("damping"),
        coulomb_real=real("coulomb"),
        resolution=resolution,
        tracking=operator.tracking,
        kp=np.array(operator.kp, dtype=float),
        ki=np.array(operator.ki, dtype=float),
        max_force=np.array(operator.max_force, dtype=float),
        dt=config.dt,
    )


N_BASELINE_CONTROLLER_STATE = 6  # position_prev, v_law, Q v, L force, Q L force, F_in (rows)


def baseline_controller_step(bp: BaselineParams, state: np.ndarray, position: np.ndarray):
    """One controller period: (next state, body wrench (N, N, N m)).

    state: (6, ..., 3) rows position_prev (m, rad), v_law (m/s, rad/s),
    Q v (m/s, rad/s), L force path (N, N m), Q L force path (N, N m) and
    F_in, the wrench of the last period (N, N m). position: encoders (..., 3).
    """
    position_prev, v_law_prev, q_velocity, l_force, q_force, f_in = state
    velocity = (position - position_prev) / bp.dt
    v_law = bp.pole_v * v_law_prev + (1.0 - bp.pole_v) * velocity
    sgn_v = np.clip(v_law / bp.deadband, -1.0, 1.0)
    # Q_1 v and the filtered acceleration Q_1 D v = c (v - Q_1 v)
    v_filtered = bp.pole_q * q_velocity + (1.0 - bp.pole_q) * v_law
    acceleration = bp.gain_acc * (v_law - v_filtered)
    # Q_1 L (F_c,n sgn(v) - F_in)
    l_next = bp.pole_v * l_force + (1.0 - bp.pole_v) * (bp.coulomb_nominal * sgn_v - f_in)
    q_next = bp.pole_q * q_force + (1.0 - bp.pole_q) * l_next
    # (14) F_hat = Q L [M_n a + D_n v + F_c,n sgn(v) - F_in]  (L already applied to v)
    f_ext_hat = bp.mass_nominal * acceleration + bp.damping_nominal * v_filtered + q_next
    # (5) F = (k - 1) F_hat + (D_n - k D_d) v + (F_c,n - k F_c,d) sgn(v), x_ref = 0
    force = (bp.gain - 1.0) * f_ext_hat + bp.damping_law * v_law + bp.coulomb_law * sgn_v
    return np.stack((position, v_law, v_filtered, l_next, q_next, force)), force


def baseline_plant_step(bp: BaselineParams, position, velocity, force):
    """(1) M a + D v + F_c sign(v) = F over one period: (position, velocity) next.

    Forward Euler on v, trapezoid on x; an axis at rest sticks while
    |F| <= F_c, and a step that would reverse the velocity stops it at 0.
    """
    moving = velocity != 0.0
    direction = np.where(moving, np.sign(velocity), np.sign(force))
    slides = moving | (np.abs(force) > bp.coulomb_real)
    accel = np.where(slides, (force - bp.damping_real * velocity - bp.coulomb_real * direction)
                     / bp.mass_real, 0.0)
    velocity_next = velocity + bp.dt * accel
    velocity_next = np.where(moving & (velocity_next * velocity < 0.0), 0.0, velocity_next)
    return position + 0.5 * bp.dt * (velocity + velocity_next), velocity_next


def baseline_encoders(bp: BaselineParams, position):
    """Encoder reading round(x / q) q (m, m, rad); the true position when ideal."""
    if not bp.resolution.any():
        return position
    return bp.resolution * np.floor(position / bp.resolution + 0.5)


def baseline_hand(bp: BaselineParams, integral, scripted, target, velocity):
    """The person: (next integral (m, rad), push (N, N m)), as ``operator_push``."""
    if not bp.tracking:
        return integral, scripted
    error = target - velocity
    hand = bp.kp * error + bp.ki * (integral + error * bp.dt)
    saturated = np.abs(hand) > bp.max_force
    integral_next = np.where(saturated, integral, integral + error * bp.dt)  # no wind-up
    return integral_next, scripted + np.clip(hand, -bp.max_force, bp.max_force)


def signals(name: str) -> list[str]:
    """Signal names ``name[0..2]`` of one x, y, phi vector."""
    return [f"{name}[{i}]" for i in range(3)]


def baseline_controller_nlsys(bp: BaselineParams) -> ct.NonlinearIOSystem:
    """The controller as a discrete nlsys: encoder positions -> body wrench (direct feedthrough)."""
    n = N_BASELINE_CONTROLLER_STATE

    def update(t, x, u, params):
        return baseline_controller_step(bp, x.reshape(n, 3), u)[0].ravel()

    def output(t, x, u, params):
        return baseline_controller_step(bp, x.reshape(n, 3), u)[1]

    return ct.nlsys(update, output, inputs=signals("position"), outputs=signals("force"),
                    states=3 * n, dt=bp.dt, name="controller")


def baseline_loop(bp: BaselineParams) -> ct.InterconnectedSystem:
    """Controller + plant + hand joined by signal name; inputs scripted push and target velocity."""

    def plant_update(t, x, u, params):
        return np.concatenate(baseline_plant_step(bp, x[:3], x[3:], u[:3] + u[3:]))

    def plant_output(t, x, u, params):
        return np.concatenate((baseline_encoders(bp, x[:3]), x[3:]))

    def hand_update(t, x, u, params):
        return baseline_hand(bp, x, u[:3], u[3:6], u[6:])[0]

    def hand_output(t, x, u, params):
        return baseline_hand(bp, x, u[:3], u[3:6], u[6:])[1]

    plant = ct.nlsys(plant_update, plant_output, inputs=signals("force") + signals("push"),
                     outputs=signals("position") + signals("velocity"), states=6, dt=bp.dt,
                     name="plant")
    hand = ct.nlsys(hand_update, hand_output,
                    inputs=signals("scripted") + signals("target") + signals("velocity"),
                    outputs=signals("push"), states=3, dt=bp.dt, name="hand")
    return ct.interconnect([baseline_controller_nlsys(bp), plant, hand],
                           inplist=signals("scripted") + signals("target"),
                           outlist=signals("velocity"), dt=bp.dt, name="closed_loop")


def baseline_response(bp: BaselineParams, operator: Operator, duration: float):
    """Simulate the nlsys loop with ``input_output_response``: (velocity (N, 3), wall ns)."""
    loop = baseline_loop(bp)
    timepts = np.arange(int(round(duration / bp.dt))) * bp.dt
    push, target = operator.sample(timepts)
    inputs = np.vstack((push.T, target.T))
    start = time.perf_counter_ns()
    response = ct.input_output_response(loop, timepts, inputs, np.zeros(loop.nstates))
    wall = time.perf_counter_ns() - start
    return response.outputs.T, wall


def baseline_batch(bp: BaselineParams, operator: Operator, duration: float):
    """The numpy-vectorised batch loop: (final velocity (B, 3), wall ns)."""
    n_steps = int(round(duration / bp.dt))
    push, target = operator.sample(np.arange(n_steps) * bp.dt)
    shape = bp.mass_real.shape
    controller = np.zeros((N_BASELINE_CONTROLLER_STATE,) + shape)
    position, velocity, integral = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    start = time.perf_counter_ns()
    for k in range(n_steps):
        controller, force = baseline_controller_step(bp, controller, baseline_encoders(bp, position))
        integral, hand = baseline_hand(bp, integral, push[k], target[k], velocity)
        position, velocity = baseline_plant_step(bp, position, velocity, force + hand)
    return velocity, time.perf_counter_ns() - start


# --- measurements ------------------------------------------------------------------------


def timer_floor_ns(n: int = 20_000) -> float:
    """Median cost (ns) of two back-to-back perf_counter_ns calls (included in (a))."""
    clock = time.perf_counter_ns
    samples = []
    for _ in range(n):
        t0 = clock()
        samples.append(clock() - t0)
    return float(np.median(samples))


def time_each(call: Callable, args: list[tuple], n_warmup: int) -> tuple[np.ndarray, list]:
    """Wall time (ns) of each ``call(*args[k])`` after the first ``n_warmup``, and all results.

    Only the call itself sits between the two clock reads (plus the timer floor).
    Results are copied after the clock read: ``update()`` returns its own
    output buffer, overwritten by the next call.
    """
    clock = time.perf_counter_ns
    results = [np.array(call(*a), copy=True) for a in args[:n_warmup]]
    samples = []
    for a in args[n_warmup:]:
        t0 = clock()
        result = call(*a)
        t1 = clock()
        samples.append(t1 - t0)
        results.append(np.array(result, copy=True))
    return np.array(samples, dtype=np.int64), results


def agreement(v_ropod: np.ndarray, v_baseline: np.ndarray) -> dict:
    """Max velocity difference over the run (m/s or rad/s) and relative to ropod's peak speed."""
    diff = float(np.max(np.abs(v_ropod - v_baseline)))
    peak = float(np.max(np.abs(v_ropod)))
    return {"max_abs_velocity_diff": diff, "peak_velocity": peak,
            "relative": diff / peak if peak > 0.0 else 0.0}


def measure_update(size: RunSize, real: RobotParams, operator: Operator, console: Console) -> dict:
    """(a) one update() call vs one nlsys controller period, on a recorded walk."""
    n_total = size.update_warmup + size.update_calls
    encoders = Encoders()
    recorded = simulate(real, operator, n_total * DT, CONFIG, encoders=encoders)
    resolution = encoders.resolution_array()
    readings = [np.ascontiguousarray(r) for r in resolution * np.floor(recorded.position / resolution + 0.5)]
    args = [(k * DT, reading) for k, reading in enumerate(readings)]

    controller = CompliantController(CONFIG)
    controller.activate()
    ropod_ns, forces = time_each(controller.update, args, size.update_warmup)
    force_diff = float(np.max(np.abs(np.array(forces) - recorded.force)))

    bp = baseline_params(CONFIG, [real], operator, encoders)
    sys = baseline_controller_nlsys(bp)
    state = np.zeros(sys.nstates)

    def baseline_period(t, position):
        nonlocal state
        force = sys.outfcn(t, state, position, sys.params)
        state = sys.updfcn(t, state, position, sys.params)
        return force

    baseline_ns, baseline_forces = time_each(baseline_period, args, size.update_warmup)
    baseline_diff = float(np.max(np.abs(np.array(baseline_forces) - recorded.force)))
    console.print(f"(a) replaying simulate()'s encoder readings: max |force - simulate force| = "
                  f"{force_diff:.3g} N for update() (fault {controller.reason!r}), "
                  f"{baseline_diff:.3g} N for the nlsys controller")
    p50, p99 = np.percentile(ropod_ns, [50, 99]) / 1e3
    b50, b99 = np.percentile(baseline_ns, [50, 99]) / 1e3
    return {"p50_us": float(p50), "p99_us": float(p99), "max_us": float(ropod_ns.max() / 1e3),
            "baseline_p50_us": float(b50), "baseline_p99_us": float(b99),
            "calls": size.update_calls, "force_replay_max_diff_N": force_diff,
            "baseline_force_replay_max_diff_N": baseline_diff,
            "fault": controller.reason}


def measure_simulate(size: RunSize, real: RobotParams, operator: Operator) -> dict:
    """(b) 60 s of closed loop vs the nlsys loop over a shorter horizon, scaled."""
    simulate(real, operator, HORIZON, CONFIG)  # first call: JIT compile or cache load, not timed
    walls = []
    for _ in range(size.simulate_repeats):
        start = time.perf_counter_ns()
        response = simulate(real, operator, HORIZON, CONFIG)
        walls.append(time.perf_counter_ns() - start)
    wall_s = float(np.median(walls)) / 1e9

    bp = baseline_params(CONFIG, [real], operator, Encoders())
    v_baseline, baseline_ns = baseline_response(bp, operator, size.baseline_horizon)
    short = simulate(real, operator, size.baseline_horizon, CONFIG)
    baseline_s = baseline_ns / 1e9 * HORIZON / size.baseline_horizon
    return {"wall_s": wall_s, "wall_min_s": min(walls) / 1e9, "repeats": size.simulate_repeats,
            "first_fault": response.reason,
            "baseline_wall_s": baseline_s, "baseline_horizon_s": size.baseline_horizon,
            "baseline_step_us": baseline_ns / 1e3 / len(v_baseline),
            "walk_agreement": agreement(short.velocity, v_baseline)}


def measure_step_agreement(size: RunSize, real: RobotParams) -> dict:
    """The 40 N step push on x with ideal encoders: ropod ``simulate`` vs the nlsys loop."""
    operator = free_push(step("x", 40.0, start=0.1, stop=1.1), label="40 N step on x")
    ropod_response = simulate(real, operator, size.step_horizon, CONFIG, encoders=IDEAL)
    bp = baseline_params(CONFIG, [real], operator, IDEAL)
    v_baseline, _ = baseline_response(bp, operator, size.step_horizon)
    return agreement(ropod_response.velocity, v_baseline)


def measure_batch(size: RunSize, operator: Operator) -> dict:
    """(c) a batch of robots, masses uniform on x and y (seeded), vs the numpy-vectorised loop."""
    rng = np.random.default_rng(SEED)
    masses = rng.uniform(*BATCH_MASS_RANGE, size=(size.batch_robots, 2))
    base = TABLE_I.value
    reals = [RobotParams(AxisParams(m_x, base.x.damping, base.x.coulomb),
                         AxisParams(m_y, base.y.damping, base.y.coulomb), base.phi)
             for m_x, m_y in masses]
    packed = np.stack([plant_params(r, dt=DT) for r in reals])
    n_steps = int(round(size.batch_horizon / DT))

    simulate_batch(packed[:2], operator, 10 * DT, CONFIG)  # first call: JIT compile or cache load
    walls = []
    for _ in range(size.batch_repeats):
        start = time.perf_counter_ns()
        result = simulate_batch(packed, operator, size.batch_horizon, CONFIG)
        walls.append(time.perf_counter_ns() - start)
    wall_ns = float(np.median(walls))
    axis_steps = size.batch_robots * 3 * n_steps

    bp = baseline_params(CONFIG, reals, operator, Encoders())
    v_baseline, baseline_ns = baseline_batch(bp, operator, size.batch_horizon)
    return {"ns_per_axis_step": wall_ns / axis_steps, "wall_s": wall_ns / 1e9,
            "robots": size.batch_robots, "steps": n_steps, "repeats": size.batch_repeats,
            "faulted_robots": int(np.count_nonzero(result.fault)),
            "baseline_ns_per_axis_step": baseline_ns / axis_steps,
            "baseline_wall_s": baseline_ns / 1e9,
            "final_velocity_agreement": agreement(result.velocity, v_baseline)}


def measure_map(size: RunSize) -> dict:
    """(d) 10^6-point impedance stability map vs python-control poles per point (scaled)."""
    from ropod.analysis.frequency import frictionless
    from ropod.analysis.loops import closed_loop
    from ropod.analysis.maps import stability_map

    masses = np.linspace(36.0, 500.0, MAP_GRID)
    ratios = np.linspace(0.5, 1.5, MAP_GRID)
    bands = np.logspace(-1, 1, MAP_GRID)
    damping_per_kg = TABLE_I.value.y.damping / TABLE_I.value.y.mass
    start = time.perf_counter_ns()
    m = stability_map("impedance", masses, ratios, bands, damping_per_kg=damping_per_kg,
                      mass_desired=18.0, damping_desired=1.5)
    wall_ns = time.perf_counter_ns() - start
    n_base = 5 if size is QUICK else 20
    rng = np.random.default_rng(SEED)
    start = time.perf_counter_ns()
    for _ in range(n_base):
        mr, ratio, band = rng.choice(masses), rng.choice(ratios), rng.choice(bands)
        real = AxisParams(mr, damping_per_kg * mr, 0.0)
        cfg = ControllerConfig(
            nominal=frictionless(TABLE_I.value).replace_axis("y", AxisParams(ratio * mr, ratio * damping_per_kg * mr, 0.0)),
            desired=frictionless(ControllerConfig().desired),
            observer=ropod.params.ObserverParams(band), real=None, compliant_axes=())
        closed_loop("impedance", real, cfg, "y").poles()
    per_point_ns = (time.perf_counter_ns() - start) / n_base
    return {"wall_s": wall_ns / 1e9, "points": int(m.stable.size), "stable_fraction": float(m.stable.mean()),
            "baseline_wall_s": per_point_ns * m.stable.size / 1e9, "baseline_points_timed": n_base}


def machine_facts(load_at_start: float) -> dict:
    """Where the numbers come from: cores, 1-min load before the run, versions, numba, timer floor."""
    import numba

    cpuinfo = Path("/proc/cpuinfo")
    models = [line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines()
              if line.startswith("model name")] if cpuinfo.exists() else []
    return {"nproc": len(os.sched_getaffinity(0)), "cpu": models[0] if models else platform.processor(),
            "load_average_1min": load_at_start, "python": platform.python_version(),
            "numpy": np.__version__, "control": ct.__version__, "numba": numba.__version__,
            "numba_jit": JIT, "numba_threads": numba.get_num_threads(), "ropod": ropod.__version__,
            "timer_floor_ns": timer_floor_ns()}


# --- report ------------------------------------------------------------------------------


def figure_rows(update: dict, sim: dict, batch: dict, stab: dict) -> list[dict]:
    """One row per figure: value, target (None: reported only), pass, baseline, speed-up."""
    rows = [
        {"figure": "(a) update p50", "unit": "us", "value": update["p50_us"], "target": None,
         "baseline": update["baseline_p50_us"]},
        {"figure": "(a) update p99", "unit": "us", "value": update["p99_us"],
         "target": TARGET_UPDATE_P99_US, "baseline": update["baseline_p99_us"]},
        {"figure": "(b) simulate 60 s", "unit": "s", "value": sim["wall_s"],
         "target": TARGET_SIMULATE_S, "baseline": sim["baseline_wall_s"]},
        {"figure": "(c) batch, per axis-step", "unit": "ns",
         "value": batch["ns_per_axis_step"], "target": TARGET_BATCH_NS,
         "baseline": batch["baseline_ns_per_axis_step"]},
        {"figure": "(d) stability map, 10^6 points", "unit": "s", "value": stab["wall_s"],
         "target": TARGET_MAP_S, "baseline": stab["baseline_wall_s"]},
    ]
    for row in rows:
        row["pass"] = None if row["target"] is None else row["value"] <= row["target"]
        row["speedup"] = row["baseline"] / row["value"]
    return rows


def print_report(console: Console, facts: dict, rows: list[dict], checks: dict, size: RunSize) -> list[str]:
    """Print the tables; return one line per missed target or failed agreement check."""
    console.print(
        f"machine: nproc {facts['nproc']} ({facts['cpu']}), load before run {facts['load_average_1min']:.2f}, "
        f"numba {facts['numba']} JIT {'on' if facts['numba_jit'] else 'OFF'} "
        f"({facts['numba_threads']} threads), python {facts['python']}, numpy {facts['numpy']}, "
        f"control {facts['control']}, timer floor {facts['timer_floor_ns']:.0f} ns")
    if facts["load_average_1min"] > 0.5 * facts["nproc"]:
        console.print("[yellow]warning: the machine is busy (1-min load above half the cores); "
                      "timings are pessimistic and p99 is noisy[/yellow]")
    table = Table(title="ropod benchmark (speed-up = baseline / ropod)")
    for name in ("figure", "ropod", "target", "status", "baseline", "speed-up"):
        table.add_column(name, justify="left" if name == "figure" else "right")
    missed = []
    for row in rows:
        unit = row["unit"]
        if row["pass"] is None:
            target, status = "-", "[dim]info[/dim]"
        else:
            target = f"<= {row['target']:g} {unit}"
            status = "[green]PASS[/green]" if row["pass"] else "[red]MISS[/red]"
            if not row["pass"]:
                missed.append(f"{row['figure']}: {row['value']:.4g} {unit} > {row['target']:g} {unit}")
        table.add_row(row["figure"], f"{row['value']:.4g} {unit}", target, status,
                      f"{row['baseline']:.4g} {unit}", f"{row['speedup']:.3g}x")
    console.print(table)
    console.print(
        "baselines: (a) updfcn + outfcn of the controller nlsys, one period; "
        f"(b) control.input_output_response on the interconnected nlsys loop over "
        f"{size.baseline_horizon:g} s, scaled x{HORIZON / size.baseline_horizon:g} to 60 s; "
        f"(c) {size.batch_robots} robots x {size.batch_horizon:g} s, the same loop vectorised "
        "with numpy over the batch, same horizon; (d) python-control poles per point, "
        "timed on a few points and scaled to 10^6")

    agree = Table(title="baseline vs ropod velocity (m/s; max |dv| over the run)")
    for name in ("case", "max |dv|", "peak |v|", "relative", "status"):
        agree.add_column(name, justify="left" if name == "case" else "right")
    for case, a in checks.items():
        ok = a["relative"] <= AGREEMENT_TOLERANCE
        agree.add_row(case, f"{a['max_abs_velocity_diff']:.3g}", f"{a['peak_velocity']:.3g}",
                      f"{100 * a['relative']:.3f} %",
                      "[green]agree[/green]" if ok else "[red]DIFFER[/red]")
        if not ok:
            missed.append(f"baseline disagrees with ropod ({case}): {100 * a['relative']:.2f} % "
                          f"> {100 * AGREEMENT_TOLERANCE:g} %; its ratio does not compare like with like")
    console.print(agree)
    if missed:
        console.print("[bold red]targets missed:[/bold red]")
        for line in missed:
            console.print(f"  - {line}")
    else:
        console.print("[bold green]all targets met[/bold green]")
    return missed


def main(quick: bool = typer.Option(False, "--quick", help="shorter run (fewer repeats, shorter horizons)"),
         json_path: Optional[Path] = typer.Option(None, "--json", help="write all numbers to this file")) -> None:
    """Measure (a) update latency, (b) 60 s simulation, (c) batch cost, (d) stability map, each against a baseline."""
    console = Console()
    load_at_start = os.getloadavg()[0]
    size = (QUICK if quick else FULL) if JIT else NO_JIT
    if not JIT:
        console.print(f"[yellow]numba is off: one repeat each, batch of {size.batch_robots} robots[/yellow]")
    real = TABLE_I.value
    operator = walk("x", 0.8)
    update = measure_update(size, real, operator, console)
    sim = measure_simulate(size, real, operator)
    checks = {"40 N step x, ideal enc.": measure_step_agreement(size, real),
              f"walk x 0.8, {size.baseline_horizon:g} s": sim["walk_agreement"]}
    batch = measure_batch(size, operator)
    checks[f"batch final v, {size.batch_horizon:g} s"] = batch["final_velocity_agreement"]
    stab = measure_map(size)
    facts = machine_facts(load_at_start)
    rows = figure_rows(update, sim, batch, stab)
    missed = print_report(console, facts, rows, checks, size)
    if json_path is not None:
        json_path.write_text(json.dumps(
            {"quick": quick, "machine": facts, "figures": rows, "agreement": checks,
             "missed": missed, "update": update, "simulate": sim, "batch": batch, "map": stab},
            indent=2))
        console.print(f"wrote {json_path}")


if __name__ == "__main__":
    typer.run(main)

"""Wrench allocation within the wheel force (103 N, Section VII-B) and power limits.

The properties checked (issue 5, acceptance):
* no wheel force exceeds ``max_force`` and no wheel power ``|f s|`` exceeds
  ``max_power``; the kernel shrinks a saturated factor by 8 units of rounding,
  so these hold strictly in floating point (the issue allows 1e-9 relative);
* a saturated wrench is parallel to the commanded one: the allocation is
  linear, so the applied wrench is ``scale x`` the commanded one up to the
  rounding of two 3x3 products (about 1e-15 relative); checked at 1e-9;
* an unsaturated wrench passes unchanged (scale exactly 1, forces exactly the
  least-norm split);
* the factor is the largest possible: ``scale (1 + 1e-6)`` violates a limit,
  and it matches an independent bisection on feasibility to 1e-12.
"""

import math

import numpy as np
import pytest

from ropod.control.allocation import (
    Limit,
    MAX_WHEEL_FORCE,
    MAX_WHEEL_POWER,
    WheelLimits,
    allocate,
    allocate_wrench,
)
from ropod.kinematics import OmniGeometry
from ropod.params import ParameterError

GEOMETRY = OmniGeometry()
LIMITS = WheelLimits()
N_SWEEP = 20_000


def sweep(seed=11, n=N_SWEEP, geometry=GEOMETRY):
    """Seeded wrenches up to 500 N / 100 N m and wheel speeds from twists up to 2 m/s, 4 rad/s.

    Half the wrenches are scaled by a log-uniform factor in [1e-3, 1] so that
    many stay below the limits; the twists reach rim speeds of about 3 m/s,
    where 103 N would need 300 W, so the 150 W limit binds in part of the sweep.
    """
    rng = np.random.default_rng(seed)
    wrench = np.column_stack([rng.uniform(-500, 500, n), rng.uniform(-500, 500, n),
                              rng.uniform(-100, 100, n)])
    shrink = np.where(rng.random(n) < 0.5, 10.0 ** rng.uniform(-3, 0, n), 1.0)
    wrench *= shrink[:, None]
    twist = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-2, 2, n), rng.uniform(-4, 4, n)])
    twist[rng.random(n) < 0.1] = 0.0  # some at rest
    return wrench, geometry.rim_speeds(twist)


def utilisation(forces, rim_speed, limits=LIMITS):
    """Largest of |f| / max_force and |f s| / max_power over the wheels (1 = on a limit)."""
    return np.maximum(np.max(np.abs(forces), axis=-1) / limits.max_force,
                      np.max(np.abs(forces * rim_speed), axis=-1) / limits.max_power)


def bisect_scale(geometry, limits, wrench, rim_speed, iterations=60):
    """Largest feasible factor in [0, 1] by bisection (independent of the kernel's formula)."""
    f0 = geometry.wheel_forces(wrench)

    def feasible(s):
        f = s * f0
        return (np.max(np.abs(f)) <= limits.max_force
                and np.max(np.abs(f * rim_speed)) <= limits.max_power)

    if feasible(1.0):
        return 1.0
    lo, hi = 0.0, 1.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
    return lo


def test_defaults():
    assert LIMITS.max_force == MAX_WHEEL_FORCE == 103.0  # Section VII-B
    assert LIMITS.max_power == MAX_WHEEL_POWER == 150.0  # assumption, see allocation.py
    # the assumption: full force up to walking speed 1.4 m/s (Section II-B) fits in 150 W
    assert MAX_WHEEL_FORCE * 1.4 < MAX_WHEEL_POWER


def test_sweep_limits_direction_and_maximality():
    wrench, rim = sweep()
    out = allocate(GEOMETRY, LIMITS, wrench, rim)
    codes = out.limit
    # the sweep exercises every branch (counts measured: printed on failure)
    counts = {c: int(np.sum(codes == c)) for c in (Limit.NONE, Limit.FORCE, Limit.POWER)}
    assert all(v > 1000 for v in counts.values()), counts
    assert not np.any(codes == Limit.NONFINITE)

    # limits hold strictly (the issue allows 1e-9 relative; the kernel's 8-ulp shrink gives 0)
    assert np.max(np.abs(out.forces)) <= LIMITS.max_force
    assert np.max(np.abs(out.forces * rim)) <= LIMITS.max_power

    # unsaturated: unchanged, bit for bit
    free = codes == Limit.NONE
    assert np.all(out.scale[free] == 1.0)
    A, w = GEOMETRY.wrench_to_force, wrench[free]
    f0 = A[None, :, 0] * w[:, 0, None] + A[None, :, 1] * w[:, 1, None] + A[None, :, 2] * w[:, 2, None]
    assert np.array_equal(out.forces[free], f0)  # same sum order as the kernel
    assert np.max(np.abs(out.wrench[free] - wrench[free]) / np.linalg.norm(wrench[free], axis=1)[:, None]) < 1e-12

    # saturated: direction kept. sin(angle) = |w x a| / (|w| |a|), and a = scale w
    sat = ~free
    w, a = wrench[sat], out.wrench[sat]
    sin_angle = np.linalg.norm(np.cross(w, a), axis=1) / (np.linalg.norm(w, axis=1) * np.linalg.norm(a, axis=1))
    assert np.max(sin_angle) < 1e-9
    assert np.all(np.sum(w * a, axis=1) > 0.0)  # same sense, not opposite
    rel = np.linalg.norm(a - out.scale[sat, None] * w, axis=1) / np.linalg.norm(a, axis=1)
    assert np.max(rel) < 1e-9
    assert np.all((out.scale[sat] > 0.0) & (out.scale[sat] < 1.0))

    # maximal: 1 + 1e-6 more would break a limit; and the binding limit is on its bound
    u = utilisation(out.forces[sat], rim[sat])
    assert np.all(u * (1 + 1e-6) > 1.0)
    assert np.min(u) > 1 - 1e-14  # only the 8-ulp shrink (1.8e-15) below the limit
    # the reported limit and wheel are the binding ones
    rows = np.flatnonzero(sat)
    wheel = out.wheel[sat]
    f_bind = np.abs(out.forces[rows, wheel])
    p_bind = np.abs(out.forces[rows, wheel] * rim[rows, wheel])
    is_force = codes[sat] == Limit.FORCE
    assert np.all(np.abs(f_bind[is_force] / LIMITS.max_force - 1) < 1e-14)
    assert np.all(np.abs(p_bind[~is_force] / LIMITS.max_power - 1) < 1e-14)


def test_scale_matches_bisection():
    """The closed-form factor equals bisection on feasibility (60 halvings: 1e-18) to 1e-12."""
    wrench, rim = sweep(seed=12, n=500)
    out = allocate(GEOMETRY, LIMITS, wrench, rim)
    reference = np.array([bisect_scale(GEOMETRY, LIMITS, w, s) for w, s in zip(wrench, rim)])
    assert np.max(np.abs(out.scale - reference)) < 1e-12


def test_four_wheels():
    g = OmniGeometry(wheel_radius=0.076, centre_distance=0.3,
                     mounting_angle=tuple(math.radians(x) for x in (45, 135, 225, 315)))
    wrench, rim = sweep(seed=13, n=5000, geometry=g)
    out = allocate(g, LIMITS, wrench, rim)
    assert np.max(np.abs(out.forces)) <= LIMITS.max_force
    assert np.max(np.abs(out.forces * rim)) <= LIMITS.max_power
    sat = out.limit != Limit.NONE
    assert np.max(np.linalg.norm(out.wrench[sat] - out.scale[sat, None] * wrench[sat], axis=1)
                  / np.linalg.norm(out.wrench[sat], axis=1)) < 1e-9


def test_closed_form_capacity_of_symmetric_base():
    """At rest the largest pure wrenches of the 120-degree base (f_i from the closed form
    f_i = (2/3)(-sin a_i Fx + cos a_i Fy) + Mz/(3 d), a_i = 60, 180, 300 deg):
    Fx = sqrt(3) 103 = 178.40 N, Fy = 1.5 x 103 = 154.5 N, Mz = 3 x 0.2 x 103 = 61.8 N m.
    The 8-ulp shrink is the only difference: 1e-14 relative."""
    for axis, capacity in ((0, math.sqrt(3) * 103), (1, 1.5 * 103), (2, 3 * 0.2 * 103)):
        w = np.zeros(3)
        w[axis] = 1000.0
        out = allocate(GEOMETRY, LIMITS, w)
        assert out.limit == Limit.FORCE
        assert abs(out.wrench[axis] / capacity - 1) < 1e-14
        assert abs(out.scale - capacity / 1000.0) < 1e-14


def test_power_limit_at_speed():
    """Pure yaw: each rim moves at d wz, each force is Mz/(3 d); power binds at |Mz wz| / 3 = 150 W."""
    wz = 5.0  # rim speed 1 m/s; 103 N there would be 103 W < 150 W, so force binds first
    rim = GEOMETRY.rim_speeds([0, 0, wz])
    out = allocate(GEOMETRY, LIMITS, [0, 0, 100.0], rim)
    assert out.limit == Limit.FORCE
    rim = GEOMETRY.rim_speeds([0, 0, 10.0])  # 2 m/s: 103 N would be 206 W
    out = allocate(GEOMETRY, LIMITS, [0, 0, 100.0], rim)
    assert out.limit == Limit.POWER
    # power per wheel = 150 W -> force 75 N -> Mz = 3 d 75 = 45 N m
    assert abs(out.wrench[2] / 45.0 - 1) < 1e-14
    assert np.max(np.abs(out.forces)) <= 75.0


def test_zero_wrench_and_zero_speed():
    out = allocate(GEOMETRY, LIMITS, [0.0, 0.0, 0.0], GEOMETRY.rim_speeds([1, 1, 1]))
    assert out.limit == Limit.NONE and out.scale == 1.0 and np.all(out.forces == 0.0)
    # at rest no power limit binds, however small
    out = allocate(GEOMETRY, WheelLimits(max_power=1e-9), [50.0, 0.0, 0.0], np.zeros(3))
    assert out.limit == Limit.NONE and out.scale == 1.0
    out = allocate(GEOMETRY, LIMITS, [50.0, 0.0, 0.0])  # rim_speed=None: at rest
    assert out.limit == Limit.NONE
    # max_power = inf disables the power limit
    out = allocate(GEOMETRY, WheelLimits(max_power=math.inf), [0, 0, 100.0],
                   GEOMETRY.rim_speeds([0, 0, 100.0]))
    assert out.limit == Limit.FORCE


@pytest.mark.parametrize(
    "wrench, rim",
    [
        ([math.nan, 0.0, 0.0], [0.0, 0.0, 0.0]),
        ([0.0, math.inf, 0.0], [0.0, 0.0, 0.0]),
        ([0.0, 0.0, -math.inf], [0.0, 0.0, 0.0]),
        ([10.0, 0.0, 0.0], [0.0, math.nan, 0.0]),
        ([10.0, 0.0, 0.0], [math.inf, 0.0, 0.0]),
        ([1e308, 1e308, 1e308], [0.0, 0.0, 0.0]),  # finite, but f0 = A w overflows
    ],
)
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # uncompiled path
def test_nonfinite_gives_zero_force(wrench, rim):
    out = allocate(GEOMETRY, LIMITS, wrench, rim)
    assert out.limit == Limit.NONFINITE and out.reason == "nonfinite"
    assert out.scale == 0.0 and out.wheel == -1
    assert np.all(out.forces == 0.0) and np.all(out.wrench == 0.0)


def test_kernel_direct_call_and_python_path():
    """The per-step kernel, called as the controller kernel will call it, writes in place;
    the uncompiled source gives the same numbers (to rounding: numba may fuse multiply-adds)."""
    wrench, rim = sweep(seed=14, n=300)
    forces = np.empty(3)
    py = getattr(allocate_wrench, "py_func", allocate_wrench)
    forces_py = np.empty(3)
    for w, s in zip(wrench, rim):
        scale, code, wheel = allocate_wrench(GEOMETRY.wrench_to_force, 103.0, 150.0, w, s, forces)
        ref = allocate(GEOMETRY, LIMITS, w, s)
        assert (scale, code, wheel) == (ref.scale, ref.limit, ref.wheel)
        assert np.array_equal(forces, ref.forces)
        scale_py, code_py, wheel_py = py(GEOMETRY.wrench_to_force, 103.0, 150.0, w, s, forces_py)
        assert (code_py, wheel_py) == (code, wheel)
        assert abs(scale_py - scale) < 1e-15 and np.max(np.abs(forces_py - forces)) < 1e-12


def test_report_fields():
    out = allocate(GEOMETRY, LIMITS, [[10.0, 0, 0], [1000.0, 0, 0]])
    assert list(out.saturated) == [False, True]
    assert out.reason == ["none", "force"]
    single = allocate(GEOMETRY, LIMITS, [1000.0, 0, 0])
    assert single.saturated and single.reason == "force" and isinstance(single.scale, float)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(max_force=0.0), ["max_force", "0.0", "> 0"]),
        (dict(max_force=-103.0), ["max_force", "-103.0", "> 0"]),
        (dict(max_force=math.nan), ["max_force", "nan", "> 0"]),
        (dict(max_force=math.inf), ["max_force", "inf", "finite"]),
        (dict(max_force="103 N"), ["max_force", "'103 N'", "real number"]),
        (dict(max_power=0.0), ["max_power", "0.0", "> 0"]),
        (dict(max_power=-1.0), ["max_power", "-1.0", "> 0"]),
        (dict(max_power=math.nan), ["max_power", "nan", "> 0"]),
    ],
)
def test_limits_validation(kwargs, words):
    with pytest.raises(ParameterError) as err:
        WheelLimits(**kwargs)
    for w in words:
        assert w in str(err.value)


def test_allocate_validation():
    with pytest.raises(ParameterError, match="wrench shape"):
        allocate(GEOMETRY, LIMITS, [1.0, 2.0])
    with pytest.raises(ParameterError, match="rim_speed shape"):
        allocate(GEOMETRY, LIMITS, [1.0, 2.0, 3.0], [0.0, 0.0])
    with pytest.raises(ParameterError, match="geometry"):
        allocate(None, LIMITS, [1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match="limits"):
        allocate(GEOMETRY, 103.0, [1.0, 2.0, 3.0])

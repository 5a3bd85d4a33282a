"""Decoupled plant (eq. 1 with exact stick-slip) against its closed forms.

Per axis ``M dv/dt = F - D v - F_f sign(v)`` with F held over each period.
While sliding with a constant friction level the motion is the exponential
approach to ``(F - F_c sign v) / D``; the references below evaluate those
closed forms in 40-digit mpmath from the exact float parameters, so the only
error left on the plant's side is its own floating-point rounding.

Rounding budget used throughout: one period is a handful of IEEE operations
(each <= 1.1e-16 relative), so N periods accumulate at most about
N x 1e-15 relative even if every rounding adds up (they mostly cancel:
measured about 5e-13 after 10^4 periods).
"""

import math

import mpmath as mp
import numpy as np
import pytest
from conftest import DT

from ropod.params import AXES, TABLE_I, AxisParams, ParameterError, RobotParams
from ropod.plant.decoupled import DecoupledPlant, FrictionCurve

mp.mp.dps = 40
REAL = TABLE_I.value
# forces above Coulomb = static friction on each axis (Table I: 26.87 N, 26.167 N, 4.686 N m)
PUSH = np.array([40.0, 40.0, 8.0])


def run(plant, force, n_steps):
    """Step ``n_steps`` periods; returns positions and velocities (n_steps + 1, 3), row 0 = start.

    ``force`` is one (3,) force or a callable k -> (3,) force for period k.
    """
    pos = np.empty((n_steps + 1, 3))
    vel = np.empty((n_steps + 1, 3))
    pos[0], vel[0] = plant.position, plant.velocity
    constant = None if callable(force) else np.asarray(force, dtype=float)
    for k in range(n_steps):
        plant.step(constant if constant is not None else force(k))
        pos[k + 1], vel[k + 1] = plant.position, plant.velocity
    return pos, vel


def undamped(real):
    return RobotParams(*(AxisParams(a.mass, 0.0, a.coulomb) for a in real))


def stribeck(real, ratio=1.2, stribeck_velocity=0.02):
    """FrictionCurve with static = ratio x coulomb on every axis (Fig. 17)."""
    return {name: FrictionCurve(static=ratio * real.axis(name).coulomb,
                                stribeck_velocity=stribeck_velocity) for name in AXES}


def sliding(axis, accel, v0, t):
    """Exact v(t), x(t) - x(0) of dv/dt = accel - (D/M) v from v0 (mpmath)."""
    lam = mp.mpf(axis.damping) / mp.mpf(axis.mass)
    accel, v0, t = mp.mpf(accel), mp.mpf(v0), mp.mpf(t)
    if lam == 0:
        return v0 + accel * t, v0 * t + accel * t * t / 2
    e = mp.expm1(-lam * t)  # e^{-lam t} - 1
    # v = v0 e^{-lam t} + (accel/lam)(1 - e^{-lam t});  x = (v0 - accel/lam)(1 - e^{-lam t})/lam + (accel/lam) t
    v = v0 * (1 + e) - accel / lam * e
    x = -(v0 - accel / lam) * e / lam + accel / lam * t
    return v, x


# --------------------------------------------------------------------------
# constant force from rest
# --------------------------------------------------------------------------

@pytest.mark.parametrize("damped", [True, False], ids=["table_I", "damping_0"])
def test_constant_force_from_rest_matches_closed_form(damped):
    real = REAL if damped else undamped(REAL)
    n = 10_000  # 10 s at dt = 1 ms
    pos, vel = run(DecoupledPlant(real, dt=DT), PUSH, n)
    for i, axis in enumerate(real):
        accel = (PUSH[i] - axis.coulomb) / axis.mass
        for k in (1, 10, 1000, 5000, n):
            # v(t) = v_inf (1 - exp(-D t / M)), v_inf = (F - F_c)/D; damping 0: v = (F - F_c) t / M
            v_ref, x_ref = sliding(axis, accel, 0.0, k * mp.mpf(DT))  # t = k dt exactly
            err_v = abs(vel[k, i] - float(v_ref)) / float(v_ref)
            err_x = abs(pos[k, i] - float(x_ref)) / float(x_ref)
            # 1e-6: the requirement ...
            assert err_v < 1e-6 and err_x < 1e-6
            # ... and 1e-11: the step is the exact solution, so only rounding
            # remains, <= 1e-15 per period x 1e4 periods (measured <= 5e-13)
            assert err_v < 1e-11 and err_x < 1e-11, (AXES[i], k, err_v, err_x)


def test_constant_force_is_odd_in_the_force():
    # every operation of a step is odd in (F, v, x) and IEEE negation is exact,
    # so the mirrored push must give the mirrored motion bit for bit
    pos_p, vel_p = run(DecoupledPlant(REAL), PUSH, 2000)
    pos_m, vel_m = run(DecoupledPlant(REAL), -PUSH, 2000)
    assert np.array_equal(pos_m, -pos_p) and np.array_equal(vel_m, -vel_p)


# --------------------------------------------------------------------------
# stick, breakaway
# --------------------------------------------------------------------------

def assert_stuck_60s(plant, force):
    """60 s at 1 ms from rest: position and velocity exactly 0 in every period."""
    pos, vel = run(plant, force, 60_000)
    moved = np.flatnonzero(np.any(pos != 0.0, axis=1) | np.any(vel != 0.0, axis=1))
    assert moved.size == 0, f"moved at period {moved[:1]}: x = {pos[moved[0]]}, v = {vel[moved[0]]}"


def test_stick_with_force_exactly_at_static_friction():
    # |F| = F_s (= F_c without a Stribeck curve) must not break away: rule |F| <= F_s.
    # (At exactly |F| = F_s the net force on a body at rest is 0 either way, so
    # this also holds for a plant that used |F| < F_s; the point is no creep.)
    static = np.array([a.coulomb for a in REAL])
    assert_stuck_60s(DecoupledPlant(REAL), static * np.array([1.0, -1.0, 1.0]))


def test_stick_with_alternating_forces_below_static():
    static = np.array([a.coulomb for a in REAL])
    assert_stuck_60s(DecoupledPlant(REAL), lambda k: 0.999 * static * (-1.0) ** k)


def test_stick_with_random_forces_up_to_static():
    static = np.array([a.coulomb for a in REAL])
    forces = np.random.default_rng(7).uniform(-1.0, 1.0, size=(60_000, 3)) * static
    forces[::1000] = static  # and the boundary itself now and then
    assert_stuck_60s(DecoupledPlant(REAL), lambda k: forces[k])


@pytest.mark.parametrize("level", [1.0, 1.1, 1.2], ids=["coulomb", "between", "static"])
def test_stick_with_stribeck_curve(level):
    # static = 1.2 coulomb: any |F| <= F_s (including F_c < |F| <= F_s, where a
    # sliding body would accelerate) keeps the body at rest. 1.2 * F_c is the
    # same float expression as the curve's static level, so "static" is |F| = F_s.
    force = np.array([level * a.coulomb for a in REAL]) * np.array([1.0, -1.0, -1.0])
    assert_stuck_60s(DecoupledPlant(REAL, stribeck(REAL)), force)


@pytest.mark.parametrize("friction", [None, "stribeck"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_breakaway_just_above_static_moves_with_the_force(friction, sign):
    curve = stribeck(REAL) if friction else None
    static = np.array([(1.2 if friction else 1.0) * a.coulomb for a in REAL])
    force = sign * static * (1.0 + 1e-6)
    pos, vel = run(DecoupledPlant(REAL, curve), force, 1000)
    # moves from the first period on, in the direction of the force, monotonically
    assert np.all(np.sign(vel[1:]) == sign) and np.all(np.sign(pos[1:]) == sign)
    assert np.all(sign * np.diff(pos, axis=0) > 0.0)
    if friction is None:
        # Coulomb: the closed form of the constant-force test after 1 s. The net
        # force F - F_c = 1e-6 F_c is formed exactly (Sterbenz: F and F_c are
        # within a factor 2), by the plant and by this reference alike; what is
        # left is rounding over 1e3 periods, <= 1e-12 (measured <= 5e-14)
        for i, axis in enumerate(REAL):
            v_ref, x_ref = sliding(axis, (force[i] - sign * axis.coulomb) / axis.mass, 0.0,
                                   1000 * mp.mpf(DT))
            assert vel[-1, i] == pytest.approx(float(v_ref), rel=1e-11)
            assert pos[-1, i] == pytest.approx(float(x_ref), rel=1e-11)


# --------------------------------------------------------------------------
# stopping and reversal
# --------------------------------------------------------------------------

def stop_closed_form(axis, v0):
    """Stopping time and distance from v0 > 0 with F = 0 (Coulomb + viscous), mpmath.

    t* = (M/D) ln(1 + D v0 / F_c),  x* = (M/D) (v0 - (F_c/D) ln(1 + D v0 / F_c));
    D = 0: t* = M v0 / F_c, x* = M v0^2 / (2 F_c).
    """
    m, d, fc, v0 = (mp.mpf(q) for q in (axis.mass, axis.damping, axis.coulomb, v0))
    if d == 0:
        return m * v0 / fc, m * v0 * v0 / (2 * fc)
    t_stop = m / d * mp.log1p(d * v0 / fc)
    return t_stop, m / d * (v0 - fc / d * mp.log1p(d * v0 / fc))


@pytest.mark.parametrize("damped", [True, False], ids=["table_I", "damping_0"])
def test_stop_at_closed_form_time_and_distance_then_rest(damped):
    real = REAL if damped else undamped(REAL)
    v0 = np.array([1.0, -0.8, 2.0])
    plant = DecoupledPlant(real)
    plant.reset(velocity=v0)
    n = 3000  # every axis stops within 3 s (t* <= 1.32 s damped, 1.36 s undamped)
    pos, vel = run(plant, np.zeros(3), n)
    for i, axis in enumerate(real):
        t_stop, x_stop = stop_closed_form(axis, abs(v0[i]))
        k_stop = float(t_stop) / DT
        assert 1e-3 < k_stop % 1.0 < 1 - 1e-3  # t* not on a period boundary: the test is sharp
        k = math.floor(k_stop)
        # still sliding at the last boundary before t*, exactly 0 at the first one after
        assert np.sign(vel[k, i]) == np.sign(v0[i]) and vel[k + 1, i] == 0.0
        # distance: 1e-9 relative. Rounding alone gives ~1e-13 (1300 periods x
        # 1e-16, measured below 1e-14); the margin covers libm's exp/log1p, and
        # the distance is insensitive to the tiny velocity error at the last step.
        assert abs(pos[k + 1, i]) == pytest.approx(float(x_stop), rel=1e-9)
        assert np.sign(pos[k + 1, i]) == np.sign(v0[i])
        # then at rest: exactly v = 0 and not a bit of creep, up to 3 s
        assert np.all(vel[k + 1:, i] == 0.0) and np.all(pos[k + 1:, i] == pos[k + 1, i])


def test_stopping_time_brackets_closed_form_in_one_step():
    # one period just shorter / just longer than t*: the period that ends
    # 1e-6 t* before t* still slides, the one that ends 1e-6 t* after is at rest
    # and has covered the whole x* (one exact step: 1e-12 relative).
    axis = REAL.x
    v0 = 1.0
    t_stop, x_stop = (float(q) for q in stop_closed_form(axis, v0))
    short = DecoupledPlant(REAL, dt=t_stop * (1 - 1e-6))
    short.reset(velocity=(v0, 0.0, 0.0))
    short.step(np.zeros(3))
    # remaining speed ~ (F_c + D v)/M x 1e-6 t*: positive, and equal to the closed form
    v_ref, _ = sliding(axis, -axis.coulomb / axis.mass, v0, t_stop * (1 - 1e-6))
    assert short.velocity[0] > 0.0
    # 1e-8: the step cancels O(1) m/s down to ~1e-6 m/s, amplifying the ~2e-16
    # rounding of v0 e^{-lam t} by 1e6 (to ~2e-10 relative)
    assert short.velocity[0] == pytest.approx(float(v_ref), rel=1e-8)
    long = DecoupledPlant(REAL, dt=t_stop * (1 + 1e-6))
    long.reset(velocity=(v0, 0.0, 0.0))
    long.step(np.zeros(3))
    assert long.velocity[0] == 0.0
    assert long.position[0] == pytest.approx(x_stop, rel=1e-12)


def test_reversal_follows_piecewise_closed_form():
    # sliding at +v0 with F = -40 N (beyond F_s = F_c = 26.87 N on x, 26.167 N on y,
    # and -8 N m beyond 4.686 N m on phi):
    # phase 1 (v > 0): a1 = (F - F_c)/M until v = 0 at t1 = ln(1 - lam v0 / a1) / lam;
    # phase 2 (v < 0): a2 = (F + F_c)/M from rest at t1.
    v0 = np.array([0.5, 0.3, 1.0])
    force = -PUSH
    plant = DecoupledPlant(REAL)
    plant.reset(velocity=v0)
    n = 2000
    pos, vel = run(plant, force, n)
    for i, axis in enumerate(REAL):
        m, d, fc, f = (mp.mpf(float(q)) for q in (axis.mass, axis.damping, axis.coulomb, force[i]))
        lam = d / m
        a1, a2 = (f - fc) / m, (f + fc) / m
        t1 = mp.log1p(-lam * v0[i] / a1) / lam
        _, x1 = sliding(axis, a1, v0[i], t1)
        k1 = int(mp.floor(t1 / DT))
        assert 0 < k1 < n
        v_ref, x_ref = np.empty(n + 1), np.empty(n + 1)
        for k in range(n + 1):
            t = k * mp.mpf(DT)
            if t <= t1:
                v, x = sliding(axis, a1, v0[i], t)
            else:
                v, x = sliding(axis, a2, 0.0, t - t1)
                x += x1
            v_ref[k], x_ref[k] = float(v), float(x)
        # 1e-12 of each signal's scale (its largest magnitude over the run):
        # rounding over 2000 periods is <= 2e-12 worst case and typically
        # ~1e-14 (random walk); the stop inside a period is an exact event
        # (t1 solved in closed form), so it adds nothing
        err_v = np.abs(vel[:, i] - v_ref).max() / np.abs(v_ref).max()
        err_x = np.abs(pos[:, i] - x_ref).max() / np.abs(x_ref).max()
        assert err_v < 1e-12 and err_x < 1e-12, (AXES[i], err_v, err_x)
        # the period containing t1 ends already moving backwards (reversal within a step)
        assert vel[k1, i] > 0.0 and vel[k1 + 1, i] < 0.0


def test_opposing_force_between_coulomb_and_static_stops_and_sticks():
    # Stribeck curve, static = 1.2 F_c: a force against the motion with
    # F_c < |F| < F_s stops the body, which then stays at rest (|F| <= F_s).
    plant = DecoupledPlant(REAL, stribeck(REAL))
    plant.reset(velocity=(0.5, -0.3, 1.0))
    force = np.array([-1.1, 1.1, -1.1]) * np.array([a.coulomb for a in REAL])
    pos, vel = run(plant, force, 3000)
    assert np.all(vel[-1] == 0.0)
    k = np.argmax(np.all(vel == 0.0, axis=1))  # first period at rest on all axes
    assert 0 < k < 1000 and np.all(vel[k:] == 0.0) and np.all(pos[k:] == pos[k])
    # never moved backwards: the sign of v is never opposite to v0
    assert np.all(vel * np.sign([0.5, -0.3, 1.0]) >= 0.0)


# --------------------------------------------------------------------------
# Stribeck curve
# --------------------------------------------------------------------------

def test_stribeck_terminal_velocity_is_coulomb_level():
    # at v >> v_s the level is F_c + (F_s - F_c) exp(-(v/v_s)^2) = F_c, so the
    # steady state is v_inf = (F - F_c)/D. A stiffly damped axis (D/M = 1/s)
    # reaches it in 40 s: transient e^-40 = 4e-18, Stribeck excess at
    # v_inf / v_s = 18 is exp(-324) = 0. What is left is rounding: the float
    # recursion v <- v e^{-lam h} + a h phi1 has its fixed point off by up to
    # eps / (lam h) = 1.1e-16 / 1e-4 = 1.1e-12 relative (h = 0.1 ms sub-step);
    # 1e-11 allows for that (measured 2.7e-13).
    axis = AxisParams(36.5, 36.5, REAL.x.coulomb)
    real = RobotParams(axis, axis, axis)
    force = np.array([40.0, 40.0, 40.0])
    pos, vel = run(DecoupledPlant(real, stribeck(real)), force, 40_000)
    v_inf = (40.0 - axis.coulomb) / axis.damping
    assert v_inf / 0.02 > 17
    assert vel[-1] == pytest.approx(np.full(3, v_inf), rel=1e-11)


def test_stribeck_run_relaxes_like_coulomb_above_stribeck_velocity():
    # Table I has D/M = 0.05/s (20 s time constant), too slow to wait for. But
    # once v >> v_s the Stribeck run obeys the Coulomb ODE exactly, so its
    # distance to v_inf = (F - F_c)/D decays as exp(-D (t - t0)/M):
    # checked from t0 = 2 s (v > 30 v_s on every axis) to 10 s to 1e-9:
    # rounding on v is <= 1e5 sub-steps x 1e-16 = 1e-11 of v, divided by
    # |v - v_inf| >= 0.2 v_inf here, <= 5e-11 (measured <= 1e-11).
    n, k0 = 10_000, 2000
    pos_s, vel_s = run(DecoupledPlant(REAL, stribeck(REAL)), PUSH, n)
    _, vel_c = run(DecoupledPlant(REAL), PUSH, n)
    for i, axis in enumerate(REAL):
        v_inf = (PUSH[i] - axis.coulomb) / axis.damping
        assert vel_s[k0, i] > 30 * 0.02  # exp(-30^2) underflows to 0: no Stribeck excess left
        ratio = (vel_s[n, i] - v_inf) / (vel_s[k0, i] - v_inf)
        assert ratio == pytest.approx(math.exp(-axis.damping / axis.mass * (n - k0) * DT), rel=1e-9)
    # and the extra static friction only ever slows it down
    assert np.all(vel_s[1:] < vel_c[1:])


def test_stribeck_substeps_converge_second_order():
    # Breakaway at F = 1.25 F_c through the Stribeck region (the level falls
    # from 1.2 F_c to F_c within ~0.1 s on x, ~0.01 s on phi), 0.5 s.
    # The level is evaluated at the predicted mid-step speed (explicit
    # midpoint): error ~ h^2. A priori size: the midpoint-rule error of the
    # friction impulse is ~ (h^2 / 24) |f''| T_s with f'' ~ dF / T_s^2, i.e.
    # dv ~ (h^2 / 24) (dF / M) / T_s, dF = F_s - F_c, T_s = v_s / a the
    # transition time, a = (F - F_c)/M; allow a factor 10 over that estimate
    # (measured factor about 4).
    force = np.array([1.25 * a.coulomb for a in REAL])
    n = 500
    runs = {}
    for substeps in (10, 100, 1000):
        runs[substeps] = run(DecoupledPlant(REAL, stribeck(REAL), substeps=substeps), force, n)
    for i, axis in enumerate(REAL):
        h = DT / 10
        d_friction = 0.2 * axis.coulomb
        t_transition = 0.02 / ((force[i] - axis.coulomb) / axis.mass)
        bound = 10 * (h * h / 24) * (d_friction / axis.mass) / t_transition
        d10 = np.abs(runs[10][1][:, i] - runs[100][1][:, i]).max()
        d100 = np.abs(runs[100][1][:, i] - runs[1000][1][:, i]).max()
        assert d10 < bound, (AXES[i], d10, bound)
        # second order: ten times the sub-steps, 1/100 the difference; > 30
        # means order > 1.5 (measured ~100)
        assert d10 / d100 > 30, (AXES[i], d10, d100)


def test_stribeck_default_is_ten_substeps():
    # the plant's default for a Stribeck curve is 10 sub-steps (1 for Coulomb)
    force = np.array([1.25 * a.coulomb for a in REAL])
    default = run(DecoupledPlant(REAL, stribeck(REAL)), force, 200)
    ten = run(DecoupledPlant(REAL, stribeck(REAL), substeps=10), force, 200)
    assert np.array_equal(default[0], ten[0]) and np.array_equal(default[1], ten[1])


# --------------------------------------------------------------------------
# energy
# --------------------------------------------------------------------------

@pytest.mark.parametrize("friction", [None, "stribeck"])
def test_zero_force_is_dissipative(friction):
    # with F = 0 the plant only loses energy: (1/2) M v^2 never increases from
    # one period to the next and v never changes sign; then it rests at v = 0.
    curve = stribeck(REAL) if friction else None
    plant = DecoupledPlant(REAL, curve)
    v0 = np.array([1.0, -0.8, 2.0])
    plant.reset(position=(0.1, 0.2, 0.3), velocity=v0)
    pos, vel = run(plant, np.zeros(3), 3000)
    mass = np.array([a.mass for a in REAL])
    energy = 0.5 * mass * vel**2
    assert np.all(np.diff(energy, axis=0) <= 0.0)
    assert np.all(vel * np.sign(v0) >= 0.0)
    assert np.all(vel[-1] == 0.0)
    if friction:
        # the Stribeck level lies in [F_c, F_s], so the stopping distance lies
        # between the closed forms with F_c and with F_s = 1.2 F_c
        for i, axis in enumerate(REAL):
            _, x_c = stop_closed_form(axis, abs(v0[i]))
            _, x_s = stop_closed_form(AxisParams(axis.mass, axis.damping, 1.2 * axis.coulomb), abs(v0[i]))
            assert float(x_s) < abs(pos[-1, i] - pos[0, i]) < float(x_c)


def test_reset_restores_state():
    plant = DecoupledPlant(REAL)
    plant.step(PUSH)
    plant.reset(position=(1.0, 2.0, 3.0), velocity=(0.1, 0.2, 0.3))
    assert np.array_equal(plant.position, [1.0, 2.0, 3.0])
    assert np.array_equal(plant.velocity, [0.1, 0.2, 0.3])
    plant.reset()
    assert plant.state.tobytes() == bytes(plant.state.nbytes)  # every field zero


# --------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------

@pytest.mark.parametrize("force", [
    [math.nan, 0.0, 0.0], [0.0, math.inf, 0.0], [0.0, 0.0, -math.inf],
    [1.0, 2.0], [1.0, 2.0, 3.0, 4.0], [[1.0, 2.0, 3.0]], 5.0,
])
def test_step_rejects_bad_force(force):
    plant = DecoupledPlant(REAL)
    with pytest.raises(ParameterError, match="force"):
        plant.step(force)
    assert plant.state.tobytes() == bytes(plant.state.nbytes)  # and nothing was integrated


def test_static_below_coulomb_raises_naming_the_parameter():
    with pytest.raises(ParameterError, match=r"y\.static = 20\.0: must be >= coulomb"):
        DecoupledPlant(REAL, {"y": FrictionCurve(static=20.0)})


@pytest.mark.parametrize("static", [math.nan, math.inf])
def test_static_not_finite_raises(static):
    # static = inf used to pass (inf >= F_c) and then gave inf * exp(-(v/v_s)^2) = inf * 0 = NaN
    with pytest.raises(ParameterError, match="static"):
        FrictionCurve(static=static)


@pytest.mark.parametrize("v_s", [0.0, -0.01, math.nan, math.inf])
def test_stribeck_velocity_must_be_positive_finite(v_s):
    with pytest.raises(ParameterError, match="stribeck_velocity"):
        FrictionCurve(static=30.0, stribeck_velocity=v_s)


def test_friction_for_unknown_axis_raises():
    # "theta" is not an axis (phi is); silently ignoring it left phi on Coulomb
    with pytest.raises(ParameterError, match="theta"):
        DecoupledPlant(REAL, {"theta": FrictionCurve(static=5.0)})


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan, math.inf])
def test_dt_must_be_positive_finite(dt):
    with pytest.raises(ParameterError, match="dt"):
        DecoupledPlant(REAL, dt=dt)


@pytest.mark.parametrize("substeps", [0, -1, 1.5, math.nan, math.inf])
def test_substeps_must_be_positive_integer(substeps):
    with pytest.raises(ParameterError, match="substeps"):
        DecoupledPlant(REAL, substeps=substeps)

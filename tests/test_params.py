"""Parameters, the thesis presets (Tables I, III, IV) and the design rules that guard them.

Also holds the impedance design rules of ``control.impedance`` (eqs. 20, 34)
and the validation of ``control.controller.ControllerConfig``: both are
parameter checks, used read-only here.
"""

import dataclasses
import math

import numpy as np
import pytest

from ropod.control.config import ControllerConfig, inner_loop_poles
from ropod.control.impedance import check_impedance_design
from ropod.observer import filter_pole
from ropod.params import (
    AXES,
    OBSERVER_BANDWIDTH_HZ,
    SAMPLE_TIME,
    TABLE_I,
    TABLE_III,
    TABLE_IV,
    AxisParams,
    IdentifiedRobot,
    ObserverParams,
    ParameterError,
    PerAxis,
    RobotParams,
    check_positive,
    per_axis,
)

FIELDS = ("mass", "damping", "coulomb")


# --------------------------------------------------------------------------
# AxisParams, RobotParams, IdentifiedRobot
# --------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, message", [
    (dict(mass=0.0), "mass = 0.0: must be > 0"),
    (dict(mass=-1.0), "mass = -1.0: must be > 0"),
    (dict(mass=math.nan), "mass = nan: must be finite"),
    (dict(mass=math.inf), "mass = inf: must be finite"),
    (dict(mass=-math.inf), "mass = -inf: must be finite"),
    (dict(damping=-0.1), "damping = -0.1: must be >= 0"),
    (dict(damping=math.nan), "damping = nan: must be finite"),
    (dict(damping=math.inf), "damping = inf: must be finite"),
    (dict(coulomb=-1.0), "coulomb = -1.0: must be >= 0"),
    (dict(coulomb=math.nan), "coulomb = nan: must be finite"),
    (dict(coulomb=math.inf), "coulomb = inf: must be finite"),
])
def test_axis_params_rejects_with_name_value_rule(kwargs, message):
    values = dict(mass=36.5, damping=1.852, coulomb=26.87) | kwargs
    with pytest.raises(ParameterError) as info:
        AxisParams(**values)
    # the whole message: parameter name, its value, the rule
    assert str(info.value) == message


def test_axis_params_accepts_zero_friction_and_coerces_to_float():
    axis = AxisParams(36, 0, 0)
    assert (axis.mass, axis.damping, axis.coulomb) == (36.0, 0.0, 0.0)
    assert all(type(getattr(axis, f)) is float for f in FIELDS)


def test_axis_params_is_immutable_and_scales():
    axis = TABLE_I.value.x
    with pytest.raises(dataclasses.FrozenInstanceError):
        axis.mass = 1.0
    # 0.75 M_r, 0.75 D_r, 0.75 F_c (Section VI's second Bode comparison): one
    # float product each, so equal to the product computed here bit for bit
    assert axis.scaled(0.75) == AxisParams(0.75 * 36.5, 0.75 * 1.852, 0.75 * 26.870)
    with pytest.raises(ParameterError, match="mass = 0.0: must be > 0"):
        axis.scaled(0.0)


def test_robot_axis_lookup():
    assert TABLE_I.value.axis("phi") is TABLE_I.value.phi
    assert tuple(TABLE_III) == (TABLE_III.x, TABLE_III.y, TABLE_III.phi)
    for name in ("z", "theta", "X"):
        with pytest.raises(ParameterError) as info:
            TABLE_I.value.axis(name)
        assert str(info.value) == f"axis = {name!r}: must be one of ('x', 'y', 'phi')"


def test_robot_params_type_checked_and_replace_axis():
    with pytest.raises(ParameterError, match=r"y = \(1, 2, 3\): must be an AxisParams"):
        RobotParams(TABLE_III.x, (1, 2, 3), TABLE_III.phi)
    swapped = TABLE_III.replace_axis("y", TABLE_IV.y)
    assert (swapped.x, swapped.y, swapped.phi) == (TABLE_III.x, TABLE_IV.y, TABLE_III.phi)
    assert TABLE_III.y == AxisParams(33.0, 0.7479, 25.7372)  # the original is untouched


def test_identified_robot_orders_its_bounds():
    lo, mid, hi = TABLE_I.lower, TABLE_I.value, TABLE_I.upper
    with pytest.raises(ParameterError) as info:
        IdentifiedRobot(value=mid, lower=hi, upper=lo)
    assert "x.damping = 1.852 with bounds" in str(info.value)
    assert "must satisfy lower <= value <= upper" in str(info.value)


# --------------------------------------------------------------------------
# presets: the printed tables, digit for digit
# --------------------------------------------------------------------------

# Table I as printed: (value, 95 % half width); the weighed masses have none.
TABLE_I_PRINTED = {
    "x": ((36.5, None), (1.852, 0.473), (26.870, 0.5640)),
    "y": ((36.5, None), (1.126, 0.378), (26.167, 0.430)),
    "phi": ((0.73, 0.06), (0.119, 0.024), (4.686, 0.073)),
}
# the interval ends, worked out by hand from the printed digits
TABLE_I_ENDS = {
    "x": ((36.5, 36.5), (1.379, 2.325), (26.306, 27.434)),
    "y": ((36.5, 36.5), (0.748, 1.504), (25.737, 26.597)),
    "phi": ((0.67, 0.79), (0.095, 0.143), (4.613, 4.759)),
}


def test_table_i_values_exact():
    for axis, row in TABLE_I_PRINTED.items():
        got = TABLE_I.value.axis(axis)
        assert tuple(getattr(got, f) for f in FIELDS) == tuple(v for v, _ in row)


def test_table_i_interval_ends():
    for axis, row in TABLE_I_ENDS.items():
        for f, (lo, hi), (_, half_width) in zip(FIELDS, row, TABLE_I_PRINTED[axis]):
            got_lo = getattr(TABLE_I.lower.axis(axis), f)
            got_hi = getattr(TABLE_I.upper.axis(axis), f)
            if half_width is None:
                # weighed: no interval, lower == value == upper exactly
                assert got_lo == got_hi == getattr(TABLE_I.value.axis(axis), f) == lo
                continue
            # value -/+ half width is one float operation on two decimals that are
            # not binary fractions: error <= 1.1e-16 (|v| + |hw|) / |v -/+ hw| + 1.1e-16,
            # at most 3e-16 here (x damping); 1e-15 bounds it
            assert got_lo == pytest.approx(lo, rel=1e-15, abs=0), (axis, f)
            assert got_hi == pytest.approx(hi, rel=1e-15, abs=0), (axis, f)


def test_table_iii_and_iv_exact():
    assert TABLE_III == RobotParams(
        AxisParams(33.0, 1.3795, 26.3055), AxisParams(33.0, 0.7479, 25.7372),
        AxisParams(0.669, 0.0955, 4.6126))
    assert TABLE_IV == RobotParams(
        AxisParams(18.0, 1.5, 5.0), AxisParams(18.0, 1.5, 5.0), AxisParams(0.3, 0.05, 0.9))
    # Section VIII: 1 Hz Q; the TURTLE's 1 kHz loop
    assert OBSERVER_BANDWIDTH_HZ == 1.0 and SAMPLE_TIME == 1e-3


# Half a unit of the last printed digit of the value plus that of the half
# width: how far the printed lower bound may lie from the unrounded one.
PRINTED_ROUNDING = {
    ("x", "damping"): 0.0005 + 0.0005, ("x", "coulomb"): 0.0005 + 0.00005,
    ("y", "damping"): 0.0005 + 0.0005, ("y", "coulomb"): 0.0005 + 0.0005,
    ("phi", "mass"): 0.005 + 0.005, ("phi", "damping"): 0.0005 + 0.0005,
    ("phi", "coulomb"): 0.0005 + 0.0005,
}


def deviations():
    """Table III relative to Table I's lower end, for the parameters with an interval."""
    return {(a, f): getattr(TABLE_III.axis(a), f) / getattr(TABLE_I.lower.axis(a), f) - 1.0
            for a, f in PRINTED_ROUNDING}


def test_table_iii_at_or_below_table_i_lower_bounds_within_printed_rounding():
    # Section VIII: "the nominal parameters are chosen at the lower confidence
    # bounds given in Table I". Table III prints 4 decimals, Table I's bounds
    # follow from 3-decimal numbers, so "at or below" can only hold up to the
    # rounding of the printed Table I digits.
    for (axis, f), rounding in PRINTED_ROUNDING.items():
        nominal = getattr(TABLE_III.axis(axis), f)
        lower = getattr(TABLE_I.lower.axis(axis), f)
        assert nominal <= lower + rounding, (axis, f, nominal, lower)
    # the weighed masses have no interval: 33 kg is below the weighed 36.5 kg
    # (and above every quick estimate of Table II, 30.63 ... 31.65 kg)
    for axis in ("x", "y"):
        assert TABLE_III.axis(axis).mass == 33.0 < TABLE_I.lower.axis(axis).mass == 36.5


def test_table_iii_versus_table_i_lower_bounds_which_are_not_equal():
    dev = deviations()
    # none of the seven equals the printed lower bound exactly
    assert all(d != 0.0 for d in dev.values())
    # within 1e-3 relative: five of seven. The two that are not:
    #   phi.mass    0.669 vs 0.67:   -1.5e-3 (below: on the safe side)
    #   phi.damping 0.0955 vs 0.095: +5.3e-3 (above, but 0.0005 is within the
    #               0.001 printed rounding of 0.119 +- 0.024)
    close = {k for k, d in dev.items() if abs(d) <= 1e-3}
    assert close == {("x", "damping"), ("x", "coulomb"), ("y", "damping"),
                     ("y", "coulomb"), ("phi", "coulomb")}
    assert dev[("phi", "mass")] == pytest.approx(0.669 / 0.67 - 1, rel=1e-12)
    assert dev[("phi", "damping")] == pytest.approx(0.0955 / 0.095 - 1, rel=1e-12)
    # strictly above the printed lower bound (only rounding allows it):
    #   x.damping 1.3795 > 1.379, y.coulomb 25.7372 > 25.737, phi.damping 0.0955 > 0.095
    above = {k for k, d in dev.items() if d > 0.0}
    assert above == {("x", "damping"), ("y", "coulomb"), ("phi", "damping")}


# --------------------------------------------------------------------------
# ObserverParams, per_axis
# --------------------------------------------------------------------------

def test_observer_params_defaults_and_corner():
    obs = ObserverParams()
    assert (obs.bandwidth_hz, obs.order) == (1.0, 1)
    assert ObserverParams(bandwidth_hz=3.0).g == 2 * math.pi * 3.0  # same one product
    assert ObserverParams(order=2.0).order == 2 and type(ObserverParams(order=2.0).order) is int


@pytest.mark.parametrize("order", [0, 5, 1.5, -1, "2"])
def test_observer_order_must_be_integer_1_to_4(order):
    with pytest.raises(ParameterError) as info:
        ObserverParams(order=order)
    assert str(info.value) == f"order = {order!r}: must be an integer in 1..4"


@pytest.mark.parametrize("order", [math.nan, math.inf])
def test_observer_order_not_finite_raises_parameter_error(order):
    with pytest.raises(ParameterError, match="order"):
        ObserverParams(order=order)


@pytest.mark.parametrize("bandwidth, rule", [
    (0.0, "must be > 0"), (-1.0, "must be > 0"), (math.nan, "must be finite"), (math.inf, "must be finite"),
])
def test_observer_bandwidth_must_be_positive(bandwidth, rule):
    with pytest.raises(ParameterError) as info:
        ObserverParams(bandwidth_hz=bandwidth)
    assert str(info.value) == f"bandwidth_hz = {bandwidth!r}: {rule}"


def test_per_axis_normalisation():
    assert per_axis("d", 0.5) == PerAxis(0.5, 0.5, 0.5)
    assert per_axis("d", 2) == PerAxis(2.0, 2.0, 2.0)
    assert per_axis("d", (1, 2, 3)) == PerAxis(1.0, 2.0, 3.0)
    assert per_axis("d", [1.0, 2.0, 3.0]) == PerAxis(1.0, 2.0, 3.0)
    assert per_axis("d", np.array([1.0, 2.0, 3.0])) == PerAxis(1.0, 2.0, 3.0)
    assert per_axis("d", np.float64(0.25)) == PerAxis(0.25, 0.25, 0.25)
    assert per_axis("d", PerAxis(1.0, 2.0, 3.0)) == PerAxis(1.0, 2.0, 3.0)
    assert tuple(per_axis("d", (1, 2, 3))) == (1.0, 2.0, 3.0)


@pytest.mark.parametrize("value, check, message", [
    ((1.0, 2.0), None, r"d = \(1\.0, 2\.0\): must be one value or three \(x, y, phi\)"),
    ((1.0, 2.0, 3.0, 4.0), None, r"must be one value or three"),
    ((1.0, -2.0, 3.0), None, r"d\.y = -2\.0: must be >= 0"),
    ((1.0, 2.0, math.nan), None, r"d\.phi = nan: must be finite"),
    (PerAxis(1.0, 2.0, -3.0), None, r"d\.phi = -3\.0: must be >= 0"),  # a PerAxis is re-checked
    (0.0, check_positive, r"d\.x = 0\.0: must be > 0"),
])
def test_per_axis_rejects(value, check, message):
    with pytest.raises(ParameterError, match=message):
        per_axis("d", value) if check is None else per_axis("d", value, check)


@pytest.mark.parametrize("value", [np.int64(2), np.float32(0.5)])
def test_per_axis_accepts_numpy_scalars(value):
    assert per_axis("d", value) == PerAxis(*(3 * (float(value),)))


# --------------------------------------------------------------------------
# impedance design rules (Section VI-A eq. 20, Appendix B eq. 34)
# --------------------------------------------------------------------------

@pytest.mark.parametrize("real", [None, TABLE_I.value, TABLE_I.lower, TABLE_I.upper],
                         ids=["conservative", "table_I", "table_I_lower", "table_I_upper"])
def test_thesis_presets_pass_design_rules(real):
    # Table III nominal with Table IV desired is the experiment of Section VIII;
    # it must pass for the identified robot and anywhere in its 95 % box
    for axis in AXES:
        check_impedance_design(axis, TABLE_III.axis(axis), TABLE_IV.axis(axis),
                               None if real is None else real.axis(axis))


def test_felt_mass_must_be_positive():
    # (20) M_r - M_n + M_d > 0: with M_n = 33, M_d = 18 the limit is M_r = 15 kg
    # (15 - 33 + 18 = 0.0 exactly in floats: all integers)
    nominal, desired = TABLE_III.x, TABLE_IV.x
    with pytest.raises(ParameterError) as info:
        check_impedance_design("x", nominal, desired, AxisParams(15.0, 1.852, 26.87))
    msg = str(info.value)
    assert msg.startswith("x: desired mass = 18.0: eq. (20) needs M_r - M_n + M_d > 0")
    assert "M_r = 15.0" in msg and "M_n = 33.0" in msg
    # just above the limit it passes
    check_impedance_design("x", nominal, desired, AxisParams(15.0 + 1e-9, 1.852, 26.87))


def test_felt_damping_must_be_positive():
    # (20)/(34) D_r - D_n + D_d > 0: D_r = D_n - D_d = 1.3795 - 1.5 < 0 is
    # impossible, so take desired damping 0 on the conservative reading (real = nominal)
    with pytest.raises(ParameterError, match=r"^phi: desired damping = 0\.0: eq\. \(20\) needs D_r - D_n \+ D_d > 0"):
        check_impedance_design("phi", TABLE_III.phi, AxisParams(0.3, 0.0, 0.9))
    # with the real base: D_r - D_n + D_d = 0.25 - 0.75 + 0.5 = 0.0 exactly
    # (binary fractions), the boundary, which (20) excludes
    with pytest.raises(ParameterError, match=r"^y: desired damping = 0\.5: .*D_r = 0\.25, D_n = 0\.75"):
        check_impedance_design("y", AxisParams(33.0, 0.75, 25.0), AxisParams(18.0, 0.5, 5.0),
                               AxisParams(36.5, 0.25, 26.0))


def test_felt_coulomb_must_not_be_negative():
    # (34) F_c,r - F_c,n + F_c,d: negative means the friction block injects energy
    with pytest.raises(ParameterError, match=r"^x: desired coulomb = 5\.0: eq\. \(34\)"):
        check_impedance_design("x", TABLE_III.x, TABLE_IV.x, AxisParams(36.5, 1.852, 20.0))
    # F_c,d = F_c,r - F_c,n = 0 (no friction anywhere in the block) is allowed
    check_impedance_design("x", AxisParams(33.0, 1.0, 20.0), AxisParams(18.0, 1.5, 0.0),
                           AxisParams(36.5, 1.852, 20.0))


def test_felt_coulomb_zero_with_desired_friction_is_rejected():
    with pytest.raises(ParameterError, match="coulomb"):
        # 20 - 25 + 5 = 0 exactly (integers)
        check_impedance_design("x", AxisParams(33.0, 1.0, 25.0), AxisParams(18.0, 1.5, 5.0),
                               AxisParams(36.5, 1.852, 20.0))


# --------------------------------------------------------------------------
# ControllerConfig
# --------------------------------------------------------------------------

def test_thesis_configuration_passes():
    for real in (None, TABLE_I.value, TABLE_I.lower):
        config = ControllerConfig(real=real)
        assert config.nominal == TABLE_III and config.desired == TABLE_IV
    ControllerConfig(law="rejection")
    ControllerConfig(law="off")


def test_inner_loop_pole_first_order_closed_form():
    # order 1: (z - a) + (k - 1)(1 - a) = 0, so z = a - (k - 1)(1 - a), k = M_n / M_d
    obs = ObserverParams()
    a = math.exp(-2 * math.pi * 1.0 * 1e-3)
    assert filter_pole(obs, 1e-3) == a
    for mass_d in (18.0, 1.0, 0.2):
        k = 33.0 / mass_d
        (pole,) = inner_loop_poles(33.0, mass_d, obs, 1e-3)
        # np.roots of a degree-1 polynomial: one division, 1e-12 of the O(1) pole
        assert pole == pytest.approx(a - (k - 1) * (1 - a), abs=1e-12)


def boundary_mass(mass_n, order, dt=SAMPLE_TIME, bandwidth=1.0):
    """Smallest desired mass with all inner-loop poles inside |z| < 1 (closed form).

    Order 1: z = a - (k - 1)(1 - a) leaves through z = -1 at k = 2 / (1 - a).
    Order 2: z^2 + ((k - 1)(1 - a)^2 - 2a) z + a^2; Jury: P(-1) = (1 + a)^2 - (k - 1)(1 - a)^2 > 0,
    so k - 1 < ((1 + a) / (1 - a))^2 (P(1) > 0 and a^2 < 1 always hold).
    """
    a = math.exp(-2 * math.pi * bandwidth * dt)
    k_max = 2 / (1 - a) if order == 1 else 1 + ((1 + a) / (1 - a)) ** 2
    return mass_n / k_max


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("axis", AXES)
def test_desired_mass_too_small_leaves_unit_circle(axis, order):
    # 1 % either side of the closed-form boundary (x, order 1: M_d* = 0.1034 kg;
    # order 2: 1.6e-4 kg): the pole moves by ~1 % of its distance past z = -1,
    # far beyond np.roots' 1e-12 accuracy, so the verdict is unambiguous
    obs = ObserverParams(order=order)
    mass_n = TABLE_III.axis(axis).mass
    m_star = boundary_mass(mass_n, order)
    desired_d, coulomb_d = TABLE_IV.axis(axis).damping, TABLE_IV.axis(axis).coulomb

    def config(mass_d):
        return ControllerConfig(observer=obs, desired=TABLE_IV.replace_axis(
            axis, AxisParams(mass_d, desired_d, coulomb_d)))

    assert np.max(np.abs(inner_loop_poles(mass_n, 1.01 * m_star, obs, SAMPLE_TIME))) < 1.0
    assert np.max(np.abs(inner_loop_poles(mass_n, 0.99 * m_star, obs, SAMPLE_TIME))) > 1.0
    config(1.01 * m_star)
    with pytest.raises(ParameterError) as info:
        config(0.99 * m_star)
    msg = str(info.value)
    assert msg.startswith(f"{axis}: desired mass = {0.99 * m_star!r}:")
    assert "needs |z| < 1" in msg


def test_pole_rule_only_on_compliant_axes():
    tiny_phi = TABLE_IV.replace_axis("phi", AxisParams(1e-4, 0.05, 0.9))
    ControllerConfig(desired=tiny_phi, compliant_axes=("x", "y"))  # phi not compliant: no rule
    with pytest.raises(ParameterError, match=r"^phi: desired mass = 0\.0001"):
        ControllerConfig(desired=tiny_phi)
    ControllerConfig(desired=tiny_phi, law="rejection")  # no impedance law, no rule


def test_desired_mass_below_nominal_minus_real_raises():
    # (20) with the real base given: M_d <= M_n - M_r is unstable. Real y = 14 kg:
    # 14 - 33 + 18 = -1 kg
    light_y = TABLE_I.value.replace_axis("y", AxisParams(14.0, 1.126, 26.167))
    with pytest.raises(ParameterError, match=r"^y: desired mass = 18\.0: eq\. \(20\)"):
        ControllerConfig(real=light_y)
    # exactly at the limit, M_d = M_n - M_r (15 kg real): felt mass 0 is not > 0
    with pytest.raises(ParameterError, match=r"^y: desired mass"):
        ControllerConfig(real=TABLE_I.value.replace_axis("y", AxisParams(15.0, 1.126, 26.167)))
    # without ``real`` the conservative reading (real = nominal) passes the same design
    ControllerConfig()


@pytest.mark.parametrize("kwargs, message", [
    (dict(law="admitance"), r"law = 'admitance': must be one of"),
    (dict(compliant_axes=("x", "z")), r"compliant_axes: 'z' is not one of"),
    (dict(dt=0.0), r"dt = 0\.0: must be > 0"),
    (dict(dt=math.nan), r"dt = nan: must be finite"),
    (dict(velocity_cutoff_hz=0.0), r"velocity_cutoff_hz = 0\.0: must be > 0"),
    (dict(max_dt=0.5e-3), r"max_dt = 0\.0005: must be >= dt"),
    (dict(max_speed=(5.0, 0.0, 15.0)), r"max_speed\.y = 0\.0: must be > 0"),
    (dict(friction_deadband=-0.01), r"friction_deadband\.x = -0\.01: must be >= 0"),
])
def test_controller_config_validation(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        ControllerConfig(**kwargs)


@pytest.mark.parametrize("value", [True, np.bool_(False), "1.0", b"1", 1 + 0j, np.complex128(1.0),
                                   np.array(1.0 + 2.0j), np.array(True)])
def test_bool_str_complex_are_not_real_numbers(value):
    # float() would take each of them (True -> 1.0, "1.0" -> 1.0, a 0-d array -> its value)
    # or drop an imaginary part with only a warning: the parameter is refused by name
    with pytest.raises(ParameterError, match=r"^mass = .*: must be a real number"):
        AxisParams(value, 1.0, 1.0)
    with pytest.raises(ParameterError, match=r"^friction_deadband"):
        ControllerConfig(friction_deadband=value)


def test_error_carries_field_value_and_rule():
    err = ParameterError(field="nominal.x.mass", value=0.0, rule="must be > 0")
    assert str(err) == "nominal.x.mass = 0.0: must be > 0"
    assert err.as_dict() == {"field": "nominal.x.mass", "value": 0.0, "rule": "must be > 0"}
    # a message of the same form is split into the same three parts
    assert ParameterError("dt = 'x': must be a real number").as_dict() == {
        "field": "dt", "value": "'x'", "rule": "must be a real number"}


@pytest.mark.parametrize("t, position, name", [
    (0.001, [1j, 0.0, 0.0], "position"),                 # the imaginary part would be dropped
    (0.001, np.zeros(3, dtype=complex), "position"),
    (0.001, [True, 0.0, 0.0], "position"),
    ("0.001", np.zeros(3), "t"),                          # a string time
    (1j, np.zeros(3), "t"),
    (True, np.zeros(3), "t"),
])
def test_controller_update_refuses_non_real_input(t, position, name):
    from ropod.control.controller import CompliantController

    controller = CompliantController(ControllerConfig())
    controller.activate()
    controller.update(0.0, np.zeros(3))
    with pytest.raises(ParameterError, match=rf"^{name} = .*: must be real"):
        controller.update(t, position)
    # a real-time caller's float and float64 array (and an int time, a list) still work
    assert np.all(np.isfinite(controller.update(0.001, np.zeros(3))))
    assert np.all(np.isfinite(controller.update(np.float64(0.002), [0.0, 0.0, 0.0])))

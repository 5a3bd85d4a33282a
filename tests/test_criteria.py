"""Design check: criteria (20), (27), (34), (40), poles with the real Q, `ropod check`."""

import dataclasses
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from ropod.analysis.criteria import AxisReport, check, check_axis, exit_failures
from ropod.cli import app
from ropod.config import load_config, parse_config
from ropod.control import ControllerConfig
from ropod.params import TABLE_I, TABLE_III, TABLE_IV, AxisParams, ParameterError

runner = CliRunner()
REAL = {a: {"mass": p.mass, "damping": p.damping, "coulomb": p.coulomb}
        for a, p in zip(("x", "y", "phi"), TABLE_I.value)}


@pytest.mark.parametrize("law", ["impedance", "admittance", "force-feedback"])
def test_thesis_presets_pass(law):
    for report in check(ControllerConfig(law=law), TABLE_I.value):
        assert all(c.passed for c in report.criteria), [c for c in report.criteria if not c.passed]


def test_margins_are_the_printed_quantities():
    # eq. (20)/(34) margins on x with Table I / III / IV: 36.5 - 33 + 18 = 21.5 kg,
    # 1.852 - 1.3795 + 1.5 = 1.9725 N s/m, 26.87 - 26.3055 + 5 = 5.5645 N
    rows = {c.name: c.margin for c in check_axis(ControllerConfig(), TABLE_I.value, "x").criteria}
    assert rows["eq. (20) felt mass"] == pytest.approx(21.5, abs=1e-12)
    assert rows["eq. (20) felt damping"] == pytest.approx(1.9725, abs=1e-12)
    assert rows["eq. (34) friction passive"] == pytest.approx(5.5645, abs=1e-12)


def test_slowest_pole_is_felt_damping_over_felt_mass():
    # With Q = 1 the non-zero pole is -(D_r - D_n + D_d)/(M_r - M_n + M_d), eq. (20):
    # -1.9725/21.5 = -0.0917 rad/s. The real Q moves it by the lag term of
    # docs/theory.md (felt mass + 0.5 %): within 1 %.
    r = check_axis(ControllerConfig(), TABLE_I.value, "x")
    slowest = max((p for p in r.poles if abs(p) > 1e-7), key=lambda p: p.real)
    assert slowest.real == pytest.approx(-1.9725 / 21.5, rel=0.01)


def test_nominal_heavier_than_real_with_small_desired_mass_fails_by_name(tmp_path):
    # Issue acceptance: nominal mass 20 % above the real one with a small
    # desired mass: M_r - M_n + M_d = 36.5 - 43.8 + 5 = -2.3 < 0 fails (20),
    # and the real-Q poles confirm it (a pole in the right half plane).
    cfg = tmp_path / "heavy.toml"
    cfg.write_text('law = "impedance"\n[nominal.x]\nmass = 43.8\n[desired.x]\nmass = 5.0\n'
                   + "".join(f"[real.{a}]\nmass = {v['mass']}\ndamping = {v['damping']}\n"
                             f"coulomb = {v['coulomb']}\n" for a, v in REAL.items()))
    res = runner.invoke(app, ["check", str(cfg), "--json"])
    assert res.exit_code == 1
    out = json.loads(res.output)
    x = next(a for a in out["axes"] if a["axis"] == "x")
    failed = {c["name"]: c["margin"] for c in x["criteria"] if not c["passed"]}
    assert failed["eq. (20) felt mass"] == pytest.approx(-2.3, abs=1e-9)
    assert "closed-loop poles, kernel at 1000 Hz (discrete)" in failed
    assert "closed-loop poles, loop as it runs (continuous)" in failed
    res = runner.invoke(app, ["check", str(cfg)])
    assert res.exit_code == 1 and "eq. (20) felt mass" in res.output


def test_force_feedback_printed_condition_is_wrong_and_corrected_one_holds():
    # After (27) the thesis prints (M_n - M_r) K - M_r > 0; with nominal = real
    # that reads -M_r > 0, false for every K, yet its own Fig. 9 (K = 1,
    # nominal = real) is stable. The corrected (M_r - M_n) K + M_r > 0 holds, and
    # the numeric poles agree with the corrected one.
    r = check_axis(ControllerConfig(law="force-feedback", nominal=TABLE_I.value), TABLE_I.value, "y")
    rows = {c.name: c for c in r.criteria}
    assert rows["eq. (27) mass (corrected sign)"].margin == pytest.approx(36.5)
    assert rows["closed-loop poles, kernel at 1000 Hz (discrete)"].passed
    # a heavier nominal with large K breaks the corrected criterion: (36.5 - 80) 2 + 36.5 < 0
    heavy = TABLE_I.value.replace_axis("y", AxisParams(80.0, 1.126, 26.167))
    r = check_axis(ControllerConfig(law="force-feedback", nominal=heavy, force_gain=2.0), TABLE_I.value, "y")
    rows = {c.name: c for c in r.criteria}
    assert not rows["eq. (27) mass (corrected sign)"].passed
    assert not rows["closed-loop poles, kernel at 1000 Hz (discrete)"].passed


def test_admittance_reports_position_loop_margins():
    r = check_axis(ControllerConfig(law="admittance", nominal=TABLE_I.value), TABLE_I.value, "y")
    # Section VI-D: 16.2 Hz on the y axis with nominal = real, on the nominal model (see test_loops);
    # the loop as it runs adds the observer's path -F_hat = -Q L (G_n^-1 x - F_in), whose gain
    # |Q L| ~ (1/17)(20/26) = 0.045 near 17 Hz raises the loop gain by a few per cent, and the
    # loop's slope there is about -1 (lead network): the crossover moves up by a few per cent
    assert r.nominal_model_margins.crossover_hz == pytest.approx(16.2, abs=0.2)
    assert 16.2 < r.margins_discrete.crossover_hz < 16.2 * 1.1
    assert r.margins_discrete.phase_margin_deg > 40


def test_config_files_toml_and_yaml(tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text('law = "admittance"\nforce_gain = 2.0\n[observer]\nbandwidth_hz = 2.0\norder = 2\n'
                    '[nominal.y]\nmass = 30.0\n[position_controller.y]\ngain = 250.0\n')
    cfg, real = load_config(toml)
    assert cfg.law == "admittance" and cfg.observer.order == 2 and real is None
    assert cfg.nominal.y.mass == 30.0 and cfg.nominal.y.damping == TABLE_III.y.damping  # defaults kept
    assert cfg.position_controller[1].gain == 250.0 and cfg.position_controller[0].gain == 300.0
    yml = tmp_path / "c.yaml"
    yml.write_text("law: force-feedback\nreal:\n" + "".join(
        f"  {a}: {{mass: {v['mass']}, damping: {v['damping']}, coulomb: {v['coulomb']}}}\n"
        for a, v in REAL.items()))
    cfg, real = load_config(yml)
    assert cfg.law == "force-feedback" and real == TABLE_I.value


@pytest.mark.parametrize("data,field", [
    ({"nominal": {"x": {"mas": 3.0}}}, "nominal.x.mas"),
    ({"observr": {}}, "observr"),
    ({"nominal": {"z": {}}}, "nominal.z"),
    ({"observer": {"order": 7}}, "observer"),
    ({"desired": {"y": {"mass": -1.0}}}, "desired.y"),
    ({"real": {"x": {"mass": 36.5, "damping": 1.0, "coulomb": 1.0}}}, "real.y"),
])
def test_config_errors_name_the_field(data, field):
    with pytest.raises(ParameterError, match=field.replace(".", r"\.")):
        parse_config(data)


def test_check_cli_bad_config_exits_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[nominal.x]\nmass = 0.0\n")
    res = runner.invoke(app, ["check", str(bad)])
    assert res.exit_code == 2 and "nominal.x" in res.output


def test_discrete_and_continuous_poles_agree_for_slow_modes():
    # z = exp(s T) for the slow poles (|s T| << 1): the kernel's loop and the
    # continuous analysis describe the same dynamics up to O((sT)^2).
    r = check_axis(ControllerConfig(), TABLE_I.value, "y")
    slow_c = sorted(p.real for p in r.poles if 1e-7 < abs(p) < 20)
    zs = [z for z in r.poles_discrete if abs(z) > 0.5 and abs(z - 1) > 1e-7]  # slow ones only
    slow_d = [np.log(abs(z)) / 1e-3 for z in zs]
    for p in slow_c:
        assert min(abs(p - q) for q in slow_d) < 0.02 * abs(p)


# --- the loop as it runs, assembled independently ------------------------------------------
# Each block written here from the kernel's difference equations (controller.py, observer.py,
# admittance.py) or from the continuous blocks of Section V, as explicit state-space matrices,
# minimal, and joined with python-control's interconnect: nothing of ropod.analysis.loops.
import math  # noqa: E402

import control as ct  # noqa: E402
from scipy.linalg import expm  # noqa: E402
from scipy.optimize import brentq, linear_sum_assignment  # noqa: E402

from ropod.analysis.frequency import frictionless  # noqa: E402
from ropod.params import ObserverParams, RobotParams  # noqa: E402


def _chain(poles, gains, taps, dt):
    """Cascade s_j = stage_j(s_{j-1}), s_0 = input; output sum_j taps[j] s_j (taps[0]: input).

    Discrete stage: s_j[k] = p_j s_j[k-1] + g_j s_{j-1}[k] (state s_j[k-1]);
    continuous: s_j' = p_j s_j + g_j s_{j-1} (state s_j)."""
    m = len(poles)
    A, B = np.zeros((m, m)), np.zeros((m, 1))
    cur_x, cur_u = np.zeros(m), 1.0  # s_0 in terms of (state, input)
    C, D = taps[0] * cur_x, taps[0] * cur_u
    for j, (p, g) in enumerate(zip(poles, gains)):
        if dt:
            row_x, row_u = g * cur_x, g * cur_u
            row_x[j] += p
            A[j], B[j, 0] = row_x, row_u          # next state = s_j[k]
            cur_x, cur_u = row_x, row_u
        else:
            A[j] = g * cur_x
            A[j, j] += p
            B[j, 0] = g * cur_u
            cur_x, cur_u = np.eye(m)[j], 0.0
        C, D = C + taps[j + 1] * cur_x, D + taps[j + 1] * cur_u
    return A, B, C[None, :], np.array([[D]])


def _ss(A, B, C, D, dt, inputs, outputs, name):
    return ct.ss(A, B, C, D, dt, inputs=inputs, outputs=outputs, name=name)


def independent_loop(law, real, config, axis, discrete):
    """(closed F_dist -> x, open motor force u -> controller force F), built here."""
    i = ("x", "y", "phi").index(axis)
    n, d = config.nominal.axis(axis), config.desired.axis(axis)
    T = config.dt if discrete else 0
    order, pc = config.observer.order, config.position_controller[i]
    g, w_v = 2 * math.pi * config.observer.bandwidth_hz, 2 * math.pi * config.velocity_cutoff_hz
    Ac = np.array([[0.0, 1.0], [0.0, -real.damping / real.mass]])
    Bc = np.array([[0.0], [1.0 / real.mass]])
    if discrete:
        # zero-order hold: [[Ad, Bd], [0, I]] = expm([[Ac, Bc], [0, 0]] T)
        E = expm(np.block([[Ac, Bc], [np.zeros((1, 3))]]) * T)
        Ap, Bp = E[:2, :2], E[:2, 2:]
        a, a_v = math.exp(-g * T), math.exp(-w_v * T)
        b = 1 - a
        c_acc = (1 - a) / (a * T)
        # v[k] = a_v v[k-1] + (1 - a_v)(x[k] - x[k-1]) / T, minimal: w = a_v v[k-1] - (1 - a_v) x[k-1] / T
        vel = ([[a_v]], [[-(1 - a_v) ** 2 / T]], [[1.0]], [[(1 - a_v) / T]])
        # observer: s_j = Q_1 s_{j-1}; F_hat_v = M_n c (s_{n-1} - s_n) + D_n s_n (the kernel's chain)
        taps = np.zeros(order + 1)
        taps[order - 1] += n.mass * c_acc
        taps[order] += n.damping - n.mass * c_acc
        obs_v = _chain([a] * order, [b] * order, taps, T)
        # force path: r_0 = a_v r_0 + (1 - a_v)(-F_in), then n stages of Q_1
        obs_f = _chain([a_v] + [a] * order, [-(1 - a_v)] + [b] * order, np.eye(order + 2)[-1], T)
        delay = ([[0.0]], [[1.0]], [[1.0]], [[0.0]])
        # reference model: v_d[k] = (1 - T D_d/M_d) v_d[k-1] + T F / M_d, x_d[k] = x_d[k-1] + T v_d[k]
        r_ = 1 - T * d.damping / d.mass
        ref = ([[1.0, T * r_], [0.0, r_]], [[T * T / d.mass], [T / d.mass]], [[1.0, T * r_]], [[T * T / d.mass]])
        # lead-lag by Tustin, s = (2/T)(z - 1)/(z + 1) in K (1 + s/w_z)/(1 + s/w_p)
        kz, kp = 2 / (T * 2 * math.pi * pc.zero_hz), 2 / (T * 2 * math.pi * pc.pole_hz)
        b0, b1, a1 = pc.gain * (1 + kz) / (1 + kp), pc.gain * (1 - kz) / (1 + kp), (1 - kp) / (1 + kp)
        lead = ([[-a1]], [[b1 - a1 * b0]], [[1.0]], [[b0]])
    else:
        Ap, Bp = Ac, Bc
        vel = ([[-w_v]], [[1.0]], [[-w_v * w_v]], [[w_v]])              # L(s) s
        taps = np.zeros(order + 1)
        taps[order - 1] += n.mass * g                                   # M_n s q_n = M_n g (q_{n-1} - q_n)
        taps[order] += n.damping - n.mass * g
        obs_v = _chain([-g] * order, [g] * order, taps, 0)
        obs_f = _chain([-w_v] + [-g] * order, [-w_v] + [g] * order, np.eye(order + 2)[-1], 0)
        delay = None
        ref = ([[0.0, 1.0], [0.0, -d.damping / d.mass]], [[0.0], [1.0 / d.mass]], [[1.0, 0.0]], [[0.0]])
        wz, wp = 2 * math.pi * pc.zero_hz, 2 * math.pi * pc.pole_hz
        lead = ([[-wp]], [[1.0]], [[pc.gain * wp / wz * (wz - wp)]], [[pc.gain * wp / wz]])
    parts = [_ss(Ap, Bp, [[1.0, 0.0]], [[0.0]], T, "Fp", "x", "p"),
             _ss(*vel, T, "x", "v", "vel"), _ss(*obs_v, T, "v", "fv", "ov"), _ss(*obs_f, T, "Fin", "ff", "of")]
    parts.append(_ss(*delay, T, "F", "Fin", "dl") if delay else _ss([], [], [], [[1.0]], T, "F", "Fin", "dl"))
    if law == "impedance":
        k = n.mass / d.mass
        gains = [[k - 1, k - 1, n.damping - k * d.damping]]
        parts.append(_ss([], [], [], gains, T, ["fv", "ff", "v"], "F", "law"))
    elif law == "force-feedback":
        parts.append(_ss([], [], [], [[config.force_gain] * 2], T, ["fv", "ff"], "F", "law"))
    else:
        parts += [_ss(*ref, T, "Fh", "xd", "ref"), _ss(*lead, T, "e", "u", "lead"),
                  _ss([], [], [], [[1.0, 1.0]], T, ["fv", "ff"], "Fh", "sum"),
                  _ss([], [], [], [[1.0, -1.0]], T, ["xd", "x"], "e", "err"),
                  _ss([], [], [], [[1.0, -1.0]], T, ["u", "Fh"], "F", "law")]
    closed = ct.interconnect(parts + [_ss([], [], [], [[1.0, 1.0]], T, ["F", "Fd"], "Fp", "push")],
                             inplist="Fd", outlist="x")
    opened = ct.interconnect(parts, inplist="Fp", outlist="F")
    return closed, opened


def independent_margins(opened, discrete, dt):
    """Highest gain crossover with its phase margin; phase crossover with the gain margin nearest 1."""
    f_hi = 0.999 / (2 * dt) if discrete else 1e4
    w = 2 * np.pi * np.logspace(-4, np.log10(f_hi), 3000)

    def L(x):
        return -np.asarray(opened.frequency_response(np.atleast_1d(x)).complex).reshape(-1)

    resp = L(w)

    def refine(fun, vals):
        idx = np.nonzero(np.diff(np.sign(vals)) != 0)[0]
        return [brentq(lambda x: fun(L(x)[0]), w[j], w[j + 1], xtol=1e-15 * w[j], rtol=1e-15) for j in idx]

    gx = refine(lambda r: abs(r) - 1.0, np.abs(resp) - 1.0)
    px = [x for x in refine(lambda r: r.imag / abs(r), resp.imag / np.abs(resp)) if L(x)[0].real < 0]
    out = {"crossover_hz": math.nan, "phase_margin_deg": math.inf, "gain_margin": math.inf}
    if gx:
        out["crossover_hz"] = gx[-1] / (2 * np.pi)
        out["phase_margin_deg"] = 180.0 + math.degrees(np.angle(-L(gx[-1])[0] * -1)) - 0.0
        out["phase_margin_deg"] = (out["phase_margin_deg"] + 180.0) % 360.0 - 180.0
    if px:
        out["gain_margin"] = min((1 / abs(L(x)[0]) for x in px), key=lambda m: abs(math.log(m)))
    return out


def _clusters(poles):
    """(centroid, multiplicity) of poles within 1e-2 relative of each other.

    A pole of multiplicity m (the observer's stages, all at -g or a) is computed with an
    error of eps^(1/m) relative (1e-4 for m = 4: a Jordan block perturbed by rounding),
    but the mean of the m computed values is accurate to eps: compare centroids."""
    left, out = list(poles), []
    while left:
        p = left.pop(0)
        group = [p] + [q for q in left if abs(q - p) <= 1e-2 * max(abs(p), 1e-3)]
        left = [q for q in left if not any(q is r for r in group[1:])]
        out.append((np.mean(group), len(group)))
    return np.array(out)


def _same(ours, ref, rel):
    if not np.isfinite(ref):
        return ours == ref or (np.isnan(ref) and np.isnan(ours))
    return abs(ours - ref) <= rel * abs(ref)


def _scaled(params, factor):
    return RobotParams(*(a.scaled(factor) for a in params))


CONFIGS = {
    # Table I real, Table III nominal (real > nominal), Table IV desired: the default
    "tables": (TABLE_I.value, {}),
    # Fig. 9: nominal = real, K = 1, desired half the nominal
    "nominal=real": (TABLE_I.value, {"nominal": TABLE_I.value,
                                     "desired": RobotParams(*(AxisParams(a.mass / 2, a.damping / 2, a.coulomb / 2)
                                                              for a in TABLE_I.value))}),
    # Fig. 10: nominal 0.75 real
    "real>nominal": (TABLE_I.value, {"nominal": _scaled(TABLE_I.value, 0.75)}),
    # nominal 15 % heavier than the real base (eq. 20 still holds with Table IV's desired)
    "nominal>real": (TABLE_I.value, {"nominal": _scaled(TABLE_I.value, 1.15)}),
    # second-order 2 Hz observer, 40 Hz velocity filter, K = 2, stiffer lead-lag, Table III as real
    "order 2": (TABLE_III, {"observer": ObserverParams(2.0, 2), "velocity_cutoff_hz": 40.0, "force_gain": 2.0}),
}


@pytest.mark.parametrize("name", CONFIGS)
@pytest.mark.parametrize("law", ["impedance", "admittance", "force-feedback"])
def test_check_is_the_loop_as_it_runs(law, name):
    # Issue acceptance: crossover, phase margin, gain margin and poles of `check` equal an
    # independently assembled loop (real plant, observer with Q and velocity filter, law,
    # 1 kHz kernel) to 1e-6 relative. The two differ only by rounding (same mathematics,
    # different matrices): measured <= 1e-9; 1e-6 leaves room for the brentq refinements
    # (1e-15 relative) on a loaded machine's different BLAS.
    real, kw = CONFIGS[name]
    config = ControllerConfig(law=law, **kw)
    for axis in ("y", "phi"):
        report = check_axis(config, real, axis)
        lin = dataclasses.replace(config, nominal=frictionless(config.nominal), desired=frictionless(config.desired))
        for discrete, poles, m in ((False, report.poles, report.margins),
                                   (True, report.poles_discrete, report.margins_discrete)):
            closed, opened = independent_loop(law, frictionless(real).axis(axis), lin, axis, discrete)
            ref_poles = np.linalg.eigvals(closed.A)
            assert len(poles) == len(ref_poles), (name, axis, discrete)
            ours_c, ref_c = _clusters(poles), _clusters(ref_poles)
            assert len(ours_c) == len(ref_c), (name, axis, discrete)
            cost = np.abs(ours_c[:, None, 0] - ref_c[None, :, 0])
            rows, cols = linear_sum_assignment(cost)
            # the free integrator (0) comes out as eps |A| ~ 1e-16 x 1e7 = 1e-9: absolute floor 1e-8
            scale = np.maximum(np.abs(ref_c[cols, 0]), 1e-2)
            assert np.all(cost[rows, cols] <= 1e-6 * scale), (name, axis, discrete)
            assert np.all(ours_c[rows, 1] == ref_c[cols, 1]), (name, axis, discrete)
            ref = independent_margins(opened, discrete, config.dt)
            assert _same(m.crossover_hz, ref["crossover_hz"], 1e-6), (name, axis, discrete, m, ref)
            assert _same(m.phase_margin_deg, ref["phase_margin_deg"], 1e-6), (name, axis, discrete, m, ref)
            assert _same(m.gain_margin, ref["gain_margin"], 1e-6), (name, axis, discrete, m, ref)


def test_admittance_margins_on_the_thesis_config_differ_from_the_nominal_model():
    # The thesis's admittance config (Table I real, III nominal, IV desired) on y: the loop as it
    # runs crosses over at 17.09 Hz with 43.6 deg (discrete), 17.07 Hz / 46.4 deg continuous;
    # the nominal model C_p G_n alone gives 17.38 Hz / 49.0 deg (atan(1738) - atan(17.38/20)).
    r = check_axis(ControllerConfig(law="admittance"), TABLE_I.value, "y")
    assert r.nominal_model_margins.crossover_hz == pytest.approx(17.38, abs=0.01)
    assert r.nominal_model_margins.phase_margin_deg == pytest.approx(49.0, abs=0.05)
    # the zero-order hold and the period of delay cost w T / 2 + ...: a few degrees at 17 Hz
    assert r.margins_discrete.phase_margin_deg < r.margins.phase_margin_deg < r.nominal_model_margins.phase_margin_deg
    res = runner.invoke(app, ["check", "--json"])
    out = json.loads(res.output)
    assert "discrete" in out["exit_code_uses"]


def test_without_velocity_filter_only_the_discrete_loop_exists():
    # a raw backward difference has no continuous form (s alone is improper): check reports the
    # continuous loop as absent and judges the discrete one, which the exit code uses anyway
    r = check_axis(ControllerConfig(velocity_cutoff_hz=float("inf")), TABLE_I.value, "y")
    assert r.poles is None and r.margins is None
    rows = {c.name: c for c in r.criteria}
    assert "closed-loop poles, loop as it runs (continuous)" not in rows
    assert rows["closed-loop poles, kernel at 1000 Hz (discrete)"].passed
    assert np.isfinite(r.margins_discrete.gain_margin)


def test_exit_failures_are_the_failed_rows_the_verdict_uses():
    # The thesis's presets pass; nominal 43.8 kg with desired 5 kg on x fails eq. (20) by
    # M_r - M_n + M_d = 36.5 - 43.8 + 5 = -2.3 (as the CLI test above), and the rows shown
    # beside the verdict (the continuous loop) are not among the failures even when they fail.
    assert exit_failures(check(ControllerConfig(), TABLE_I.value)) == []
    heavy = ControllerConfig(nominal=TABLE_III.replace_axis("x", AxisParams(43.8, TABLE_III.x.damping,
                                                                            TABLE_III.x.coulomb)),
                             desired=TABLE_IV.replace_axis("x", AxisParams(5.0, TABLE_IV.x.damping,
                                                                           TABLE_IV.x.coulomb)))
    reports = check(heavy, TABLE_I.value)
    failed = exit_failures(reports)
    assert {c.axis for c in failed} == {"x"}
    assert next(c for c in failed if c.name == "eq. (20) felt mass").margin == pytest.approx(-2.3, abs=1e-9)
    shown = [c for r in reports for c in r.criteria if not c.used_by_exit_code and not c.passed]
    assert shown and not set(map(id, shown)) & set(map(id, failed))
    assert all(not c.passed and c.used_by_exit_code for c in failed)


def test_axis_report_slowest_poles_and_outermost_discrete_pole():
    # made by hand: the slowest poles are those with the largest real part (-0.01, then the
    # pair at -0.1, then -1); the outermost z-plane pole is -0.9 (|0.3 + 0.4j| = 0.5)
    r = AxisReport("y", [], np.array([-1.0, -0.1 + 2j, -0.1 - 2j, -5.0, -0.01]),
                   np.array([0.5, -0.9, 0.3 + 0.4j]), None, None, None)
    assert r.slowest_poles(4) == [-0.01, -0.1 + 2j, -0.1 - 2j, -1.0]
    assert r.max_abs_pole_discrete == 0.9
    assert AxisReport("y", [], None, np.array([0.5]), None, None, None).slowest_poles() == []

"""Design check: criteria (20), (27), (34), (40), poles with the real Q, `ropod check`."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from ropod.analysis.criteria import check, check_axis
from ropod.cli import app
from ropod.config import load_config, parse_config
from ropod.control.controller import ControllerConfig
from ropod.params import TABLE_I, TABLE_III, AxisParams, ParameterError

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
    assert "closed-loop poles, real Q (continuous)" in failed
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
    assert rows["closed-loop poles, real Q (continuous)"].passed
    # a heavier nominal with large K breaks the corrected criterion: (36.5 - 80) 2 + 36.5 < 0
    heavy = TABLE_I.value.replace_axis("y", AxisParams(80.0, 1.126, 26.167))
    r = check_axis(ControllerConfig(law="force-feedback", nominal=heavy, force_gain=2.0), TABLE_I.value, "y")
    rows = {c.name: c for c in r.criteria}
    assert not rows["eq. (27) mass (corrected sign)"].passed
    assert not rows["closed-loop poles, real Q (continuous)"].passed


def test_admittance_reports_position_loop_margins():
    r = check_axis(ControllerConfig(law="admittance", nominal=TABLE_I.value), TABLE_I.value, "y")
    # Section VI-D: 16.2 Hz on the y axis with nominal = real (see test_loops)
    assert r.position_loop_margins["crossover_hz"] == pytest.approx(16.2, abs=0.2)
    assert r.position_loop_margins["phase_margin_deg"] > 45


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

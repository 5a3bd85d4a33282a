"""The report: rows whose verdicts follow from their numbers, the headline, the exit code,
the figures and the data beside them."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from ropod.cli import app
from ropod.report.section import (
    AllOf,
    Between,
    Bound,
    Difference,
    Row,
    Section,
    Verdict,
    Within,
    headline,
)

runner = CliRunner()
THEORY = Path(__file__).resolve().parents[1] / "docs" / "theory.md"


# --- the row type -------------------------------------------------------------------------

def test_a_row_cannot_carry_a_literal_verdict():
    with pytest.raises(TypeError):
        Row("Fig. 1", "q", "paper", "ours", True)
    with pytest.raises(TypeError):
        Bound(True, "<=", 1.0)
    with pytest.raises(TypeError):
        Within(1.0, np.bool_(True), 0.1)
    with pytest.raises(ValueError):
        Bound(1.0, "~", 1.0)
    # a claim of ours ("-") fails when its criterion fails; it has no thesis to differ from
    with pytest.raises(ValueError):
        Row("beyond", "q", "-", "ours", Bound(1.0, "<", 0.0), Difference("why", "where"))


def test_verdict_is_computed_from_the_criterion():
    why = Difference("an erratum", "Errata (the thesis against its own numbers)")
    assert Row("T", "q", "1.0", "1.02", Within(1.02, 1.0, 0.05)).verdict is Verdict.REPRODUCES
    assert Row("T", "q", "1.0", "1.2", Within(1.2, 1.0, 0.05)).verdict is Verdict.FAILS
    assert Row("T", "q", "1.0", "1.2", Within(1.2, 1.0, 0.05), why).verdict is Verdict.DIFFERS
    assert Row("T", "q", "1.0", "1.02", Within(1.02, 1.0, 0.05), why).verdict is Verdict.REPRODUCES
    assert Row("T", "q", "-", "nan", Within(math.nan, 0.0, 1.0)).verdict is Verdict.FAILS  # NaN never agrees
    assert not AllOf((Between(1.0, 0.0, 2.0), Bound(3.0, "<", 2.0))).holds()
    rows = [Row("T", "a", "1", "1", Within(1.0, 1.0, 0.0)), Row("T", "b", "1", "2", Within(2.0, 1.0, 0.5), why),
            Row("T", "c", "-", "2", Bound(2.0, "<", 1.0))]
    assert headline([Section("s", rows)]) == "1 reproduce, 1 differ, 1 fail"


def _holds(c: dict) -> bool:
    """The criterion re-evaluated from its numbers in report.json (independent of the row type)."""
    kind = c["kind"]
    if kind == "within":
        return abs(c["ours"] - c["reference"]) <= c["tolerance"]
    if kind == "between":
        return c["low"] <= c["ours"] <= c["high"]
    if kind == "bound":
        a, b = c["ours"], c["bound"]
        return {"<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b}[c["sense"]]
    assert kind == "all"
    return all(_holds(p) for p in c["parts"])


# --- the whole report, once ------------------------------------------------------------------

@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """`reproduce` once (it runs every table's simulations): the sections and the output directory."""
    from ropod.report.reproduce import reproduce
    out = tmp_path_factory.mktemp("reproduce")
    path, sections = reproduce(out)
    return out, path, sections


@pytest.mark.slow  # uses the whole of `ropod reproduce` (minutes cold): .ci/run runs it with -m slow
def test_every_verdict_follows_from_its_numbers(report):
    out, path, sections = report
    data = json.loads((out / "report.json").read_text())
    headings = {line.lstrip("#").strip() for line in THEORY.read_text().splitlines() if line.startswith("#")}
    counted = {"reproduces": 0, "differs": 0, "fails": 0}
    rows = [r for s in data["sections"] for r in s["rows"]]
    assert len(rows) == sum(len(s.rows) for s in sections) > 30
    for r in rows:
        holds = _holds(r["criterion"])
        expected = "reproduces" if holds else ("differs" if r["difference"] else "fails")
        assert r["verdict"] == expected, r
        if r["verdict"] == "differs":
            # one sentence, and the docs/theory.md section it points to exists
            assert r["difference"]["reason"].count(". ") == 0, r
            assert r["difference"]["theory_section"] in headings, r
        if r["paper"] == "-":
            assert r["verdict"] != "differs", r
        counted[r["verdict"]] += 1
    assert data["counts"] == counted
    text = path.read_text()
    head = f"{counted['reproduces']} reproduce, {counted['differs']} differ, {counted['fails']} fail"
    assert head in text and data["headline"] == head
    assert "PASS" not in text


@pytest.mark.slow  # uses the whole of `ropod reproduce` (minutes cold): .ci/run runs it with -m slow
def test_known_differences_and_failures_are_reported(report):
    _, _, sections = report
    rows = {(r.source, r.quantity): r for s in sections for r in s.rows}

    def find(source, words):
        hits = [r for (src, q), r in rows.items() if src == source and all(w in q for w in words)]
        assert len(hits) >= 1, (source, words)
        return hits

    # Table II: the thesis's estimates are about 14 % low, ours a few per cent: differs, with the reason
    (quick,) = find("Table II", ["mean deviation", "mass"])
    assert quick.verdict is Verdict.DIFFERS
    # the thesis's 16.2 Hz is the nominal model's crossover; the loop as it runs differs
    (nominal,) = find("Sec. VI-D", ["nominal model"])
    (running,) = find("Sec. VI-D", ["as it runs"])
    assert nominal.verdict is Verdict.REPRODUCES and running.verdict is Verdict.DIFFERS
    # x, y only: the heading hold keeps the base from turning (the thesis's yaw position control)
    (turn,) = find("Sec. VIII", ["x, y compliant only", "rotation"])
    assert turn.verdict is Verdict.REPRODUCES
    # a row per law for the fade and the acceleration limit (Figs. 14 and 15)
    for law in ("impedance", "admittance", "force-feedback"):
        assert len(find("Fig. 14", [law])) == 3 and len(find("Fig. 15", [law])) >= 2


# expected lines per axis (in figure order), each with finite data
LINES = {
    "fig19_21_friction_fits.png": [5, 5, 5],
    "fig11_felt_x.png": [4], "fig12_felt_y.png": [4], "fig13_felt_phi.png": [4],
    "fig9_bode_nominal_equals_real.png": [9, 9], "fig10_bode_nominal_075_real.png": [9, 9],
    # impedance: eq. (20) and nominal = real; admittance: also its unstable corner; force feedback: nominal = real
    "stability_map.png": [2, 3, 1],
    # 2 x 3 panels (speed with the fade's two speeds; push and aid), then each column's aid-factor axis
    "fig14_speed_fade.png": [3, 3, 3, 2, 2, 2, 1, 1, 1],
    "fig15_acceleration_limit.png": [2, 2, 2, 4, 3, 4],  # admittance: no same-step line
    # six runs; six runs, +-3 rad/s, the release, the 1 rad/s bound
    "coupling_three_axes.png": [6, 10],
    "coupling_sweep.png": [5, 5],
    # the slope and its estimate; the planar speed; gravity, held, the push and its estimate
    "slope_ramp_crossing.png": [2, 1, 4],
    # per encoder count: today and the aid, their circles, squares where the push is hidden (the
    # coarsest count at 1e6 N/m), the first count's curve (left only); the 10 N target
    "breakaway_map.png": [18, 15],
    # the base's and the axle's paths; undeclared, declared, the target's two lines
    "docked_path.png": [2, 4],
    # with and without the mass check, the fade's end, the loss and the fallback; the same two, mu, its threshold
    "docked_undock.png": [5, 4],
    # speed and the switch; push, force and the switch (the phases are spans, not lines)
    "docked_flow.png": [2, 3],
    # the cart's ratio, the base alone's four, the threshold, the push's start, the finding; the
    # force into the axle, its +-1 N, the push's start, the finding
    "docked_probe.png": [8, 5],
    # four castors and the velocity's direction; the deviation and its target
    "castor_turn.png": [5, 2],
    # castors along and across the push at the start, the desired circle
    "castor_polar.png": [3],
}


@pytest.mark.slow  # uses the whole of `ropod reproduce` (minutes cold): .ci/run runs it with -m slow
def test_figures_have_their_curves_and_the_npz_holds_them(report):
    out, _, sections = report
    figures = {name: (s, fig) for s in sections for name, fig in s.figures.items()}
    assert set(figures) == set(LINES)
    for name, (section, fig) in figures.items():
        fig.canvas.draw()  # renders
        counts = [len(ax.get_lines()) for ax in fig.axes]
        assert counts == LINES[name], (name, counts)
        saved = np.load(out / (name[:-4] + ".npz"))
        named = [saved[k] for k in saved.files if not k.startswith("axes")]
        for i, ax in enumerate(fig.axes):
            assert ax.get_xlabel() or ax.get_ylabel() or ax.get_title(), (name, i)
            for j, line in enumerate(ax.get_lines()):
                y = np.asarray(line.get_ydata(), dtype=float)
                assert y.size and np.all(np.isfinite(y)), (name, i, j)
                assert np.array_equal(saved[f"axes{i} line{j} y"], y), (name, i, j)
                assert np.array_equal(saved[f"axes{i} line{j} x"], np.asarray(line.get_xdata(), dtype=float))
                if name.startswith(("fig9", "fig10", "fig14", "fig15")) and y.size > 2:
                    # every curve of these figures is one of the named arrays saved beside it
                    assert any(a.shape == y.shape and np.array_equal(a, y) for a in named), (name, i, j)
        for ax in fig.axes:  # every quantity with its unit
            for label in (ax.get_xlabel(), ax.get_ylabel()):
                assert not label or re.search(r"\[.+\]", label), (name, label)
        assert name in section.captions, name


def test_reproduce_exit_code_follows_the_rows(monkeypatch, tmp_path):
    # exit 1 exactly when a row fails; the headline counts all three verdicts
    import ropod.report.reproduce as rep
    ok = Row("T", "a", "1", "1", Within(1.0, 1.0, 0.1))
    differs = Row("T", "b", "1", "2", Within(2.0, 1.0, 0.1), Difference("a better method", "Errata"))
    bad = Row("T", "c", "-", "2", Bound(2.0, "<", 1.0))
    for rows, code, head in (([ok, differs], 0, "1 reproduce, 1 differ, 0 fail"),
                             ([ok, differs, bad], 1, "1 reproduce, 1 differ, 1 fail")):
        monkeypatch.setattr(rep, "reproduce", lambda out, progress=None, rows=rows: (tmp_path / "r.md", [Section("s", rows)]))
        res = runner.invoke(app, ["reproduce", "--out", str(tmp_path)])
        assert res.exit_code == code, res.output
        assert head in res.output


def test_a_figure_drawn_where_its_section_was_made_is_the_file_the_report_writes(tmp_path):
    # reproduce draws each section's figures while the others compute (Section.render); the
    # report then writes those PNGs, and draws what was not drawn yet, the same way
    from matplotlib.figure import Figure

    from ropod.report.section import FIGURE_DPI, write_report

    def section(title):
        fig = Figure(figsize=(3, 2))
        fig.add_subplot().plot([0.0, 1.0, 2.0], [0.0, 1.0, 4.0])
        return Section(title, [Row("T", "a", "1", "1", Within(1.0, 1.0, 0.1))], {f"{title}.png": fig})

    drawn, later = section("drawn").render(), section("later")
    assert set(drawn.png) == {"drawn.png"} and not later.png
    write_report([drawn, later], tmp_path)
    assert (tmp_path / "drawn.png").read_bytes() == drawn.png["drawn.png"]
    direct = tmp_path / "direct.png"
    later.figures["later.png"].savefig(direct, dpi=FIGURE_DPI)
    assert (tmp_path / "later.png").read_bytes() == direct.read_bytes()
    assert (tmp_path / "later.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_heading_hold_stiffness_stops_the_x_y_only_rotation():
    # docs/theory.md, "x, y compliant only": a heading hold of K = tau / 0.0125 rad (critically
    # damped, D = 2 sqrt(K I)) on the yaw axis, here applied by the operator model's velocity-
    # tracking hand (its PI on yaw rate is a PD on heading: ki = K, kp = D), turns the x, y-only
    # base less than 0.001 rad per metre where it turned 1.1 rad/m without it.
    from ropod.analysis.coupling import coupled_base, coupling_config, measure, translational_push
    from ropod.report.coupling import HEADING_ERROR, UNEVEN, yaw_imbalance_torque
    from ropod.sim.closed_loop import simulate
    from ropod.sim.operator import Operator

    base = coupled_base(UNEVEN)
    stiffness = abs(yaw_imbalance_torque(base)) / HEADING_ERROR
    damping = 2 * math.sqrt(stiffness * base.params_obj.inertia)
    push = translational_push(0.0)
    hand = Operator(push=push.push, target_velocity=lambda t: np.zeros((len(t), 3)),
                    kp=(0.0, 0.0, damping), ki=(0.0, 0.0, stiffness), max_force=(1e-9, 1e-9, 30.0))
    free = measure(simulate(None, push, 10.0, coupling_config("xy", False, hold_bandwidth_hz=None),
                            plant=base, record_every=10))
    held = measure(simulate(None, hand, 10.0, coupling_config("xy", False, hold_bandwidth_hz=None),
                            plant=base, record_every=10))
    # the controller's own heading hold (ControllerConfig.hold_bandwidth_hz, K = 324 N m/rad >= the
    # stiffness above) does the same without the hand
    own = measure(simulate(None, push, 10.0, coupling_config("xy", False), plant=base, record_every=10))
    assert free.rotation_per_metre > 0.5
    assert held.rotation_per_metre < 1e-3
    assert coupling_config("xy").hold_stiffness.phi >= stiffness
    assert own.rotation_per_metre < 1e-3

"""CLI: the commands run, print what they claim, and fail loudly on bad input."""

import csv
import json

import pytest
from typer.testing import CliRunner

from ropod.cli import app

runner = CliRunner()


def test_simulate_json_csv_plot(tmp_path):
    png, table = tmp_path / "run.png", tmp_path / "run.csv"
    res = runner.invoke(app, ["simulate", "--scenario", "walk", "--amplitude", "0.8", "--length", "2",
                              "--duration", "6", "--json", "--plot", str(png), "--csv", str(table)])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output)
    # the hand holds 0.8 m/s: the peak speed is that target within the hand's overshoot
    assert 0.75 < summary["peak_speed_m_per_s"] < 0.9
    assert summary["fault"] == "ok"
    assert png.stat().st_size > 10_000
    rows = list(csv.DictReader(table.open()))
    assert len(rows) == 6000 and "f_ext_hat_x_N" in rows[0]


def test_simulate_rejects_unstable_design():
    # a desired mass far below what the 1 kHz loop through F_in tolerates (docs/theory.md)
    res = runner.invoke(app, ["simulate", "--desired-mass", "0.05"])
    assert res.exit_code == 2
    assert "desired mass" in res.output


def test_measure_compliance_json():
    res = runner.invoke(app, ["measure-compliance", "--axis", "y", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["axis"] == "y" and all(out[k]["passed"] for k in ("mass", "damping", "coulomb"))


def test_reproduce_writes_report(tmp_path):
    res = runner.invoke(app, ["reproduce", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    report = (tmp_path / "report.md").read_text()
    assert "Table V" in report and "FAIL" not in report
    for n in (9, 10, 11, 12, 13, 14, 15):
        assert list(tmp_path.glob(f"fig{n}_*.png"))
    assert (tmp_path / "stability_map.png").exists() and "Figures 9 and 10" in report
    assert (tmp_path / "coupling_three_axes.png").exists()
    import numpy as np
    data = np.load(tmp_path / "stability_map.npz")
    # nominal <= real is stable for impedance over the whole mass range (see the report's check)
    assert data["stable_impedance"][:, data["nominal_over_real"] <= 1.0].all()


def test_simulate_each_controller():
    # every strategy from the CLI: a 60 N push moves the robot and it comes to rest
    for law in ("impedance", "admittance", "force-feedback"):
        res = runner.invoke(app, ["simulate", "--controller", law, "--amplitude", "60", "--length", "1",
                                  "--duration", "30", "--json"])
        assert res.exit_code == 0, res.output
        out = json.loads(res.output)
        assert out["peak_speed_m_per_s"] > 0.1 and out["final_speed_m_per_s"] == 0.0, (law, out)


def test_identify_json_gives_nominal_below_the_true_mass():
    # Section VII-A guarantee (the estimate never exceeds the true mass) through the CLI,
    # and within the 15 % below it; 100 kg load on the simulated TURTLE
    res = runner.invoke(app, ["identify", "--load-mass", "100", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    for axis, key in (("x", "mass_kg"), ("y", "mass_kg"), ("phi", "mass_kg_m2")):
        est, true = out[axis][key], out[axis]["true_mass_simulated"]
        assert 0.85 * true <= est <= true
        assert out[axis]["travel_m" if axis != "phi" else "travel_rad"] > 0


def test_simulate_writes_mcap(tmp_path):
    # the CLI's --mcap output opens with mcap's own reader and holds one odometry per period
    mcap_reader = __import__("pytest").importorskip("mcap.reader")
    path = tmp_path / "run.mcap"
    res = runner.invoke(app, ["simulate", "--duration", "1", "--mcap", str(path), "--json"])
    assert res.exit_code == 0, res.output
    with open(path, "rb") as fh:
        counts = {}
        for _schema, channel, _message in mcap_reader.make_reader(fh).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts["/ropod/odom"] == 1000 and counts["/ropod/push_estimated"] == 1000


def test_run_sim_json_and_mcap(tmp_path):
    # 1 s of the real-time runner on the in-process base: it ran every period
    # (periods = rate x duration), reported timing with units, and logged them all.
    pytest.importorskip("mcap")
    from mcap.reader import make_reader

    path = tmp_path / "run.mcap"
    res = runner.invoke(app, ["run", "--sim", "--duration", "1", "--json", "--mcap", str(path),
                              "--plot", str(tmp_path / "run.png")])
    assert res.exit_code in (0, 1), res.output  # 1 only if the machine stalled into a fault
    out = json.loads(res.output)
    assert out["periods"] == 1000 and out["rate_hz"] == 1000.0
    for key in ("period_jitter_p99_us", "deadline_misses", "compute_p99_us", "first_fault_reason"):
        assert key in out
    summary = make_reader(open(path, "rb")).get_summary()
    counts = {c.topic: summary.statistics.channel_message_counts[i] for i, c in summary.channels.items()}
    assert counts["/ropod/status"] == 1000 - out["lost_periods"]
    assert (tmp_path / "run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_wheel_model_on_uneven_wheels():
    # Issue 6 through the runtime: a 0.5 m/s walk along x on wheels 30 % uneven, all three
    # axes compliant, the per-wheel nominal identified on the base. Measured: it ends
    # 2e-5 rad off its heading, peak yaw rate 0.03 rad/s; the decoupled controller on the
    # same walk turns 0.033 rad, peaking at 0.40 rad/s. The bounds sit between the two.
    res = runner.invoke(app, ["run", "--sim", "--duration", "6", "--json", "--unevenness", "1.3,1,0.7",
                              "--wheel-model"])
    out = json.loads(res.output)
    assert res.exit_code == 0, res.output
    assert out["wheel_model"] is True and out["unevenness"] == [1.3, 1.0, 0.7]
    assert out["true_final_x_m"] > 2.0
    assert abs(out["true_final_yaw_rad"]) < 0.01
    assert out["true_max_yaw_rate_rad_per_s"] < 0.1


def test_run_needs_exactly_one_base():
    for args in (["run"], ["run", "--sim", "--loopback"]):
        res = runner.invoke(app, args)
        assert res.exit_code == 2 and "--sim or --loopback" in res.output
    res = runner.invoke(app, ["run", "--sim", "--scenario", "dance"])
    assert res.exit_code == 2 and "scenario" in res.output

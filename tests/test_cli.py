"""CLI: the commands run, print what they claim, and fail loudly on bad input."""

import csv
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
from typer.main import get_command
from typer.testing import CliRunner

import ropod
from ropod.cli import EXIT_BUG, EXIT_USAGE, app

runner = CliRunner()
COMMAND = get_command(app)


def _one_line_error(res, *words):
    """The error contract: exit 2, one line on stderr naming field, value and rule, no traceback."""
    assert res.exit_code == EXIT_USAGE, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ropod: error: "), res.stderr
    assert "Traceback" not in res.output and res.stdout == ""
    for word in words:
        assert word in lines[0], (word, lines[0])


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("configs")
    files = {
        "binary.toml": b"\x00\xff\xfe\x00mass",
        "utf16.toml": "[nominal.x]\nmass = 30.0\n".encode("utf-16"),
        "axes.toml": b"compliant_axes = 5\n",
        "bool.toml": b"[nominal.x]\nmass = true\n",
        "string.yaml": b"dt: '0.001'\n",
        "denormal.toml": b"[desired.x]\nmass = 1e-320\n",
        "unknown.toml": b"[observer]\nbandwidth = 2.0\n",
        "syntax.toml": b"law = \n",
        "syntax.yaml": b"law: [\n",
        "list.yaml": b"- 1\n- 2\n",
        "txt.json": b"{}",
    }
    for name, data in files.items():
        (d / name).write_bytes(data)
    (d / "a_file").write_text("not a folder")
    return d


# (arguments, words the one-line error must contain); {d} is the folder of bad files
ERROR_CASES = [
    (["check", "/nonexistent.toml"], ["CONFIG", "/nonexistent.toml", "must be an existing file"]),
    (["check", "{d}"], ["CONFIG", "must be a file, not a directory"]),
    (["check", "{d}/binary.toml"], ["CONFIG", "binary.toml", "UTF-8"]),
    (["check", "{d}/utf16.toml"], ["CONFIG", "utf16.toml", "UTF-8"]),
    (["check", "{d}/txt.json"], ["CONFIG", ".toml, .yaml or .yml"]),
    (["check", "{d}/axes.toml"], ["compliant_axes = 5", "list"]),
    (["check", "{d}/bool.toml"], ["nominal.x.mass = True", "number"]),
    (["check", "{d}/string.yaml"], ["dt = '0.001'", "number"]),
    (["check", "{d}/denormal.toml"], ["desired.x.mass = 1e-320", ">= 0.001"]),
    (["check", "{d}/unknown.toml"], ["observer.bandwidth", "unknown field"]),
    (["check", "{d}/syntax.toml"], ["config", "TOML"]),
    (["check", "{d}/syntax.yaml"], ["config", "YAML"]),
    (["check", "{d}/list.yaml"], ["config", "mapping"]),
    (["run", "--sim", "--config", "{d}/bool.toml"], ["nominal.x.mass = True"]),
    (["measure-compliance", "--config", "/nonexistent.yaml"], ["--config", "must be an existing file"]),
    (["identify", "--config", "{d}/string.yaml"], ["dt = '0.001'"]),
    (["config", "{d}/denormal.toml"], ["desired.x.mass"]),
    (["simulate", "--plot", "/proc/x.png"], ["--plot", "/proc/x.png", "writable"]),
    (["simulate", "--plot", "{d}/run.txt"], ["--plot", "must end in .png"]),
    (["simulate", "--plot", "{d}"], ["--plot", "not a directory"]),
    (["simulate", "--csv", "{d}/missing/run.csv"], ["--csv", "writable"]),
    (["simulate", "--csv", "{d}/a_file/run.csv"], ["--csv", "writable"]),
    (["simulate", "--mcap", "{d}/missing/run.mcap"], ["--mcap", "writable"]),
    (["run", "--sim", "--mcap", "{d}/missing/run.mcap"], ["--mcap", "writable"]),
    (["reproduce", "--out", "{d}/a_file/out"], ["--out", "writable directory"]),
    (["run", "--sim", "--drop", "1.5"], ["--drop = 1.5", "< 1"]),
    (["run", "--sim", "--drop", "0.5"], ["drop = 0.5", "loopback"]),
    (["run", "--sim", "--scenario", "felt", "--duration", "3"], ["--duration = 3.0", ">= 35 s"]),
    (["run", "--sim", "--config", "{e}/castor.toml", "--unevenness", "1.3,1,1"], ["--unevenness", "omni base"]),
    (["run", "--sim", "--config", "{e}/castor.toml", "--wheel-model"], ["--wheel-model", "omni base"]),
    (["simulate", "--config", "{e}/castor.toml"], ["config.geometry", "castor"]),
    (["run", "--sim", "--unevenness", "1,x,1"], ["unevenness", "three numbers"]),
    (["run", "--sim", "--config", "{e}/cart.toml", "--scenario", "felt", "--duration", "40"],
     ["--scenario = 'felt'", "[cart] docked"]),
    (["run", "--sim", "--config", "{e}/cart.toml", "--wheel-model"], ["--wheel-model", "[cart] docked"]),
    (["run", "--sim", "--config", "{e}/cart.toml", "--unevenness", "1.3,1,1"], ["unevenness", "docked cart"]),
    (["simulate", "--axis", "z"], ["--axis", "'z'"]),
    (["simulate", "--duration", "abc"], ["--duration", "number"]),
    (["simulate", "--nope"], ["--nope"]),
    (["simulate", "--desired-mass", "0.05"], ["desired mass"]),
    (["simulate", "--config", "{d}/bool.toml"], ["nominal.x.mass = True"]),
    (["simulate", "--config", "{e}/admittance.toml", "--controller", "impedance"],
     ["--controller = 'impedance'", "cannot be combined with --config"]),
    (["simulate", "--config", "{e}/admittance.toml", "--noise-counts", "1"], ["--noise-counts = 1.0", "--config"]),
    (["check", "--config", "/nonexistent.toml"], ["--config", "must be an existing file"]),
    (["check", "--config", "{d}/string.yaml"], ["dt = '0.001'"]),
    (["check", "{e}/impedance.toml", "--config", "{e}/admittance.toml"], ["--config", "give the config once"]),
    (["reproduce", "--config", "{d}/unknown.toml"], ["observer.bandwidth", "unknown field"]),
    (["reproduce", "--config", "{e}/impedance.toml"], ["--config", "impedance.toml", "thesis's presets"]),
]
EXAMPLES = Path(__file__).parents[1] / "examples"


@pytest.mark.parametrize("args,words", ERROR_CASES, ids=[" ".join(a) for a, _ in ERROR_CASES])
def test_user_error_is_one_line_exit_2(bad_files, args, words):
    res = runner.invoke(app, [a.format(d=bad_files, e=EXAMPLES) for a in args])
    _one_line_error(res, *[w.format(d=bad_files, e=EXAMPLES) for w in words])


def _annotation(param):
    return param.type_descriptor.annotation


def _bounded_options():
    """Every option with a bound (ropod.cli.bounded), and values that break it."""
    for name, command in COMMAND.commands.items():
        for param in command.params:
            bound = getattr(param.callback, "bound", None)
            if bound is None:
                continue
            lo, hi = bound
            integer = _annotation(param) in (int, int | None)
            bad = ["nan", "inf"] if not integer else []
            bad += [] if lo is None else [repr(lo - 1 if integer else lo - 1e-9 * max(1.0, abs(lo)) - 1e-12)]
            bad += [] if hi is None else [repr(hi + 1 if integer else hi * (1 + 1e-9) + 1e-12)]
            for value in bad:
                base = ["run", "--sim"] if name == "run" else [name]
                yield base, param.opts[0], value


BOUNDED = list(_bounded_options())


@pytest.mark.parametrize("base,option,value", BOUNDED, ids=[f"{b[0]} {o} {v}" for b, o, v in BOUNDED])
def test_every_option_bound_is_enforced_before_work(base, option, value):
    res = runner.invoke(app, [*base, option, value])
    _one_line_error(res, option, "must be")


def test_bounded_options_cover_every_command_with_numbers():
    # the parametrised test above is not vacuous: each number option of each command is bounded
    numbers = {(n, p.opts[0]) for n, c in COMMAND.commands.items() for p in c.params
               if _annotation(p) in (int, float, int | None, float | None)}
    assert numbers == {(b[0], o) for b, o, _ in BOUNDED}


def test_json_error_is_one_json_document(bad_files):
    for args, field, value in ((["check", f"{bad_files}/string.yaml"], "dt", "0.001"),
                               (["run", "--sim", "--drop", "1.5"], "--drop", 1.5),
                               (["simulate", "--duration", "abc"], "--duration", "abc")):
        res = runner.invoke(app, [*args, "--json"])
        assert res.exit_code == EXIT_USAGE and res.stderr == ""
        error = json.loads(res.stdout)["error"]
        assert error["field"] == field and error["value"] == value and error["rule"], error


def test_a_bug_says_so_and_where_to_report(monkeypatch):
    import ropod.analysis.criteria as criteria

    def broken(*args, **kwargs):
        raise ZeroDivisionError("float division by zero")
    monkeypatch.setattr(criteria, "check", broken)
    res = runner.invoke(app, ["check"])
    assert res.exit_code == EXIT_BUG
    line, = res.stderr.strip().splitlines()
    assert "a bug in ropod" in line and "ZeroDivisionError" in line and "report" in line
    report = re.search(r"traceback in (\S+)$", line)[1]
    with open(report) as fh:
        text = fh.read()
    Path(report).unlink()
    assert "Traceback" in text and "broken" in text


def test_closed_pipe_exits_quietly():
    # the reader closes the pipe before the schema (12 kB) is written
    proc = subprocess.Popen([sys.executable, "-m", "ropod.cli", "config", "--schema"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait() == 141 and err == "", err


def test_version():
    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0 and res.stdout.strip() == f"ropod {ropod.__version__}"


def test_help_prints_every_bracketed_unit():
    # rich markup would eat "[s]", "[kg]", "ropod[log]": every bracketed text of every
    # option's help must appear in the rendered help of its command
    checked = 0
    for name, command in COMMAND.commands.items():
        rendered = " ".join(runner.invoke(app, [name, "--help"]).stdout.split())
        for param in command.params:
            for bracket in re.findall(r"\S*\[[^\]]+\]", getattr(param, "help", None) or ""):
                assert " ".join(bracket.split()) in rendered, (name, bracket)
                checked += 1
    assert checked >= 10


def test_config_schema_is_json_schema_with_bounds_and_units():
    res = runner.invoke(app, ["config", "--schema"])
    assert res.exit_code == 0
    schema = json.loads(res.stdout)
    axis = schema["$defs"]["Axis"]["properties"]
    mass = next(s for s in axis["mass"]["anyOf"] if s.get("type") == "number")
    assert mass["minimum"] == 1e-3 and "kg" in axis["mass"]["description"]
    assert "m/s^2" in schema["properties"]["accel_limit"]["description"]
    assert schema["additionalProperties"] is False


def test_simulate_json_csv_plot(tmp_path):
    png, table = tmp_path / "run.png", tmp_path / "run.csv"
    res = runner.invoke(app, ["simulate", "--scenario", "walk", "--amplitude", "0.8", "--length", "2",
                              "--duration", "6", "--json", "--plot", str(png), "--csv", str(table)])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    # the hand holds 0.8 m/s: the peak speed is that target within the hand's overshoot
    assert 0.75 < summary["peak_speed_m_per_s"] < 0.9
    assert summary["fault"] == "ok"
    assert png.stat().st_size > 10_000
    rows = list(csv.DictReader(table.open()))
    assert len(rows) == 6000 and "f_ext_hat_x_N" in rows[0]


BARE_BASE = """law = "off"
[real.x]
mass = 50.0
damping = 0.0
coulomb = 10.0
[real.y]
mass = 50.0
damping = 0.0
coulomb = 10.0
[real.phi]
mass = 5.0
damping = 0.0
coulomb = 1.0
"""


def test_simulate_config_sets_the_robot_and_the_controller(tmp_path):
    # A file with its own real base (50 kg, no damping, 10 N Coulomb on x) and the law "off"
    # (the observer runs, the output is zero): the 40 N step of 2 s then meets the bare base,
    # whose speed grows at (40 - 10) / 50 m/s^2 to (F - F_c) T / M = 1.2 m/s, exactly up to
    # rounding over 2000 steps (1e-9). (Table I with the default impedance law would assist.)
    path = tmp_path / "bare.toml"
    path.write_text(BARE_BASE)
    res = runner.invoke(app, ["simulate", "--config", str(path), "--duration", "3", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["peak_speed_m_per_s"] == pytest.approx((40.0 - 10.0) * 2.0 / 50.0, rel=1e-9)
    assert out["peak_assist_N"] == 0.0 and out["fault"] == "ok"


def test_check_takes_the_config_as_an_option_too():
    # the option and the positional argument give the same report; the file's law replaces the default
    by_option = runner.invoke(app, ["check", "--config", str(EXAMPLES / "admittance.toml"), "--json"])
    by_argument = runner.invoke(app, ["check", str(EXAMPLES / "admittance.toml"), "--json"])
    default = runner.invoke(app, ["check", "--json"])
    assert by_option.exit_code == by_argument.exit_code == default.exit_code == 0, by_option.output
    assert json.loads(by_option.stdout) == json.loads(by_argument.stdout)
    assert json.loads(by_option.stdout)["law"] == "admittance" and json.loads(default.stdout)["law"] == "impedance"


def test_measure_compliance_json():
    res = runner.invoke(app, ["measure-compliance", "--axis", "y", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["axis"] == "y" and all(out[k]["passed"] for k in ("mass", "damping", "coulomb"))


def test_simulate_on_a_slope(tmp_path):
    # at rest on a 4.8 deg ramp (29.95 N of gravity on the Table I base, above its 26.9 N friction):
    # compensated, the motors hold the nominal 33 kg's share (27.07 N within the estimate's 0.1 deg,
    # 0.56 N) and the base stays; uncompensated it runs downhill until the speed fade ends the aid
    png = tmp_path / "slope.png"
    res = runner.invoke(app, ["simulate", "--slope", "4.8", "--scenario", "none", "--duration", "2", "--json",
                              "--plot", str(png)])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    # (the first period, before the first estimate is applied: (29.95 - 26.87) / 36.5 m/s^2 for 1 ms, 0.04 um)
    assert out["travel_m"] < 1e-6 and out["fault"] == "ok" and not out["braked_at_end"]
    assert out["gravity_N"][0] == pytest.approx(36.5 * 9.80665 * math.sin(math.radians(4.8)), abs=1e-3)
    assert out["gravity_held_N"][0] == pytest.approx(33.0 * 9.80665 * math.sin(math.radians(4.8)), abs=0.56)
    assert png.stat().st_size > 10_000
    res = runner.invoke(app, ["simulate", "--slope", "4.8", "--no-compensate", "--scenario", "none",
                              "--duration", "2", "--json"])
    assert res.exit_code == 0 and json.loads(res.stdout)["travel_m"] > 0.5, res.output
    res = runner.invoke(app, ["simulate", "--slope", "25"])
    assert res.exit_code == 2 and "--slope = 25.0: must be within +-20 deg" in res.output



def test_simulate_from_rest_starts_the_base_with_a_light_push():
    # a push ramped at 5 N/s from rest on the base with pre-sliding (1e5 N/m, damping ratio 0.1),
    # ideal counts as in benchmarks/breakaway.py: with the identified standstill aid the base
    # starts (1 mm/s) and has moved 5 mm below the 10 N the push from rest asks for (5.7 and
    # 8.4 N there); the thesis's controller on the same base only once the bristles have
    # deflected by a count and more (16.5-25 N on this base there), and for 5 mm past the base's
    # full breakaway, 26.9 N, by what the ramp adds while the surplus moves it: 5 t^3 / (6 M) =
    # 5 mm takes 0.6 s, 3 N more. With the default half a count of encoder noise the same: the
    # noise's velocity leaving the friction deadband for a few periods is not yet the handover to
    # the laws (8.1-8.4 N at 5 mm on seeds 0-3; 13.3 N when it was, the base standing again)
    for noise in (["--noise-counts", "0"], ["--seed", "3"]):
        res = runner.invoke(app, ["simulate", "--scenario", "ramp", "--amplitude", "40", "--length", "8",
                                  "--duration", "6", *noise, "--from-rest", "--json"])
        assert res.exit_code == 0, res.output
        out = json.loads(res.stdout)
        assert 0.0 < out["start_push_N"] <= out["push_at_5_mm_N"] <= 10.0, (noise, out)
        assert 15.0 <= out["start_push_without_the_aid_N"] <= out["push_at_5_mm_without_the_aid_N"] <= 30.0, (
            noise, out)
    res = runner.invoke(app, ["simulate", "--from-rest", "--slope", "3"])
    assert res.exit_code == 2 and "--from-rest" in res.output and "slope" in res.output, res.output

EXAMPLE_CART = Path(__file__).parent.parent / "examples" / "cart.toml"


def test_simulate_cart_pushes_nothing_into_the_declared_axle(tmp_path):
    # 40 N sideways at the base's centre: the 150 kg pair turns about its fixed axle. With the
    # example's [axle] the drives push nothing into it (the requirement: <= 1 N RMS; the file's
    # nominal is pair_model's rounded to 3 digits: 0.018 N measured); without it the same
    # controller pushes its estimate of the axle's reaction into it (31.8 N RMS, 91 N at most)
    args = ["simulate", "--scenario", "step", "--axis", "y", "--amplitude", "40", "--length", "2",
            "--duration", "3", "--json"]
    res = runner.invoke(app, [*args, "--cart", str(EXAMPLE_CART)])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["axle_force_rms_N"] <= 1.0 and not out["fixed_wheel_slid"] and out["fallback_s"] is None, out
    text = EXAMPLE_CART.read_text()
    undeclared = tmp_path / "undeclared.toml"
    undeclared.write_text(re.sub(r"^\[axle\].*?(?=^[\[#])", "", text, flags=re.S | re.M))  # the section out
    res = runner.invoke(app, [*args, "--cart", str(undeclared)])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["axle_force_rms_N"] > 2.0


def test_simulate_cart_undocked_falls_back_to_the_base():
    # the person walks the pair at 0.8 m/s; the cart comes off at 2.5 s: the example's mass check
    # falls back to the base's own model within 0.5 s (the requirement; 0.305 s measured), the peak
    # speed below the fade's end (0.96 m/s measured)
    res = runner.invoke(app, ["simulate", "--cart", str(EXAMPLE_CART), "--scenario", "walk", "--amplitude", "0.8",
                              "--length", "4", "--duration", "5", "--undock", "2.5", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["undock_s"] == 2.5 and 0.0 < out["fallback_s"] - 2.5 <= 0.5, out
    assert out["peak_speed_m_per_s"] <= 1.25 and out["fault"] == "ok", out


@pytest.mark.parametrize("args, message", [
    (["--cart", "examples/impedance.toml"], "--cart = 'examples/impedance.toml': must have a [cart] section"),
    (["--undock", "2"], "--undock = 2.0: needs --cart"),
    (["--cart", str(EXAMPLE_CART), "--slope", "3"], "--slope = 3.0: cannot be combined with --cart"),
    (["--cart", str(EXAMPLE_CART), "--law", "admittance"], "cannot be combined with --cart, which sets it"),
    (["--cart", str(EXAMPLE_CART), "--undock", "-1"], "--undock = -1.0: must be >= 0"),
])
def test_simulate_cart_refuses_bad_input_in_one_line(args, message):
    res = runner.invoke(app, ["simulate", *args], catch_exceptions=False)
    assert res.exit_code == 2 and message in res.output and len(res.output.strip().splitlines()) == 1, res.output


def test_simulate_each_controller():
    # every strategy from the CLI: a 60 N push moves the robot and it comes to rest
    for law in ("impedance", "admittance", "force-feedback"):
        res = runner.invoke(app, ["simulate", "--controller", law, "--amplitude", "60", "--length", "1",
                                  "--duration", "30", "--json"])
        assert res.exit_code == 0, res.output
        out = json.loads(res.stdout)
        assert out["peak_speed_m_per_s"] > 0.1 and out["final_speed_m_per_s"] == 0.0, (law, out)


@pytest.mark.slow  # the quick mass procedure end to end (12 s); its figures are tests/test_identify.py's
def test_identify_json_gives_nominal_below_the_true_mass():
    # Section VII-A guarantee (the estimate never exceeds the true mass) through the CLI,
    # and within the 15 % below it; 100 kg load on the simulated TURTLE
    res = runner.invoke(app, ["identify", "--load-mass", "100", "--json"])
    assert res.exit_code == 0, res.output
    assert res.stdout.startswith("{")  # exactly one JSON document: no progress line before it
    out = json.loads(res.stdout)
    for axis, key in (("x", "mass_kg"), ("y", "mass_kg"), ("phi", "mass_kg_m2")):
        est, true = out[axis][key], out[axis]["true_mass_simulated"]
        assert 0.85 * true <= est <= true
        assert out[axis]["travel_m" if axis != "phi" else "travel_rad"] > 0


def test_identify_on_a_castor_config_refuses_what_is_the_omni_bases(tmp_path):
    # the castor base's procedure identifies friction per drive; the load and --spread are checked first
    for args, message in ((["--load-mass", "3"], "--load-mass = 3.0: must be 0 with a castor config"),
                          (["--spread", "1.2"], "--spread = 1.2: must be < 1")):
        res = runner.invoke(app, ["identify", "--config", str(EXAMPLES / "castor.toml"), *args])
        assert res.exit_code == 2 and message in res.output, res.output
    res = runner.invoke(app, ["identify", "--spread", "0.2"])
    assert res.exit_code == 2 and "needs a castor base" in res.output, res.output


@pytest.mark.slow  # the per-drive procedure end to end (about 20 s); its figures are tests/test_identify_drives.py's
def test_identify_on_a_castor_config_gives_a_wheel_nominal_the_config_takes(tmp_path):
    res = runner.invoke(app, ["identify", "--config", str(EXAMPLES / "castor.toml"), "--spread", "0.3", "--seed", "2",
                              "--json"])
    assert res.exit_code == 0, res.output
    assert res.stdout.startswith("{")
    out = json.loads(res.stdout)
    for wheel in out["wheels"]:  # each level's lower bound below the simulated wheel's, within 3 %
        e = wheel["coulomb_N"]
        assert e["lower"] <= e["true_simulated"] and abs(e["value"] / e["true_simulated"] - 1.0) < 0.03, wheel
    text = (EXAMPLES / "castor.toml").read_text().replace(
        "coulomb = 3.359", "coulomb = " + json.dumps(out["wheel_nominal"]["coulomb"])).replace(
        "damping = 0.2315", f"damping = {out['wheel_nominal']['damping']}")
    path = tmp_path / "identified.toml"
    path.write_text(text)
    from ropod.config import load_setup
    nominal = load_setup(path).controller.wheel_nominal
    assert nominal.coulomb == pytest.approx(tuple(out["wheel_nominal"]["coulomb"]), rel=1e-12)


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
    out = json.loads(res.stdout)
    assert out["periods"] == 1000 and out["rate_hz"] == 1000.0
    for key in ("period_jitter_p99_us", "deadline_misses", "compute_p99_us", "first_fault_reason"):
        assert key in out
    summary = make_reader(open(path, "rb")).get_summary()
    counts = {c.topic: summary.statistics.channel_message_counts[i] for i, c in summary.channels.items()}
    assert counts["/ropod/status"] == 1000 - out["lost_periods"]
    assert (tmp_path / "run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_sim_docks_the_configs_cart():
    # examples/cart.toml: a 150 kg cart, its axle declared; the walk along its wheels (0.5 m/s
    # along x from 0.5 s, the person's hand tracking it) on the contact plant with the cart docked
    res = runner.invoke(app, ["run", "--sim", "--config", str(EXAMPLE_CART), "--scenario", "walk", "--duration", "2",
                              "--json", "--no-live"])
    assert res.exit_code in (0, 1), res.output  # 1 only if the machine stalled into a fault
    out = json.loads(res.stdout)
    assert out["cart_docked_kg"] == 150.0
    # along x at the walk's 0.5 m/s from 1 s (its ramp from 0.5 s): about 0.5 m; straight, the
    # axle declared (nothing pushed across the wheels)
    assert 0.3 < out["true_final_x_m"] < 0.7 and abs(out["true_final_y_m"]) < 0.01, out


@pytest.mark.slow  # end-to-end: identification and a 6 s run through the command
def test_run_wheel_model_on_uneven_wheels():
    # Issue 6 through the runtime: a 0.5 m/s walk along x on wheels 30 % uneven, all three
    # axes compliant, the per-wheel nominal identified on the base. Measured: it ends
    # 2e-5 rad off its heading, peak yaw rate 0.03 rad/s; the decoupled controller on the
    # same walk turns 0.033 rad, peaking at 0.40 rad/s. The bounds sit between the two.
    res = runner.invoke(app, ["run", "--sim", "--duration", "6", "--json", "--unevenness", "1.3,1,0.7",
                              "--wheel-model"])
    out = json.loads(res.stdout)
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


def test_first_compile_is_announced_in_one_line_after_validation(monkeypatch):
    numba = pytest.importorskip("numba")
    import ropod.cli as cli

    real_simulate = cli.simulate

    def simulate_compiling(*args, **kwargs):
        # two kernels no cache holds: two compiles, as a cold cache gives
        numba.njit(lambda x: x + 1.0)(1.0)
        numba.njit(lambda x: x * 2.0)(1.0)
        return real_simulate(*args, **kwargs)
    monkeypatch.setattr(cli, "simulate", simulate_compiling)
    res = runner.invoke(app, ["simulate", "--duration", "-1"])  # bad input: refused before any compile
    _one_line_error(res, "--duration")
    res = runner.invoke(app, ["simulate", "--duration", "0.01", "--json"])
    assert res.exit_code == 0, res.output
    notice, = res.stderr.strip().splitlines()  # once, however many kernels compile
    assert notice == f"compiling the 1 kHz kernels, once, about {cli.COMPILE_S['simulate']} s"
    assert json.loads(res.stdout)["duration_s"] == pytest.approx(0.01)

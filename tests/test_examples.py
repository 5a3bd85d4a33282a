"""examples/: every commented config loads and passes `ropod check`, and says what it claims."""

import dataclasses
import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from ropod.cli import app
from ropod.config import load_setup
from ropod.control import ControllerConfig
from ropod.params import TABLE_I

EXAMPLES = sorted((Path(__file__).parent.parent / "examples").glob("*.*ml"))
runner = CliRunner()


def test_there_is_an_example_per_law_and_per_robot():
    laws = {load_setup(p).controller.law for p in EXAMPLES}
    assert {"impedance", "admittance", "force-feedback"} <= laws
    assert any(p.suffix == ".yaml" for p in EXAMPLES) and any(p.suffix == ".toml" for p in EXAMPLES)
    assert any(load_setup(p).controller.nominal.x.mass > 200 for p in EXAMPLES)  # the 250 kg cart


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_passes_ropod_check(path):
    res = runner.invoke(app, ["check", str(path)])
    assert res.exit_code == 0, res.output
    assert "FAIL" not in res.stdout and "PASS" in res.stdout


def test_impedance_example_is_the_presets_written_out():
    # its header says so: the file's controller is exactly the default one, and its real
    # base is Table I's estimates
    setup = load_setup(next(p for p in EXAMPLES if p.name == "impedance.toml"))
    assert setup.controller == ControllerConfig()
    assert setup.real == TABLE_I.value


def test_cart_example_sets_the_geometry_limits_and_encoders():
    setup = load_setup(next(p for p in EXAMPLES if p.name == "cart-250kg.toml"))
    g = setup.controller.geometry
    assert g.wheel_radius == 0.1 and g.n_wheels == 3
    assert [math.degrees(a) for a in g.mounting_angle] == pytest.approx([60.0, 180.0, 300.0], abs=1e-12)
    assert dataclasses.astuple(setup.controller.wheel_limits) == (300.0, 400.0)
    # 2 pi r / 8192 counts, the comment's arithmetic, to the two digits it prints
    assert setup.encoders.resolution.x == pytest.approx(2 * math.pi * 0.1 / 8192, rel=0.01)
    assert setup.real.x.mass == 250.0

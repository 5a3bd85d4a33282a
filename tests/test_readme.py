"""README.md: its Python blocks run as printed, its commands are CI's, its tables are the presets."""

import re
from pathlib import Path

import pytest

from ropod.params import TABLE_I, TABLE_III, TABLE_IV

ROOT = Path(__file__).parent.parent
README = (ROOT / "README.md").read_text()
BLOCKS = re.findall(r"```(\w+)\n(.*?)```", README, re.S)
PYTHON = [code for lang, code in BLOCKS if lang == "python"]


def test_readme_has_a_library_example():
    assert PYTHON and any("CompliantController" in code for code in PYTHON)


@pytest.mark.parametrize("code", PYTHON, ids=[f"block{i}" for i in range(len(PYTHON))])
def test_python_block_runs(code, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)  # the blocks use repository paths (examples/...)
    exec(compile(code, "README.md", "exec"), {"__name__": "__readme__"})
    out = capsys.readouterr().out
    assert "safe state" not in out  # the example's loop ran to its end
    if "pushed" in code:
        # the person walks the base along x at 0.5 m/s for most of the 3 s (world "walk"):
        # it moved about a metre, not nothing and not a runaway
        pushed = float(re.search(r"pushed (\S+) m", out)[1])
        assert 0.3 < pushed < 1.5, out


def test_the_test_command_is_the_one_ci_runs():
    ci = (ROOT / ".ci" / "run").read_text()
    bash = [code for lang, code in BLOCKS if lang == "bash"]
    test_block = next(code for code in bash if "pytest" in code)
    command = test_block.strip().splitlines()[-1]
    assert command in ci


def test_table_of_the_default_robot_is_the_presets():
    rows = {m[0]: m for m in re.findall(r"^\| (x|y|phi) \| (.*?) \| (.*?) \| (.*?) \| (.*?) \| (.*?) \|$",
                                        README, re.M)}
    assert set(rows) == {"x", "y", "phi"}
    for axis, (_, mass, damping, coulomb, nominal, desired) in rows.items():
        value, upper = TABLE_I.value.axis(axis), TABLE_I.upper.axis(axis)
        numbers = [float(n) for n in re.findall(r"[\d.]+", f"{mass} {damping} {coulomb}")]
        expected = [value.mass] + ([upper.mass - value.mass] if axis == "phi" else []) + [
            value.damping, upper.damping - value.damping, value.coulomb, upper.coulomb - value.coulomb]
        assert numbers == pytest.approx(expected, abs=1e-9), axis
        assert [float(n) for n in nominal.split(",")] == list(vars(TABLE_III.axis(axis)).values())
        assert [float(n) for n in desired.split(",")] == list(vars(TABLE_IV.axis(axis)).values())

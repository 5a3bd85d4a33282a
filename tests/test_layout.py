"""The layout DESIGN.md asks of the kernels, enforced: named fields, not index tables; small kernels.

An index table is a set of hand-numbered integer constants that name the slots
of an array (``S_POS, S_VEL = 0, 1``, ``X_FAULT = 8`` beside ``X_FAULT + 1``
...): adding a field means renumbering by hand. A kernel reads named fields of
a record instead (NumPy structured dtypes), and codes are ``IntEnum`` members.

The detector reads each module's top-level statements (an ``IntEnum``'s members
live in its class body and are not looked at) and flags:

- ``NAMES = range(...)``: a table numbered by ``range``;
- a tuple of names bound to a tuple of integral literals (``A, B = 0, 1``, also
  ``PH_CAL, PH_RAMP = 0.0, 1.0``; an entry may be an expression of integral
  literals and names, ``Q_ACC = 2 * MAX_ORDER``);
- two or more consecutive statements ``NAME = <integer literal>`` (comments and
  blank lines between them do not break the run) whose values are numbered one
  after the other (``X_POS = 0``, ``X_VEL = 1``; in any order): one integer alone
  is a count or a setting (``FRICTION_NORM = 4``), unrelated settings side by
  side are not numbered in a row (``SWEEP_BASES = 100``, ``SWEEP_SEED = 0``), a
  physical constant is a float (``MAX_WHEEL_FORCE = 103.0``), and a literal written
  in hex is a register's value or mask given by a protocol (``SYNC_COB_ID = 0x80``);
- a function decorated with one of ``ropod._jit``'s njit decorators that is longer
  than ``MAX_KERNEL_LINES`` lines, its ``def`` line to its last line.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).parent.parent / "src" / "ropod"
MAX_KERNEL_LINES = 60
NJIT_DECORATORS = {"njit", "njit_kernel", "njit_inline", "njit_parallel", "njit_closure"}


def _integral_literal(node: ast.AST) -> bool:
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return _integral_literal(node.operand)
    return (isinstance(node, ast.Constant) and not isinstance(node.value, bool)
            and isinstance(node.value, (int, float)) and float(node.value).is_integer())


def _int_value(node: ast.AST, source: str) -> int | None:
    """The value of a decimal integer literal (possibly negated), else None."""
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        value = _int_value(node.operand, source)
        return None if value is None else -value
    if not (isinstance(node, ast.Constant) and type(node.value) is int):
        return None
    text = ast.get_source_segment(source, node) or ""
    return None if text[:2].lower() in ("0x", "0b", "0o") else node.value


def _index_expression(node: ast.AST) -> bool:
    """An integral literal, a name, or arithmetic of them (``2 * MAX_ORDER``, ``N + 1``)."""
    if _integral_literal(node) or isinstance(node, ast.Name):
        return True
    if isinstance(node, ast.BinOp):
        return _index_expression(node.left) and _index_expression(node.right)
    return False


def _literals_in(node: ast.AST) -> bool:
    return any(_integral_literal(n) for n in ast.walk(node))


def _single_name(stmt: ast.stmt) -> bool:
    return (isinstance(stmt, ast.Assign) and len(stmt.targets) == 1
            and isinstance(stmt.targets[0], ast.Name))


def _numbered(values: list[int]) -> bool:
    """Two or more distinct integers with nothing missing between them (0, 1, 2; 3, 4)."""
    ordered = sorted(values)
    return len(ordered) >= 2 and all(b - a == 1 for a, b in zip(ordered, ordered[1:]))


def index_tables(source: str) -> list[str]:
    """The index tables among a module's top-level statements, as 'line N: what'."""
    tree = ast.parse(source)
    found = []
    run: list[tuple[ast.Assign, int]] = []

    def close_run():
        if _numbered([value for _, value in run]):
            names = ", ".join(s.targets[0].id for s, _ in run)
            found.append(f"line {run[0][0].lineno}: integer constants numbered in a row {names}")
        run.clear()

    for stmt in tree.body:
        value = _int_value(stmt.value, source) if _single_name(stmt) else None
        if value is not None:
            run.append((stmt, value))
            continue
        close_run()
        if not isinstance(stmt, ast.Assign):
            continue
        value = stmt.value
        if (isinstance(value, ast.Call) and isinstance(value.func, ast.Name) and value.func.id == "range"):
            found.append(f"line {stmt.lineno}: names numbered by range()")
            continue
        for target in stmt.targets:
            if (isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple)
                    and len(target.elts) == len(value.elts) >= 2
                    and all(isinstance(t, ast.Name) for t in target.elts)
                    and all(_index_expression(v) for v in value.elts) and _literals_in(value)):
                names = ", ".join(t.id for t in target.elts)
                found.append(f"line {stmt.lineno}: names bound to integral literals {names}")
    close_run()
    return found


def _decorator_name(node: ast.expr) -> str | None:
    if isinstance(node, ast.Call):
        node = node.func
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return node.attr
    return None


def long_kernels(tree: ast.Module) -> list[str]:
    """The njit-decorated functions longer than MAX_KERNEL_LINES, as 'name: N lines'."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and any(
                _decorator_name(d) in NJIT_DECORATORS for d in node.decorator_list):
            lines = node.end_lineno - node.lineno + 1
            if lines > MAX_KERNEL_LINES:
                found.append(f"{node.name}: {lines} lines")
    return found


def findings(path: Path) -> list[str]:
    source = path.read_text()
    return index_tables(source) + long_kernels(ast.parse(source, filename=str(path)))


MODULES = sorted(p.relative_to(SRC).as_posix() for p in SRC.rglob("*.py"))


@pytest.mark.parametrize("module", MODULES)
def test_no_index_table_and_no_long_kernel(module):
    found = findings(SRC / module)
    assert not found, (f"{module}: use a structured dtype's named fields or an IntEnum, and kernels "
                       f"of at most {MAX_KERNEL_LINES} lines: {found}")


# --- the detector itself, on examples it must and must not flag ---------------------------

@pytest.mark.parametrize("source", [
    "S_STATUS, S_PHASE, S_T = range(3)",
    "A, B, C = 0, 1, 2",
    "PH_CAL, PH_RAMP = 0.0, 1.0",
    "Q_VEL, Q_ACC, Q_FORCE = 0, MAX_ORDER, 2 * MAX_ORDER",
    "X_POS = 0\nX_VEL = 1",
    "X_POS = 0  # position\n# the velocity\n\nX_VEL = 1",
    "LIMIT_NONE = 0\nLIMIT_FORCE = 1\nLIMIT_POWER = 2",
    "X_BUMP = 19\nX_OBSERVER = 20",
    "K_B = 10\nK_A = 9",
])
def test_the_detector_flags_index_tables(source):
    assert index_tables(source)


@pytest.mark.parametrize("source", [
    "WHEEL_FORCE = 103.0",
    "MAX_WHEEL_FORCE = 103.0\nMAX_WHEEL_POWER = 150.0",
    "FRICTION_NORM = 4",
    "FRICTION_NORM = 4\nSUSTAIN_MOTION = 0.1\nSAMPLES = 8",
    "LO, HI = 0.75, 1.25",
    "class Law(IntEnum):\n    OFF = 0\n    IMPEDANCE = 1",
    "SIGNALS = ('position', 'velocity')",
    "ENABLED = True\nVERBOSE = False",
    "SWEEP_BASES = 100\nSWEEP_SEED = 0",
    "MODE_CYCLIC_SYNC_TORQUE = 10\nPER_MILLE_LIMIT = 32767",
    "SYNC_COB_ID = 0x80\nNMT_OPERATIONAL = 0x81",
])
def test_the_detector_passes_physical_constants_and_enums(source):
    assert not index_tables(source)


def test_the_detector_counts_a_kernels_lines_from_def_to_its_end():
    body = "\n".join(f"    x{k} = {k}" for k in range(MAX_KERNEL_LINES - 2))
    fits = f"@njit_inline\ndef f():\n{body}\n    return 0\n"     # def + 58 + return = 60 lines
    over = f"@njit_kernel\ndef f():\n{body}\n    x = 1\n    return 0\n"
    plain = f"def f():\n{body}\n    x = 1\n    return 0\n"     # not a kernel: not counted
    assert not long_kernels(ast.parse(fits))
    assert long_kernels(ast.parse(over)) == [f"f: {MAX_KERNEL_LINES + 1} lines"]
    assert not long_kernels(ast.parse(plain))

"""The dependency order of shared/DESIGN.md: nothing low imports anything high.

Rooms and their levels (a module may import its own room and lower levels);
the plant imports only params and kinematics, so a simulated robot never
depends on the controller it is meant to test.
"""

import ast
from pathlib import Path

import ropod

LEVEL = {"_jit": 0, "params": 0, "kinematics": 1, "observer": 2, "control": 3, "plant": 3,
         "interface": 3, "sim": 4, "analysis": 5, "identify": 6, "config": 7, "log": 7, "runtime": 7,
         "report": 7, "hardware": 7, "ros2": 8, "cli": 9}
PLANT_MAY_IMPORT = {"_jit", "params", "kinematics", "plant"}
# real bases: the protocol, parameters and geometry, the runtime's record types; never the
# controller or the simulator (a simulated drive is handed its plant from outside)
HARDWARE_MAY_IMPORT = {"_jit", "params", "kinematics", "interface", "runtime", "hardware"}
ROOT = Path(ropod.__file__).parent


def _room(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    return rel.parts[0]


def _imported_rooms(path: Path):
    tree = ast.parse(path.read_text())
    package = path.relative_to(ROOT).parent.parts  # () for top-level modules
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the module's package
                base = list(package)[: len(package) - (node.level - 1)] if node.level > 1 else list(package)
                target = base + (node.module.split(".") if node.module else [])
                if not target:  # "from . import x"
                    target = [node.names[0].name]
                yield target[0]
            elif node.module and node.module.startswith("ropod."):
                yield node.module.split(".")[1]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("ropod."):
                    yield alias.name.split(".")[1]


def test_every_room_is_known():
    rooms = {_room(p) for p in ROOT.rglob("*.py") if p.name != "__init__.py" or p.parent != ROOT}
    assert rooms <= set(LEVEL), rooms - set(LEVEL)


def test_nothing_low_imports_anything_high():
    violations = []
    for path in ROOT.rglob("*.py"):
        if path.parent == ROOT and path.name == "__init__.py":
            continue
        room = _room(path)
        for target in _imported_rooms(path):
            if target not in LEVEL:
                continue
            if (LEVEL[target] > LEVEL[room] or (room == "plant" and target not in PLANT_MAY_IMPORT)
                    or (room == "hardware" and target not in HARDWARE_MAY_IMPORT)):
                violations.append(f"{path.relative_to(ROOT)} imports {target}")
    assert not violations, violations


def test_the_run_record_shares_the_response_type_not_the_simulator():
    # DESIGN.md: the runtime never imports sim internals; the result type it shares with the
    # simulator and the report lives low, in sim/response.py
    source = (ROOT / "runtime" / "record.py").read_text()
    modules = {node.module for node in ast.walk(ast.parse(source)) if isinstance(node, ast.ImportFrom)}
    assert "sim.response" in modules and not any(m and m.startswith("sim.") and m != "sim.response"
                                                  for m in modules), modules

"""pytest plugin: which numba kernels the test suite compiles, in which test, for how much CPU.

    PYTHONPATH=benchmarks python -m pytest -q -p suite_compiles [--compiles-json out.json]

Times every outermost ``numba:compile`` event (a compile, never a load from the
cache) in CPU seconds of the pytest process, with the test that was running,
and prints the largest at the end. Empty the kernel cache first
(``ROPOD_CACHE_DIR``) for the cold figure. Subprocesses (the CLI, the ROS 2
node, the runtime process) are not counted. Where the cold test command's
time went: benchmarks/README.md.
"""

from __future__ import annotations

import json
import time

import pytest

_running = {"test": "(collection)"}
_starts: list[float] = []
_compiles: list[dict] = []


def _listen() -> None:
    from numba.core import event

    class Listener(event.Listener):
        def on_start(self, ev):
            _starts.append(time.process_time())

        def on_end(self, ev):
            start = _starts.pop()
            if _starts:  # a callee compiled inside its caller's compile: counted there
                return
            func = getattr((ev.data or {}).get("dispatcher"), "py_func", None)
            name = f"{getattr(func, '__module__', '?')}.{getattr(func, '__qualname__', '?')}"
            _compiles.append({"kernel": name, "test": _running["test"], "cpu_s": time.process_time() - start})

    event.register("numba:compile", Listener())


def pytest_addoption(parser):
    parser.addoption("--compiles-json", default=None, help="write every outermost compile as JSON to this path")


def pytest_configure(config):
    try:
        _listen()
    except ImportError:  # no numba: nothing compiles
        pass


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _running["test"] = item.nodeid
    yield


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    total = sum(c["cpu_s"] for c in _compiles)
    terminalreporter.section(f"numba compiles: {len(_compiles)} outermost, {total:.1f} s CPU")
    for c in sorted(_compiles, key=lambda c: -c["cpu_s"])[:20]:
        terminalreporter.write_line(f"{c['cpu_s']:7.1f} s  {c['kernel']}  ({c['test']})")
    path = config.getoption("--compiles-json")
    if path:
        with open(path, "w") as f:
            json.dump(_compiles, f, indent=1)

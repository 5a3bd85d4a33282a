"""Helper processes of the runtime (the loopback server, the MCAP logger): waiting for them to start."""

from __future__ import annotations

import time
from collections.abc import Callable


def wait_started(proc, ready: Callable[[float], bool], timeout: float, what: str) -> None:
    """Wait until ``ready(0.1)`` is true (it waits up to 0.1 s itself) or give up.

    proc: the started ``multiprocessing`` process; what: its name for the errors.
    Raises ``RuntimeError`` at once if the process dies first (its traceback is
    on stderr), ``TimeoutError`` after ``timeout`` s (the process is terminated).
    """
    give_up = time.perf_counter() + timeout
    while not ready(0.1):
        if not proc.is_alive():
            raise RuntimeError(f"{what} process died while starting (exit code {proc.exitcode}); "
                               "see its traceback above")
        if time.perf_counter() > give_up:
            proc.terminate()
            raise TimeoutError(f"{what} did not start within {timeout} s")


__all__ = ["wait_started"]

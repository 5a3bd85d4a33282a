"""The 1 kHz runtime in its own process, and the two ways into and out of it.

The node's executor and the control loop never share an interpreter lock: the
loop (:class:`ropod.runtime.runner.Runner` on the base) runs in a child
process started at ``configure`` (``spawn``: no state of rclpy or DDS is
inherited), and talks to the node through

* the **state queue** (:class:`ropod.ros2.queue.StateQueue`): a ring of ``queue_rows``
  rows in shared memory, one row (named fields) every
  ``publish_every`` periods, written by the loop without a lock or a system
  call; the executor drains it. When the executor falls behind, the loop
  overwrites the oldest rows: it never waits, and the rows lost are counted
  (``dropped``, on ``/diagnostics``);
* the **inputs** (shared memory, read every ``publish_every`` periods): the
  ``cmd_vel`` reference and the monotonic time it arrived, so that the loop
  itself zeroes a reference older than ``cmd_vel_timeout`` (a node that
  hangs cannot leave the base driving on its last command);
* a **command pipe** (mode, a new configuration, the simulated world's push and
  faults, stop), polled without waiting at the same moments; the loop's
  replies (started, stopped with its result, identification) go back on it.

Modes (``set_mode``): ``compliant`` (the configured law with the reference as
its ``x_ref``, as the thesis's controllers take one), ``reference-only`` (the
same law with the desired dynamics equal to the nominal ones: no assistance of
a push, the reference still the law's) and ``safe`` (the controller's safe state,
``Fault.SAFE_REQUESTED``: zero wheel forces every period, the drives enabled; a
fault latched before keeps its own reason). A change to one of the first two
re-activates the controller (its observer restarts from the next sample, one
period of zero force); none leaves a fault latched by the controller or the
runtime (only a new ``activate`` transition does).
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import os
import signal
import time
from multiprocessing import shared_memory

import numpy as np

from ..config import Setup
from ..control import CompliantController
from ..control.faults import FAULT_NONE, FAULT_REASONS, Fault
from ..kinematics import CastorGeometry, integrate_pose
from ..params import ParameterError
from ..runtime.child import wait_started
from ..runtime.record import F_MISSED, F_READ_FAILED, F_SKIPPED
from .bases import BodyAxes, LosableBase
from .queue import StateQueue, state_dtype

MODES = ("compliant", "reference-only", "safe")
BASES = ("sim", "loopback")
# periods the ring record of the run keeps (the node reads the queue, not the record): 10 s at 1 kHz
HISTORY = 10_000


# inputs: reference (3), its arrival time on time.monotonic (s; -inf: none yet)
N_INPUTS = 4


def _mode_config(config, mode: str):
    """The controller configuration of a mode (see the module docstring)."""
    return dataclasses.replace(config, desired=config.nominal) if mode == "reference-only" else config


class _Loop:
    """The child's side: the base, the controller, the runner and the per-callback work."""

    def __init__(self, setup: Setup, base_kind: str, publish_every: int, queue: StateQueue,
                 inputs: np.ndarray, timeout: float, conn):
        from ..runtime.runner import Runner
        from ..runtime.scenarios import factory, world
        dt = setup.controller.dt
        self.setup, self.conn, self.queue, self.inputs, self.timeout = setup, conn, queue, inputs, timeout
        # the simulated world has the configuration's drives (the omni wheels, or its castor drives)
        # and the file's cart docked, if any
        g = setup.controller.geometry
        kwargs = {"dt": dt, "castor": g if isinstance(g, CastorGeometry) else None, "cart": setup.cart}
        if base_kind == "loopback":
            from ..runtime.loopback import LoopbackBase
            self.base = LoopbackBase(factory("idle", 1.0, **kwargs), realtime=setup.runner.realtime)
        else:
            self.base = LosableBase(world("idle", 1.0, **kwargs))
            self.base.read()  # the plant's kernels now, not in the first period (disabled: no force)
            self.base.write(np.zeros(self.base.geometry.n_wheels))
        self.config = setup.controller
        self.controller = CompliantController(self.config)
        runner_config = dataclasses.replace(setup.runner, callback_every=publish_every)
        self.runner = Runner(self.base, self.controller, runner_config)
        self.config = self.controller.config  # with the runner's max_dt
        self.reference = np.zeros(3)
        self._parent = os.getppid()
        self.mode = "compliant"
        self.pose = np.zeros(3)
        self.increment = np.zeros(3)
        integrate_pose(self.pose, self.increment)  # compile (or load) it now, not in the first callback

    # --- the callback of the running loop -----------------------------------
    def on_period(self, k: int, rec) -> bool:
        if os.getppid() != self._parent:  # the node is gone: end the run (zero write, disable)
            return True
        stop = False
        while self.conn.poll():
            stop = self.command(*self.conn.recv()) or stop
        ref, arrived = self.inputs[:3], self.inputs[3]
        stale = time.monotonic() - arrived > self.timeout
        if stale:
            self.reference[:] = 0.0
        else:
            self.reference[:] = ref
        # odometry: every period's encoder increment since the last callback, turned into the odom frame
        cap = rec.timepts.shape[0]
        for j in range(self._k_seen, k):
            p = rec.position[j % cap]
            if p[0] == p[0]:  # skipped periods hold NaN: the next sample carries their motion
                np.subtract(p, self._last_position, out=self.increment)
                integrate_pose(self.pose, self.increment)
                self._last_position[:] = p
            flags = rec.flags[j % cap]
            self._misses += (flags & F_MISSED) != 0
            self._lost += (flags & F_SKIPPED) != 0
            self._read_failures += (flags & F_READ_FAILED) != 0
        self._k_seen = k
        i = (k - 1) % cap
        row = self.queue.next_row()
        row["stamp"] = self._wall0 + rec.timepts[i]
        row["t"] = rec.timepts[i]
        row["position"] = rec.position[i]
        row["pose"] = self.pose
        row["velocity"] = rec.velocity[i]
        row["f_ext_hat"] = rec.f_ext_hat[i]
        row["force"] = rec.force[i]
        row["aid_factor"] = rec.aid_factor[i]
        row["reference"] = self.reference
        row["wheel_force"] = rec.wheel_force[i]
        row["wheel_angle"] = rec.wheel_angle[i]
        if self.controller.pivots is not None:
            row["pivots"] = self.controller.pivots
        row["true_pose"] = rec.truth_world_pose[i]
        row["true_velocity"] = rec.truth_velocity[i]
        row["true_push"] = rec.truth_push[i]
        row["fault"] = self.controller.fault
        row["mode"] = MODES.index(self.mode)
        row["reference_stale"] = stale
        row["periods"] = k
        row["deadline_misses"] = self._misses
        row["lost_periods"] = self._lost
        row["read_failures"] = self._read_failures
        found = self.controller.found_axle
        row["axle_found"] = ((self.controller.axle_time, *found.centre, found.heading) if found is not None
                             else math.nan)
        row["fallback_s"] = self.controller.mismatch_time if self.controller.fell_back else math.nan
        self.queue.commit()
        return stop

    def command(self, kind: str, *args) -> bool:
        """One command of the node while running; True: end the run."""
        ctl = self.controller
        if kind == "stop":
            return True
        if kind == "config":  # validated by the node; bumpless (set_config), the runner's max_dt kept
            self.config = dataclasses.replace(args[0], max_dt=self.config.max_dt)
            ctl.set_config(_mode_config(self.config, self.mode))
        elif kind == "mode":
            mode = args[0]
            if mode == "safe":
                if ctl.fault == FAULT_NONE:  # a latched fault keeps its own reason
                    ctl.trip(Fault.SAFE_REQUESTED)
            elif ctl.fault in (FAULT_NONE, Fault.SAFE_REQUESTED):
                if mode != self.mode:
                    ctl.configure(_mode_config(self.config, mode))
                    ctl.activate()
            else:
                self.conn.send(("mode", False, f"the controller is in its safe state ({ctl.reason}): "
                                "deactivate and activate the node to resume"))
                return False
            self.mode = mode
            self.conn.send(("mode", True, f"mode {mode}"))
        elif kind == "push":
            self.base.set_extra_push(args[0])
        elif kind == "lose_base":
            self.base.lose()
        elif kind == "undock":
            self.base.undock()
        return False

    # --- the child's life ------------------------------------------------
    def run(self) -> None:
        self.pose[:] = 0.0
        self._k_seen = 0
        self._misses = self._lost = self._read_failures = 0
        self._last_position = np.zeros(3)
        self.mode = "compliant"
        self.controller.configure(self.config)
        self._wall0 = time.time()
        self.conn.send(("started",))
        result = self.runner.run(math.inf, on_period=self.on_period, reference=self.reference,
                                 history=HISTORY)
        final = self.base.truth if hasattr(self.base, "truth") and self.base.truth is not None else None
        # the controller's fault as the run ended (the summary's first fault may be an earlier
        # one of the kept record, e.g. a safe mode requested and left)
        end_fault = int(self.controller.fault)
        self.conn.send(("stopped", {**result.summary(), "end_fault": end_fault,
                                    "end_fault_reason": FAULT_REASONS[end_fault], "enabled_after": getattr(
            getattr(self.base, "inner", self.base), "enabled", None),
            "applied_wheel_force_after": None if final is None else final.applied_wheel_force.tolist()}))

    def identify(self) -> None:
        """The quick mass procedure (Section VII) on every axis of the base, not running; on castor
        drives the per-drive procedure (each wheel's and bearing's friction, ropod.identify.drives)."""
        from ..identify.procedures import IdentificationError, identify_nominal
        from ..params import TABLE_I
        real = self.setup.real
        if not isinstance(self.base, LosableBase):
            self.conn.send(("identified", None, "the quick mass procedure needs a base whose read waits for "
                            "the next period (the simulated base, --base sim)"))
            return
        if isinstance(self.base.geometry, CastorGeometry):
            from ..identify.drives import identify_drives_on
            try:
                result = identify_drives_on(self.base, level=self.config.slope)
            except (IdentificationError, ParameterError) as err:
                self.conn.send(("identified", None, str(err)))
                return
            self.conn.send(("identified", result.nominal(), result.as_dict()))
            return
        try:
            result = identify_nominal(BodyAxes(self.base), unloaded_lower=real if real is not None
                                      else TABLE_I.lower, desired=self.config.desired, level=self.config.slope)
        except (IdentificationError, ParameterError) as err:
            self.conn.send(("identified", None, str(err)))
            return
        self.conn.send(("identified", result.nominal, result.as_dict()))

    def close(self) -> None:
        close = getattr(self.base, "close", None)
        if close is not None:
            close()


def _queue_dtype(setup: Setup) -> np.dtype:
    """The state queue's row for ``setup``: one force and angle per wheel of the configured
    geometry (3 without one), a castor base's pivots."""
    geometry = setup.controller.geometry
    n_wheels = geometry.n_wheels if geometry is not None else 3
    return state_dtype(n_wheels, geometry.n_drives if isinstance(geometry, CastorGeometry) else 0)


def _child_main(setup, base_kind, publish_every, rows, queue_name, inputs_name, timeout, conn) -> None:
    # Ctrl-C in a terminal reaches the whole process group: the node decides the order (safe
    # state first); a run interrupted here still ends with its zero write and disable
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    inputs_shm = shared_memory.SharedMemory(name=inputs_name)
    inputs = np.frombuffer(inputs_shm.buf, dtype=np.float64, count=N_INPUTS)
    queue = StateQueue(_queue_dtype(setup), rows, name=queue_name)
    n_wheels = queue.dtype["wheel_force"].shape[0]
    loop = None
    try:
        loop = _Loop(setup, base_kind, publish_every, queue, inputs, timeout, conn)
        if loop.base.geometry.n_wheels != n_wheels:
            raise ParameterError(f"the base has {loop.base.geometry.n_wheels} wheels, the configured "
                                 f"geometry {n_wheels}")
        conn.send(("ready", loop.base.geometry))
        parent = multiprocessing.parent_process()
        while parent.is_alive():
            if not conn.poll(0.2):
                continue
            kind, *args = conn.recv()
            if kind == "run":
                loop.run()
            elif kind == "identify":
                loop.identify(*args)
            elif kind == "quit":
                break
            elif kind == "stop":
                conn.send(("stopped", None))  # not running: nothing to stop
            else:  # world commands while not running act on the world as they would running
                loop.command(kind, *args)
    except ParameterError as err:
        conn.send(("error", str(err)))
    finally:
        if loop is not None:
            loop.close()
        loop = inputs = None  # the views into the shared memory go before it closes
        try:
            queue.close()
            inputs_shm.close()
        except BufferError:  # an exception's traceback still holds a view: the exit unmaps it
            pass


class RuntimeProcess:
    """The node's handle on the runtime child (see the module docstring).

    setup: the validated configuration; base: ``sim`` (the simulated omni-wheel base in
    the child, with its world controls) or ``loopback`` (that base in a third
    process over UDP); publish_every: periods between two queue rows; rows: the
    queue's length; timeout: s after which a reference is stale.
    """

    def __init__(self, setup: Setup, base: str, publish_every: int, rows: int, timeout: float,
                 start_timeout: float = 300.0):
        if base not in BASES:
            raise ParameterError(field="--base", value=base, rule=f"must be one of {', '.join(BASES)}")
        self.base_kind = base
        ctx = multiprocessing.get_context("spawn")
        self._inputs_shm = shared_memory.SharedMemory(create=True, size=8 * N_INPUTS)
        self.inputs = np.frombuffer(self._inputs_shm.buf, dtype=np.float64, count=N_INPUTS)
        self.inputs[:] = (0.0, 0.0, 0.0, -math.inf)
        self.conn, child = ctx.Pipe()
        self.queue = StateQueue(_queue_dtype(setup), rows)
        # not a daemon: it starts the loopback server; it ends its run and exits when this
        # process is gone (on_period and its idle loop watch the parent)
        self._proc = ctx.Process(target=_child_main, name="ropod-runtime", daemon=False, args=(
            setup, base, publish_every, rows, self.queue.shm.name, self._inputs_shm.name, timeout, child))
        self._proc.start()
        try:
            wait_started(self._proc, self.conn.poll, start_timeout, "the runtime")
            msg = self.conn.recv()
        except BaseException:
            self.close()
            raise
        if msg[0] != "ready":
            self.close()
            raise ParameterError(msg[1])
        self.geometry = msg[1]
        self.running = False
        self.replies: list[tuple] = []

    def send(self, *command) -> None:
        self.conn.send(command)

    def wait_for(self, kind: str, timeout: float) -> tuple:
        """The next reply of ``kind`` (others are kept in :attr:`replies`); TimeoutError after ``timeout`` s."""
        for i, msg in enumerate(self.replies):
            if msg[0] == kind:
                return self.replies.pop(i)
        give_up = time.monotonic() + timeout
        while (left := give_up - time.monotonic()) > 0:
            if not self._proc.is_alive():
                raise RuntimeError(f"the runtime process died (exit code {self._proc.exitcode})")
            if self.conn.poll(min(left, 0.1)):
                msg = self.conn.recv()
                if msg[0] == kind:
                    return msg
                self.replies.append(msg)
        raise TimeoutError(f"the runtime did not answer {kind!r} within {timeout} s")

    def poll_replies(self) -> list[tuple]:
        """Replies that came without being waited for (e.g. ``stopped`` after the base was lost)."""
        while self.conn.poll():
            self.replies.append(self.conn.recv())
        out, self.replies = self.replies, []
        return out

    def start(self) -> None:
        self.send("run")
        self.wait_for("started", 10.0)
        self.running = True

    def stop(self, timeout: float = 5.0) -> dict | None:
        """End the run (zero write, disable); the run's summary (None if it was not running)."""
        self.send("stop")
        msg = self.wait_for("stopped", timeout)
        self.running = False
        return msg[1]

    def set_reference(self, twist) -> None:
        """A new reference (m/s, m/s, rad/s, body axes), stamped now on the monotonic clock."""
        self.inputs[3] = -math.inf  # not read as fresh while half written
        self.inputs[:3] = twist
        self.inputs[3] = time.monotonic()

    @property
    def alive(self) -> bool:
        return self._proc.is_alive()

    def close(self, timeout: float = 5.0) -> None:
        if self._proc.is_alive():
            try:
                self.send("quit")
            except OSError:
                pass
            self._proc.join(timeout)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(1.0)
        if self.queue is not None:
            self.queue.close()
            self.queue = None
        self.inputs = None
        self._inputs_shm.close()
        self._inputs_shm.unlink()


__all__ = ["BASES", "HISTORY", "MODES", "RuntimeProcess"]

"""Command line: thin wrappers that parse, call the library, and print (rich or --json).

Exit codes: 0 done; 1 a check or criterion failed (or a run ended in its safe
state); 2 bad input (one line on stderr naming the option or field, the value and
the rule; with ``--json`` one JSON document ``{"error": {"field", "value",
"rule"}}`` on stdout), always before any work starts; 70 an internal error, a bug.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import sys
import tempfile
import time
import traceback
from enum import Enum, IntEnum
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.errors import LiveError
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Table
from typer import _click as click
from typer.core import TyperGroup

from .analysis.felt import (
    FELT_MASS_TOLERANCE,
    check_felt,
    felt_walk_least_duration,
    measure_felt,
    runs_per_axis,
)
from .control.controller import ControllerConfig
from .params import (
    AXES,
    TABLE_I,
    TABLE_III,
    TABLE_IV,
    AxisParams,
    ObserverParams,
    ParameterError,
)
from .plant.sensors import Encoders, count_noise
from .sim import operator as op
from .sim.closed_loop import simulate



class ExitCode(IntEnum):
    """The command line's exit codes (0: success)."""

    FAILED = 1  # a criterion or check failed, or the run ended in the safe state
    USAGE = 2   # bad input: an option, a file, a value (one line says which)
    BUG = 70    # EX_SOFTWARE of sysexits.h: a crash inside ropod


EXIT_FAILED, EXIT_USAGE, EXIT_BUG = ExitCode


def _report_to() -> str:
    """Where a bug is reported: the package's "Issues" URL if its metadata has one."""
    from importlib.metadata import PackageNotFoundError, metadata
    try:
        for entry in metadata("ropod").get_all("Project-URL") or ():
            label, _, url = entry.partition(",")
            if label.strip().lower() in ("issues", "bug tracker", "bugs"):
                return url.strip()
    except PackageNotFoundError:
        pass
    return "the ropod maintainers (the project's issue tracker)"


def _usage_error(err: Exception, args: list[str]) -> ParameterError:
    """A click usage error (unknown option, value not a number ...) as field, value, rule."""
    param = getattr(err, "param", None)
    field = _name(param) if param is not None else None
    value = None
    if field in args and args.index(field) + 1 < len(args):
        value = args[args.index(field) + 1]
    return ParameterError(err.format_message(), field=field, value=value, rule=err.format_message())


def _closed_pipe() -> int:
    """Nothing more can reach the reader: silence stdout and exit as a writer killed by SIGPIPE."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.__stdout__.fileno())
    return 141  # 128 + SIGPIPE, what the shell reports for a killed writer


# --- the first compile, announced: one line, not 15-90 s of silence ---------------------------

# s, what compiling a command's kernels from a cold cache took on this project's 2-core
# machine: the command's cold wall time less its warm one (numba 0.68; reproduce 134 - 34 s,
# simulate 60 - 5 s, measure-compliance 69 - 7 s, identify 20 - 8 s, run --sim 103 s for 1 s)
COMPILE_S = {"simulate": 55, "measure-compliance": 60, "identify": 12, "run": 100, "reproduce": 100}


def _compile_notice(command: str):
    """A listener of numba's compile events (a compile, never a load from the cache): the
    first one prints the notice line on stderr; on a terminal a spinner with the count of
    kernels compiled and the time stands below it while each compile runs."""
    from numba.core import event

    class Notice(event.Listener):
        def __init__(self):
            self.depth, self.count, self.start, self.status = 0, 0, None, None

        def on_start(self, ev):
            self.depth += 1
            if self.depth > 1:
                return
            if self.start is None:
                self.start = time.perf_counter()
                print(f"compiling the 1 kHz kernels, once, about {COMPILE_S.get(command, 30)} s",
                      file=sys.stderr, flush=True)
            self.count += 1
            if status_console.is_terminal:
                self.status = status_console.status(
                    f"kernel {self.count}, {time.perf_counter() - self.start:.0f} s")
                try:
                    self.status.start()
                except LiveError:  # an older rich, with a progress bar live already: that one shows it
                    self.status = None

        def on_end(self, ev):
            self.depth -= 1
            if self.depth == 0 and self.status is not None:
                self.status.stop()
                self.status = None

    return Notice()


class _Group(TyperGroup):
    """The command group with ropod's error contract (see the module docstring).

    Every command of ``app`` gets it; a command only raises ParameterError (bad
    input, before work starts) or typer.Exit(EXIT_FAILED) (a criterion failed).
    """

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        args = sys.argv[1:] if args is None else list(args)
        as_json = "--json" in args
        from ._jit import JIT
        notice = _compile_notice(next((a for a in args if not a.startswith("-")), "")) if JIT else None
        if notice is not None:
            from numba.core import event
            event.register("numba:compile", notice)
        try:
            rv = super().main(args=args, prog_name=prog_name or "ropod", complete_var=complete_var,
                              standalone_mode=False, **extra)
            code = rv if isinstance(rv, int) else 0
        except click.exceptions.NoArgsIsHelpError as err:
            print(err.format_message())
            code = 0
        except (ParameterError, click.ClickException) as err:
            if not isinstance(err, ParameterError):
                err = _usage_error(err, args)
            if as_json:
                print(json.dumps({"error": err.as_dict()}))
            else:
                print(f"ropod: error: {err}", file=sys.stderr)
            code = EXIT_USAGE
        except typer.Abort:
            code = 130
        except BrokenPipeError:  # the reader went away (``ropod ... | head -1``): stop quietly
            code = _closed_pipe()
        except SystemExit:  # typer's own handler of a closed pipe exits 1: not "a check failed"
            if not isinstance(sys.stdout, click.utils.PacifyFlushWrapper):
                raise
            code = _closed_pipe()
        except Exception as err:  # anything else is a bug in ropod, not in the user's input
            with tempfile.NamedTemporaryFile("w", prefix="ropod-bug-", suffix=".txt", delete=False) as fh:
                fh.write(f"ropod {' '.join(args)}\n\n{traceback.format_exc()}")
            where = traceback.extract_tb(err.__traceback__)[-1]
            print(f"ropod: internal error, a bug in ropod (not in your input): {type(err).__name__}: {err} "
                  f"at {Path(where.filename).name}:{where.lineno}. Please report it to {_report_to()} "
                  f"with the traceback in {fh.name}", file=sys.stderr)
            code = EXIT_BUG
        finally:
            if notice is not None:
                event.unregister("numba:compile", notice)
        if standalone_mode:
            sys.exit(code)
        return code


app = typer.Typer(cls=_Group, add_completion=False, no_args_is_help=True, rich_markup_mode=None,
                  pretty_exceptions_enable=False,
                  help="Force-sensorless compliant control for holonomic robots (ROPOD thesis).")
console = Console(highlight=False)
status_console = Console(stderr=True, highlight=False)  # progress and notices: never on stdout


def _version(value: bool) -> None:
    if value:
        from . import __version__
        print(f"ropod {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: bool = typer.Option(False, "--version", is_eager=True, callback=_version,
                                       help="Print the version and exit.")) -> None:
    """Force-sensorless compliant control for holonomic robots (ROPOD thesis)."""


# --- option validation, shared by every command (use as ``callback=``) --------------------------

def _name(param) -> str:
    """How the user wrote it: ``--duration``, or an argument's metavar (``CONFIG``)."""
    if param.param_type_name == "argument":
        return (param.metavar or param.name.upper()).strip("[]")
    return param.opts[0]


def bounded(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
            hi_open: bool = False):
    """A callback that checks a number option is finite and within [lo, hi] (open ends if asked)."""
    rule = " and ".join(r for r in (
        None if lo is None else f"{'>' if lo_open else '>='} {lo:g}",
        None if hi is None else f"{'<' if hi_open else '<='} {hi:g}") if r)

    def check(ctx, param, value):
        if value is None:
            return value
        if not math.isfinite(value):
            raise ParameterError(field=_name(param), value=value, rule="must be finite")
        if ((lo is not None and (value <= lo if lo_open else value < lo))
                or (hi is not None and (value >= hi if hi_open else value > hi))):
            raise ParameterError(field=_name(param), value=value, rule=f"must be {rule}")
        return value
    check.bound = (lo, hi)  # read by the tests, which try a value beyond each end
    return check


POSITIVE = bounded(0.0, lo_open=True)
NONNEGATIVE = bounded(0.0)
FINITE = bounded()


def config_file(ctx, param, value: Path | None) -> Path | None:
    """A config file: an existing UTF-8 .toml/.yaml/.yml file, every field valid (checked now)."""
    if value is not None:
        from .config import read_config_text
        read_config_text(value, field=_name(param))
        _load(value)
    return value


def output_file(*suffixes: str):
    """A callback: the file can be written (its folder exists and is writable), tried now."""
    def check(ctx, param, value: Path | None) -> Path | None:
        if value is None:
            return value
        field = _name(param)
        if value.is_dir():
            raise ParameterError(field=field, value=str(value), rule="must be a file, not a directory")
        if suffixes and value.suffix.lower() not in suffixes:
            raise ParameterError(field=field, value=str(value), rule=f"must end in {' or '.join(suffixes)}")
        existed = value.exists()
        try:
            with open(value, "a"):
                pass
        except OSError as err:
            raise ParameterError(field=field, value=str(value),
                                 rule=f"must be writable ({err.strerror})") from None
        if not existed:
            value.unlink()
        return value
    return check


def output_dir(ctx, param, value: Path | None) -> Path | None:
    """A callback: the folder exists or can be made, and a file can be written in it, tried now."""
    if value is None:
        return value
    try:
        value.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=value):
            pass
    except OSError as err:
        raise ParameterError(field=_name(param), value=str(value),
                             rule=f"must be a writable directory ({err.strerror})") from None
    return value


class Axis(str, Enum):
    x = "x"
    y = "y"
    phi = "phi"


class Scenario(str, Enum):
    step = "step"
    ramp = "ramp"
    sine = "sine"
    walk = "walk"
    none = "none"


class RunBase(str, Enum):
    sim = "sim"
    loopback = "loopback"
    canopen_sim = "canopen-sim"


class Law(str, Enum):
    impedance = "impedance"
    admittance = "admittance"
    force_feedback = "force-feedback"
    rejection = "rejection"
    off = "off"


def _progress() -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(),
                    MofNCompleteColumn(), TimeElapsedColumn(), console=status_console, transient=True)


def _fail(err: Exception) -> None:
    """Bad input found inside a command: the one-line error of the module docstring, exit 2."""
    if isinstance(err, ParameterError):
        raise err
    raise ParameterError(str(err)) from err


def _print_summary(summary: dict, title: str, as_json: bool) -> None:
    """A flat summary as JSON, or as a two-column rich table."""
    if as_json:
        print(json.dumps(summary, indent=2))
        return
    table = Table(title=title)
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for k, v in summary.items():
        table.add_row(escape(k), f"{v:.6g}" if isinstance(v, float) else escape(str(v)))
    console.print(table)


def _operator(scenario: Scenario, axis: str, amplitude: float, start: float, length: float,
              frequency: float) -> op.Operator:
    if scenario is Scenario.step:
        return op.free_push(op.step(axis, amplitude, start, start + length), "step")
    if scenario is Scenario.ramp:
        return op.free_push(op.ramp(axis, amplitude / length, start, start + length), "ramp")
    if scenario is Scenario.sine:
        return op.free_push(op.sine(axis, amplitude, frequency, start, start + length), "sine")
    if scenario is Scenario.walk:
        return op.walk(axis, amplitude, hold=length, start=start)
    return op.Operator(label="none")


@app.command("simulate")
def simulate_cmd(
    ctx: typer.Context,
    scenario: Scenario = typer.Option(Scenario.step, help="Push: step, ramp, sine, walk (hand holding a speed) or none."),
    axis: Axis = typer.Option(Axis.x, help="Axis pushed."),
    amplitude: float = typer.Option(40.0, callback=FINITE, help="Push in N (N m on phi); for walk: target speed in m/s (rad/s)."),
    start: float = typer.Option(0.5, callback=NONNEGATIVE, help="Push start [s]."),
    length: float = typer.Option(2.0, callback=POSITIVE, help="Push length [s] (walk: time held at speed)."),
    frequency: float = typer.Option(0.5, callback=POSITIVE, help="Sine frequency [Hz]."),
    duration: float = typer.Option(10.0, callback=POSITIVE, help="Simulated time [s]."),
    law: Law = typer.Option(Law.impedance, "--controller", "--law", help="Compliant law."),
    force_gain: float = typer.Option(1.0, callback=POSITIVE, help="K of force feedback."),
    desired_mass: float | None = typer.Option(None, callback=POSITIVE, help="Felt mass on the pushed axis [kg or kg m^2] (Table IV)."),
    desired_damping: float | None = typer.Option(None, callback=NONNEGATIVE, help="Felt damping [N s/m or N m s/rad] (Table IV)."),
    desired_coulomb: float | None = typer.Option(None, callback=NONNEGATIVE, help="Felt Coulomb friction [N or N m] (Table IV)."),
    observer_hz: float = typer.Option(1.0, callback=POSITIVE, help="Observer filter Q bandwidth [Hz]."),
    observer_order: int = typer.Option(1, callback=bounded(1, ObserverParams.MAX_ORDER), help="Observer filter Q order."),
    noise_counts: float = typer.Option(0.5, callback=NONNEGATIVE, help="Encoder noise, standard deviation in counts."),
    seed: int = typer.Option(0, callback=NONNEGATIVE, help="Seed of the encoder noise."),
    config_path: Path | None = typer.Option(None, "--config", callback=config_file,
                                            help="TOML or YAML config: its controller, its encoders and its real "
                                                 "base (else Table I) replace the options above, which may then "
                                                 "not be given."),
    slope: float = typer.Option(0.0, callback=FINITE,
                                help="Floor slope [deg], up to 20 (building codes allow ramps of 4.8). Not 0: the "
                                     "base carries an IMU (TDK ICM-42688-P, calibrated on the level) and the "
                                     "controller compensates gravity (config: its slope section)."),
    downhill: float = typer.Option(0.0, callback=FINITE,
                                   help="Direction of the slope's descent [deg], from the world x axis; the base "
                                        "starts facing x."),
    compensate: bool = typer.Option(True, "--compensate/--no-compensate",
                                    help="With --slope: compensate gravity (off: the thesis's controller, which "
                                         "reads gravity as a push)."),
    from_rest: bool = typer.Option(False, "--from-rest",
                                   help="The base's drive trains deflect before they slide (LuGre pre-sliding, "
                                        "1e5 N/m, bristle damping ratio 0.1) and the controller has the standstill "
                                        "aid, its bristle stiffness and breakaway identified first by a slow force "
                                        "ramp per axis; the summary gives the push at which the base started "
                                        "(faster than 1 mm/s or 1 mrad/s along the pushed axis) and at which it had "
                                        "moved 5 mm (5 mrad), with the aid and with the thesis's controller on the "
                                        "same base."),
    cart_path: Path | None = typer.Option(None, "--cart", callback=config_file,
                                          help="A config file with a [cart] section (examples/cart.toml): the "
                                               "Table I omni base with that cart docked, run by the file's "
                                               "controller (its axle, nominal and mass check); the summary adds the "
                                               "force the drives push into the cart's fixed axle [N]."),
    undock: float | None = typer.Option(None, callback=NONNEGATIVE,
                                        help="With --cart: the time [s] the cart comes off the base."),
    plot: Path | None = typer.Option(None, callback=output_file(".png"), help="Write a PNG of the time series here."),
    csv_path: Path | None = typer.Option(None, "--csv", callback=output_file(), help="Write the time series as CSV here."),
    mcap_path: Path | None = typer.Option(None, "--mcap", callback=output_file(), help="Write the run as MCAP (ROS 2 schemas; needs ropod[log])."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Simulate the robot (Table I, or the config's real base) pushed by a person, with the compliant controller."""
    from .sim.summary import response_summary

    a = axis.value
    docked, on_slope = None, False
    try:
        if undock is not None and cart_path is None:
            raise ParameterError(field="--undock", value=undock, rule="needs --cart (the cart that comes off)")
        operator = _operator(scenario, a, amplitude, start, length, frequency)
        if cart_path:
            for name, given in (("--config", config_path), ("--from-rest", from_rest), ("--slope", slope)):
                if given:
                    raise ParameterError(field=name, value=str(given) if isinstance(given, Path) else given,
                                         rule="cannot be combined with --cart")
            _refuse_with_config(ctx, CONTROLLER_OPTIONS, "--cart")
            docked = _docked(cart_path, operator, duration, noise_counts, seed, undock)
            r = docked.response
        else:
            if config_path:
                _refuse_with_config(ctx, CONTROLLER_OPTIONS + ("noise_counts", "seed"))
                setup = _load(config_path)
                config, encoders = setup.controller, setup.encoders
                real = setup.real if setup.real is not None else TABLE_I.value
            else:
                d = TABLE_IV.axis(a)
                desired = TABLE_IV.replace_axis(a, AxisParams(
                    d.mass if desired_mass is None else desired_mass,
                    d.damping if desired_damping is None else desired_damping,
                    d.coulomb if desired_coulomb is None else desired_coulomb))
                config = ControllerConfig(nominal=TABLE_III, desired=desired, law=law.value,
                                          observer=ObserverParams(observer_hz, observer_order),
                                          force_gain=force_gain)
                encoders = Encoders(noise_std=count_noise(noise_counts), seed=seed)
                real = TABLE_I.value
            on_slope = bool(slope) or config.slope is not None  # (a config's slope section needs the IMU)
            if on_slope and from_rest:
                raise ParameterError(field="--from-rest", value="(given)",
                                     rule="cannot be combined with a slope (the pre-sliding base is on the level)")
            if on_slope:
                on_floor = _on_slope(real, operator, duration, config, encoders, slope, downhill, compensate)
                r = on_floor.response
            elif from_rest:
                r, starts = _from_rest(real, operator, duration, config, encoders, a)
            else:
                r = simulate(real, operator, duration, config, encoders=encoders)
    except ParameterError as err:
        _fail(err)
    summary = response_summary(r, a)
    if on_slope:
        summary.update(_slope_summary(on_floor, compensate))
    if from_rest:
        summary.update(starts)
    if docked is not None:
        from .sim.docked import docked_summary
        summary.update(docked_summary(docked))
    if csv_path:
        cols = r.signals()
        with open(csv_path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(cols.keys())
            w.writerows(zip(*cols.values()))
        summary["csv"] = str(csv_path)
    if mcap_path:
        from .log import write_response
        try:
            write_response(mcap_path, r)
        except ImportError as err:
            _fail(err)
        summary["mcap"] = str(mcap_path)
    if plot:
        from .report.timeseries import incline_figure, response_figure
        title = f"{scenario.value} on {a}"
        if docked is not None:
            from .report.docked import path_figure
            figure = path_figure({"this run": docked}, docked.cart, title)
        else:
            figure = (incline_figure(on_floor, f"{title}, {slope:g} deg slope{'' if compensate else ', uncompensated'}")
                      if on_slope else response_figure(r, a, title=title))
        figure.savefig(plot, dpi=120)
        summary["plot"] = str(plot)
    _print_summary(summary, f"simulate: {scenario.value} on {a}", as_json)


def _docked(path: Path, operator, duration: float, noise_counts: float, seed: int, undock: float | None):
    """The run of ``path``'s [cart] docked on the Table I omni base, under the file's controller."""
    from .plant.castor import OmniWheels
    from .sim.docked import simulate_docked

    setup = _load(path)
    if setup.cart is None:
        raise ParameterError(field="--cart", value=str(path), rule="must have a [cart] section (examples/cart.toml)")
    config = setup.controller
    base = OmniWheels(config.geometry) if config.geometry is not None else OmniWheels()
    return simulate_docked(setup.cart, operator, duration, config, base=base, noise_counts=noise_counts, seed=seed,
                           undock=undock)


def _from_rest(real, operator, duration, config, encoders, axis):
    """The run on a base with pre-sliding, the standstill aid identified on it first (a config's own
    aid is kept); and the push at which the base started, with the aid and without it."""
    from .identify.presliding import identify_standstill_aid
    from .plant.decoupled import bristled
    from .plant.presliding import DAMPING_RATIO_RANGE, DEFAULT_STIFFNESS
    from .sim.base import SimulatedBase
    from .sim.summary import start_push

    friction = bristled(real, DEFAULT_STIFFNESS, DAMPING_RATIO_RANGE[0])
    if config.standstill is None:
        with status_console.status("identifying the pre-sliding by a slow force ramp per axis (x, y, yaw)"):
            aid = identify_standstill_aid(lambda: SimulatedBase(real, friction, encoders=encoders),
                                          tuple(config.nominal_axes.axis(n).coulomb for n in AXES),
                                          encoders.resolution_array())
        config = dataclasses.replace(config, standstill=aid)
    r = simulate(real, operator, duration, config, encoders=encoders, friction=friction)
    today = simulate(real, operator, duration, dataclasses.replace(config, standstill=None), encoders=encoders,
                     friction=friction)
    unit, travel = ("N_m", "5_mrad") if axis == "phi" else ("N", "5_mm")
    (start, moved), (start_today, moved_today) = start_push(r, axis), start_push(today, axis)
    return r, {f"start_push_{unit}": start, f"start_push_without_the_aid_{unit}": start_today,
               f"push_at_{travel}_{unit}": moved, f"push_at_{travel}_without_the_aid_{unit}": moved_today}


def _on_slope(real, operator, duration, config, encoders, slope, downhill, compensate):
    """The run on an inclined floor (ropod.sim.incline), the IMU calibrated on the level first."""
    from .plant.floor import MAX_SLOPE, Floor
    from .plant.imu import Imu
    from .sim.incline import level_calibrated, simulate_on_floor

    if abs(slope) > math.degrees(MAX_SLOPE):
        raise ParameterError(field="--slope", value=slope, rule=f"must be within +-{math.degrees(MAX_SLOPE):g} deg")
    floor = Floor(math.radians(slope), math.radians(downhill))
    imu = Imu()
    if not compensate:
        config = dataclasses.replace(config, slope=None)
    else:  # the simulated part calibrated on the level; a config's offsets are its real part's
        calibrated = level_calibrated(imu, config.dt)
        settings = config.slope or calibrated
        config = dataclasses.replace(config, slope=dataclasses.replace(
            settings, accel_offset=calibrated.accel_offset, gyro_offset=calibrated.gyro_offset))
    return simulate_on_floor(real, operator, duration, floor, config, encoders=encoders, imu=imu)


def _slope_summary(run, compensate: bool) -> dict:
    """What the slope did: its true and estimated value, gravity (body x, y) and what was held, the brake."""
    out = {"slope_deg": round(math.degrees(float(run.slope[-1])), 4),
           "gravity_compensation": compensate,
           "gravity_N": [round(float(v), 3) for v in run.gravity[-1, :2]],
           "braked_at_end": bool(run.braked[-1])}
    if compensate:
        out["slope_estimate_deg"] = round(math.degrees(float(run.slope_estimate[-1])), 4)
        out["gravity_held_N"] = [round(float(v), 3) for v in run.gravity_hat[-1, :2]]
    return out


def _digits(*values: float) -> int | None:
    """Significant digits (4..12) at which every two different values print differently;
    None if even 12 digits do not tell them apart."""
    distinct = sorted(set(values))
    for digits in range(4, 13):
        if len({f"{v:.{digits}g}" for v in distinct}) == len(distinct):
            return digits
    return None


def _range(lower: float, upper: float, *others: float) -> str:
    """``lower .. upper`` with enough digits to differ from each other and from ``others``."""
    digits = _digits(lower, upper, *others)
    if digits is None or lower == upper:
        return "not resolved"
    return f"{lower:#.{digits}g} .. {upper:#.{digits}g}"


@app.command("measure-compliance")
def measure_compliance_cmd(
    axis: Axis = typer.Option(Axis.x, help="Axis measured."),
    config_path: Path | None = typer.Option(None, "--config", callback=config_file,
                                            help="TOML or YAML config of the controller (default: thesis presets)."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
) -> None:
    """Measure the felt damping, Coulomb friction and mass (Section VIII protocol).

    The robot is the simulated Table I base; the controller runs without its safety
    features, as in Section VIII. Exits 1 when a measured value is outside its bounds.
    """
    from .report.reproduce import ENCODERS

    a = axis.value
    config = _load(config_path).controller if config_path else ControllerConfig()
    config = config.without_safety()  # Section VIII ran without the safety features
    with _progress() as progress:
        task = progress.add_task(f"measuring felt dynamics on {a}", total=runs_per_axis(a))
        felt = measure_felt(TABLE_I.value, config, a, encoders=ENCODERS,
                            progress=lambda: progress.advance(task))
    checks = check_felt(felt, TABLE_I, config.nominal.axis(a), config.desired.axis(a))
    rows = {name: c.as_dict() for name, c in checks.items()}
    units = {"mass": "kg" if a != "phi" else "kg_m2", "damping": "N_s_per_m" if a != "phi" else "N_m_s_per_rad",
             "coulomb": "N" if a != "phi" else "N_m"}
    result = {"axis": a, "units": units, **rows,
              "points": {"speed": felt.speeds.tolist(), "push": felt.forces.tolist(),
                         "accel": felt.accels.tolist(), "inertial_push": felt.accel_forces.tolist()}}
    if as_json:
        print(json.dumps(result, indent=2))
    else:
        table = Table(title=f"felt dynamics, {a} axis (Table I real, nominal and desired of the config)",
                      caption=f"bounds: mass eq. (28) ± {FELT_MASS_TOLERANCE:.0%}; damping and Coulomb "
                              "eq. (28) over Table I's 95 % intervals")
        for col in ("quantity", "measured", "95 % CI", "eq. (28)", "bounds", "check"):
            table.add_column(col)
        for name, row in rows.items():
            digits = _digits(row["measured"], row["bound_lower"], row["bound_upper"]) or 12
            table.add_row(escape(f"{name} [{units[name]}]"), f"{row['measured']:#.{digits}g}",
                          _range(row["ci95_lower"], row["ci95_upper"], row["measured"]),
                          f"{row['expected_eq28']:#.{digits}g}",
                          _range(row["bound_lower"], row["bound_upper"], row["measured"]),
                          "PASS" if row["passed"] else "FAIL")
        console.print(table)
    if not all(r["passed"] for r in rows.values()):
        raise typer.Exit(code=EXIT_FAILED)


def _load(path: Path):
    """The configuration file's objects (ropod.config.Setup)."""
    from .config import load_setup
    return load_setup(path)


# simulate's options that build the controller: a config file (--config, --cart) sets them instead
CONTROLLER_OPTIONS = ("law", "force_gain", "desired_mass", "desired_damping", "desired_coulomb", "observer_hz",
                      "observer_order")


def _refuse_with_config(ctx, names: tuple[str, ...], option: str = "--config") -> None:
    """One error when an option the config file sets was also given on the command line."""
    for param in ctx.command.params:
        if param.name in names and ctx.get_parameter_source(param.name) != click.core.ParameterSource.DEFAULT:
            value = ctx.params[param.name]
            raise ParameterError(field=param.opts[0], value=getattr(value, "value", value),
                                 rule=f"cannot be combined with {option}, which sets it")


@app.command("config")
def config_cmd(
    config_path: Path | None = typer.Argument(None, metavar="[CONFIG]", callback=config_file,
                                              help="TOML or YAML config to validate and print in full."),
    schema: bool = typer.Option(False, "--schema", help="Print the JSON Schema of a config file "
                                                        "(fields, units, bounds) and exit."),
) -> None:
    """The configuration: its JSON Schema, or a file validated and printed with every default filled in."""
    if schema:
        from .config import schema as config_schema
        print(json.dumps(config_schema(), indent=2))
        return
    setup = _load(config_path) if config_path else None
    if setup is None:
        from .config import parse_setup
        setup = parse_setup({})

    def plain(value):
        if dataclasses.is_dataclass(value):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, (tuple, list)):
            return [plain(v) for v in value]
        if isinstance(value, float) and not math.isfinite(value):
            return str(value)
        return value
    print(json.dumps({"controller": plain(setup.controller), "real": plain(setup.real),
                      "encoders": plain(setup.encoders), "runtime": plain(setup.runner)}, indent=2))


EXIT_CODE_USES = ("the thesis's criteria (eqs. 20, 27, 34, 40) and the poles of the discrete loop as the "
                  "kernel runs it (zero-order hold, F_in one period late); the continuous loop is shown, not used")


def _margins_text(m) -> str:
    if m is None:
        return "no continuous form"
    cross = (f"crossover {m.crossover_hz:.4g} Hz, phase margin {m.phase_margin_deg:.3g} deg"
             if np.isfinite(m.crossover_hz) else "no gain crossover (|L| < 1)")
    gain = (f"gain margin {m.gain_margin:.3g} ({m.gain_margin_db:+.3g} dB) at {m.phase_crossover_hz:.3g} Hz"
            if np.isfinite(m.phase_crossover_hz) else "no phase crossover")
    return f"{cross}; {gain}"


def _poles_json(poles) -> list | None:
    return None if poles is None else [[float(p.real), float(p.imag)] for p in poles]


@app.command("check")
def check_cmd(
    config_path: Path | None = typer.Argument(None, metavar="[CONFIG]", callback=config_file,
                                              help="TOML or YAML controller config (default: thesis presets)."),
    config_option: Path | None = typer.Option(None, "--config", callback=config_file,
                                              help="The same as CONFIG (give one of the two)."),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
) -> None:
    """Design check: stability/passivity criteria with margins, and the loop as it runs.

    The loop as it runs: the real plant (config's real mass and damping, friction
    off as the linear analysis linearises it), the disturbance observer with its Q
    filters and velocity filter, the law (lead-lag and reference model for
    admittance); continuous and discrete (1 kHz kernel: zero-order hold, F_in one
    period late). Poles, and margins of the loop broken at the motor force. For
    admittance the nominal-model margins (C_p G_n, Q = 1) are shown beside, labelled.

    Exit code: uses the thesis's criteria and the discrete loop's poles (the
    continuous rows are shown, not used). Exits 1 when one of those fails, 2 when
    the config itself is invalid.
    """
    from .analysis.criteria import check, exit_failures
    from .config import load_config

    if config_path and config_option:
        _fail(ParameterError(field="--config", value=str(config_option),
                             rule=f"give the config once: CONFIG is already {config_path}"))
    config_path = config_path or config_option
    try:
        config, real = load_config(config_path) if config_path else (ControllerConfig(), TABLE_I.value)
        if config.law not in ("impedance", "admittance", "force-feedback"):
            raise ParameterError(f"law = {config.law!r}: check needs impedance, admittance or force-feedback")
        reports = check(config, real)
    except ParameterError as err:
        _fail(err)
    failed = exit_failures(reports)
    if as_json:
        print(json.dumps({
            "law": config.law, "real_given": real is not None, "passed": not failed,
            "exit_code_uses": EXIT_CODE_USES,
            "axes": [{"axis": r.axis, "criteria": [c.as_dict() for c in r.criteria],
                      "loop_as_it_runs": {
                          "continuous": {"poles_rad_per_s": _poles_json(r.poles),
                                         "margins_at_motor_force": r.margins and r.margins.as_dict()},
                          "discrete": {"poles_z": _poles_json(r.poles_discrete),
                                       "max_abs_pole": r.max_abs_pole_discrete,
                                       "margins_at_motor_force": r.margins_discrete.as_dict()}},
                      "nominal_model_position_loop": r.nominal_model_margins and r.nominal_model_margins.as_dict()}
                     for r in reports]}, indent=2))
    else:
        for r in reports:
            table = Table(title=f"{config.law}, {r.axis} axis" + ("" if real is not None else
                                                                  " (real unknown: real = nominal)"))
            for col in ("criterion", "rule", "margin", "check"):
                table.add_column(col)
            for c in r.criteria:
                verdict = "[green]PASS[/green]" if c.passed else "[red]FAIL[/red]"
                table.add_row(escape(c.name), escape(c.rule), f"{c.margin:.4g}",
                              verdict if c.used_by_exit_code else verdict + " (shown)")
            console.print(table)
            if r.poles is not None:
                console.print(escape("  slowest poles, continuous [rad/s]: ")
                              + ", ".join(f"{p:.4g}" for p in r.slowest_poles(4)))
            console.print("  loop at the motor force, discrete (as the kernel runs): "
                          + escape(_margins_text(r.margins_discrete)))
            console.print("  loop at the motor force, continuous: " + escape(_margins_text(r.margins)))
            if r.nominal_model_margins is not None:
                console.print("  nominal model C_p G_n (Q = 1, the thesis's Section VI-D view): "
                              + escape(_margins_text(r.nominal_model_margins)))
        console.print(escape(f"exit code uses {EXIT_CODE_USES}"))
        for c in failed:
            console.print(f"[red]FAIL[/red] {c.axis}: {escape(c.name)} ({escape(c.rule)}), margin {c.margin:.4g}")
    if failed:
        raise typer.Exit(code=EXIT_FAILED)


@app.command("identify")
def identify_cmd(
    load_mass: float = typer.Option(0.0, "--load-mass", callback=NONNEGATIVE, help="Load carried by the simulated robot [kg]."),
    noise_counts: float = typer.Option(0.5, callback=NONNEGATIVE, help="Encoder noise, standard deviation in counts."),
    seed: int = typer.Option(0, callback=NONNEGATIVE, help="Seed of the encoder noise."),
    config_path: Path | None = typer.Option(None, "--config", callback=config_file,
                                            help="TOML or YAML config: its real base is the simulated "
                                                 "robot, its desired dynamics validate the result."),
    spread: float = typer.Option(0.0, "--spread", callback=NONNEGATIVE,
                                 help="Castor base ([castor] in --config) only: each wheel's rolling friction "
                                      "drawn 1 -+ SPREAD times the even one (seeded by --seed), < 1."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
) -> None:
    """Quick mass procedure (Section VII) on the simulated robot (Table I) carrying a load: nominal parameters.

    With a castor base (a --config with [castor]): each wheel's rolling friction and each pivot
    bearing's, from the power the drives put in (the per-drive procedure)."""
    from .identify.procedures import IdentificationError, identify_nominal
    from .kinematics import CastorGeometry
    from .report.identification import FRICTION
    from .sim.base import LoadModel, SimulatedBase, loaded

    setup = _load(config_path) if config_path else None
    if setup is not None and isinstance(setup.controller.geometry, CastorGeometry):
        if load_mass:
            _fail(ParameterError(field="--load-mass", value=load_mass,
                                 rule="must be 0 with a castor config (the per-drive procedure identifies each "
                                      "wheel's friction, not a load's mass)"))
        _identify_drives(setup.controller.geometry, noise_counts, seed, spread, as_json)
        return
    if spread:
        _fail(ParameterError(field="--spread", value=spread, rule="needs a castor base (a --config with [castor])"))
    # the file's real base (friction without a static peak) or the thesis's robot (Table I)
    robot, lower, friction = ((setup.real, setup.real, None) if setup is not None and setup.real is not None
                              else (TABLE_I.value, TABLE_I.lower, FRICTION))
    desired = setup.controller.desired if setup is not None else TABLE_IV
    try:
        load = LoadModel(mass=load_mass)
        encoders = Encoders(noise_std=count_noise(noise_counts), seed=seed)
        base = SimulatedBase(robot, friction, load, encoders)
        with _progress() as progress:
            task = progress.add_task(f"identifying ({load_mass:g} kg load)", total=None)
            result = identify_nominal(base, unloaded_lower=lower, desired=desired,
                                      progress=lambda: progress.advance(task))
    except (ParameterError, IdentificationError) as err:
        _fail(err)
    real, _ = loaded(robot, friction, load)
    out = {"load_mass_kg": load_mass, **result.as_dict()}
    for a in AXES:  # the simulator knows the truth; a real base would not
        out[a]["true_mass_simulated"] = real.axis(a).mass
    if as_json:
        print(json.dumps(out, indent=2))
        return
    table = Table(title=f"identified nominal parameters, {load_mass:g} kg load (simulated)")
    for col in ("axis", "mass (true)", "damping", "coulomb", "static friction", "travel", "duration"):
        table.add_column(col, justify="right")
    for a in AXES:
        n, q = result.nominal.axis(a), result.quick[a]
        m_unit, d_unit, f_unit, x_unit = (("kg", "N s/m", "N", "mm") if a != "phi"
                                          else ("kg m^2", "N m s/rad", "N m", "mrad"))
        table.add_row(a, escape(f"{n.mass:.4g} {m_unit} ({real.axis(a).mass:.4g})"),
                      f"{n.damping:.4g} {d_unit}", f"{n.coulomb:.4g} {f_unit}",
                      f"{q.static_friction:.4g} {f_unit}", f"{q.travel * 1e3:.3g} {x_unit}",
                      f"{q.duration:.1f} s")
    console.print(table)
    console.print(f"total {result.duration:.1f} s; damping and Coulomb friction: unloaded lower "
                  "bounds (Table I, or the config's real base; Section VII-A); config validated by "
                  "ControllerConfig")


def _identify_drives(geometry, noise_counts: float, seed: int, spread: float, as_json: bool) -> None:
    """``ropod identify`` on a simulated castor base: the per-drive procedure, printed per wheel."""
    import numpy as np

    from .analysis.castor import uneven_base
    from .identify.common import IdentificationError
    from .identify.drives import drive_runs, identify_drives_on
    from .plant.castor import CastorBase
    from .sim.contact_base import ContactWheelBase

    if not spread < 1.0:
        _fail(ParameterError(field="--spread", value=spread, rule="must be < 1 (a share of the even friction)"))
    base = CastorBase.on(geometry)
    if spread:
        base = uneven_base(np.random.default_rng(seed), spread, base)
    robot = ContactWheelBase(base, noise_counts=noise_counts, seed=seed)
    try:
        with _progress() as progress:
            task = progress.add_task("identifying each wheel and bearing (power balance)",
                                     total=len(drive_runs(geometry)))
            result = identify_drives_on(robot, progress=lambda i, n: progress.update(task, completed=i))
    except IdentificationError as err:
        _fail(err)
    coulomb = [c for d in base.drives for c in d.coulomb]  # the simulator knows the truth; a robot would not
    out = result.as_dict()
    for wheel, true in zip(out["wheels"], coulomb):
        wheel["coulomb_N"]["true_simulated"] = true
    for bearing, drive in zip(out["bearings"], base.drives):
        bearing["coulomb_N_m"]["true_simulated"] = drive.bearing_coulomb
    nominal = result.nominal()
    out["wheel_nominal"] = {"coulomb": list(nominal.coulomb), "damping": nominal.damping[0]}
    if as_json:
        print(json.dumps(out, indent=2))
        return
    table = Table(title=f"per-drive friction of the simulated castor base ({len(base.drives)} drives, "
                        f"{result.runs} runs)")
    for col in ("drive", "wheel", "Coulomb N [95 %]", "(simulated)"):
        table.add_column(col, justify="right")
    for wheel in out["wheels"]:
        e = wheel["coulomb_N"]
        table.add_row(f"{wheel['drive']}", wheel["side"], f"{e['value']:.3f} [{e['lower']:.3f}, {e['upper']:.3f}]",
                      f"{e['true_simulated']:.3f}")
    for bearing in out["bearings"]:
        e = bearing["coulomb_N_m"]
        table.add_row(f"{bearing['drive']}", "pivot bearing", escape(f"{e['value']:.4f} N m [{e['lower']:.4f}, "
                                                                      f"{e['upper']:.4f}]"), f"{e['true_simulated']:.4f}")
    console.print(table)
    d, b = out["damping_N_s_per_m"], out["bearing_damping_N_m_s_per_rad"]
    console.print(f"viscous, one for every wheel: {d['value']:.4f} N s/m [{d['lower']:.4f}, {d['upper']:.4f}]; "
                  f"for every bearing {b['value']:.4f} N m s/rad [{b['lower']:.4f}, {b['upper']:.4f}]; "
                  f"residual {result.residual_std * 1e3:.2f} mW")
    console.print("for the config (each wheel at its lower 95 % bound, as Table III; left, right per drive):")
    console.print(escape("[wheel_nominal]\ncoulomb = [" + ", ".join(f"{c:.3f}" for c in nominal.coulomb)
                         + f"]\ndamping = {nominal.damping[0]:.4f}"), highlight=False)


VERDICT_STYLE = {"reproduces": "green", "differs": "yellow", "fails": "red"}


@app.command("reproduce")
def reproduce_cmd(
    out: Path = typer.Option(Path("reproduce"), callback=output_dir,
                             help="Directory for report.md, report.json and the figures."),
    config_path: Path | None = typer.Option(None, "--config", callback=config_file,
                                            help="Not used: the reproduction runs the thesis's presets "
                                                 "(Tables I, III, IV), the only ones its numbers are for. A "
                                                 "file is validated, then refused (exit 2); check or simulate "
                                                 "your robot with ropod check / simulate --config."),
) -> None:
    """Regenerate the thesis's reproduced tables and figures and a paper-versus-ours report.

    Each row: the thesis's number or claim, ours, the criterion (tolerance or bound)
    and the verdict computed from them: reproduces, differs (with the reason and the
    section of docs/theory.md) or fails. Exits 1 when any row fails. Always the
    thesis's robot and controller presets: the thesis's numbers are for those, so a
    config of another robot or controller would compare it with numbers not its own.
    """
    from .report.reproduce import planned_runs, reproduce
    from .report.section import Verdict, counts, headline

    if config_path:
        _fail(ParameterError(field="--config", value=str(config_path),
                             rule="reproduce runs the thesis's presets only, the ones its numbers are for; "
                                  "use ropod check --config or ropod simulate --config for this file"))

    with _progress() as progress:
        task = progress.add_task("reproducing", total=planned_runs())
        path, sections = reproduce(out, progress=lambda: progress.advance(task))
    for s in sections:
        table = Table(title=s.title)
        for col in ("source", "quantity", "paper", "ours", "criterion", "verdict"):
            table.add_column(col)
        for r in s.rows:
            style = VERDICT_STYLE[r.verdict.value]
            table.add_row(escape(r.source), escape(r.quantity), escape(r.paper), escape(r.ours),
                          escape(r.criterion.text), f"[{style}]{escape(r.verdict_text)}[/{style}]")
        console.print(table)
    console.print(f"{headline(sections)}; report: {escape(str(path))}")
    if counts(sections)[Verdict.FAILS]:
        raise typer.Exit(code=EXIT_FAILED)


@app.command("run")
def run_cmd(
    base_kind: RunBase | None = typer.Option(None, "--base", help="The base: sim (the simulated base, "
                                             "in-process: the omni wheels or the config's castor drives, the "
                                             "config's [cart] docked), loopback (it in a second process, over UDP on 127.0.0.1) "
                                             "or canopen-sim (simulated CiA 402 drives moving it, over a CAN bus "
                                             "inside this process, in lockstep with them; docs/hardware.md)."),
    sim: bool = typer.Option(False, "--sim", help="Same as --base sim."),
    loopback: bool = typer.Option(False, "--loopback", help="Same as --base loopback."),
    scenario: str = typer.Option("walk", help="World: idle, walk or felt (see ropod.runtime.scenarios)."),
    duration: float = typer.Option(10.0, callback=POSITIVE,
                                   help="Run time [s] (real time; with --base canopen-sim the lockstep clock's)."),
    config_path: Path | None = typer.Option(None, "--config", callback=config_file, help="TOML or YAML controller config."),
    noise_counts: float = typer.Option(0.0, callback=NONNEGATIVE, help="Encoder noise, standard deviation in counts."),
    unevenness: str = typer.Option("1,1,1", help="Friction factor per wheel, e.g. 1.3,1,1."),
    wheel_model: bool = typer.Option(False, "--wheel-model",
                                     help="Nominal friction per wheel, identified on the base (docs/theory.md)."),
    drop: float = typer.Option(0.0, callback=bounded(0.0, 1.0, hi_open=True), help="Loopback only: fraction of sample replies the server drops."),
    drive_timeout: float | None = typer.Option(None, callback=POSITIVE,
                                               help="Longest gap [s] without a fresh sample, a good read or an "
                                               "on-time period before the safe state (like a drive's watchdog; "
                                               "default: the config's runtime.drive_timeout, else 0.02 s)."),
    realtime: bool | None = typer.Option(None, "--realtime/--no-realtime",
                                         help="Pin the loop (and the loopback server) to a CPU at SCHED_FIFO "
                                              "where the system permits it (default: the config's "
                                              "runtime.realtime, else on)."),
    live: bool = typer.Option(True, "--live/--no-live", help="Live terminal view (speed, push, aid, faults)."),
    mcap_path: Path | None = typer.Option(None, "--mcap", callback=output_file(), help="Write the run as MCAP (needs ropod[log])."),
    plot: Path | None = typer.Option(None, callback=output_file(".png"), help="Write a PNG of speed, true and estimated push, assistance (x)."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """The fixed-rate runtime (1 kHz) on a simulated base: jitter, deadlines, faults, felt dynamics.

    A real robot runs the same ropod.runtime.runner.Runner on its own
    implementation of ropod.interface.WheelBase (docs/runtime.md).
    """
    from .control.controller import CompliantController
    from .kinematics import CastorGeometry
    from .runtime.figures import felt_of_run, truth_summary
    from .runtime.runner import Runner, RunnerConfig
    from .runtime.scenarios import factory, world

    chosen = {b for b, given in ((base_kind, base_kind is not None), (RunBase.sim, sim),
                                 (RunBase.loopback, loopback)) if given}
    if len(chosen) != 1:
        _fail(ParameterError(field="--base", value=" and ".join(sorted(b.value for b in chosen)) or "none",
                             rule="choose one base: --base sim|loopback|canopen-sim (--sim or --loopback "
                                  "for the first two)"))
    kind = chosen.pop()
    loopback = kind is RunBase.loopback
    if kind is RunBase.canopen_sim:
        try:
            import can  # noqa: F401
            import canopen  # noqa: F401
        except ImportError as err:
            _fail(ParameterError(field="--base", value=kind.value,
                                 rule=f"needs the hardware extra: pip install 'ropod[hardware]' ({err})"))
    if drop and not loopback:
        _fail(ParameterError(f"drop = {drop!r}: only the loopback base drops samples"))
    if scenario == "felt" and duration < (least := felt_walk_least_duration()):
        _fail(ParameterError(field="--duration", value=duration,
                             rule=f"must be >= {least:g} s with --scenario felt (one full cycle of the walk to fit)"))
    try:
        if config_path:
            setup = _load(config_path)
            config, runner_config = setup.controller, setup.runner
        else:
            config, runner_config = ControllerConfig(), RunnerConfig()
        try:
            factors = tuple(float(u) for u in unevenness.split(","))
        except ValueError:
            raise ParameterError(f"unevenness = {unevenness!r}: must be three numbers, e.g. 1.3,1,1") from None
        kwargs = {"noise_counts": noise_counts, "dt": config.dt, "unevenness": factors}
        if isinstance(config.geometry, CastorGeometry):  # the config's castor drives: the world has them
            if factors != (1.0, 1.0, 1.0) or wheel_model:
                raise ParameterError(field="--unevenness" if factors != (1.0, 1.0, 1.0) else "--wheel-model",
                                     value=unevenness if factors != (1.0, 1.0, 1.0) else True,
                                     rule="is the omni base's (the config's [castor] drives take their "
                                          "friction per wheel from [wheel_nominal])")
            kwargs = {"noise_counts": noise_counts, "dt": config.dt, "castor": config.geometry}
        cart = setup.cart if config_path else None
        if cart is not None:  # the file's cart docked on the simulated base (the contact plant)
            if wheel_model or scenario == "felt":
                raise ParameterError(field="--wheel-model" if wheel_model else "--scenario", value=True if
                                     wheel_model else scenario, rule="is the base's alone, not with the config's "
                                     "[cart] docked (ropod simulate --cart measures the pair)")
            kwargs["cart"] = cart
        make = factory(scenario, duration, **kwargs)
        probe = world(scenario, duration, **kwargs)
        if wheel_model:  # identified through the drive protocol, as on a robot
            from .identify.wheels import identify_wheels_on
            from .sim.wheel_base import SimulatedWheelBase
            with status_console.status("identifying each wheel's friction (Section VII per wheel)"):
                wheels = identify_wheels_on(SimulatedWheelBase(probe.params, dt=config.dt))
            config = dataclasses.replace(config, wheel_nominal=wheels.nominal())
        probe.read()
        probe.write(np.zeros(probe.geometry.n_wheels))  # compile/load the plant's kernels now
        given = {"drive_timeout": drive_timeout, "realtime": realtime}  # the command line wins over the file
        runner_config = dataclasses.replace(runner_config, **{k: v for k, v in given.items() if v is not None})
    except ParameterError as err:
        _fail(err)
    controller = CompliantController(config)
    if mcap_path:
        try:
            from .log import _require_mcap
            _require_mcap()
        except ImportError as err:
            _fail(err)
    log = {"log_path": mcap_path, "log_metadata": {"source": "ropod run", "scenario": scenario}}
    latest: dict = {}

    def on_period(k, rec):
        latest["k"], latest["rec"] = k, rec

    def view():
        return _live_table(latest, duration, config.dt)

    def go(base, clock=None):
        try:
            runner = Runner(base, controller, runner_config, clock=clock)
        except ParameterError as err:
            _fail(err)
        if not live or as_json:
            return runner.run(duration, **log)
        from rich.live import Live
        with Live(get_renderable=view, console=console, refresh_per_second=4, transient=False):
            return runner.run(duration, on_period=on_period, **log)

    link = {}
    if loopback:
        from .runtime.loopback import LoopbackBase
        with LoopbackBase(make, drop=drop, realtime=realtime) as base:
            result = go(base)
            link["server_realtime"] = base.server_realtime
            link["client_dropped"] = base.dropped
            try:
                link.update({f"server_{k}": v for k, v in base.server_counters().items()})
            except OSError:  # the server is gone (that is what the run's fault says)
                link["server_counters"] = "not available: the server did not answer"
    elif kind is RunBase.canopen_sim:
        from .hardware.canopen_sim import LOCKSTEP, SimulatedCanopenBase, lockstep_config
        from .runtime.runner import VirtualClock
        with SimulatedCanopenBase(make(), config=lockstep_config(config.dt, runner_config.drive_timeout)) as base:
            result = go(base, VirtualClock())
            base.settle()
            link.update({"clock": LOCKSTEP, **base.traffic_summary()})
    else:
        result = go(make())
    summary = {"base": kind.value, "scenario": scenario,
               "unevenness": list(factors), "wheel_model": wheel_model, **result.summary(), **link}
    if kwargs.get("cart") is not None:
        summary["cart_docked_kg"] = kwargs["cart"].mass
    q = result.record
    summary.update(truth_summary(q))  # a simulated base: where it went
    if scenario == "felt" and result.first_fault:
        summary["felt"] = "not fitted: the run ended in the safe state"
    elif scenario == "felt":
        if isinstance(config.geometry, CastorGeometry):  # castors along x: every wheel rolls; its friction per wheel
            run = felt_of_run(q, probe.plant.base.along_castors(), config.nominal_axes.x, config.desired.x)
        else:
            run = felt_of_run(q, probe.params.equivalent_decoupled().x, config.nominal.x, config.desired.x)
        summary.update({"felt_mass_x_kg": run.felt.mass, "felt_damping_x_N_s_per_m": run.felt.damping,
                        "felt_coulomb_x_N": run.felt.coulomb, "expected_mass_x_kg": run.expected.mass})
    if mcap_path:
        summary["mcap"] = str(mcap_path)
    if plot:
        from .report.timeseries import response_figure
        response_figure(q.to_response(), "x", title=f"ropod run --base {kind.value}: {scenario}").savefig(
            plot, dpi=120)
        summary["plot"] = str(plot)
    _print_summary(summary, f"run --base {kind.value}: {scenario}, {duration:g} s", as_json)
    if result.first_fault:
        raise typer.Exit(code=EXIT_FAILED)


log_app = typer.Typer(no_args_is_help=True, help="MCAP logs of runs: read them, even when cut by a crash.")
app.add_typer(log_app, name="log")


@log_app.command("info")
def log_info_cmd(
    path: Path = typer.Argument(..., help="The MCAP file (closed properly, or cut by a crash or power loss)."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """What a log holds: whether it is complete or where it was cut, messages per topic, faults."""
    from .control.faults import FAULT_REASONS
    from .log import read

    try:
        contents = read(path)
    except (OSError, ValueError, ImportError) as err:
        _fail(err)
    summary = {"file": str(path), "size_bytes": contents.size, "complete": contents.complete,
               "cut_at_byte": contents.cut_at}
    for topic, msgs in contents.messages.items():
        summary[f"{topic} messages"] = len(msgs)
        if msgs:
            summary[f"{topic} span_s"] = f"{msgs[0][0] * 1e-9:.3f} .. {msgs[-1][0] * 1e-9:.3f}"
    first = contents.first_fault()
    summary["first_fault"] = (f"{FAULT_REASONS.get(first[1], first[1])} at {first[0] * 1e-9:.3f} s"
                              if first else "none")
    summary["source"] = contents.metadata.get("ropod", {}).get("source", "")
    _print_summary(summary, f"log {path.name}", as_json)


def _readable_config(ctx, param, value: Path | None) -> Path | None:
    """A config file that exists and reads as UTF-8 text (its fields are checked by the command)."""
    if value is not None:
        from .config import read_config_text
        read_config_text(value, field=_name(param))
    return value


@app.command("ros2", context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def ros2_cmd(
    ctx: typer.Context,
    config_path: Path | None = typer.Option(None, "--config", callback=_readable_config,
                                            help="ROS 2 parameter file (/**: ros__parameters:) or a TOML/YAML "
                                                 "config; parameters given after --ros-args win over it."),
    base: str = typer.Option("sim", help="sim: the simulated omni-wheel base in the runtime process; "
                                         "loopback: that base in a second process, over UDP on 127.0.0.1."),
) -> None:
    """The compliant base as a ROS 2 lifecycle node (needs ropod[ros]; docs/ros2.md).

    Starts unconfigured: configure, activate, deactivate, cleanup and shutdown through
    the lifecycle services (ros2 lifecycle set /ropod configure). Arguments after
    --ros-args go to ROS (remapping, -p name:=value, --params-file). SIGINT or SIGTERM:
    the safe state first (zero wheel forces, drives disabled), then the node ends.
    """
    try:
        from .ros2.node import main
    except ImportError as err:
        _fail(ParameterError(field="ros2", value=str(err),
                             rule="needs ROS 2's Python packages: pip install 'ropod[ros]'"))
    try:
        code = main(config_path, base, list(ctx.args))
    except ParameterError as err:
        _fail(err)
    raise typer.Exit(code=code)


def _live_table(latest: dict, duration: float, dt: float) -> Table:
    """The live view: the newest period of the run (speed, push, aid, faults, timing)."""
    from .control.faults import FAULT_REASONS
    from .runtime.figures import period_counts

    table = Table(title="ropod run")
    table.add_column("signal")
    for axis in AXES:
        table.add_column(axis, justify="right")
    rec = latest.get("rec")
    if rec is None:
        table.add_row("starting", "", "", "")
        return table
    k = latest["k"] - 1
    table.add_row("time (s)", f"{(k + 1) * dt:.2f} / {duration:g}", "", "")
    table.add_row("speed (m/s, rad/s)", *(f"{v:+.3f}" for v in rec.velocity[k]))
    table.add_row("estimated push (N, N m)", *(f"{v:+.1f}" for v in rec.f_ext_hat[k]))
    table.add_row("assistance (N, N m)", *(f"{v:+.1f}" for v in rec.force[k]))
    table.add_row("aid factor", *(f"{v:.2f}" for v in rec.aid_factor[k]))
    table.add_row("missed / repeated / lost", *(str(c) for c in period_counts(rec, k + 1)))
    code = int(rec.fault[k])
    table.add_row("fault", f"[red]{FAULT_REASONS[code]}[/red]" if code else "[green]ok[/green]", "", "")
    return table


if __name__ == "__main__":  # pragma: no cover
    app()

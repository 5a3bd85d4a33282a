"""Command line: thin wrappers that parse, call the library, and print (rich or --json)."""

from __future__ import annotations

import csv
import json
from enum import Enum
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Table

from .analysis.felt import expected_bounds, expected_felt, measure_felt, runs_per_axis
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
from .plant.sensors import DEFAULT_RESOLUTION, Encoders
from .sim import operator as op
from .sim.closed_loop import Response, simulate

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Force-sensorless compliant control for holonomic robots (ROPOD thesis).")
console = Console()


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


class Law(str, Enum):
    impedance = "impedance"
    admittance = "admittance"
    force_feedback = "force-feedback"
    rejection = "rejection"
    off = "off"


def _progress() -> Progress:
    return Progress(TextColumn("[progress.description]{task.description}"), BarColumn(),
                    MofNCompleteColumn(), TimeElapsedColumn(), console=console, transient=True)


def _fail(err: Exception) -> None:
    console.print(f"[red]error:[/red] {err}")
    raise typer.Exit(code=2)


def _print_summary(summary: dict, title: str, as_json: bool) -> None:
    """A flat summary as JSON, or as a two-column rich table."""
    if as_json:
        print(json.dumps(summary, indent=2))
        return
    table = Table(title=title)
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for k, v in summary.items():
        table.add_row(k, f"{v:.6g}" if isinstance(v, float) else str(v))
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


def _summary(r: Response, axis: str) -> dict:
    i = AXES.index(axis)
    unit = {"x": ("m", "N"), "y": ("m", "N"), "phi": ("rad", "N_m")}[axis]
    pushing = np.abs(r.push[:, i]) > 0
    est_err = (float(np.sqrt(np.mean((r.f_ext_hat[pushing, i] - r.push[pushing, i]) ** 2)))
               if pushing.any() else 0.0)
    return {
        "axis": axis,
        "duration_s": float(r.timepts[-1] + (r.timepts[1] - r.timepts[0])),
        f"travel_{unit[0]}": float(r.position[-1, i]),
        f"peak_speed_{unit[0]}_per_s": float(np.abs(r.velocity[:, i]).max()),
        f"final_speed_{unit[0]}_per_s": float(r.velocity[-1, i]),
        f"peak_push_{unit[1]}": float(np.abs(r.push[:, i]).max()),
        f"peak_assist_{unit[1]}": float(np.abs(r.force[:, i]).max()),
        f"push_estimate_rms_error_{unit[1]}": est_err,
        "fault": r.reason,
    }


@app.command("simulate")
def simulate_cmd(
    scenario: Scenario = typer.Option(Scenario.step, help="Push: step, ramp, sine, walk (hand holding a speed) or none."),
    axis: Axis = typer.Option(Axis.x, help="Axis pushed."),
    amplitude: float = typer.Option(40.0, help="Push in N (N m on phi); for walk: target speed in m/s (rad/s)."),
    start: float = typer.Option(0.5, help="Push start [s]."),
    length: float = typer.Option(2.0, help="Push length [s] (walk: time held at speed)."),
    frequency: float = typer.Option(0.5, help="Sine frequency [Hz]."),
    duration: float = typer.Option(10.0, help="Simulated time [s]."),
    law: Law = typer.Option(Law.impedance, "--controller", "--law", help="Compliant law."),
    force_gain: float = typer.Option(1.0, help="K of force feedback."),
    desired_mass: float | None = typer.Option(None, help="Felt mass on the pushed axis [kg or kg m^2] (Table IV)."),
    desired_damping: float | None = typer.Option(None, help="Felt damping [N s/m or N m s/rad] (Table IV)."),
    desired_coulomb: float | None = typer.Option(None, help="Felt Coulomb friction [N or N m] (Table IV)."),
    observer_hz: float = typer.Option(1.0, help="Observer filter Q bandwidth [Hz]."),
    observer_order: int = typer.Option(1, help="Observer filter Q order."),
    noise_counts: float = typer.Option(0.5, help="Encoder noise, standard deviation in counts."),
    seed: int = typer.Option(0, help="Seed of the encoder noise."),
    plot: Path | None = typer.Option(None, help="Write a PNG of the time series here."),
    csv_path: Path | None = typer.Option(None, "--csv", help="Write the time series as CSV here."),
    mcap_path: Path | None = typer.Option(None, "--mcap", help="Write the run as MCAP (ROS 2 schemas; needs ropod[log])."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Simulate the robot (Table I) pushed by a person, with the compliant controller."""
    a = axis.value
    try:
        d = TABLE_IV.axis(a)
        desired = TABLE_IV.replace_axis(a, AxisParams(
            d.mass if desired_mass is None else desired_mass,
            d.damping if desired_damping is None else desired_damping,
            d.coulomb if desired_coulomb is None else desired_coulomb))
        config = ControllerConfig(nominal=TABLE_III, desired=desired, law=law.value,
                                  observer=ObserverParams(observer_hz, observer_order),
                                  force_gain=force_gain)
        encoders = Encoders(noise_std=tuple(noise_counts * np.array(DEFAULT_RESOLUTION)), seed=seed)
        operator = _operator(scenario, a, amplitude, start, length, frequency)
        r = simulate(TABLE_I.value, operator, duration, config, encoders=encoders)
    except ParameterError as err:
        _fail(err)
    summary = _summary(r, a)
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
        from .report.timeseries import response_figure
        response_figure(r, a, title=f"{scenario.value} on {a}").savefig(plot, dpi=120)
        summary["plot"] = str(plot)
    _print_summary(summary, f"simulate: {scenario.value} on {a}", as_json)


@app.command("measure-compliance")
def measure_compliance_cmd(
    axis: Axis = typer.Option(Axis.x, help="Axis measured."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
) -> None:
    """Measure the felt damping, Coulomb friction and mass (Section VIII protocol)."""
    from .report.reproduce import ENCODERS

    a = axis.value
    config = ControllerConfig().without_safety()  # Section VIII ran without the safety features
    with _progress() as progress:
        task = progress.add_task(f"measuring felt dynamics on {a}", total=runs_per_axis(a))
        felt = measure_felt(TABLE_I.value, config, a, encoders=ENCODERS,
                            progress=lambda: progress.advance(task))
    expected = expected_felt(TABLE_I.value.axis(a), config.nominal.axis(a), config.desired.axis(a))
    lo, hi = expected_bounds(TABLE_I, a, config.nominal.axis(a), config.desired.axis(a))
    rows = {}
    for name in ("mass", "damping", "coulomb"):
        est = getattr(felt, name)
        low, high = getattr(lo, name), getattr(hi, name)
        exp = getattr(expected, name)
        ok = (abs(est.value - exp) <= 0.05 * exp) if name == "mass" else (low <= est.value <= high)
        rows[name] = {"measured": est.value, "ci95_lower": est.lower, "ci95_upper": est.upper,
                      "expected_eq28": exp, "bound_lower": low, "bound_upper": high, "passed": bool(ok)}
    units = {"mass": "kg" if a != "phi" else "kg_m2", "damping": "N_s_per_m" if a != "phi" else "N_m_s_per_rad",
             "coulomb": "N" if a != "phi" else "N_m"}
    result = {"axis": a, "units": units, **rows,
              "points": {"speed": felt.speeds.tolist(), "push": felt.forces.tolist(),
                         "accel": felt.accels.tolist(), "inertial_push": felt.accel_forces.tolist()}}
    if as_json:
        print(json.dumps(result, indent=2))
    else:
        table = Table(title=f"felt dynamics, {a} axis (Table I real, Table III nominal, Table IV desired)")
        for col in ("quantity", "measured", "95 % CI", "eq. (28)", "Table I bounds", "check"):
            table.add_column(col)
        for name, row in rows.items():
            table.add_row(escape(f"{name} [{units[name]}]"), f"{row['measured']:.5g}",
                          f"{row['ci95_lower']:.5g} .. {row['ci95_upper']:.5g}",
                          f"{row['expected_eq28']:.5g}",
                          f"{row['bound_lower']:.5g} .. {row['bound_upper']:.5g}",
                          "PASS" if row["passed"] else "FAIL")
        console.print(table)
    if not all(r["passed"] for r in rows.values()):
        raise typer.Exit(code=1)


@app.command("check")
def check_cmd(
    config_path: Path | None = typer.Argument(None, metavar="[CONFIG]",
                                              help="TOML or YAML controller config (default: thesis presets)."),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
) -> None:
    """Design check: stability/passivity criteria with margins, closed-loop poles, margins.

    Exits 1 when a criterion fails, 2 when the config itself is invalid.
    """
    from .analysis.criteria import check
    from .config import load_config

    try:
        config, real = load_config(config_path) if config_path else (ControllerConfig(), TABLE_I.value)
        if config.law not in ("impedance", "admittance", "force-feedback"):
            raise ParameterError(f"law = {config.law!r}: check needs impedance, admittance or force-feedback")
        reports = check(config, real)
    except ParameterError as err:
        _fail(err)
    failed = [c for r in reports for c in r.criteria if not c.passed]
    if as_json:
        print(json.dumps({
            "law": config.law, "real_given": real is not None, "passed": not failed,
            "axes": [{"axis": r.axis, "criteria": [c.as_dict() for c in r.criteria],
                      "poles_rad_per_s": [[p.real, p.imag] for p in r.poles],
                      "max_abs_pole_discrete": float(np.abs(r.poles_discrete).max()),
                      "position_loop": r.position_loop_margins} for r in reports]}, indent=2))
    else:
        for r in reports:
            table = Table(title=f"{config.law}, {r.axis} axis" + ("" if real is not None else
                                                                  " (real unknown: real = nominal)"))
            for col in ("criterion", "rule", "margin", "check"):
                table.add_column(col)
            for c in r.criteria:
                table.add_row(escape(c.name), escape(c.rule), f"{c.margin:.4g}",
                              "[green]PASS[/green]" if c.passed else "[red]FAIL[/red]")
            console.print(table)
            slow = sorted(r.poles, key=lambda p: -p.real)[:4]
            console.print(escape("  slowest poles [rad/s]: ") + ", ".join(f"{p:.4g}" for p in slow))
            if r.position_loop_margins:
                m = r.position_loop_margins
                console.print(f"  position loop: crossover {m['crossover_hz']:.3g} Hz, "
                              f"phase margin {m['phase_margin_deg']:.3g} deg, gain margin {m['gain_margin']:.3g}")
        for c in failed:
            console.print(f"[red]FAIL[/red] {c.axis}: {escape(c.name)} ({escape(c.rule)}), margin {c.margin:.4g}")
    if failed:
        raise typer.Exit(code=1)


@app.command("identify")
def identify_cmd(
    load_mass: float = typer.Option(0.0, "--load-mass", help="Load carried by the simulated robot [kg]."),
    noise_counts: float = typer.Option(0.5, help="Encoder noise, standard deviation in counts."),
    seed: int = typer.Option(0, help="Seed of the encoder noise."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
) -> None:
    """Quick mass procedure (Section VII) on a simulated TURTLE carrying a load: nominal parameters."""
    from .identify.procedures import IdentificationError, identify_nominal
    from .report.identification import FRICTION
    from .sim.base import LoadModel, SimulatedBase, loaded

    try:
        load = LoadModel(mass=load_mass)
        encoders = Encoders(noise_std=tuple(noise_counts * np.array(DEFAULT_RESOLUTION)), seed=seed)
        base = SimulatedBase(TABLE_I.value, FRICTION, load, encoders)
        with _progress() as progress:
            task = progress.add_task(f"identifying ({load_mass:g} kg load)", total=None)
            result = identify_nominal(base, progress=lambda: progress.advance(task))
    except (ParameterError, IdentificationError) as err:
        _fail(err)
    real, _ = loaded(TABLE_I.value, FRICTION, load)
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
                  "bounds (Table I, Section VII-A); config validated by ControllerConfig")


@app.command("reproduce")
def reproduce_cmd(
    out: Path = typer.Option(Path("reproduce"), help="Directory for report.md and the figures."),
) -> None:
    """Regenerate the thesis's reproduced tables and figures and a paper-versus-ours report."""
    from .report.reproduce import planned_runs, reproduce

    with _progress() as progress:
        task = progress.add_task("reproducing", total=planned_runs())
        path, sections = reproduce(out, progress=lambda: progress.advance(task))
    failed = 0
    for s in sections:
        table = Table(title=s.title)
        for col in ("source", "quantity", "paper", "ours", "check"):
            table.add_column(col)
        for c in s.checks:
            failed += not c.passed
            table.add_row(escape(c.source), escape(c.quantity), escape(c.paper), escape(c.ours),
                          "[green]PASS[/green]" if c.passed else "[red]FAIL[/red]")
        console.print(table)
    console.print(f"report: {path}")
    if failed:
        raise typer.Exit(code=1)


@app.command("run")
def run_cmd(
    sim: bool = typer.Option(False, "--sim", help="Run on the in-process simulated omni-wheel base."),
    loopback: bool = typer.Option(False, "--loopback",
                                  help="Run on the simulated base in a second process, over UDP on 127.0.0.1."),
    scenario: str = typer.Option("walk", help="World: idle, walk or felt (see ropod.runtime.scenarios)."),
    duration: float = typer.Option(10.0, help="Run time [s] (real time)."),
    config_path: Path | None = typer.Option(None, "--config", help="TOML or YAML controller config."),
    noise_counts: float = typer.Option(0.0, help="Encoder noise, standard deviation in counts."),
    unevenness: str = typer.Option("1,1,1", help="Friction factor per wheel, e.g. 1.3,1,1 (issue 6)."),
    wheel_model: bool = typer.Option(False, "--wheel-model",
                                     help="Nominal friction per wheel, identified on the base (issue 6)."),
    drop: float = typer.Option(0.0, help="Loopback only: fraction of sample replies the server drops."),
    drive_timeout: float = typer.Option(0.02, help="Longest gap [s] without a fresh sample, a good read or an "
                                        "on-time period before the safe state (like a drive's watchdog)."),
    realtime: bool = typer.Option(True, "--realtime/--no-realtime",
                                  help="Pin the loop (and the loopback server) to a CPU at SCHED_FIFO where "
                                       "the system permits it."),
    live: bool = typer.Option(True, "--live/--no-live", help="Live terminal view (speed, push, aid, faults)."),
    mcap_path: Path | None = typer.Option(None, "--mcap", help="Write the run as MCAP (needs ropod[log])."),
    plot: Path | None = typer.Option(None, help="Write a PNG of speed, true and estimated push, assistance (x)."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """The fixed-rate runtime (1 kHz) on a simulated base: jitter, deadlines, faults, felt dynamics.

    A real robot runs the same ropod.runtime.runner.Runner on its own
    implementation of ropod.interface.WheelBase (docs/runtime.md).
    """
    from .analysis.felt import fit_felt_run
    from .control.controller import CompliantController
    from .runtime.runner import F_REPEATED, Runner, RunnerConfig
    from .runtime.scenarios import factory, world

    if sim == loopback:
        _fail(ParameterError("choose one base: --sim or --loopback"))
    try:
        if config_path:
            from .config import load_config
            config, _ = load_config(config_path)
        else:
            config = ControllerConfig()
        try:
            factors = tuple(float(u) for u in unevenness.split(","))
        except ValueError:
            raise ParameterError(f"unevenness = {unevenness!r}: must be three numbers, e.g. 1.3,1,1") from None
        kwargs = {"noise_counts": noise_counts, "dt": config.dt, "unevenness": factors}
        make = factory(scenario, duration, **kwargs)
        probe = world(scenario, duration, **kwargs)
        if wheel_model:  # identified through the drive protocol, as on a robot
            import dataclasses

            from .identify.wheels import identify_wheels_on
            from .sim.wheel_base import SimulatedWheelBase
            with console.status("identifying each wheel's friction (Section VII per wheel)"):
                wheels = identify_wheels_on(SimulatedWheelBase(probe.params, dt=config.dt))
            config = dataclasses.replace(config, wheel_nominal=wheels.nominal())
        probe.read()
        probe.write(np.zeros(probe.geometry.n_wheels))  # compile/load the plant's kernels now
        if drop and not loopback:
            raise ParameterError(f"drop = {drop!r}: only the loopback base drops samples")
        runner_config = RunnerConfig(drive_timeout=drive_timeout, realtime=realtime)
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

    def go(base):
        try:
            runner = Runner(base, controller, runner_config)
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
    else:
        result = go(make())
    summary = {"base": "loopback" if loopback else "sim", "scenario": scenario,
               "unevenness": list(factors), "wheel_model": wheel_model, **result.summary(), **link}
    q = result.record
    if np.isfinite(q.truth_world_pose).any():  # a simulated base: where it went
        pose = q.truth_world_pose[np.isfinite(q.truth_world_pose[:, 0])]
        summary.update({"true_final_x_m": float(pose[-1, 0]), "true_final_y_m": float(pose[-1, 1]),
                        "true_final_yaw_rad": float(pose[-1, 2]),
                        "true_max_yaw_rate_rad_per_s": float(np.nanmax(np.abs(q.truth_velocity[:, 2])))})
    if scenario == "felt" and result.first_fault:
        summary["felt"] = "not fitted: the run ended in the safe state"
    elif scenario == "felt":
        fresh = np.isfinite(q.t_hw) & ((q.flags & F_REPEATED) == 0)  # one row per hardware sample
        felt = fit_felt_run(q.t_hw[fresh], q.truth_velocity[fresh], q.truth_push[fresh], "x")
        summary.update({"felt_mass_x_kg": felt.mass, "felt_damping_x_N_s_per_m": felt.damping,
                        "felt_coulomb_x_N": felt.coulomb})
        real_x = probe.params.equivalent_decoupled().x
        summary["expected_mass_x_kg"] = expected_felt(real_x, config.nominal.x, config.desired.x).mass
    if mcap_path:
        summary["mcap"] = str(mcap_path)
    if plot:
        from .report.timeseries import response_figure
        response_figure(q.to_response(), "x", title=f"ropod run --{summary['base']}: {scenario}").savefig(
            plot, dpi=120)
        summary["plot"] = str(plot)
    _print_summary(summary, f"run --{summary['base']}: {scenario}, {duration:g} s", as_json)
    if result.first_fault:
        raise typer.Exit(code=1)


log_app = typer.Typer(no_args_is_help=True, help="MCAP logs of runs: read them, even when cut by a crash.")
app.add_typer(log_app, name="log")


@log_app.command("info")
def log_info_cmd(
    path: Path = typer.Argument(..., help="The MCAP file (closed properly, or cut by a crash or power loss)."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """What a log holds: whether it is complete or where it was cut, messages per topic, faults."""
    from .control.controller import FAULT_REASONS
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
    faults = [(t, code) for t, code in contents.fault_codes() if code]
    summary["first_fault"] = (f"{FAULT_REASONS.get(faults[0][1], faults[0][1])} at {faults[0][0] * 1e-9:.3f} s"
                              if faults else "none")
    summary["source"] = contents.metadata.get("ropod", {}).get("source", "")
    _print_summary(summary, f"log {path.name}", as_json)


def _live_table(latest: dict, duration: float, dt: float) -> Table:
    """The live view: the newest period of the run (speed, push, aid, faults, timing)."""
    from .control.controller import FAULT_REASONS
    from .runtime.runner import F_MISSED, F_READ_FAILED, F_REPEATED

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
    flags = rec.flags[:k + 1]
    table.add_row("missed / repeated / lost", str(int(np.count_nonzero(flags & F_MISSED))),
                  str(int(np.count_nonzero(flags & F_REPEATED))),
                  str(int(np.count_nonzero(flags & F_READ_FAILED))))
    code = int(rec.fault[k])
    table.add_row("fault", f"[red]{FAULT_REASONS[code]}[/red]" if code else "[green]ok[/green]", "", "")
    return table


if __name__ == "__main__":  # pragma: no cover
    app()

"""Quiet at rest and in motion, per law: what the encoders' counts make the motors do.

    python benchmarks/quiet.py            # every figure, about a minute on 2 cores
    python benchmarks/quiet.py --json out.json

Per law (impedance, admittance, force feedback), the thesis's gains (Tables
III, IV, the position controller of Section IV-D), default encoders (8192
counts per wheel turn, ``ropod.plant.sensors.DEFAULT_RESOLUTION``) on the
decoupled base of Table I:

* rest: no push, 10 s; RMS of the commanded body force x, y (N) and torque
  (N m) over the last 8 s, with ideal counts and with half a count of
  position noise (the ``ropod simulate`` default), the latter also without the
  default config's 4-count encoder play (``ControllerConfig.encoder_play=0``);
* walk: a hand walks the base at 0.8 m/s along x (``sim.operator.walk``);
  RMS of the commanded x force's content above 20 Hz (FFT of the 6 s hold,
  bins above 20 Hz) (N);
* admittance only: phase margin (deg) and crossover (Hz) of the position
  loop on the real loop: the plant (Table I, zero-order hold), the observer
  with its feedback loop and its one-period delay of F_in, the velocity
  low-pass, the reference model and the lead-lag, each a python-control
  block at 1 kHz, the loop broken at the lead-lag's output (:func:`position_loop_margin`);
* felt mass, damping and Coulomb friction of x by the Section VIII protocol
  (``ropod.analysis.felt.measure_felt``, safety features off as in Section VIII);
  it and the crossovers against the figures before one safety layer served
  every law (within 2 % and 10 %).

A figure is compared with its target (``<=`` / ``>=``) and printed beside it;
the exit code is 0 unless the script crashes.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import control as ct
import numpy as np

from ropod.analysis.felt import measure_felt
from ropod.control import ControllerConfig
from ropod.observer import filter_pole
from ropod.params import TABLE_I
from ropod.plant.sensors import DEFAULT_RESOLUTION, Encoders
from ropod.sim import operator as op
from ropod.sim.closed_loop import simulate

LAWS = ("impedance", "admittance", "force-feedback")
REST_DURATION, REST_SKIP = 10.0, 2.0
WALK_SPEED, WALK_ACCEL, WALK_HOLD, WALK_START = 0.8, 0.5, 6.0, 0.5
HIGH_HZ = 20.0
TARGET_REST = (1.0, 1.0, 0.1)  # N, N, N m
TARGET_HIGH = {"admittance": 10.0, "impedance": 3.0}  # N RMS above 20 Hz
TARGET_PM = 45.0  # deg
TARGET_CROSSOVER, TARGET_FELT = 0.10, 0.02  # fractions of the figures before
# Before: the tree before one safety layer served every law (git c05eedd^), measured there
# with this script's position_loop_margin and with measure_felt as it is now (the Hann-weighted
# window, patched into that tree; benchmarks/README.md gives the commands)
BEFORE_CROSSOVER_HZ = {"x": 16.17109, "y": 16.17111, "phi": 16.34027}  # admittance position loop
BEFORE_FELT_X = {"impedance": (21.6083, 1.9725, 5.5645), "admittance": (21.9501, 1.9727, 5.5631),
                 "force-feedback": (20.0580, 1.1622, 13.7173)}  # kg, N s/m, N
def rest_rms(law: str, noise_counts: float, play: bool = True) -> np.ndarray:
    """RMS (x, y, phi) of the commanded wrench of the untouched base (N, N, N m); ``play``: the
    default config's encoder play, else none (``ControllerConfig.encoder_play=0``)."""
    enc = Encoders(noise_std=tuple(noise_counts * np.array(DEFAULT_RESOLUTION)), seed=1)
    config = ControllerConfig(law=law) if play else ControllerConfig(law=law, encoder_play=0.0)
    r = simulate(TABLE_I.value, op.Operator(), REST_DURATION, config, encoders=enc)
    f = r.force[r.timepts >= REST_SKIP]
    return np.sqrt(np.mean(f ** 2, axis=0))


def high_rms(signal: np.ndarray, dt: float, cutoff_hz: float = HIGH_HZ) -> float:
    """RMS of the content of ``signal`` above ``cutoff_hz`` (Parseval over the FFT's bins)."""
    spectrum = np.fft.rfft(signal - np.mean(signal))
    freqs = np.fft.rfftfreq(signal.size, dt)
    power = np.abs(spectrum) ** 2
    power[1:-1 if signal.size % 2 == 0 else None] *= 2.0  # one-sided: the mirrored bins
    return float(math.sqrt(np.sum(power[freqs > cutoff_hz]) / signal.size ** 2))


def walk_high_rms(law: str, noise_counts: float = 0.0) -> float:
    """Content above 20 Hz of the commanded x force while a hand holds 0.8 m/s (N RMS)."""
    enc = Encoders(noise_std=tuple(noise_counts * np.array(DEFAULT_RESOLUTION)), seed=1)
    t_acc = WALK_SPEED / WALK_ACCEL
    operator = op.walk("x", WALK_SPEED, WALK_ACCEL, WALK_HOLD, WALK_START)
    r = simulate(TABLE_I.value, operator, WALK_START + 2 * t_acc + WALK_HOLD + 1.0,
                 ControllerConfig(law=law), encoders=enc)
    hold = (r.timepts >= WALK_START + t_acc + 1.0) & (r.timepts < WALK_START + t_acc + WALK_HOLD)
    return high_rms(r.force[hold, 0], r.timepts[1] - r.timepts[0])


def position_loop_blocks(config: ControllerConfig, axis: int = 0) -> dict[str, ct.TransferFunction]:
    """The discrete blocks of one axis' admittance loop at the controller's dt, python-control.

    Written from the kernel's equations (control/controller.py, observer.py, admittance.py),
    not from ropod.analysis.loops, so that the figure does not move with that module.
    """
    T = config.dt
    name = ("x", "y", "phi")[axis]
    real = TABLE_I.value.axis(name)
    nominal, desired = config.nominal.axis(name), config.desired.axis(name)
    z = ct.tf([1.0, 0.0], [1.0], T)
    a = filter_pole(config.observer, T)
    q = ((1 - a) * z / (z - a)) ** config.observer.order
    a_v = math.exp(-2 * math.pi * config.velocity_cutoff_hz * T)
    lowpass = (1 - a_v) * z / (z - a_v)
    diff = (z - 1) / (T * z)  # the backward difference of the encoder counts
    b0, b1, a1 = config.position_controller[axis].tustin(T)
    return {
        "plant": ct.c2d(ct.tf([1.0], [real.mass, real.damping, 0.0]), T, "zoh"),
        # observer: F_hat = Q L (M_n D^2 + D_n D) x - Q L z^-1 F (F_in: last period's force)
        "observer_x": q * lowpass * (nominal.mass * diff * diff + nominal.damping * diff),
        "observer_f": q * lowpass / z,
        # semi-implicit Euler of (6)
        "reference": (T * z / (z - 1)) * ((T / desired.mass) * z / (z - 1 + T * desired.damping / desired.mass)),
        "lead_lag": ct.tf([b0, b1], [1.0, a1], T),
    }


def position_loop_response(config: ControllerConfig, omega: np.ndarray, axis: int = 0) -> np.ndarray:
    """Open loop L(e^{j w T}) of the position loop broken at the lead-lag's output u.

    Fig. 7 with F_dist = 0: F = u - F_hat, x = G_r F, F_hat = O_x x - O_f F,
    e = G_d F_hat - x, u' = C_p e, L = -u'/u:
        F = u / (1 + O_x G_r - O_f),  L = C_p (G_r - G_d (O_x G_r - O_f)) / (1 + O_x G_r - O_f)
    """
    b = {k: np.asarray(ct.frequency_response(v, omega).complex).reshape(-1)
         for k, v in position_loop_blocks(config, axis).items()}
    observed = b["observer_x"] * b["plant"] - b["observer_f"]
    return b["lead_lag"] * (b["plant"] - b["reference"] * observed) / (1.0 + observed)


def position_loop_margin(config: ControllerConfig, axis: int = 0) -> tuple[float, float]:
    """(phase margin deg, crossover Hz) of :func:`position_loop_response`: the highest |L| = 1."""
    omega = 2 * math.pi * np.logspace(-1, math.log10(0.45 / config.dt), 20000)
    loop = position_loop_response(config, omega, axis)
    mag = np.abs(loop)
    k = np.nonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))[0][-1]
    # interpolate ln|L| linearly in ln w between the two grid points
    s = math.log(mag[k]) / (math.log(mag[k]) - math.log(mag[k + 1]))
    w = math.exp(math.log(omega[k]) + s * (math.log(omega[k + 1]) - math.log(omega[k])))
    phase = np.angle(position_loop_response(config, np.array([w]), axis)[0], deg=True)
    return float(180.0 + phase if phase < 0 else phase - 180.0), w / (2 * math.pi)


def felt_x(law: str) -> tuple[float, float, float]:
    """Felt (mass kg, damping N s/m, Coulomb N) of x, Section VIII protocol, safety off."""
    felt = measure_felt(TABLE_I.value, ControllerConfig(law=law).without_safety(), "x")
    return felt.mass.value, felt.damping.value, felt.coulomb.value


def measure() -> dict:
    out = {}
    for law in LAWS:
        row = {"rest_rms_ideal": rest_rms(law, 0.0).tolist(),
               "rest_rms_noise": rest_rms(law, 0.5).tolist(),
               "rest_rms_noise_no_play": rest_rms(law, 0.5, play=False).tolist(),
               "walk_high_rms_N": walk_high_rms(law),
               "felt_x": felt_x(law)}
        if law == "admittance":
            for i, axis in enumerate(("x", "y", "phi")):
                pm, fc = position_loop_margin(ControllerConfig(law=law), i)
                row[f"phase_margin_deg_{axis}"], row[f"crossover_hz_{axis}"] = pm, fc
        out[law] = row
    return out


def print_table(results: dict) -> None:
    def verdict(value, target, above=False):
        ok = value >= target if above else value <= target
        return f"{value:.4g} ({'>=' if above else '<='} {target:g}: {'PASS' if ok else 'MISS'})"

    def against(value, before, tolerance):
        change = value / before - 1.0
        ok = abs(change) <= tolerance
        return f"{value:.5g} (before {before:.5g}: {change:+.2%}, within {tolerance:.0%}: {'PASS' if ok else 'MISS'})"
    for law, row in results.items():
        print(f"== {law}")
        for key, label in (("rest_rms_ideal", "rest, ideal counts"), ("rest_rms_noise", "rest, 0.5 count noise"),
                           ("rest_rms_noise_no_play", "rest, 0.5 count noise, without the encoder play")):
            vals = row[key]
            print(f"  {label}: RMS force x {verdict(vals[0], TARGET_REST[0])} N, "
                  f"y {verdict(vals[1], TARGET_REST[1])} N, yaw {verdict(vals[2], TARGET_REST[2])} N m")
        high = row["walk_high_rms_N"]
        target = TARGET_HIGH.get(law)
        print(f"  walk 0.8 m/s, x force above 20 Hz: "
              f"{verdict(high, target) if target is not None else f'{high:.4g} (no target)'} N RMS")
        if "phase_margin_deg_x" in row:
            for axis in ("x", "y", "phi"):
                print(f"  position loop {axis}: phase margin "
                      f"{verdict(row[f'phase_margin_deg_{axis}'], TARGET_PM, above=True)} deg, "
                      f"crossover {against(row[f'crossover_hz_{axis}'], BEFORE_CROSSOVER_HZ[axis], TARGET_CROSSOVER)} Hz")
        felt = [against(now, before, TARGET_FELT) for now, before in zip(row["felt_x"], BEFORE_FELT_X[law])]
        print(f"  felt x (Section VIII): mass {felt[0]} kg, damping {felt[1]} N s/m, Coulomb {felt[2]} N")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="write the figures as JSON here")
    args = parser.parse_args(argv)
    results = measure()
    print_table(results)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

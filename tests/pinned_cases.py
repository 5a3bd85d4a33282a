"""Trajectories pinned before the kernels were rewritten on named records.

Each case runs one compiled kernel through the public API and returns its
outputs as named float arrays. ``python tests/pinned_cases.py`` wrote
tests/data/pinned.npz on the project's CI image from the flat-array kernels;
tests/test_pinned.py recomputes every case and requires the very same floats
(bit for bit), so a restructuring of a kernel that changes one rounding shows.
A deliberate change of behaviour re-pins and names the cases that moved: the two
admittance cases, when the reference model's Coulomb friction became exact while the
base moves (docs/safety.md); every other array stayed bit for bit. When the encoder play
became the default, the cases kept their config without it (``_without_play``: every
array bit for bit) and two cases of the default config joined them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ropod.control.controller import ControllerConfig
from ropod.control.wheel_nominal import WheelNominal
from ropod.identify.friction import measure_friction
from ropod.identify.quick_mass import quick_mass
from ropod.identify.wheels import identify_wheels
from ropod.params import TABLE_I as _TABLE_I
from ropod.plant.decoupled import FrictionCurve
from ropod.plant.presliding import Bristles
from ropod.plant.sensors import Encoders
from ropod.runtime.scenarios import world
from ropod.sim import operator as op
from ropod.sim.base import SimulatedBase
from ropod.sim.closed_loop import simulate, simulate_batch
from ropod.sim.wheel_base import SimulatedWheelBase

TABLE_I = _TABLE_I.value
PATH = Path(__file__).parent / "data" / "pinned.npz"
# an off-axis push: x, y and yaw at once, so no axis is trivially zero
_PARTS = (op.piecewise("x", [0.0, 0.5, 2.0, 2.5], [0.0, 40.0, 40.0, 0.0]),
          op.piecewise("y", [0.0, 0.7, 1.8, 2.2], [0.0, -50.0, -50.0, 0.0]),
          op.piecewise("phi", [0.0, 0.6, 1.5, 2.0], [0.0, 9.0, 9.0, 0.0]))
OFF_AXIS = op.free_push(lambda t: sum(part(t) for part in _PARTS), "off-axis push")


def _response(r) -> dict[str, np.ndarray]:
    out = {name: np.asarray(getattr(r, name), dtype=float)
           for name in ("position", "velocity", "f_ext_hat", "force", "force_unlimited", "aid_factor",
                        "wheel_force", "fault")}
    if r.world_pose is not None:
        out["world_pose"] = np.asarray(r.world_pose, dtype=float)
    return out


def _without_play(**kwargs) -> ControllerConfig:
    """The config the trajectories were first pinned with: before the encoder play was the default."""
    return ControllerConfig(encoder_play=0.0, **kwargs)


def cases() -> dict[str, dict[str, np.ndarray]]:
    noisy = Encoders(noise_std=2e-5, seed=3)
    omni = world("felt", 4.0).params
    stribeck = {a: FrictionCurve(static=1.3 * getattr(TABLE_I, a).coulomb, stribeck_velocity=0.02) for a in "xy"}
    presliding = {"x": FrictionCurve(bristles=Bristles.with_damping_ratio(1e5, 0.5, 36.0))}
    weak_wheels = WheelNominal(coulomb=[0.9 * w.coulomb for w in omni.wheels],
                               damping=[w.damping for w in omni.wheels], geometry=omni.geometry)
    out = {
        "impedance_decoupled": _response(simulate(TABLE_I, OFF_AXIS, 4.0, _without_play(), encoders=noisy,
                                                  friction=stribeck)),
        "admittance_decoupled": _response(simulate(TABLE_I, OFF_AXIS, 4.0, _without_play(law="admittance"),
                                                   encoders=noisy)),
        "force_feedback_decoupled": _response(simulate(TABLE_I, OFF_AXIS, 4.0,
                                                       _without_play(law="force-feedback"), encoders=noisy)),
        "impedance_presliding": _response(simulate(TABLE_I, OFF_AXIS, 3.0, _without_play(), friction=presliding)),
        "impedance_omni": _response(simulate(None, OFF_AXIS, 4.0, _without_play(), encoders=noisy, plant=omni)),
        "admittance_omni": _response(simulate(None, OFF_AXIS, 3.0, _without_play(law="admittance"),
                                              plant=omni)),
        # the per-wheel nominal model (W1), its wheels 10 % below the base's (pinned from the tree
        # before it followed a reference: without one it must not change)
        "impedance_omni_wheel_model": _response(simulate(None, OFF_AXIS, 3.0,
                                                         _without_play(wheel_nominal=weak_wheels), plant=omni)),
        # the default config, its encoder play included
        "impedance_decoupled_default": _response(simulate(TABLE_I, OFF_AXIS, 4.0, encoders=noisy)),
        "admittance_decoupled_default": _response(simulate(TABLE_I, OFF_AXIS, 4.0, ControllerConfig(law="admittance"),
                                                           encoders=noisy)),
    }
    batch = simulate_batch([TABLE_I] * 3, OFF_AXIS, 3.0, _without_play())
    out["batch"] = {"position": np.asarray(batch.position, dtype=float),
                    "velocity": np.asarray(batch.velocity, dtype=float)}
    qm = quick_mass(SimulatedBase(encoders=Encoders(noise_std=2e-5, seed=5)), "y")
    out["quick_mass_y"] = {"mass": np.array([qm.mass, qm.static_friction, qm.travel]),
                          "breakaway": np.asarray(qm.breakaway, dtype=float)}
    fr = measure_friction(SimulatedBase(encoders=Encoders(seed=7)), "x", [0.2, 0.5, 0.8])
    out["friction_x"] = {"speeds": np.asarray(fr.speeds, dtype=float),
                        "forces": np.asarray(fr.forces, dtype=float)}
    wheels = identify_wheels(omni)
    out["wheels"] = {"damping": np.asarray(wheels.damping, dtype=float),
                     "coulomb": np.asarray(wheels.coulomb, dtype=float)}
    base = SimulatedWheelBase(omni, OFF_AXIS)
    angles = []
    for k in range(1500):
        t, a = base.read()
        angles.append(a)
        base.write(np.array([10.0, -5.0, 2.0]) * np.sin(0.01 * k))
    out["wheel_base"] = {"angles": np.asarray(angles, dtype=float)}
    return out


def flat(c: dict[str, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {f"{case}.{name}": arr for case, signals in c.items() for name, arr in signals.items()}


ENVIRONMENT = "_environment"  # the key of the pin's build: what makes its floats exactly reproducible


def environment() -> str:
    """The compiler and libraries the floats come from: numba, llvmlite, numpy, the machine."""
    import platform

    import llvmlite
    import numba
    return (f"numba {numba.__version__}, llvmlite {llvmlite.__version__}, numpy {np.__version__}, "
            f"{platform.machine()}")


if __name__ == "__main__":
    np.savez_compressed(PATH, **flat(cases()), **{ENVIRONMENT: np.array(environment())})
    print(f"wrote {PATH}", file=sys.stderr)

"""Report section "Beyond the thesis: the caster base": the controller on smart-wheel castor drives.

The thesis's conclusion: "the final ropod will feature caster wheels. The initial orientation
of these caster wheels can have a large impact on the friction acting on the system, meaning
that the current friction model would no longer be sufficient." The section runs the castor
base (``ropod.plant.castor.CastorBase``, four drives) under the impedance law with the
per-wheel nominal on the castor Jacobian at the pivot angles read each period
(``ropod.analysis.castor``) and reports, each with its criterion: the castors' orientation
against the breakaway push, the felt mass on x and y from random castor angles, the felt
friction over push direction, a let-go on uneven wheels and the drives' internal force; the
notes give what is not met yet, computed.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from ..analysis.castor import (SMOOTH, breakaway, castor_config, direction_change, felt_force_over_direction,
                               felt_once_moving, internal_force, let_go, uneven_base)
from ..identify.drives import identify_drives_on
from ..params import TABLE_IV
from ..plant.castor import CastorBase
from ..sim.contact_base import ContactWheelBase
from .section import Bound, Row, Section

FELT = 0.05        # relative felt-mass error
IDENTIFIED = 0.05  # relative error of each wheel's identified Coulomb level
ISOTROPY = 0.01    # relative spread of the felt push over directions
ROTATION = 0.06    # rad per metre pushed (the omni base's let-go criterion)
INTERNAL = 0.10    # internal over useful wheel force
DEVIATION = 15.0   # N, the direction change's felt-force deviation
RAMP = 20.0        # N/s, the breakaway pushes
SPEED = 0.5        # m/s, the felt push over direction
N_DIRECTIONS = 8
SEED = 21


def turn_figure(change) -> Figure:
    """The castors' headings in the world against the velocity's direction, and the felt-force
    deviation, over a 90 deg direction change."""
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    heading, deviation = fig.subplots(1, 2)
    r = change.run.response
    yaw = r.world_pose[:, 2]
    for j in range(change.run.angles.shape[1]):
        heading.plot(r.timepts, np.degrees(yaw + change.run.angles[:, j]), lw=1.0, label=f"drive {j + 1}'s castor")
    moving = np.hypot(r.velocity[:, 0], r.velocity[:, 1]) > 0.05
    direction = np.degrees(yaw + np.arctan2(r.velocity[:, 1], r.velocity[:, 0]))
    heading.plot(r.timepts[moving], direction[moving], "k--", lw=1.2, label="the base's velocity (above 5 cm/s)")
    heading.set_xlabel("time [s]")
    heading.set_ylabel("heading in the world [deg]")
    heading.set_title("castors swivel behind the motion's direction (a hand turns it by 90 deg over 1 s)",
                      fontsize=9)
    heading.legend(fontsize=8)
    inside = (r.timepts >= SMOOTH) & (r.timepts <= r.timepts[-1] - SMOOTH)  # the smoothing's full window
    deviation.plot(r.timepts[inside], change.deviation[inside], label="|push - (M_d a + D_d v + F_c,d v/|v|)|")
    deviation.axhline(DEVIATION, color="k", ls="-.", lw=1.0, label=f"target {DEVIATION:g} N")
    deviation.set_xlabel("time [s]")
    deviation.set_ylabel("felt-force deviation [N]")
    deviation.set_title("the push less what the desired felt base needs for its motion", fontsize=9)
    deviation.legend(fontsize=8)
    for ax in (heading, deviation):
        ax.grid(True, alpha=0.3)
    return fig


def polar_figure(directions: np.ndarray, along: np.ndarray, across: np.ndarray, desired: float) -> Figure:
    """The steady push at :data:`SPEED` over push direction, from castors along and across it."""
    fig = Figure(figsize=(5.6, 5.2), layout="constrained")
    ax = fig.add_subplot(projection="polar")
    closed = np.append(directions, directions[0])
    ax.plot(closed, np.append(along, along[0]), "o-", label="castors along the push at the start")
    ax.plot(closed, np.append(across, across[0]), "s--", label="castors across the push at the start")
    circle = np.linspace(0.0, 2.0 * math.pi, 181)
    ax.plot(circle, np.full_like(circle, desired), "k:", label=f"desired D_d v + F_c,d = {desired:.2f} N")
    ax.set_title(f"steady push [N] at {SPEED:g} m/s over the push direction (body frame)", fontsize=9)
    ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(-0.1, -0.15))
    return fig


def castor_section() -> Section:
    base = CastorBase()
    rng = np.random.default_rng(SEED)
    starts = rng.uniform(-math.pi, math.pi, size=(3, 4))
    felt = {axis: felt_once_moving(base, axis, starts[i], castor_config(base, safety=axis != "phi"))[0]
            for i, axis in enumerate(("x", "y", "phi"))}
    error = {axis: felt[axis].mass / TABLE_IV.axis(axis).mass - 1.0 for axis in felt}
    along_push = breakaway(base, 0.4, np.full(4, 0.4), rate=RAMP)
    across_push = breakaway(base, 0.4, np.full(4, 0.4 + 0.5 * math.pi), rate=RAMP)
    directions = np.arange(N_DIRECTIONS) * 2.0 * math.pi / N_DIRECTIONS + 0.3
    config = castor_config(base)
    along = felt_force_over_direction(base, config, directions, speed=SPEED, turned=0.0, duration=4.0)
    across = felt_force_over_direction(base, config, directions, speed=SPEED, turned=0.5 * math.pi, duration=4.0)
    desired = TABLE_IV.x.damping * SPEED + TABLE_IV.x.coulomb
    spread = float((along.max() - along.min()) / desired)
    uneven = uneven_base(rng)
    # the uneven base's nominal per wheel identified through its drives, as on a robot
    identified = identify_drives_on(ContactWheelBase(uneven, noise_counts=0.5, seed=SEED))
    plant_coulomb = np.array([c for d in uneven.drives for c in d.coulomb])
    level_error = float(np.max(np.abs(np.array([e.value for e in identified.coulomb]) / plant_coulomb - 1.0)))
    below = int(np.sum(np.array([e.lower for e in identified.coulomb]) <= plant_coulomb))
    uneven_config = castor_config(uneven, wheels=identified.nominal())
    direction = float(rng.uniform(-math.pi, math.pi))
    aligned, _ = let_go(uneven, uneven_config, direction, np.full(4, direction))
    random_start, _ = let_go(uneven, uneven_config, direction, rng.uniform(-math.pi, math.pi, 4))
    change = direction_change(base, config, speed=SPEED, turn=1.0)
    internal = float(np.nanmax(internal_force(change.run, base)))
    rows = [
        Row("Section X", "castors across the push against along it: the push at which the base starts (ramped at "
            f"{RAMP:g} N/s), ratio", "the castors' initial orientation can have a large impact on the friction",
            f"{across_push:.1f} N across, {along_push:.1f} N along ({across_push / along_push:.2f} times)",
            Bound(across_push / along_push, ">=", 1.2, "")),
        *(Row("beyond", f"felt mass along {axis} from random castor angles (fitted once moving), relative to "
              f"Table IV's {TABLE_IV.axis(axis).mass:g} kg", "-",
              f"{felt[axis].mass:.2f} kg ({100 * error[axis]:+.1f} %)", Bound(abs(error[axis]), "<=", FELT, ""))
          for axis in ("x", "y")),
        Row("beyond", "felt yaw inertia from random castor angles (without the fades, as Section VIII), relative "
            f"to Table IV's {TABLE_IV.phi.mass:g} kg m^2", "-",
            f"{felt['phi'].mass:.3f} kg m^2 ({100 * error['phi']:+.1f} %)", Bound(abs(error["phi"]), "<=", FELT, "")),
        Row("beyond", f"felt push at {SPEED:g} m/s over {N_DIRECTIONS} push directions, castors along it: spread "
            "relative to the desired", "-", f"{along.min():.3f}-{along.max():.3f} N for {desired:.2f} N",
            Bound(spread, "<=", ISOTROPY, "")),
        Row("Section X", "wheels 0.7-1.3 times uneven, each wheel's rolling friction identified through the drives "
            "(power balance, half a count of encoder noise): largest error of the eight Coulomb levels",
            "the current friction model would no longer be sufficient", f"{100 * level_error:.2f} % "
            f"({identified.runs} runs; each bearing's torque too)", Bound(level_error, "<=", IDENTIFIED, "")),
        Row("beyond", "the same: identified lower 95 % bounds at or below the plant's level (the nominal the "
            "controller takes, real >= nominal as Table III)", "-", f"{below} of {len(plant_coulomb)}",
            Bound(float(below), ">=", float(len(plant_coulomb)), "")),
        Row("beyond", "the same base on its identified nominal, castors along a push, then let go: rotation per "
            "metre pushed [rad/m]", "-", f"{aligned.rotation_per_metre:.4f} rad/m over {aligned.path_length:.2f} m, "
            f"{'at rest' if aligned.at_rest else 'still moving'}",
            Bound(aligned.rotation_per_metre if aligned.at_rest else math.inf, "<=", ROTATION, "rad/m")),
        Row("beyond", "the same from random castor angles: at rest when let go (1: yes)", "-",
            f"{'at rest' if random_start.at_rest else 'still moving'} after {random_start.path_length:.2f} m",
            Bound(float(random_start.at_rest), ">=", 1.0, "")),
        Row("beyond", "a 90 deg direction change over 1 s at 0.5 m/s: the wheel forces' internal share (cancelling "
            "in the body wrench), largest", "-", f"{100 * internal:.2f} %", Bound(internal, "<=", INTERNAL, "")),
    ]
    figures = {"castor_turn.png": turn_figure(change),
               "castor_polar.png": polar_figure(directions, along, across, desired)}
    captions = {
        "castor_turn.png": "A hand walks the castor base at 0.5 m/s along x and turns its direction to y over 1 s "
                           "(from 3 s). Left: each castor's heading in the world (the base's yaw plus its pivot "
                           "angle) and the direction of the base's velocity (dashed): the castors swing round "
                           "behind it. Right: the felt-force deviation, the person's push less what the desired "
                           "felt base (Table IV, friction along the motion) needs for the motion it makes, and "
                           "the 15 N target: the drives' inertia about their pivots and the bearings' friction, "
                           "reflected through the 1 cm castor offset, are felt while the castors swivel (the "
                           "first peak is the start from rest: the wheels' friction before they turn, which the "
                           "encoders cannot see).",
        "castor_polar.png": "The steady push a hand needs to walk the castor base at 0.5 m/s, over the push "
                            "direction in the body frame: from castors along the push at the start (circles: the "
                            "desired felt push in every direction) and across it (squares: the castors' bearings "
                            "hold the tyres' sideways forces of the swing, which the person then carries), and "
                            "the desired D_d v + F_c,d (dotted)."}
    r = change.run.response
    data = {"castor_turn.npz": {"time_s": r.timepts, "velocity": r.velocity, "world_pose": r.world_pose,
                                "pivot_angle_rad": change.run.angles, "deviation_N": change.deviation},
            "castor_polar.npz": {"direction_rad": directions, "push_along_N": along, "push_across_N": across}}
    notes = ["The plant is the contact plant (ropod.plant.castor) on four smart-wheel drives at the corners of a "
             "0.5 m square (two 0.104 m wheels 0.0775 m apart, the axle 1 cm behind a free pivot), Table I's "
             "mass and rolling friction shared by the eight wheels; the controller's nominal per wheel is the "
             "plant's own on this even base, and on the uneven base the one its per-drive identification gave "
             "(ropod.identify.drives: the motors' power against the wheels' and bearings' dissipation, which "
             "the bearings' held sideways forces do not enter).",
             f"Not yet: the swivel. The 90 deg direction change's felt-force deviation peaks at {change.peak:.1f} N "
             f"(target {DEVIATION:g} N) and stays above {change.band:g} N for {change.settle:.2f} s after the turn: "
             "each drive's inertia about its pivot is felt as J_p/e^2 = 50 kg sideways while it swivels, its "
             "bearing's friction as tau_c/e = 5 N (docs/theory.md, 'The controller on the castor base').",
             f"Not yet: from castors across the push the steady push is {across.min():.1f}-{across.max():.1f} N "
             f"for {desired:.2f} N, and from random castor angles the let-go turns the base by "
             f"{random_start.rotation_per_metre:.2f} rad per metre: the bearings' static friction keeps the tyres' "
             "sideways forces of the castors' swing.",
             "One castor start per figure here; benchmarks/castor.py measures each over many castor starts and "
             "uneven bases (the felt mass is not within 5 % from every start, least so in yaw)."]
    return Section("Beyond the thesis: the caster base", rows, figures, notes, data, captions)


__all__ = ["castor_section", "polar_figure", "turn_figure"]

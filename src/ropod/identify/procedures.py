"""From identification to control: nominal parameters for a robot carrying an unknown load.

Section VII-A, last paragraph: after the quick procedure, the new mass/inertia
is used for the compliant control, and "for the viscous damping and coulomb
friction, the initial values of the robot without load will be used. This will
not cause any stability issues since it is assumed that both viscous damping
and coulomb friction will only increase if the mass of the robot-load
combination increases." With the stability rule of Section VI (nominal <= real
on every parameter), :func:`identify_nominal` therefore returns

    mass:    the quick estimate (<= the real mass by construction, see
             :mod:`ropod.identify.quick_mass`),
    damping, coulomb: the unloaded robot's *lower* 95 % bounds (Table I by default),

and proves them acceptable by building a :class:`ControllerConfig` with them.

This module is also the public face of the procedures: everything a caller
needs is importable from here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..control.controller import ControllerConfig
from ..params import (
    AXES,
    TABLE_I,
    TABLE_III,
    TABLE_IV,
    AxisParams,
    ParameterError,
    RobotParams,
)
from .common import IdentificationError
from .friction import (
    ACCELS,
    DEFAULT_TRACKING,
    SPEEDS,
    FrictionFit,
    InertiaFit,
    TrackingConfig,
    measure_friction,
    measure_inertia,
)
from .quick_mass import (
    DEFAULT_CONFIG,
    QuickMassConfig,
    QuickMassResult,
    SinePass,
    quick_mass,
)


@dataclass(frozen=True)
class NominalIdentification:
    """Result of :func:`identify_nominal`.

    nominal: parameters for observer and compliant law (mass identified,
        damping and Coulomb friction from the unloaded lower bounds);
    quick: the quick mass result per identified axis (estimate, travel, duration);
    config: the :class:`ControllerConfig` built with ``nominal`` (validated).
    """

    nominal: RobotParams
    quick: dict[str, QuickMassResult]
    config: ControllerConfig = field(repr=False)

    @property
    def travel(self) -> dict[str, float]:
        return {a: r.travel for a, r in self.quick.items()}

    @property
    def duration(self) -> float:
        """Total time of the procedures (s)."""
        return sum(r.duration for r in self.quick.values())

    def as_dict(self) -> dict:
        units = {"x": ("kg", "N_s_per_m", "N", "m"), "y": ("kg", "N_s_per_m", "N", "m"),
                 "phi": ("kg_m2", "N_m_s_per_rad", "N_m", "rad")}
        out = {}
        for a in AXES:
            n = self.nominal.axis(a)
            mu, du, cu, tu = units[a]
            row = {f"mass_{mu}": n.mass, f"damping_{du}": n.damping, f"coulomb_{cu}": n.coulomb}
            if a in self.quick:
                q = self.quick[a]
                row.update({"identified": True, f"static_friction_{cu}": q.static_friction,
                            f"travel_{tu}": q.travel, "duration_s": q.duration,
                            "frequency_hz": q.frequency_hz,
                            "feedforward_passes": len(q.passes)})
            else:
                row["identified"] = False
            out[a] = row
        out["total_duration_s"] = self.duration
        return out


def proportional_desired(nominal: RobotParams, reference_nominal: RobotParams = TABLE_III,
                         reference_desired: RobotParams = TABLE_IV) -> RobotParams:
    """Desired dynamics with the thesis's assistance ratio for a new nominal mass.

    Table IV asks the 33 kg TURTLE (Table III) to feel like 18 kg: the law's gain
    ``k = M_n / M_d = 1.83``. Keeping the *desired* mass at 18 kg on a 530 kg
    robot would make ``k`` about 29 (104 on phi): admissible for eqs. (20)/(34),
    but the observer's encoder noise reaches the wheels multiplied by ``k - 1``
    (measured: about 1 kN of jitter and a creeping base with half a count of
    noise). This keeps ``k`` at the thesis's value per axis, with Table IV's
    damping and friction.
    """
    axes = {}
    for a in AXES:
        ratio = reference_desired.axis(a).mass / reference_nominal.axis(a).mass
        d = reference_desired.axis(a)
        axes[a] = AxisParams(nominal.axis(a).mass * ratio, d.damping, d.coulomb)
    return RobotParams(**axes)


def identify_nominal(base, axes=AXES, *, configs: dict[str, QuickMassConfig] | None = None,
                     unloaded_lower: RobotParams = TABLE_I.lower,
                     desired: RobotParams = TABLE_IV, progress=None, level=None) -> NominalIdentification:
    """Quick mass procedure on each of ``axes`` of ``base``, then nominal parameters for control.

    unloaded_lower: the unloaded robot's lower 95 % bounds (Table I); their
        damping and Coulomb friction are used on every axis, their mass on axes
        not identified.
    desired: felt dynamics the returned config is validated against.
    level: the IMU's level calibration, for the level check of a base with an IMU
    (:func:`ropod.identify.common.check_level`).
    Raises :class:`IdentificationError` (after stopping the base: zero force,
    disabled) if a procedure cannot succeed, and :class:`ParameterError` if the
    result does not make a valid controller configuration.
    """
    configs = configs or {}
    for a in axes:
        if a not in AXES:
            raise ParameterError(f"axes: {a!r} is not one of {AXES}")
    quick: dict[str, QuickMassResult] = {}
    values = {}
    for a in AXES:
        lower = unloaded_lower.axis(a)
        if a in axes:
            result = quick_mass(base, a, configs.get(a), progress=progress, level=level)
            if not result.ok:
                raise IdentificationError(a, result.reason, result.code)
            quick[a] = result
            values[a] = AxisParams(result.mass, lower.damping, lower.coulomb)
        else:
            values[a] = lower
    nominal = RobotParams(**values)
    # the proof that the controller accepts them: eq. (20)/(34) checks and the
    # discrete inner-loop pole, raised as ParameterError naming axis and rule
    config = ControllerConfig(nominal=nominal, desired=desired)
    return NominalIdentification(nominal, quick, config)


__all__ = [
    "ACCELS", "DEFAULT_CONFIG", "DEFAULT_TRACKING", "FrictionFit", "IdentificationError",
    "InertiaFit", "NominalIdentification", "QuickMassConfig", "QuickMassResult", "SPEEDS",
    "SinePass", "TrackingConfig", "identify_nominal", "measure_friction", "measure_inertia",
    "proportional_desired", "quick_mass",
]

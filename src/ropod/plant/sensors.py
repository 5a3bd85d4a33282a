"""Sensors as on the TURTLE: encoder positions only, sampled at the control rate.

The controller never sees velocity, acceleration or the push; it reads
quantised positions (m, m, rad) and remembers the force it commanded itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._jit import njit_inline
from ..params import ParameterError, PerAxis, check_nonnegative, per_axis

# Default resolution of the body-axis odometry: a 8192-count (2048-line x4)
# encoder on a 0.06 m wheel gives 2 pi 0.06 / 8192 = 4.6e-5 m per count; the
# yaw resolution follows with the wheel-to-centre distance of about 0.2 m.
DEFAULT_RESOLUTION = (4.6e-5, 4.6e-5, 2.3e-4)


@njit_inline
def quantise(value, resolution):
    """Round ``value`` to the encoder grid (``resolution`` 0 means ideal)."""
    if resolution > 0.0:
        return resolution * np.floor(value / resolution + 0.5)
    return value


def count_noise(noise_counts: float, resolution=DEFAULT_RESOLUTION) -> tuple[float, float, float]:
    """Encoder noise given in counts, as a standard deviation per axis in SI (m, m, rad).

    noise_counts: standard deviation in counts (>= 0), the same on every axis;
    resolution: the count size per axis (m, m, rad), the default encoders' unless given.
    """
    counts = check_nonnegative("noise_counts", noise_counts)
    return tuple(counts * np.array(tuple(per_axis("resolution", resolution))))


@dataclass(frozen=True)
class Encoders:
    """Encoder model: ``round((x + n) / q) q`` with seeded Gaussian noise ``n``.

    resolution: count size per axis (m, m, rad); 0 is an ideal sensor.
    noise_std: standard deviation of the position noise per axis (m, m, rad),
        added before quantisation (so noise below a count shows up as
        occasional one-count flicker, as on a real encoder edge).
    seed: seed of ``np.random.default_rng``.
    """

    resolution: PerAxis | tuple | float = DEFAULT_RESOLUTION
    noise_std: PerAxis | tuple | float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "resolution", per_axis("resolution", self.resolution))
        object.__setattr__(self, "noise_std", per_axis("noise_std", self.noise_std))
        # checked here, where it enters: a negative or fractional seed used to pass
        # and only failed later, inside noise(), as a bare ValueError/TypeError
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ParameterError(f"seed = {self.seed!r}: must be an integer >= 0")

    def noise(self, n_samples: int) -> np.ndarray:
        """Noise samples (n_samples, 3), reproducible from ``seed``."""
        std = np.array(tuple(self.noise_std))
        if not std.any():
            return np.zeros((n_samples, 3))
        return np.random.default_rng(self.seed).standard_normal((n_samples, 3)) * std

    def resolution_array(self) -> np.ndarray:
        return np.array(tuple(self.resolution), dtype=float)


IDEAL = Encoders(resolution=0.0, noise_std=0.0)

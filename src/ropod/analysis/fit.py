"""Least-squares line fits with t-distribution confidence bounds (Appendix A-C)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from ..params import ParameterError


@dataclass(frozen=True)
class Estimate:
    """A fitted value with its two-sided confidence interval [lower, upper]."""

    value: float
    lower: float
    upper: float

    @property
    def half_width(self) -> float:
        return 0.5 * (self.upper - self.lower)

    def contains(self, x: float) -> bool:
        return self.lower <= x <= self.upper

    def as_dict(self) -> dict[str, float]:
        return {"value": self.value, "lower": self.lower, "upper": self.upper}


@dataclass(frozen=True)
class LineFit:
    """y = slope x + intercept fitted by ordinary least squares.

    slope, intercept: estimates with ``confidence`` intervals from the
    t-distribution with n - 2 degrees of freedom; residual_std: s of the residuals.
    """

    slope: Estimate
    intercept: Estimate
    residual_std: float
    n: int
    confidence: float


def fit_line(x, y, confidence: float = 0.95) -> LineFit:
    """Fit a line through (x, y); needs at least three distinct x for bounds."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ParameterError(f"x, y: must be 1-D of equal length (got {x.shape}, {y.shape})")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ParameterError("x, y: must be finite")
    if len(np.unique(x)) < 3:
        raise ParameterError(f"x: needs >= 3 distinct values for confidence bounds (got {len(np.unique(x))})")
    if not 0.0 < confidence < 1.0:
        raise ParameterError(f"confidence = {confidence!r}: must be in (0, 1)")
    n = len(x)
    x_mean = x.mean()
    sxx = np.sum((x - x_mean) ** 2)
    slope = np.sum((x - x_mean) * (y - y.mean())) / sxx
    intercept = y.mean() - slope * x_mean
    residuals = y - (slope * x + intercept)
    s = np.sqrt(np.sum(residuals**2) / (n - 2))
    t = stats.t.ppf(0.5 + confidence / 2.0, n - 2)
    se_slope = s / np.sqrt(sxx)
    se_intercept = s * np.sqrt(1.0 / n + x_mean**2 / sxx)
    return LineFit(
        slope=Estimate(slope, slope - t * se_slope, slope + t * se_slope),
        intercept=Estimate(intercept, intercept - t * se_intercept, intercept + t * se_intercept),
        residual_std=float(s), n=n, confidence=confidence)

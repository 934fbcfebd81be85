"""How sure a fit is: the Gauss-Newton covariance of least-squares estimates.

With residuals r = model - data, Jacobian J = d model / d (estimated quantities) and the noise of
each probe estimated from its own residuals (sigma_k^2 = RSS_k / N_k, times N / (N - Z) for the Z
quantities fitted), the covariance is (J^T W J)^-1 with W = 1 / sigma_k^2 on probe k's samples.
It holds for small, independent noise about a model that is right (a model error that is
correlated in time makes it too small: docs/calibration.md)."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

CORRELATED = 0.95  # |correlation| above which two estimates are said not to be told apart (10x variance)


class Uncertainty(NamedTuple):
    """One standard error per estimated quantity (in its unit) and their correlation."""

    names: tuple  # parameters, then "time_shift" and "offset:<probe>" where those were fitted
    values: np.ndarray  # (Z,) the estimates
    standard_errors: np.ndarray  # (Z,)
    correlation: np.ndarray  # (Z, Z)
    noise: dict  # probe -> the residuals' standard deviation (the probe's unit)
    message: str  # "" or what the data cannot determine


def gauss_newton(names, values, jacobian, residuals, probe_of_sample, probe_names) -> Uncertainty:
    """jacobian (N, Z): d model / d quantity at each used sample; residuals (N,): model - data;
    probe_of_sample (N,): index into probe_names of each sample."""
    names, values = tuple(names), np.asarray(values, float)
    J, r = np.asarray(jacobian, float), np.asarray(residuals, float)
    n, z = J.shape
    nan = np.full(z, np.nan)
    if n <= z:
        return Uncertainty(names, values, nan, np.full((z, z), np.nan), {},
                           f"{n} samples cannot give standard errors for {z} quantities")
    inflate = n / (n - z)
    weights, noise = np.empty(n), {}
    for k, probe in enumerate(probe_names):
        on = probe_of_sample == k
        variance = inflate * float(np.mean(r[on] ** 2))
        noise[probe] = float(np.sqrt(variance))
        weights[on] = 1.0 / variance if variance > 0 else 0.0
    if not np.any(weights):  # an exact fit (noise-free twin data): nothing scatters
        return Uncertainty(names, values, np.zeros(z), np.eye(z), noise, "")
    information = J.T @ (weights[:, None] * J)
    scale = np.sqrt(np.diag(information))
    dead = [names[i] for i in range(z) if not scale[i] > 0]
    if dead:
        return Uncertainty(names, values, np.full(z, np.inf), np.full((z, z), np.nan), noise,
                           f"the data does not depend on {', '.join(dead)} over this window: it cannot be fitted")
    normed = information / np.outer(scale, scale)
    if np.linalg.cond(normed) > 1e12:
        return Uncertainty(names, values, np.full(z, np.inf), np.full((z, z), np.nan), noise,
                           f"the data cannot tell {', '.join(names)} apart (their effects on the model are "
                           "linearly dependent): fix all but one, lengthen the window or add a probe")
    covariance = np.linalg.inv(normed) / np.outer(scale, scale)
    se = np.sqrt(np.diag(covariance))
    correlation = covariance / np.outer(se, se)
    pairs = [(names[i], names[j], correlation[i, j]) for i in range(z) for j in range(i + 1, z)
             if abs(correlation[i, j]) > CORRELATED]
    message = "; ".join(f"the data can hardly tell {a} and {b} apart (correlation {c:+.3f}): their errors are "
                        "large and trade off; fix one, lengthen the window or add a probe" for a, b, c in pairs)
    return Uncertainty(names, values, se, correlation, noise, message)

"""Exploration noise drawn in advance per episode (paper section 5, docs/learner.md).

    eps = randn(T, du)                        numpy Generator seeded with `seed`
    eps[:, i] = gaussian_filter1d(eps[:, i], sigma)   temporal smoothing, sigma in steps
    eps[:, i] /= sqrt(var(eps[:, i]))         renormalize to unit variance per dimension

as in the GPS codebase's ``generate_noise`` (its renormalization divides by the
empirical standard deviation, without removing the mean). The executed noise of
step t is then ``noise_scale * chol_t @ eps[t]``. `smoothed_noise` is the one
definition: the controller, its tests and the learner all call it.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

DEFAULT_SIGMA_STEPS = 2.0
SMOOTHING_MODE = "reflect"
"""Boundary handling of the kernel (scipy's default), part of the definition."""


def smoothed_noise(seed: int, T: int, du: int, sigma: float = DEFAULT_SIGMA_STEPS) -> np.ndarray:
    """The unit-variance, temporally smoothed noise sequence of an episode.

    Args:
        seed: non-negative integer seed of `numpy.random.default_rng`.
        T: number of steps (>= 1).
        du: action dimension (>= 1).
        sigma: Gaussian kernel standard deviation in steps; 0 disables smoothing.

    Returns:
        eps: (T, du). With T >= 2 every column has unit empirical variance; with
        T == 1 the single row is returned unsmoothed and unscaled (no variance exists).
    """
    if seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed}")
    if T < 1 or du < 1:
        raise ValueError(f"noise shape: expected T >= 1 and du >= 1, got ({T}, {du})")
    if not (np.isfinite(sigma) and sigma >= 0.0):
        raise ValueError(f"sigma: expected a finite value >= 0 (steps), got {sigma}")
    eps = np.random.default_rng(seed).standard_normal((T, du))
    if T == 1:
        return eps
    if sigma > 0.0:
        eps = gaussian_filter1d(eps, sigma, axis=0, mode=SMOOTHING_MODE)
    return eps / np.sqrt(np.var(eps, axis=0))

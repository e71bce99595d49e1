"""Annealing, resampling and crossover of the annealed particle filter (Deutscher & Reid).

Annealing (the paper's Eqs. 6-7). At layer r the weighting function is raised to a power,
``w_r = w ** beta_r`` (Eq. 6), so in log space ``log w_r = beta_r * log w``. beta_r is chosen so
that the particle survival rate

    alpha(beta) = (sum_i w_i) ** 2 / (N * sum_i w_i ** 2),    w_i = exp(beta * log w_i),

equals the target tau (0.5 in the paper, Eq. 7). alpha is 1 for equal weights and 1/N when one
particle holds all the weight; it falls monotonically as beta grows, so the root is bracketed on
[0, 1000] (the interval of the PARSEC bodytrack reference's bisection) and narrowed.

Resampling draws N indices with replacement with probability proportional to the weights
(multinomial). The cumulative sum's last entry is set to exactly 1 so that rounding can never
send an index past the end.

Crossover (Deutscher, Davison & Reid, CVPR 2001): after resampling, particles are paired at
random and, for a fraction of the pairs, one parameter group (a body part's parameters: a leg,
an arm, the global pose, ...) is swapped between the two, so good sub-solutions found by
different particles can combine.
"""

from functools import lru_cache

import numpy as np

from hmmapf_ros import native
from hmmapf_ros.errors import ConfigError


def survival_rate(log_likelihoods, beta):
    """Return the particle survival rate alpha of the weights ``exp(beta * log w)`` (Eq. 7).

    Parameters
    ----------
    log_likelihoods : numpy.ndarray, shape (n,)
        log w of each particle; -inf for a zero weight.
    beta : float
        The annealing exponent (>= 0).

    Returns
    -------
    float
        (sum w)^2 / (n sum w^2) in [1/n, 1]; 0 if every weight is zero.
    """
    log_w = np.asarray(log_likelihoods, dtype=np.float64)
    finite = np.isfinite(log_w)
    if not finite.any():
        return 0.0
    scaled = beta * log_w[finite]
    scaled -= scaled.max()
    w = np.exp(scaled)
    return float(w.sum() ** 2 / (log_w.size * np.dot(w, w)))


def _survival_rates(shifted_log_w, n, betas):
    """alpha(beta) for many betas at once; shifted_log_w are the finite log w minus their max."""
    w = np.exp(betas[:, None] * shifted_log_w[None, :])
    return w.sum(axis=1) ** 2 / (n * np.einsum('km,km->k', w, w))


def find_beta(log_likelihoods, target_survival=0.5, beta_max=1000.0, tolerance=1e-4,
              max_rounds=12, grid_points=33, backend='auto'):
    """Choose the annealing exponent beta for a target survival rate (Eqs. 6-7).

    alpha(beta) falls monotonically, so the root is bracketed and the bracket narrowed: each
    round evaluates alpha on ``grid_points`` evenly spaced betas at once (one vectorised call
    instead of one per bisection step) and keeps the sub-interval where alpha crosses the
    target, shrinking the bracket 32-fold per round.

    Parameters
    ----------
    log_likelihoods : numpy.ndarray, shape (n,)
        log w of each particle (-inf allowed).
    target_survival : float
        tau, the target survival rate in (0, 1].
    beta_max : float
        Upper end of the search interval.
    tolerance : float
        Stop when the survival rate is within this of the target.
    max_rounds : int
        Narrowing rounds at most.
    grid_points : int
        Betas evaluated per round (>= 3).
    backend : {'auto', 'native', 'numpy'}
        'native' runs the same search in C (:func:`hmmapf_ros.native.find_beta`: one call
        instead of a few dozen numpy operations); 'auto' uses it when it is built. Both give
        the same beta up to rounding.

    Returns
    -------
    float
        beta in [0, beta_max]. 0 if even beta = 0 gives a rate at or below the target (e.g.
        most weights are zero); beta_max if the rate stays above the target up to beta_max
        (all weights nearly equal).
    """
    if not 0.0 < target_survival <= 1.0:
        raise ConfigError(f'target_survival must be in (0, 1], got {target_survival}')
    log_w = np.asarray(log_likelihoods, dtype=np.float64)
    finite = log_w[np.isfinite(log_w)]
    n = log_w.size
    if finite.size == 0 or finite.size / n <= target_survival:
        return 0.0                       # alpha(0) = (alive / n) is already at or below tau
    shifted = finite - finite.max()
    if native.choose(backend, 'numpy') == 'native':
        return float(native.find_beta(shifted, n, target_survival, beta_max, tolerance,
                                      max_rounds, grid_points))
    if _survival_rates(shifted, n, np.array([beta_max]))[0] >= target_survival:
        return float(beta_max)
    low, high = 0.0, float(beta_max)
    for _ in range(max_rounds):
        grid = np.linspace(low, high, grid_points)
        rates = _survival_rates(shifted, n, grid)
        k = int(np.argmax(rates <= target_survival))   # first grid beta at or past the target
        if abs(rates[k] - target_survival) <= tolerance:
            return float(grid[k])
        if abs(rates[k - 1] - target_survival) <= tolerance:
            return float(grid[k - 1])
        low, high = grid[k - 1], grid[k]
    return 0.5 * (low + high)


def normalised_log_weights(log_likelihoods, beta):
    """Return ``log(w^beta / sum w^beta)`` (logsumexp-normalised), -inf for zero weights.

    If every weight is zero the result is uniform (log 1/n): the particle set carries no
    information and the filter keeps it as it is.
    """
    log_w = np.asarray(log_likelihoods, dtype=np.float64)
    n = log_w.size
    finite = np.isfinite(log_w)
    out = np.full(n, -np.inf)
    if not finite.any():
        return np.full(n, -np.log(n))
    scaled = beta * log_w[finite]
    top = scaled.max()
    out[finite] = scaled - (top + np.log(np.exp(scaled - top).sum()))
    return out


def effective_sample_size(log_weights):
    """Return 1 / sum(w_i^2) of normalised log-weights."""
    w = np.exp(np.asarray(log_weights, dtype=np.float64))
    return float(1.0 / np.dot(w, w))


def resample_indices(log_weights, n_draws, rng):
    """Draw indices with replacement, with probability proportional to the weights.

    Parameters
    ----------
    log_weights : numpy.ndarray, shape (n,)
        Normalised (or unnormalised) log-weights; -inf for zero weight.
    n_draws : int
        Number of indices to draw.
    rng : numpy.random.Generator

    Returns
    -------
    numpy.ndarray, shape (n_draws,)
        int64 indices in [0, n).
    """
    log_w = np.asarray(log_weights, dtype=np.float64)
    finite = np.isfinite(log_w)
    if not finite.any():
        return rng.integers(0, log_w.size, size=n_draws)
    w = np.zeros_like(log_w)
    w[finite] = np.exp(log_w[finite] - log_w[finite].max())
    cdf = np.cumsum(w)
    cdf /= cdf[-1]
    cdf[-1] = 1.0
    indices = np.searchsorted(cdf, rng.random(n_draws), side='right')
    return np.minimum(indices, log_w.size - 1)


def crossover(particles, groups, rate, rng):
    """Swap one parameter group between random pairs of particles (Deutscher et al. 2001).

    Parameters
    ----------
    particles : numpy.ndarray, shape (n, d)
        The resampled particle states; not modified.
    groups : sequence of sequence of int
        The parameter groups that may be swapped (indices into d), e.g. one per body part.
    rate : float
        Fraction in [0, 1] of the n // 2 random pairs that exchange a group.
    rng : numpy.random.Generator

    Returns
    -------
    numpy.ndarray, shape (n, d)
        A new array with the swaps applied.
    """
    out = np.array(particles, dtype=np.float64, copy=True)
    n, d = out.shape
    if rate <= 0.0 or n < 2 or not groups:
        return out
    order = rng.permutation(n)
    first, second = order[0:n - 1:2], order[1:n:2]
    swap = rng.random(first.size) < rate
    chosen_group = rng.integers(0, len(groups), size=first.size)
    mask = _group_masks(_as_key(groups), d)[chosen_group] & swap[:, None]   # (pairs, d)
    a, b = out[first], out[second]
    out[first] = np.where(mask, b, a)
    out[second] = np.where(mask, a, b)
    return out


def _as_key(groups):
    """The groups as a tuple of tuples of int (hashable, for :func:`_group_masks`)."""
    if isinstance(groups, tuple) and all(isinstance(g, tuple) for g in groups):
        return groups
    return tuple(tuple(int(c) for c in columns) for columns in groups)


@lru_cache(maxsize=16)
def _group_masks(groups, d):
    """(len(groups), d) bool: row g marks the columns of group g (read-only, cached)."""
    masks = np.zeros((len(groups), d), dtype=bool)
    for g, columns in enumerate(groups):
        masks[g, list(columns)] = True
    masks.flags.writeable = False
    return masks

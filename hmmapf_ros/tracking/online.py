"""What the online adaptations to the person share (beyond the paper).

Both :mod:`hmmapf_ros.tracking.adaptation` (the mean pose) and
:mod:`hmmapf_ros.tracking.body_adaptation` (the limbs) learn from the track's confident frames
(:class:`ConfidenceGate`) by a group-wise random search over the summed weighting functions of
the frames they keep (:func:`group_random_search`).
"""

import numpy as np


class ConfidenceGate:
    """Whether a tracked frame is confident: its best log-weight near the track's recent ones.

    A frame is confident when its best log-weight is no more than ``margin`` below the median
    of the last ``window`` finite ones (the first 3 frames always are).
    """

    def __init__(self, margin, window=30):
        self.margin, self.window = float(margin), int(window)
        self.reset()

    def reset(self):
        """Forget the track's log-weights."""
        self._recent = []

    def __call__(self, best_log_weight):
        """bool: whether this frame is confident (and remember its log-weight)."""
        recent = self._recent
        confident = bool(np.isfinite(best_log_weight)) and (
            len(recent) < 3 or best_log_weight >= np.median(recent) - self.margin)
        if np.isfinite(best_log_weight):
            self._recent = (recent + [float(best_log_weight)])[-self.window:]
        return confident


def group_random_search(score, start, groups, rng, n_candidates, n_iterations, step, bound):
    """Group-wise random search for the parameters that maximise ``score``.

    From ``start``, each iteration draws ``n_candidates`` moves of every group's parameters
    (normal, standard deviation ``step``; clipped to +- ``bound``) and scores them all in one
    call; the best move of every group that beats the current point is combined (the
    weighting function is a sum over the cones' samples, so the groups' gains nearly add), and
    the combination is kept if it scores at least as well as the best single move, else that
    move. The step halves each iteration.

    Parameters
    ----------
    score : callable
        ``score(points (k, d)) -> (k,)``, higher is better.
    start : array_like, shape (d,)
    groups : sequence of sequence of int
        The parameters each candidate moves together.
    rng : numpy.random.Generator
    n_candidates, n_iterations : int
    step, bound : float

    Returns
    -------
    numpy.ndarray, shape (d,)
    """
    current = np.clip(np.asarray(start, dtype=np.float64), -bound, bound)
    current_score = score(current[None, :])[0]
    m = n_candidates
    for _ in range(n_iterations):
        candidates = np.repeat(current[None, :], m * len(groups), axis=0)
        for g, group in enumerate(groups):
            candidates[g * m:(g + 1) * m, list(group)] += step * rng.standard_normal(
                (m, len(group)))
        candidates = np.clip(candidates, -bound, bound)
        scores = score(candidates)
        combined, best_single, best_single_score = current.copy(), None, current_score
        for g, group in enumerate(groups):
            k = g * m + int(np.argmax(scores[g * m:(g + 1) * m]))
            if scores[k] > current_score:
                combined[list(group)] = candidates[k, list(group)]
                if scores[k] > best_single_score:
                    best_single, best_single_score = candidates[k], scores[k]
        if best_single is not None:
            combined_score = score(combined[None, :])[0]
            if combined_score >= best_single_score:
                current, current_score = combined, combined_score
            else:
                current, current_score = best_single.copy(), best_single_score
        step *= 0.5
    return current

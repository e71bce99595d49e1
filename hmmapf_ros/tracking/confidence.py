"""Which tracked frames are confident enough to learn the person from (beyond the paper)."""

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

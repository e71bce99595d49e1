"""Synthetic walking-like pose trials for the activity-model tests (not a test module)."""

from types import SimpleNamespace

import numpy as np

LSHOULDER_RZ = 18


def synth_trials(rng, subjects=('01', '02'), trials_per_subject=2, n_frames=240, fps=60.0,
                 noise_rad=0.01):
    """Make walking-like 31-DOF trials: a ~1 Hz gait cycle in the learned angles.

    The left shoulder twist (index 18) sits on the +-pi seam, the heading and translation drift
    as in a walk, and every angle is wrapped to (-pi, pi] as in the shipped dataset.

    Returns
    -------
    list of SimpleNamespace
        Objects with name, subject, fps, poses (n_frames, 31).
    """
    trials = []
    amp1 = np.abs(rng.normal(0.0, 0.3, 31))
    amp2 = np.abs(rng.normal(0.0, 0.1, 31))
    off1 = rng.uniform(0, 2 * np.pi, 31)
    off2 = rng.uniform(0, 2 * np.pi, 31)
    for s in subjects:
        mean = rng.normal(0.0, 0.3, 31)
        mean[LSHOULDER_RZ] = np.pi - 0.02
        mean[3:6] = 0.0
        for k in range(trials_per_subject):
            t = np.arange(n_frames) / fps
            phase = 2 * np.pi * rng.uniform(0.9, 1.1) * t + rng.uniform(0, 2 * np.pi)
            poses = (mean + amp1 * np.sin(phase[:, None] + off1)
                     + amp2 * np.sin(2 * phase[:, None] + off2)
                     + rng.normal(0.0, noise_rad, (n_frames, 31)))
            poses[:, 2] = rng.uniform(-np.pi, np.pi) + 0.05 * t
            poses[:, 3] = 1.3 * t
            poses[:, 4] = 0.02 * np.sin(phase)
            poses[:, 5] = 0.9 + 0.01 * np.sin(2 * phase)
            ang = np.ones(31, dtype=bool)
            ang[3:6] = False
            poses[:, ang] = np.pi - np.mod(np.pi - poses[:, ang], 2 * np.pi)
            trials.append(SimpleNamespace(name=f'{s}_{k + 1:02d}', subject=s, fps=fps,
                                          poses=poses))
    return trials

"""The estimate's per-marker spread (Estimate.marker_spread_m): known answers, exactly zero for
identical particles, and small where the evidence pins a marker but large where no evidence
reaches it (a limb the weighting never sees)."""

import numpy as np
import pytest

from hmmapf_ros.body import default_body_shape, forward_kinematics, MARKER_NAMES, N_DOF
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.filters import AnnealedParticleFilter, FilterSettings, marker_spread
from hmmapf_ros.filters.propagation import DiffusionPropagator
from hmmapf_ros.filters.state_space import PoseStateSpace

HIDDEN = ('left_elbow', 'left_wrist')          # the left arm below the shoulder


def test_known_answers():
    # two particles a distance d apart, weights w and 1 - w: s = d sqrt(w (1 - w))
    d = np.array([0.3, -0.4, 0.0])             # |d| = 0.5 m
    markers = np.stack([np.zeros((1, 3)), d[None, :]]) + 2.0
    for w in (0.5, 0.25, 0.9):
        spread = marker_spread(markers, np.array([w, 1.0 - w]))
        assert spread.shape == (1,)
        assert spread[0] == pytest.approx(0.5 * np.sqrt(w * (1.0 - w)), rel=1e-12)
    # a particle without weight does not count
    assert marker_spread(markers, np.array([1.0, 0.0]))[0] == 0.0


def test_identical_particles_spread_exactly_zero(rng):
    one = rng.normal(scale=5.0, size=(15, 3))
    weights = rng.dirichlet(np.ones(40))
    spread = marker_spread(np.broadcast_to(one, (40, 15, 3)), weights)
    np.testing.assert_array_equal(spread, np.zeros(15))


def test_equals_the_rms_distance_from_the_weighted_mean(rng):
    markers = rng.normal(size=(30, 15, 3)) * rng.uniform(0.01, 1.0, size=(1, 15, 1))
    weights = rng.dirichlet(np.ones(30))
    mean = np.einsum('i,ikc->kc', weights, markers)
    plain = np.sqrt(np.array([sum(w * np.sum((m[k] - mean[k]) ** 2)
                                  for w, m in zip(weights, markers)) for k in range(15)]))
    np.testing.assert_allclose(marker_spread(markers, weights), plain, rtol=1e-10, atol=0)


def test_bad_shapes_are_refused():
    with pytest.raises(ConfigError, match='marker_spread'):
        marker_spread(np.zeros((4, 15, 2)), np.full(4, 0.25))
    with pytest.raises(ConfigError, match='marker_spread'):
        marker_spread(np.zeros((4, 15, 3)), np.full(3, 1 / 3))


class _SeenMarkers:
    """log w = -0.5 sum ((markers - target) / sigma)^2 over the markers a camera would see."""

    def __init__(self, target, shape, seen, sigma_m=0.03):
        self.target, self.shape, self.seen, self.sigma = target, shape, seen, sigma_m

    def __call__(self, poses):
        markers = forward_kinematics(poses, self.shape).markers[:, self.seen]
        return -0.5 * (((markers - self.target[self.seen]) / self.sigma) ** 2).sum(axis=(1, 2))


def _track(hidden, seed=11, n_frames=15):
    shape = default_body_shape()
    pose = np.zeros(N_DOF)
    pose[4], pose[5] = 0.0, 1.0
    pose[17], pose[23] = -1.45, 1.45           # arms down
    noise = np.full(N_DOF, 0.05)
    noise[3:6] = 0.01
    seen = np.array([k for k, name in enumerate(MARKER_NAMES) if name not in hidden])
    target = forward_kinematics(pose, shape).markers[0]
    tracker = AnnealedParticleFilter(
        PoseStateSpace(), DiffusionPropagator(noise), shape,
        FilterSettings(kind='apf', n_particles=60, n_layers=5), np.random.default_rng(seed))
    tracker.initialise(pose)
    estimates = [tracker.step(_SeenMarkers(target, shape, seen)) for _ in range(n_frames)]
    return np.mean([e.marker_spread_m for e in estimates[5:]], axis=0)


def test_a_limb_no_evidence_reaches_spreads_wider_than_one_the_evidence_pins():
    """The weighting never sees the left elbow and wrist: their particles spread wider than
    when it does, and wider than the right arm's, which it sees. (The annealing keeps half the
    particles alive in every layer, so even a pinned marker spreads by about the diffusion,
    a few centimetres here: the contrast is a factor, not an order of magnitude.)"""
    seeds = (11, 12, 13, 14)
    hidden = [dict(zip(MARKER_NAMES, _track(HIDDEN, seed))) for seed in seeds]
    seen = [dict(zip(MARKER_NAMES, _track((), seed))) for seed in seeds]
    for run in hidden:
        assert run['left_wrist'] > run['right_wrist']
    for name in HIDDEN:
        ratio = np.mean([h[name] / s[name] for h, s in zip(hidden, seen)])
        assert ratio > 1.3, (name, ratio)
    # seen, both arms spread alike; the markers the weighting sees are unaffected
    for run in seen:
        assert 0.75 < run['left_wrist'] / run['right_wrist'] < 1.33
    pinned = [n for n in MARKER_NAMES if n not in HIDDEN and 'left' not in n]
    np.testing.assert_allclose([np.mean([h[n] for h in hidden]) for n in pinned],
                               [np.mean([s[n] for s in seen]) for n in pinned], rtol=0.2)

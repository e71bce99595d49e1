"""Annealing (Eqs. 6-7), resampling, crossover, and the per-layer scalings (Eqs. 10-12)."""

import numpy as np
import pytest

from hmmapf_ros.activity.hmm import GaussianHMM
from hmmapf_ros.body import default_body_shape, forward_kinematics, N_DOF
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.filters import AnnealedParticleFilter, FilterSettings
from hmmapf_ros.filters.annealing import (
    crossover, effective_sample_size, find_beta, normalised_log_weights, resample_indices,
    survival_rate)
from hmmapf_ros.filters.propagation import (
    DiffusionPropagator, draw_states, HmmPropagator, k_step_transition_matrix, layer_scale,
    MAX_TRANSITIONS, transitions_required, walk_markov_chain)
from hmmapf_ros.filters.state_space import PoseStateSpace


# ------------------------------------------------------------------ survival rate and beta
def test_survival_rate_known_answers():
    assert survival_rate(np.zeros(10), 3.0) == pytest.approx(1.0, abs=1e-15)
    one_hot = np.full(10, -np.inf)
    one_hot[3] = -5.0
    assert survival_rate(one_hot, 1.0) == pytest.approx(0.1, abs=1e-15)
    two_of_four = np.array([0.0, 0.0, -np.inf, -np.inf])
    assert survival_rate(two_of_four, 7.0) == pytest.approx(0.5, abs=1e-15)
    assert survival_rate(np.full(4, -np.inf), 1.0) == 0.0


def test_survival_rate_falls_as_beta_grows(rng):
    log_w = -rng.gamma(2.0, 5.0, size=300)
    rates = [survival_rate(log_w, beta) for beta in np.linspace(0, 5, 50)]
    assert rates[0] == pytest.approx(1.0)
    assert np.all(np.diff(rates) <= 1e-12)


@pytest.mark.parametrize('target', [0.2, 0.5, 0.8])
def test_find_beta_hits_the_target_survival_rate(rng, target):
    for _ in range(20):
        log_w = -rng.gamma(2.0, rng.uniform(0.1, 50.0), size=200)
        log_w[rng.random(200) < 0.05] = -np.inf
        beta = find_beta(log_w, target, tolerance=1e-5)
        assert 0.0 < beta < 1000.0
        assert survival_rate(log_w, beta) == pytest.approx(target, abs=1e-5)


def test_find_beta_edge_cases():
    assert find_beta(np.zeros(50), 0.5) == 1000.0       # equal weights: no beta can sharpen
    mostly_zero = np.full(50, -np.inf)
    mostly_zero[:5] = [-1.0, -2.0, -3.0, -4.0, -5.0]    # 10% alive: already below 0.5
    assert find_beta(mostly_zero, 0.5) == 0.0
    with pytest.raises(ConfigError, match='target_survival'):
        find_beta(np.zeros(3), 0.0)


def test_normalised_log_weights():
    log_w = np.array([-1.0, -2.0, -np.inf, -1000.0])
    out = normalised_log_weights(log_w, 2.0)
    assert np.exp(out).sum() == pytest.approx(1.0, abs=1e-12)
    assert out[2] == -np.inf
    np.testing.assert_allclose(out[0] - out[1], 2.0, rtol=0, atol=1e-12)
    uniform = normalised_log_weights(np.full(4, -np.inf), 1.0)
    np.testing.assert_allclose(np.exp(uniform), 0.25, rtol=0, atol=1e-15)
    assert effective_sample_size(uniform) == pytest.approx(4.0)


# ------------------------------------------------------------------ resampling
def test_resampling_is_unbiased(rng):
    weights = np.array([0.5, 0.25, 0.15, 0.1, 0.0])
    with np.errstate(divide='ignore'):
        log_w = np.log(weights)
    n_draws = 200_000
    counts = np.bincount(resample_indices(log_w, n_draws, rng), minlength=5)
    expected = weights * n_draws
    sigma = np.sqrt(n_draws * weights * (1 - weights))
    assert counts[4] == 0
    assert np.all(np.abs(counts[:4] - expected[:4]) < 5 * sigma[:4])


class _AlmostOne:
    """A controlled RNG whose uniforms sit just below 1."""

    def random(self, n):
        return np.full(n, np.nextafter(1.0, 0.0))


def test_resampling_cannot_index_past_the_end():
    # Many tiny weights whose float sum is a hair under the true total.
    log_w = np.log(np.full(1000, 0.1)) + np.linspace(-1e-9, 0.0, 1000)
    indices = resample_indices(log_w, 10, _AlmostOne())
    assert np.all(indices == 999)


def test_resampling_with_no_weight_left_is_uniform(rng):
    indices = resample_indices(np.full(8, -np.inf), 10_000, rng)
    assert indices.min() == 0 and indices.max() == 7
    assert np.bincount(indices).min() > 1000


# ------------------------------------------------------------------ crossover
def test_crossover_swaps_whole_groups_between_pairs(rng):
    particles = rng.normal(size=(40, 6))
    groups = ((0, 1), (2, 3, 4), (5,))
    out = crossover(particles, groups, 1.0, rng)
    assert not np.array_equal(out, particles)
    for columns in groups:
        # each particle's block is some particle's original block, intact
        original = {tuple(row) for row in particles[:, columns]}
        assert {tuple(row) for row in out[:, columns]} == original
    # every column keeps its multiset of values (swaps only)
    np.testing.assert_array_equal(np.sort(out, axis=0), np.sort(particles, axis=0))
    np.testing.assert_array_equal(crossover(particles, groups, 0.0, rng), particles)


def test_crossover_chooses_every_group_equally_often_at_the_given_rate(rng):
    # Particle i holds i in every column: a changed block shows which group a pair swapped.
    n, d, rate, n_draws = 2000, 6, 0.5, 20
    groups = ((0, 1), (2, 3, 4), (5,))
    particles = np.repeat(np.arange(n, dtype=np.float64)[:, None], d, axis=1)
    counts = np.zeros(len(groups), dtype=int)
    for _ in range(n_draws):
        changed = crossover(particles, groups, rate, rng) != particles
        for g, columns in enumerate(groups):
            block = changed[:, columns]
            assert np.all(block.all(axis=1) == block.any(axis=1))     # whole groups only
            counts[g] += block.all(axis=1).sum() // 2                 # two rows per pair
        assert changed.sum(axis=1).max() <= max(len(c) for c in groups)   # one group a pair
    # Each of the n // 2 pairs swaps with probability rate, one group chosen uniformly:
    # counts[g] ~ Binomial(n_pairs, rate / len(groups)); 5 standard deviations either side.
    n_pairs = n_draws * (n // 2)
    p = rate / len(groups)
    np.testing.assert_allclose(counts, n_pairs * p, atol=5 * np.sqrt(n_pairs * p * (1 - p)))


# ------------------------------------------------------------------ Eqs. 10-12
def test_layer_scale_follows_eq_10():
    assert layer_scale(5, 5, 0.5) == 1.0
    assert layer_scale(1, 5, 0.5) == 0.5 ** 4
    assert [layer_scale(r, 5, 0.5) for r in range(5, 0, -1)] == [1, 0.5, 0.25, 0.125, 0.0625]
    with pytest.raises(ConfigError):
        layer_scale(0, 5, 0.5)


def test_transitions_required_matches_eq_12():
    a_ii = np.array([0.5, 0.9, 0.2, 0.999, 1.0, 0.0])
    k = transitions_required(a_ii, 0.6)
    assert list(k[:4]) == [2, 9, 1, 916]          # ceil(log(0.4) / log(a_ii))
    assert k[4] == MAX_TRANSITIONS and k[5] == 1
    # the defining property: K transitions leave with probability >= rho, K - 1 do not
    for a, kk in zip(a_ii[:4], k[:4]):
        assert 1 - a ** kk >= 0.6 > 1 - a ** (kk - 1)
    assert np.all(transitions_required(a_ii, 0.0) == 0)


def test_diffusion_variance_scales_with_the_layer(rng):
    std = np.linspace(0.01, 0.3, 31)
    propagator = DiffusionPropagator(std)
    for layer in (5, 3, 1):
        scale = layer_scale(layer, 5, 0.5)
        # heading 0: the heading frame is the world's, so P's diagonal is the world's
        out, _ = propagator.propagate(np.zeros((100_000, 31)), scale, rng)
        np.testing.assert_allclose(out.var(axis=0), scale * std ** 2, rtol=0.03)


@pytest.mark.parametrize('heading_deg', [90.0, -35.0, 180.0])
def test_translation_noise_is_drawn_in_the_heading_frame(rng, heading_deg):
    # forward 20 mm, left 5 mm, up 2 mm: along the particle's heading, whatever it is
    std = np.zeros(31)
    std[3:6] = [0.02, 0.005, 0.002]
    states = np.zeros((100_000, 31))
    states[:, 2] = np.deg2rad(heading_deg)
    out, _ = DiffusionPropagator(std).propagate(states, 1.0, rng)
    step = out[:, 3:6]
    h = np.deg2rad(heading_deg)
    forward = step[:, :2] @ [np.cos(h), np.sin(h)]
    left = step[:, :2] @ [-np.sin(h), np.cos(h)]
    np.testing.assert_allclose([forward.std(), left.std(), step[:, 2].std()],
                               std[3:6], rtol=0.02)
    assert abs(np.corrcoef(forward, left)[0, 1]) < 0.02
    np.testing.assert_array_equal(out[:, 2], states[:, 2])   # this std is 0: heading kept


def test_hmm_free_noise_turns_with_the_particle(rng):
    hmm = _hmm([[1.0]], [[0.0, 0.0]], [np.eye(2) * 1e-4])
    std = np.zeros(9)
    std[3:6] = [0.02, 0.005, 0.0]
    propagator = HmmPropagator(hmm, std, temperature=0.0)
    states = np.zeros((50_000, 11))
    states[:, 2] = np.pi / 2                      # facing +y: forward is +y
    out, _ = propagator.propagate(states, 1.0, rng)
    np.testing.assert_allclose(out[:, 3:5].std(axis=0), [0.005, 0.02], rtol=0.03)


def _hmm(transmat, means, covars):
    return GaussianHMM.from_params(np.asarray(means, float), np.asarray(covars, float),
                                   np.asarray(transmat, float))


def test_hmm_propagation_stays_near_own_features_when_the_state_is_kept(rng):
    covars = np.stack([np.diag([0.04, 0.01]), np.diag([0.09, 0.16])])
    hmm = _hmm(np.eye(2), [[0.0, 0.0], [5.0, 5.0]], covars)
    propagator = HmmPropagator(hmm, np.full(9, 0.01), temperature=0.6)
    features = np.array([0.3, -0.2])       # nearest state 0, but not its mean
    states = np.tile(np.concatenate([np.zeros(9), features]), (100_000, 1))
    scale = 0.25
    out, final = propagator.propagate(states, scale, rng)
    assert np.all(final == 0)
    np.testing.assert_allclose(out[:, 9:].mean(axis=0), features, rtol=0, atol=0.005)
    np.testing.assert_allclose(np.cov(out[:, 9:].T), scale * covars[0], rtol=0.03, atol=1e-3)  # sampling sd ~2e-4
    np.testing.assert_allclose(out[:, :9].std(axis=0), np.sqrt(scale) * 0.01, rtol=0.03)


def test_hmm_propagation_emits_from_the_new_state(rng):
    covars = np.stack([np.diag([0.04, 0.01]), np.diag([0.09, 0.16])])
    hmm = _hmm([[0.0, 1.0], [1.0, 0.0]], [[0.0, 0.0], [5.0, 5.0]], covars)
    propagator = HmmPropagator(hmm, np.zeros(9), temperature=0.6)
    states = np.zeros((100_000, 11))
    out, final = propagator.propagate(states, 0.5, rng)
    assert np.all(final == 1)
    np.testing.assert_allclose(out[:, 9:].mean(axis=0), [5.0, 5.0], rtol=0, atol=0.01)
    np.testing.assert_allclose(np.cov(out[:, 9:].T), 0.5 * covars[1], rtol=0.03, atol=1e-3)  # sampling sd ~2e-4


def test_hmm_temperature_scales_with_the_layer_eq_11(rng):
    # A 3-state cycle with A_ii = 0.5: after K = 2 transitions from state 0, a quarter of the
    # walks reach state 2; after K = 1, none. rho_T = 0.6 gives K = 2 at r = R and K = 1 at
    # r = 1 (rho = 0.6 / 16, ceil(log(0.9625) / log(0.5)) = 1).
    transmat = [[0.5, 0.5, 0.0], [0.0, 0.5, 0.5], [0.5, 0.0, 0.5]]
    means = [[0.0], [10.0], [20.0]]
    hmm = _hmm(transmat, means, np.full((3, 1, 1), 0.01))
    propagator = HmmPropagator(hmm, np.zeros(9), temperature=0.6)
    states = np.zeros((40_000, 10))
    _, final_first = propagator.propagate(states, layer_scale(5, 5, 0.5), rng)
    _, final_last = propagator.propagate(states, layer_scale(1, 5, 0.5), rng)
    assert np.mean(final_first == 2) == pytest.approx(0.25, abs=0.01)
    assert np.mean(final_last == 2) == 0.0
    assert np.mean(final_last == 1) == pytest.approx(0.5, abs=0.01)


def test_walk_markov_chain_distribution(rng):
    transmat = np.array([[0.1, 0.9], [0.6, 0.4]])
    final = walk_markov_chain(np.zeros(100_000, int), np.full(100_000, 3), transmat, rng)
    expected = np.linalg.matrix_power(transmat, 3)[0]
    np.testing.assert_allclose(np.bincount(final, minlength=2) / 1e5, expected, atol=0.006)


def test_k_step_matrix_is_the_walk_in_one_draw(rng):
    # A sticky state (A_00 = 0.999 asks for K = 916 transitions at rho = 0.6) and two others.
    transmat = np.array([[0.999, 0.001, 0.0], [0.2, 0.3, 0.5], [0.3, 0.3, 0.4]])
    k = transitions_required(np.diagonal(transmat), 0.6)
    assert k.tolist() == [916, 1, 1]
    matrix = k_step_transition_matrix(transmat, k)
    for i in range(3):
        np.testing.assert_allclose(matrix[i], np.linalg.matrix_power(transmat, k[i])[i],
                                   rtol=0, atol=1e-12)
    np.testing.assert_allclose(matrix.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    # The one-draw sampler and the step-by-step walk give the same distribution.
    start = np.repeat(np.arange(3), 30_000)
    cdf = np.cumsum(matrix, axis=1)
    cdf[:, -1] = 1.0
    one_draw = draw_states(cdf[start], rng)
    walked = walk_markov_chain(start, k[start], transmat, rng)
    for i in range(3):
        a = np.bincount(one_draw[start == i], minlength=3) / 30_000
        b = np.bincount(walked[start == i], minlength=3) / 30_000
        np.testing.assert_allclose(a, matrix[i], rtol=0, atol=0.012)
        np.testing.assert_allclose(b, matrix[i], rtol=0, atol=0.012)


def test_hmm_propagation_cost_does_not_grow_with_k(rng):
    """A state with A_ii = 1 - 1e-6 (K = MAX_TRANSITIONS) propagates as a plain one does."""
    hmm = _hmm([[1 - 1e-6, 1e-6], [0.5, 0.5]], [[0.0], [10.0]], np.full((2, 1, 1), 0.01))
    propagator = HmmPropagator(hmm, np.zeros(9), temperature=0.6)
    cdf = propagator.walk_cdf(0.6)
    expected = np.linalg.matrix_power(hmm.transmat_, MAX_TRANSITIONS)[0]
    np.testing.assert_allclose(np.diff(np.concatenate([[0.0], cdf[0]])), expected, rtol=0,
                               atol=1e-12)
    assert propagator.walk_cdf(0.6) is cdf                      # cached per temperature
    _, final = propagator.propagate(np.zeros((20_000, 10)), 1.0, rng)
    assert np.mean(final == 1) == pytest.approx(expected[1], abs=0.01)


# ------------------------------------------------------------------ the filter loop
def _walking_poses(n_frames):
    """A synthetic walk: legs swinging, the pelvis moving forward along x at 1.2 m/s."""
    t = np.arange(n_frames) / 60.0
    poses = np.zeros((n_frames, N_DOF))
    poses[:, 5] = 0.95
    poses[:, 3] = 1.2 * t
    phase = 2 * np.pi * t / 1.1
    poses[:, 7], poses[:, 11] = 0.4 * np.sin(phase), -0.4 * np.sin(phase)
    poses[:, 9] = poses[:, 13] = -0.3 - 0.3 * np.cos(phase)
    poses[:, 17], poses[:, 23] = -1.45, 1.45
    return poses


class _MarkerLikelihood:
    """log w = -0.5 sum ((markers - target) / sigma)^2: a smooth synthetic weighting."""

    def __init__(self, target_markers, shape, sigma_m=0.05):
        self.target, self.shape, self.sigma = target_markers, shape, sigma_m

    def __call__(self, poses):
        markers = forward_kinematics(poses, self.shape).markers
        return -0.5 * (((markers - self.target) / self.sigma) ** 2).sum(axis=(1, 2))


def _run(seed, n_frames=20, settings=None):
    shape = default_body_shape()
    truth = _walking_poses(n_frames)
    noise = np.full(N_DOF, 0.02)
    noise[3:6] = 0.01
    settings = settings or FilterSettings(kind='apf', n_particles=60, n_layers=5)
    tracker = AnnealedParticleFilter(PoseStateSpace(), DiffusionPropagator(noise), shape,
                                     settings, np.random.default_rng(seed))
    tracker.initialise(truth[0])
    estimates = []
    for pose in truth:
        target = forward_kinematics(pose, shape).markers[0]
        estimates.append(tracker.step(_MarkerLikelihood(target, shape)))
    return truth, estimates


def test_same_seed_same_track_bit_for_bit():
    _, first = _run(7)
    _, second = _run(7)
    _, other = _run(8)
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a.particle_poses, b.particle_poses)
        np.testing.assert_array_equal(a.weights, b.weights)
        np.testing.assert_array_equal(a.mean_pose, b.mean_pose)
    assert not np.array_equal(first[-1].particle_poses, other[-1].particle_poses)


def test_apf_follows_a_synthetic_walk_and_reports_its_particle_set():
    truth, estimates = _run(3, n_frames=30)
    shape = default_body_shape()
    errors = [np.linalg.norm(e.mean_markers - forward_kinematics(p, shape).markers[0],
                             axis=1).mean() for e, p in zip(estimates, truth)]
    assert np.mean(errors) < 0.04           # metres: a 4 cm mean marker error
    last = estimates[-1]
    assert last.weights.sum() == pytest.approx(1.0)
    assert 1.0 <= last.effective_sample_size <= 60
    assert last.betas.shape == (5,) and np.all(last.betas > 0)
    assert last.best_log_weight == last.log_likelihoods.max()
    assert {'resampling', 'propagation', 'weighting'} <= set(last.timing_s)


def test_rejected_particles_never_leak_nan():
    shape = default_body_shape()
    tracker = AnnealedParticleFilter(PoseStateSpace(), DiffusionPropagator(np.full(31, 0.01)),
                                     shape, FilterSettings(kind='apf', n_particles=20),
                                     np.random.default_rng(0))
    tracker.initialise(_walking_poses(1)[0])

    def reject_half(poses):
        out = np.zeros(len(poses))
        out[::2] = np.nan
        out[1::4] = -np.inf
        return out

    estimate = tracker.step(reject_half)
    assert np.all(np.isfinite(estimate.mean_pose)) and np.all(np.isfinite(estimate.weights))
    assert estimate.weights.sum() == pytest.approx(1.0)

    everything_rejected = tracker.step(lambda poses: np.full(len(poses), -np.inf))
    assert np.all(np.isfinite(everything_rejected.mean_pose))
    assert everything_rejected.best_log_weight == -np.inf


def test_settings_are_validated():
    with pytest.raises(ConfigError, match='n_layers must be an integer >= 1'):
        FilterSettings(n_layers=0)
    with pytest.raises(ConfigError, match='kind'):
        FilterSettings(kind='sir')
    with pytest.raises(ConfigError, match='temperature'):
        FilterSettings(temperature=1.0)


def test_the_filter_draws_the_learned_noise_or_isotropic_horizontal_noise():
    from hmmapf_ros.filters.propagation import horizontal_noise
    learned = np.zeros(31)
    learned[3:6] = [0.02, 0.007, 0.005]
    iso = horizontal_noise(learned, 'isotropic')
    np.testing.assert_array_equal(iso[3:6], [0.02, 0.02, 0.005])
    np.testing.assert_array_equal(horizontal_noise(learned, 'heading_frame'), learned)
    assert FilterSettings().translation_noise == 'auto'
    with pytest.raises(ConfigError, match='translation_noise'):
        FilterSettings(translation_noise='world')
    with pytest.raises(ConfigError, match="resolve 'auto'"):
        horizontal_noise(learned, 'auto')


def test_auto_translation_noise_is_isotropic_with_two_or_more_cameras():
    from hmmapf_ros.filters.propagation import translation_noise_mode
    assert translation_noise_mode('auto', 1) == 'heading_frame'
    assert translation_noise_mode('auto', 2) == translation_noise_mode('auto', 4) == 'isotropic'
    for mode in ('isotropic', 'heading_frame'):
        assert translation_noise_mode(mode, 1) == translation_noise_mode(mode, 3) == mode
    with pytest.raises(ConfigError, match='translation noise mode'):
        translation_noise_mode('along_y', 2)

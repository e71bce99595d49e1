"""Tests of the Gaussian HMM and its Baum-Welch training (hmmapf_ros.activity.hmm)."""

import itertools

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from hmmapf_ros.activity.hmm import GaussianHMM, kmeans
from hmmapf_ros.errors import ConfigError


def _random_spd(rng, n, d, scale=0.5):
    a = rng.normal(size=(n, d, d))
    return scale * (a @ np.swapaxes(a, 1, 2) / d + 0.3 * np.eye(d))


def _random_transmat(rng, n, stay=0.7):
    a = rng.uniform(size=(n, n)) + stay * n * np.eye(n)
    return a / a.sum(axis=1, keepdims=True)


def _true_model(rng, n=4, d=3, sep=3.0):
    return GaussianHMM.from_params(means=rng.normal(size=(n, d)) * sep,
                                   covars=_random_spd(rng, n, d, 0.3),
                                   transmat=_random_transmat(rng, n))


def _two_sequences(rng, model, lengths=(300, 200)):
    xs = [model.sample(n, rng)[0] for n in lengths]
    return np.concatenate(xs), list(lengths)


def test_baum_welch_matches_hmmlearn(rng):
    """Per-iteration log-likelihood and fitted parameters agree with hmmlearn.

    Both start from the same initial parameters (ours, K-means based). hmmlearn is configured
    to do exactly our updates: ``params='tmc'`` leaves the uniform start distribution fixed,
    ``init_params=''`` keeps the given initial values, ``implementation='log'`` runs the same
    log-space recursions, and its full-covariance M-step
    ``(covars_prior + scatter) / (max(covars_weight - d, 0) + n_k)`` is ours with
    ``covars_prior = psi I`` and ``covars_weight = 1``. ``tol=-inf`` runs every iteration;
    its ``monitor_.history`` holds the log-likelihood of each E-step, as our history does.
    Overlapping states and more states than the data has make EM slow, so many iterations
    are compared.
    """
    hmmlearn_hmm = pytest.importorskip('hmmlearn.hmm')
    X, lengths = _two_sequences(rng, _true_model(rng, n=4, d=3, sep=0.7))
    psi = 1e-2
    ours = GaussianHMM(n_states=6, max_iter=25, tol=1e-9, reg_covar=psi)
    init = ours.initial_parameters(X, lengths, rng)
    ours.fit(X, lengths, init=init)
    n_iter = ours.n_iter_
    assert n_iter >= 10

    ref = hmmlearn_hmm.GaussianHMM(
        n_components=6, covariance_type='full', n_iter=n_iter, tol=-np.inf, params='tmc',
        init_params='', implementation='log', covars_prior=psi * np.eye(3), covars_weight=1,
        min_covar=0.0)
    ref.startprob_ = init['startprob']
    ref.transmat_ = init['transmat']
    ref.means_ = init['means']
    ref.covars_ = init['covars']
    ref.fit(X, lengths)

    ref_history = np.array(ref.monitor_.history)
    assert ref_history.size == n_iter
    np.testing.assert_allclose(ours.log_likelihood_history_, ref_history, rtol=1e-11, atol=0)
    np.testing.assert_allclose(ours.means_, ref.means_, rtol=0, atol=1e-10)
    np.testing.assert_allclose(ours.covars_, ref.covars_, rtol=0, atol=1e-10)
    np.testing.assert_allclose(ours.transmat_, ref.transmat_, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(ours.startprob_, init['startprob'])
    np.testing.assert_allclose(ours.log_likelihood_, ref.score(X, lengths), rtol=1e-11, atol=0)


def test_log_likelihood_and_objective_never_decrease(rng):
    X, lengths = _two_sequences(rng, _true_model(rng, n=5, d=2, sep=1.5), (400, 300, 250))
    model = GaussianHMM(n_states=8, max_iter=40, tol=0.0, reg_covar=1e-3).fit(X, lengths,
                                                                               rng=rng)
    # The penalised objective is what EM provably increases (MAP-EM); the penalty is tiny
    # here, so the plain log-likelihood must not fall either.
    assert np.all(np.diff(model.objective_history_) >= -1e-8)
    assert np.all(np.diff(model.log_likelihood_history_) >= -1e-6)
    assert model.log_likelihood_ >= model.log_likelihood_history_[-1] - 1e-6
    assert model.log_likelihood_history_[-1] > model.log_likelihood_history_[0] + 1.0


def test_forward_backward_match_brute_force_over_all_paths(rng):
    n, d, T = 3, 2, 5
    model = GaussianHMM.from_params(rng.normal(size=(n, d)), _random_spd(rng, n, d),
                                    _random_transmat(rng, n, stay=0.2),
                                    startprob=np.array([0.5, 0.3, 0.2]))
    F = rng.normal(size=(T, d))
    log_b = np.array([[multivariate_normal(model.means_[k], model.covars_[k]).logpdf(f)
                       for k in range(n)] for f in F])
    log_a, log_pi = np.log(model.transmat_), np.log(model.startprob_)
    paths = np.array(list(itertools.product(range(n), repeat=T)))
    path_lp = (log_pi[paths[:, 0]] + log_a[paths[:, :-1], paths[:, 1:]].sum(axis=1)
               + log_b[np.arange(T), paths].sum(axis=1))
    log_alpha, log_beta, ll = model.forward_backward(F)
    np.testing.assert_allclose(ll, logsumexp(path_lp), rtol=1e-12, atol=0)
    for t in range(T):
        for j in range(n):
            on = paths[:, t] == j
            # alpha_t(j) = p(f_1..f_t, s_t = j): marginalise the future of the paths.
            head = (log_pi[paths[on, 0]]
                    + log_a[paths[on, :t], paths[on, 1:t + 1]].sum(axis=1)
                    + log_b[np.arange(t + 1), paths[on, :t + 1]].sum(axis=1))
            tail = (log_a[paths[on, t:-1], paths[on, t + 1:]].sum(axis=1)
                    + log_b[np.arange(t + 1, T), paths[on, t + 1:]].sum(axis=1))
            # Each head repeats n^(T-1-t) times over the enumerated futures.
            np.testing.assert_allclose(log_alpha[t, j],
                                       logsumexp(head) - (T - 1 - t) * np.log(n),
                                       rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(log_alpha[t, j] + log_beta[t, j],
                                       logsumexp(head + tail), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(model.log_likelihood(F), ll, rtol=1e-14, atol=0)


def test_recovers_a_known_hmm_from_its_samples(rng):
    true = GaussianHMM.from_params(
        means=np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]]),
        covars=np.stack([0.3 * np.eye(2), np.diag([0.2, 0.5]), np.diag([0.5, 0.2])]),
        transmat=np.array([[0.90, 0.08, 0.02], [0.05, 0.90, 0.05], [0.10, 0.02, 0.88]]))
    X, lengths = _two_sequences(rng, true, (2000, 1500, 1500))
    fit = GaussianHMM(n_states=3, max_iter=50, tol=1e-6, reg_covar=1e-3).fit(X, lengths,
                                                                              rng=rng)
    cost = ((fit.means_[:, None, :] - true.means_[None, :, :]) ** 2).sum(axis=2)
    rows, cols = linear_sum_assignment(cost)
    perm = cols[np.argsort(rows)]  # perm[i] = true state matched by fitted state i
    np.testing.assert_allclose(fit.means_, true.means_[perm], rtol=0, atol=0.1)
    np.testing.assert_allclose(fit.covars_, true.covars_[perm], rtol=0, atol=0.1)
    np.testing.assert_allclose(fit.transmat_, true.transmat_[np.ix_(perm, perm)], rtol=0,
                               atol=0.03)
    assert fit.log_likelihood_ >= true.log_likelihood(X, lengths) - 1.0


def test_most_likely_state_agrees_with_scipy_loop(rng):
    n, d = 30, 4
    model = GaussianHMM.from_params(rng.normal(size=(n, d)), _random_spd(rng, n, d, 0.2),
                                    _random_transmat(rng, n))
    F = rng.normal(size=(1000, d)) * 1.5
    ref = np.empty((F.shape[0], n))
    for k in range(n):
        ref[:, k] = multivariate_normal(model.means_[k], model.covars_[k]).logpdf(F)
    np.testing.assert_allclose(model.log_emission(F), ref, rtol=1e-10, atol=1e-10)
    states = model.most_likely_state(F)
    assert states.shape == (1000,) and states.dtype.kind == 'i'
    np.testing.assert_array_equal(states, ref.argmax(axis=1))
    assert model.most_likely_state(F[0]).shape == (1,)


def test_emission_cache_follows_new_parameters(rng):
    model = _true_model(rng)
    F = rng.normal(size=(50, 3))
    before = model.log_emission(F)
    model.means_ = model.means_ + 1.0  # a new array: the cache is keyed on identity
    after = model.log_emission(F)
    assert not np.allclose(before, after)
    ref = multivariate_normal(model.means_[0], model.covars_[0]).logpdf(F)
    np.testing.assert_allclose(after[:, 0], ref, rtol=1e-10, atol=1e-10)


def test_sample_is_reproducible_and_follows_the_model(rng):
    model = _true_model(rng, n=3, d=2, sep=5.0)
    seed = int(rng.integers(2**31))
    X1, s1 = model.sample(4000, np.random.default_rng(seed))
    X2, s2 = model.sample(4000, np.random.default_rng(seed))
    np.testing.assert_array_equal(X1, X2)
    np.testing.assert_array_equal(s1, s2)
    assert X1.shape == (4000, 2) and s1.shape == (4000,)
    counts = np.zeros((3, 3))
    np.add.at(counts, (s1[:-1], s1[1:]), 1)
    np.testing.assert_allclose(counts / counts.sum(axis=1, keepdims=True), model.transmat_,
                               rtol=0, atol=0.05)
    for k in range(3):
        np.testing.assert_allclose(X1[s1 == k].mean(axis=0), model.means_[k], rtol=0,
                                   atol=0.15)


def test_no_state_collapses_on_duplicated_points(rng):
    # Many frames on one exact point invite a singular state; the regulariser prevents it.
    X = np.concatenate([rng.normal(size=(200, 2)), np.zeros((100, 2)), rng.normal(size=(200, 2))])
    model = GaussianHMM(n_states=6, max_iter=30, tol=0.0, reg_covar=1e-3).fit(X, rng=rng)
    eig = np.linalg.eigvalsh(model.covars_)
    assert np.all(np.isfinite(model.log_likelihood_history_))
    post_max = X.shape[0]
    assert np.all(eig >= 1e-3 / post_max * (1 - 1e-9))


def test_kmeans_returns_non_empty_clusters(rng):
    X = np.concatenate([np.zeros((50, 2)), np.ones((50, 2)), rng.normal(size=(20, 2)) + 5])
    centres, labels = kmeans(X, 5, rng)
    assert centres.shape == (5, 2)
    assert np.all(np.bincount(labels, minlength=5) > 0)
    for k in range(5):
        np.testing.assert_allclose(centres[k], X[labels == k].mean(axis=0), rtol=0,
                                   atol=1e-12)


def test_fit_is_reproducible_from_its_seed(rng):
    X, lengths = _two_sequences(rng, _true_model(rng))
    a = GaussianHMM(n_states=4, max_iter=5, seed=7).fit(X, lengths)
    b = GaussianHMM(n_states=4, max_iter=5, seed=7).fit(X, lengths)
    np.testing.assert_array_equal(a.means_, b.means_)
    np.testing.assert_array_equal(a.log_likelihood_history_, b.log_likelihood_history_)


@pytest.mark.parametrize('kwargs', [dict(n_states=0), dict(max_iter=0), dict(tol=-1.0),
                                    dict(reg_covar=-1e-3), dict(n_states=2.5)])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ConfigError):
        GaussianHMM(**kwargs)


def test_bad_inputs_are_refused(rng):
    X = rng.normal(size=(20, 2))
    model = GaussianHMM(n_states=3, max_iter=2)
    with pytest.raises(ConfigError, match='lengths must sum'):
        model.fit(X, [10, 5])
    with pytest.raises(ConfigError, match='at least n_clusters'):
        GaussianHMM(n_states=30).fit(X)
    with pytest.raises(ConfigError, match='not fitted'):
        model.most_likely_state(X)
    with pytest.raises(ConfigError, match='positive definite'):
        GaussianHMM.from_params(np.zeros((2, 2)), np.zeros((2, 2, 2)), np.eye(2))
    with pytest.raises(ConfigError, match='sum to 1'):
        GaussianHMM.from_params(np.zeros((2, 2)), np.stack([np.eye(2)] * 2), np.ones((2, 2)))
    fitted = model.fit(X)
    with pytest.raises(ConfigError, match='shape'):
        fitted.most_likely_state(np.zeros((4, 3)))

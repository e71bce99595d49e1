"""A Gaussian hidden Markov model with full covariances, trained by Baum-Welch (Sec. 5, Sec. 7).

The model lambda = (S, A_ij, A_i, p_i(f)) of Sec. 5 has N states, a transition matrix A (N, N),
a start distribution A_i and one multivariate Gaussian emission per state,
p_i(f) = N(f; mu_i, Sigma_i). Training follows Sec. 7 of Darby, Li & Costen (2008):

* the initial means and covariances come from K-means clustering (k-means++ seeding, Lloyd
  iterations; seeded, our own so that empty clusters are handled deterministically);
* the initial transition matrix is uniform random with each row normalised;
* the start distribution A_i is fixed at 1/N and never re-estimated;
* at most `max_iter` (50) Baum-Welch iterations re-estimate A, mu and Sigma over several
  sequences at once (one per training trial), stopping early when the log-likelihood gains
  less than `tol`.

The E-step runs the forward-backward recursions in log space (Rabiner 1989), so no scaling is
needed for long sequences::

    log alpha_t(j) = log sum_i exp(log alpha_{t-1}(i) + log A_ij) + log p_j(f_t)
    log beta_t(i)  = log sum_j exp(log A_ij + log p_j(f_{t+1}) + log beta_{t+1}(j))

(each log-sum-exp is taken with its maximum factored out, which turns it into a matrix-vector
product of numbers in [0, 1]).

Covariance regularisation. Each M-step sets::

    Sigma_k = (sum_t gamma_tk (f_t - mu_k)(f_t - mu_k)^T + psi I) / sum_t gamma_tk

with psi = `reg_covar` (squared feature units, rad^2). This is hmmlearn's full-covariance
update with ``covars_prior = psi I`` and ``covars_weight = 1``, and it is the exact MAP update
for the penalty -1/2 psi tr(Sigma_k^-1) on each state, so EM never decreases the penalised
objective ``log p(F | lambda) - 1/2 psi sum_k tr(Sigma_k^-1)`` (recorded per iteration in
`objective_history_`). The penalty grows without bound as any Sigma_k becomes singular, so no
state can collapse onto a few frames: every eigenvalue of Sigma_k is at least psi / n_k where
n_k is the state's expected frame count. A state whose expected count falls below 1e-10 (it
owns no data) keeps its previous mean and covariance.

For tracking (Sec. 6.2, step 1), :meth:`GaussianHMM.most_likely_state` returns, for each
particle's feature vector, the state whose emission density is highest (the state most likely
to have emitted it under the uniform prior), vectorised over particles with cached inverse
Cholesky factors.
"""

import numpy as np
from scipy.special import logsumexp

from hmmapf_ros.errors import ConfigError

_LOG_2PI = np.log(2.0 * np.pi)
# Pairs of consecutive frames whose (N, N) transition posteriors are summed at once.
_XI_CHUNK = 2048


def _split(X, lengths):
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[0] == 0:
        raise ConfigError(f'X must have shape (n_frames, n_features), got {X.shape}')
    if not np.all(np.isfinite(X)):
        raise ConfigError('X must be finite')
    if lengths is None:
        lengths = [X.shape[0]]
    lengths = np.asarray(lengths)
    if lengths.ndim != 1 or lengths.size == 0 or np.any(lengths < 1) or \
            not np.issubdtype(lengths.dtype, np.integer):
        raise ConfigError(f'lengths must be a 1-D sequence of positive integers, got {lengths}')
    if int(lengths.sum()) != X.shape[0]:
        raise ConfigError(f'lengths must sum to the number of frames {X.shape[0]}, '
                          f'got {int(lengths.sum())}')
    ends = np.cumsum(lengths)
    return X, [(int(e - n), int(e)) for n, e in zip(lengths, ends)]


def kmeans(X, n_clusters, rng, max_iter=100):
    """Seeded K-means: k-means++ seeding then Lloyd iterations.

    An empty cluster is re-seeded at the point farthest from its centre, so exactly
    `n_clusters` non-empty clusters come back whenever X holds that many distinct points.

    Parameters
    ----------
    X : numpy.ndarray, shape (n, d)
    n_clusters : int
    rng : numpy.random.Generator
    max_iter : int

    Returns
    -------
    centres : numpy.ndarray, shape (n_clusters, d)
    labels : numpy.ndarray, shape (n,) int64
    """
    X = np.asarray(X, dtype=np.float64)
    n = X.shape[0]
    if n < n_clusters:
        raise ConfigError(f'K-means needs at least n_clusters = {n_clusters} points, got {n}')
    centres = np.empty((n_clusters, X.shape[1]))
    centres[0] = X[rng.integers(n)]
    d2 = ((X - centres[0]) ** 2).sum(axis=1)
    for k in range(1, n_clusters):
        total = d2.sum()
        idx = rng.choice(n, p=d2 / total) if total > 0 else rng.integers(n)
        centres[k] = X[idx]
        d2 = np.minimum(d2, ((X - centres[k]) ** 2).sum(axis=1))
    labels = np.full(n, -1)
    x2 = (X ** 2).sum(axis=1, keepdims=True)
    for _ in range(max_iter):
        # Squared distances as |x|^2 - 2 x.c + |c|^2: one matrix product instead of (n, k, d).
        dist = x2 - 2.0 * (X @ centres.T) + (centres ** 2).sum(axis=1)
        new = dist.argmin(axis=1)
        counts = np.bincount(new, minlength=n_clusters)
        for k in np.flatnonzero(counts == 0):
            far = int(dist[np.arange(n), new].argmax())
            new[far] = k
            dist[far] = 0.0
            counts = np.bincount(new, minlength=n_clusters)
        if np.array_equal(new, labels):
            break
        labels = new
        for k in range(n_clusters):
            centres[k] = X[labels == k].mean(axis=0)
    return centres, labels


class GaussianHMM:
    """Gaussian HMM with full covariances, Baum-Welch in log space (Sec. 5, 7).

    sklearn/hmmlearn estimator contract: ``__init__`` stores and validates the settings,
    :meth:`fit` learns and returns self, fitted attributes end in ``_``. Treat the fitted
    arrays as read-only (the emission cache is keyed on their identity); make a model from
    stored arrays with :meth:`from_params`.

    Parameters
    ----------
    n_states : int
        N, the number of hidden states (the paper uses 30).
    max_iter : int
        Maximum number of Baum-Welch iterations (50 in the paper).
    tol : float
        Stop when the total log-likelihood (nats, summed over sequences) gains less than this.
    reg_covar : float
        psi, the covariance regularisation (squared feature units), see the module docstring.
    kmeans_max_iter : int
        Lloyd iterations of the K-means initialisation.
    seed : int
        Seed of the generator used by :meth:`fit` when none is passed.

    Attributes
    ----------
    means_ : numpy.ndarray, shape (N, d)
    covars_ : numpy.ndarray, shape (N, d, d)
    transmat_ : numpy.ndarray, shape (N, N)
        A_ij, rows sum to 1.
    startprob_ : numpy.ndarray, shape (N,)
        A_i, fixed at 1/N.
    log_likelihood_history_ : numpy.ndarray, shape (n_iter_,)
        Total log-likelihood of the training data at each iteration's E-step, i.e. under the
        parameters before that iteration's M-step (as hmmlearn's ``monitor_.history``).
    objective_history_ : numpy.ndarray, shape (n_iter_,)
        The penalised objective (log-likelihood - 1/2 psi sum_k tr Sigma_k^-1), same times.
    log_likelihood_ : float
        Total log-likelihood under the final (fitted) parameters.
    n_iter_ : int
    converged_ : bool
        True if the tolerance stopped training before `max_iter`.
    """

    def __init__(self, n_states=30, max_iter=50, tol=1e-2, reg_covar=1e-3,
                 kmeans_max_iter=100, seed=0):
        if not isinstance(n_states, (int, np.integer)) or n_states < 1:
            raise ConfigError(f'n_states must be an integer >= 1, got {n_states!r}')
        if not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
            raise ConfigError(f'max_iter must be an integer >= 1, got {max_iter!r}')
        if not np.isfinite(tol) or tol < 0:
            raise ConfigError(f'tol must be finite and >= 0, got {tol!r}')
        if not np.isfinite(reg_covar) or reg_covar < 0:
            raise ConfigError(f'reg_covar must be finite and >= 0, got {reg_covar!r}')
        if not isinstance(kmeans_max_iter, (int, np.integer)) or kmeans_max_iter < 1:
            raise ConfigError(f'kmeans_max_iter must be an integer >= 1, got {kmeans_max_iter!r}')
        self.n_states = int(n_states)
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.reg_covar = float(reg_covar)
        self.kmeans_max_iter = int(kmeans_max_iter)
        self.seed = seed
        self._cache = None

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_params(cls, means, covars, transmat, startprob=None, **settings):
        """Make a fitted model from parameter arrays (validated).

        Parameters
        ----------
        means : array_like, shape (N, d)
        covars : array_like, shape (N, d, d)
            Symmetric positive definite.
        transmat : array_like, shape (N, N)
            Non-negative rows summing to 1.
        startprob : array_like, shape (N,), optional
            Default uniform 1/N.
        **settings
            Passed to the constructor (n_states is taken from `means`).
        """
        means = np.asarray(means, dtype=np.float64)
        if means.ndim != 2:
            raise ConfigError(f'means must have shape (N, d), got {means.shape}')
        model = cls(n_states=means.shape[0], **settings)
        model._set_params(means, covars, transmat, startprob)
        return model

    def _set_params(self, means, covars, transmat, startprob=None):
        means = np.array(means, dtype=np.float64)
        covars = np.array(covars, dtype=np.float64)
        transmat = np.array(transmat, dtype=np.float64)
        n, d = self.n_states, means.shape[1] if means.ndim == 2 else -1
        if means.shape != (n, d) or d < 1:
            raise ConfigError(f'means must have shape ({n}, d), got {means.shape}')
        if covars.shape != (n, d, d):
            raise ConfigError(f'covars must have shape ({n}, {d}, {d}), got {covars.shape}')
        if transmat.shape != (n, n):
            raise ConfigError(f'transmat must have shape ({n}, {n}), got {transmat.shape}')
        startprob = np.full(n, 1.0 / n) if startprob is None else np.array(startprob, np.float64)
        if startprob.shape != (n,):
            raise ConfigError(f'startprob must have shape ({n},), got {startprob.shape}')
        for name, a in (('means', means), ('covars', covars), ('transmat', transmat),
                        ('startprob', startprob)):
            if not np.all(np.isfinite(a)):
                raise ConfigError(f'{name} must be finite')
        if np.any(transmat < 0) or not np.allclose(transmat.sum(axis=1), 1.0, rtol=0,
                                                   atol=1e-8):
            raise ConfigError('transmat rows must be non-negative and sum to 1')
        if np.any(startprob < 0) or not np.isclose(startprob.sum(), 1.0, rtol=0, atol=1e-8):
            raise ConfigError('startprob must be non-negative and sum to 1')
        if not np.allclose(covars, np.swapaxes(covars, 1, 2), rtol=1e-10, atol=1e-14):
            raise ConfigError('covars must be symmetric')
        try:
            np.linalg.cholesky(covars)
        except np.linalg.LinAlgError:
            raise ConfigError('covars must be positive definite') from None
        self.means_, self.covars_ = means, covars
        self.transmat_, self.startprob_ = transmat, startprob
        self._cache = None

    @property
    def n_features(self):
        """int: d, the dimension of the emitted feature vectors (after fitting)."""
        return self._fitted()[0].shape[1]

    def _fitted(self):
        if getattr(self, 'means_', None) is None:
            raise ConfigError('the HMM is not fitted yet: call fit() or from_params()')
        return self.means_, self.covars_, self.transmat_, self.startprob_

    def _emission_cache(self):
        means, covars, _, _ = self._fitted()
        key = (id(means), id(covars))
        if self._cache is None or self._cache[0] != key:
            n, d = means.shape
            chol = np.linalg.cholesky(covars)
            eye = np.broadcast_to(np.eye(d), covars.shape)
            # W_k = L_k^-T, so that ||(f - mu_k) W_k||^2 = (f - mu_k)^T Sigma_k^-1 (f - mu_k).
            inv_chol_t = np.swapaxes(np.linalg.solve(chol, eye), 1, 2)
            # All states at once: f W_k - mu_k W_k for every k is one (n, d) @ (d, N d) product.
            w_all = np.ascontiguousarray(np.swapaxes(inv_chol_t, 0, 1).reshape(d, n * d))
            mu_w = np.einsum('ki,kij->kj', means, inv_chol_t).reshape(n * d)
            log_norm = -0.5 * d * _LOG_2PI - np.log(
                np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
            self._cache = (key, w_all, mu_w, log_norm, chol)
        return self._cache[1:]

    # ---------------------------------------------------------------- emissions and lookup
    def log_emission(self, F):
        """Emission log-densities log p_k(f) for every frame and state.

        Parameters
        ----------
        F : array_like, shape (n, d) or (d,)

        Returns
        -------
        numpy.ndarray, shape (n, N)
        """
        means = self._fitted()[0]
        F = np.asarray(F, dtype=np.float64)
        F = F[None, :] if F.ndim == 1 else F
        if F.ndim != 2 or F.shape[1] != means.shape[1]:
            raise ConfigError(f'F must have shape (n, {means.shape[1]}), got {F.shape}')
        w_all, mu_w, log_norm, _ = self._emission_cache()
        z = F @ w_all
        z -= mu_w
        z *= z
        return log_norm - 0.5 * z.reshape(F.shape[0], means.shape[0], means.shape[1]).sum(axis=2)

    def most_likely_state(self, F):
        """The state most likely to have emitted each feature vector (Sec. 6.2, step 1).

        argmax_k log N(f; mu_k, Sigma_k), i.e. the state posterior under the uniform prior
        A_i = 1/N, vectorised over the rows of F.

        Parameters
        ----------
        F : array_like, shape (n, d) or (d,)
            Feature vectors, one per particle.

        Returns
        -------
        numpy.ndarray, shape (n,)
            int64 state indices in [0, N).
        """
        return self.log_emission(F).argmax(axis=1)

    # ---------------------------------------------------------------- forward-backward
    def _forward(self, log_b):
        _, _, transmat, startprob = self._fitted()
        n_frames, _ = log_b.shape
        log_alpha = np.empty_like(log_b)
        with np.errstate(divide='ignore'):
            log_alpha[0] = np.log(startprob) + log_b[0]
            for t in range(1, n_frames):
                prev = log_alpha[t - 1]
                m = prev.max()
                log_alpha[t] = m + np.log(np.exp(prev - m) @ transmat) + log_b[t]
        return log_alpha

    def _backward(self, log_b):
        transmat = self._fitted()[2]
        n_frames, _ = log_b.shape
        log_beta = np.empty_like(log_b)
        log_beta[-1] = 0.0
        with np.errstate(divide='ignore'):
            for t in range(n_frames - 2, -1, -1):
                v = log_b[t + 1] + log_beta[t + 1]
                m = v.max()
                log_beta[t] = m + np.log(transmat @ np.exp(v - m))
        return log_beta

    def forward_backward(self, F):
        """Log forward and backward variables of one sequence.

        Parameters
        ----------
        F : array_like, shape (T, d)

        Returns
        -------
        log_alpha : numpy.ndarray, shape (T, N)
            log p(f_1..f_t, s_t = j).
        log_beta : numpy.ndarray, shape (T, N)
            log p(f_{t+1}..f_T | s_t = i).
        log_likelihood : float
            log p(f_1..f_T).
        """
        log_b = self.log_emission(F)
        log_alpha = self._forward(log_b)
        return log_alpha, self._backward(log_b), float(logsumexp(log_alpha[-1]))

    def log_likelihood(self, X, lengths=None):
        """Total log-likelihood sum over sequences of log p(F_s | lambda).

        Parameters
        ----------
        X : array_like, shape (n_frames, d)
            The sequences, concatenated.
        lengths : sequence of int, optional
            Length of each sequence; default one sequence.

        Returns
        -------
        float
        """
        X, spans = _split(X, lengths)
        log_b = self.log_emission(X)
        return float(sum(logsumexp(self._forward(log_b[a:b])[-1]) for a, b in spans))

    # ---------------------------------------------------------------- training
    def initial_parameters(self, X, lengths=None, rng=None):
        """The initial parameters of Sec. 7: K-means means/covariances, random transitions.

        Parameters
        ----------
        X : array_like, shape (n_frames, d)
        lengths : sequence of int, optional
        rng : numpy.random.Generator, optional
            Default ``numpy.random.default_rng(self.seed)``.

        Returns
        -------
        dict
            'means' (N, d), 'covars' (N, d, d), 'transmat' (N, N), 'startprob' (N,).
        """
        X, _ = _split(X, lengths)
        rng = np.random.default_rng(self.seed) if rng is None else rng
        n, d = self.n_states, X.shape[1]
        means, labels = kmeans(X, n, rng, self.kmeans_max_iter)
        covars = np.empty((n, d, d))
        for k in range(n):
            diff = X[labels == k] - means[k]
            covars[k] = (diff.T @ diff + self.reg_covar * np.eye(d)) / diff.shape[0]
            if self.reg_covar == 0 or diff.shape[0] <= d:
                # Too few points for a full-rank scatter: fall back on the global covariance.
                if np.linalg.matrix_rank(covars[k]) < d:
                    covars[k] = np.cov(X.T).reshape(d, d) + 1e-9 * np.eye(d)
        transmat = rng.uniform(size=(n, n))
        transmat /= transmat.sum(axis=1, keepdims=True)
        return {'means': means, 'covars': covars, 'transmat': transmat,
                'startprob': np.full(n, 1.0 / n)}

    def _penalty(self):
        chol = self._emission_cache()[3]
        eye = np.broadcast_to(np.eye(chol.shape[1]), chol.shape)
        inv_chol = np.linalg.solve(chol, eye)
        return -0.5 * self.reg_covar * float((inv_chol ** 2).sum())

    def _estep(self, X, spans):
        log_b = self.log_emission(X)
        with np.errstate(divide='ignore'):
            log_a = np.log(self.transmat_)
        gamma = np.empty_like(log_b)
        xi_sum = np.zeros((self.n_states, self.n_states))
        total = 0.0
        for a, b in spans:
            lb = log_b[a:b]
            log_alpha = self._forward(lb)
            log_beta = self._backward(lb)
            ll = float(logsumexp(log_alpha[-1]))
            if not np.isfinite(ll):
                raise ConfigError('a training sequence has zero likelihood under the model')
            total += ll
            gamma[a:b] = np.exp(log_alpha + log_beta - ll)
            right = lb[1:] + log_beta[1:]
            for c in range(0, b - a - 1, _XI_CHUNK):
                la = log_alpha[c:c + _XI_CHUNK]
                lr = right[c:c + la.shape[0]]
                la = la[:lr.shape[0]]
                xi_sum += np.exp(la[:, :, None] + log_a[None] + lr[:, None, :] - ll).sum(axis=0)
        return gamma, xi_sum, total

    def _mstep(self, X, gamma, xi_sum):
        d = X.shape[1]
        post = gamma.sum(axis=0)
        live = post > 1e-10
        means = self.means_.copy()
        covars = self.covars_.copy()
        means[live] = (gamma.T @ X)[live] / post[live, None]
        scatter = np.empty_like(covars)
        for k in range(means.shape[0]):
            diff = X - means[k]
            scatter[k] = (gamma[:, k, None] * diff).T @ diff
        covars[live] = (scatter[live] + self.reg_covar * np.eye(d)) / post[live, None, None]
        covars = 0.5 * (covars + np.swapaxes(covars, 1, 2))
        rows = xi_sum.sum(axis=1, keepdims=True)
        transmat = np.where(rows > 0, xi_sum / np.where(rows > 0, rows, 1.0), self.transmat_)
        self.means_, self.covars_, self.transmat_ = means, covars, transmat
        self._cache = None

    def fit(self, X, lengths=None, *, rng=None, init=None, callback=None):
        """Train by Baum-Welch over one or several sequences (Sec. 7).

        Parameters
        ----------
        X : array_like, shape (n_frames, d)
            The training feature vectors f, sequences concatenated.
        lengths : sequence of int, optional
            Length of each sequence (e.g. one per trial); default one sequence.
        rng : numpy.random.Generator, optional
            For the initialisation; default ``numpy.random.default_rng(self.seed)``.
        init : dict, optional
            Initial parameters ('means', 'covars', 'transmat', optional 'startprob') instead of
            :meth:`initial_parameters`.
        callback : callable, optional
            ``callback(iteration, log_likelihood)`` after each iteration (progress display).

        Returns
        -------
        GaussianHMM
            self.
        """
        X, spans = _split(X, lengths)
        if init is None:
            init = self.initial_parameters(X, lengths, rng)
        self._set_params(init['means'], init['covars'], init['transmat'],
                         init.get('startprob'))
        history, objective = [], []
        self.converged_ = False
        for it in range(self.max_iter):
            gamma, xi_sum, ll = self._estep(X, spans)
            objective.append(ll + self._penalty())
            history.append(ll)
            self._mstep(X, gamma, xi_sum)
            if callback is not None:
                callback(it + 1, ll)
            if len(history) > 1 and history[-1] - history[-2] < self.tol:
                self.converged_ = True
                break
        self.log_likelihood_history_ = np.array(history)
        self.objective_history_ = np.array(objective)
        self.n_iter_ = len(history)
        self.log_likelihood_ = self.log_likelihood(X, lengths)
        return self

    # ---------------------------------------------------------------- synthesis
    def sample(self, n, rng):
        """Emit a synthetic sequence from the model (start from A_i, move by A_ij, emit).

        Parameters
        ----------
        n : int
            Sequence length.
        rng : numpy.random.Generator

        Returns
        -------
        F : numpy.ndarray, shape (n, d)
            Emitted feature vectors.
        states : numpy.ndarray, shape (n,)
            int64 hidden states.
        """
        means, _, transmat, startprob = self._fitted()
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise ConfigError(f'n must be an integer >= 1, got {n!r}')
        cum_a = np.cumsum(transmat, axis=1)
        cum_a[:, -1] = 1.0
        cum_pi = np.cumsum(startprob)
        cum_pi[-1] = 1.0
        u = rng.uniform(size=n)
        states = np.empty(n, dtype=np.int64)
        states[0] = np.searchsorted(cum_pi, u[0], side='right')
        for t in range(1, n):
            states[t] = np.searchsorted(cum_a[states[t - 1]], u[t], side='right')
        chol = self._emission_cache()[3]
        z = rng.standard_normal((n, means.shape[1]))
        return means[states] + np.einsum('nij,nj->ni', chol[states], z), states

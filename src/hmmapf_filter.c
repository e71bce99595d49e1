/*
 * hmmapf_filter: one annealing layer of the annealed particle filter in C (Darby, Li & Costen
 * 2008, Sec. 6 and 6.2), everything of a layer but the weighting function.
 *
 * A port of the numpy implementation in hmmapf_ros/filters/ (annealing.py, propagation.py,
 * state_space.py), called from hmmapf_ros/filters/native_step.py:
 *
 *   hmmapf_filter_layer   resampling (multinomial, annealing.resample_indices), crossover
 *                         (annealing.crossover), propagation (propagation.diffuse for the
 *                         standard APF; HmmPropagator.propagate for HMM-APF: the most likely
 *                         state, the draw from the K-step walk of Eqs. 11-12, the Gaussian draw
 *                         with the state's Cholesky factor scaled by Eq. 10, the free
 *                         parameters' diffusion in the heading frame) and the state -> pose
 *                         reconstruction of Eqs. 1 and 3 (FeatureStateSpace.to_poses);
 *   hmmapf_filter_anneal  the beta of Eqs. 6-7 for the survival rate tau (hmmapf_find_beta of
 *                         hmmapf_native.c) and the logsumexp-normalised weights w ** beta;
 *   hmmapf_filter_mean    the estimate's weighted mean state (circular for angles,
 *                         state_space.circular_weighted_mean) and its pose.
 *
 * Nothing random happens here: the caller draws every random number with numpy, in the calls,
 * order and shapes of the numpy path, and passes them in, so both paths make the same particles
 * from the same seed (up to the rounding of sums taken in another order, and of libm's exp,
 * sin and cos against numpy's). Nothing of the model is kept here either: the HMM, the PCA
 * subspace, the mean pose and the noise come in with every call, so a model that changes while
 * tracking changes only the arguments.
 *
 * No allocation, no global state, no I/O: every function is re-entrant. ctypes releases the GIL
 * for the call.
 */

#define _POSIX_C_SOURCE 199309L   /* clock_gettime under -std=c99 */

#include <math.h>
#include <stdint.h>
#include <string.h>
#include <time.h>

#define N_DOF 31
#define HEADING_INDEX 2
#define TRANSLATION_START 3

/* The model of one layer: the state space and the propagator, read from the Python objects at
 * every call (keep in step with hmmapf_ros/native.py). */
typedef struct {
    int32_t hmm;                  /* 0: the state is the pose (APF); 1: x = omega' || f */
    int32_t dim;                  /* d, state columns */
    int32_t n_free;               /* diffused columns: d (APF) or 9 (HMM-APF) */
    int32_t n_states;             /* N (HMM-APF) */
    int32_t eta;                  /* feature columns (HMM-APF) */
    int32_t n_learned;            /* learned pose angles (HMM-APF) */
    const double *free_noise_std; /* (n_free,) sqrt of P's diagonal at r = R */
    const double *emission_w;     /* (eta, N * eta): W_k = L_k^-T of every state, side by side */
    const double *emission_mu_w;  /* (N * eta): mu_k W_k */
    const double *emission_log_norm; /* (N,) */
    const double *walk_cdf;       /* (N, N): cumulative rows of A^(K_i) at this layer */
    const double *means;          /* (N, eta) */
    const double *chol;           /* (N, eta, eta): L_k, Sigma_k = L_k L_k^T */
    const double *components;     /* (n_learned, eta): Phi of Eq. 1 */
    const double *epsilon_mean;   /* (n_learned,) */
    const double *mean_pose;      /* (31,) */
    const int32_t *free_index;    /* (n_free,) pose index of each free state column */
    const int32_t *learned_index; /* (n_learned,) pose index of each learned angle */
} hm_filter_model;

/* The layer's random numbers, drawn by numpy as the numpy path draws them. */
typedef struct {
    const double *u_resample;     /* (n,) uniforms of resample_indices, or NULL: */
    const int64_t *indices;       /* (n,) the resampled indices themselves */
    const int64_t *order;         /* (n,) crossover's permutation; NULL: no crossover */
    const double *u_swap;         /* (n / 2,) */
    const int64_t *group;         /* (n / 2,) */
    const double *u_walk;         /* (n,) the walk's uniforms (HMM-APF) */
    const double *z_features;     /* (n, eta) standard normals (HMM-APF) */
    const double *z_free;         /* (n, n_free) standard normals */
} hm_layer_draws;

double hmmapf_find_beta(int64_t m, const double *shifted, int64_t n, double target,
                        double beta_max, double tolerance, int32_t max_rounds,
                        int32_t grid_points);

static double seconds_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* numpy's pairwise summation of a contiguous float64 array (np.sum, np.add.reduce), so that the
 * normalisations below round as numpy's do. */
static double pairwise_sum(const double *a, int64_t n)
{
    if (n < 8) {
        double res = 0.0;
        for (int64_t i = 0; i < n; ++i)
            res += a[i];
        return res;
    }
    if (n <= 128) {
        double r[8];
        int64_t i;
        for (int j = 0; j < 8; ++j)
            r[j] = a[j];
        for (i = 8; i < n - (n % 8); i += 8)
            for (int j = 0; j < 8; ++j)
                r[j] += a[i + j];
        double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; ++i)
            res += a[i];
        return res;
    }
    int64_t n2 = n / 2;
    n2 -= n2 % 8;
    return pairwise_sum(a, n2) + pairwise_sum(a + n2, n - n2);
}

/* ------------------------------------------------------------------ resampling */

/* annealing.resample_indices: index i where cdf[i - 1] <= u < cdf[i] (searchsorted 'right'),
 * cdf the cumulative weights normalised by their total with the last set to exactly 1. cdf is
 * (n,) scratch. Returns -1 if no weight is finite (the caller then draws the indices). */
static int resample(int64_t n, const double *log_weights, const double *u, double *cdf,
                    int64_t *out)
{
    double top = -INFINITY;
    int any = 0;
    for (int64_t i = 0; i < n; ++i)
        if (isfinite(log_weights[i])) {
            if (!any || log_weights[i] > top)
                top = log_weights[i];
            any = 1;
        }
    if (!any)
        return -1;
    double total = 0.0;
    for (int64_t i = 0; i < n; ++i) {
        total += isfinite(log_weights[i]) ? exp(log_weights[i] - top) : 0.0;
        cdf[i] = total;
    }
    for (int64_t i = 0; i < n; ++i)
        cdf[i] /= total;
    cdf[n - 1] = 1.0;
    for (int64_t k = 0; k < n; ++k) {
        int64_t low = 0, high = n;       /* the first index whose cdf exceeds u */
        while (low < high) {
            int64_t mid = low + (high - low) / 2;
            if (cdf[mid] <= u[k])
                low = mid + 1;
            else
                high = mid;
        }
        out[k] = low < n ? low : n - 1;
    }
    return 0;
}

/* ------------------------------------------------------------------ propagation */

/* HmmPropagator step 1: argmax_k log N(f; mu_k, Sigma_k) as GaussianHMM.log_emission computes
 * it, ||f W_k - mu_k W_k||^2 from the model's emission arrays; the first maximum wins. */
static double log_emission(const hm_filter_model *m, const double *f, int32_t k)
{
    const int32_t N = m->n_states, eta = m->eta;
    double z[64];
    /* z_j = sum_i f_i W_k[i, j], summed over i in order for every j at once (independent
     * sums: no chain of dependent additions), then minus (mu_k W_k)_j. */
    for (int32_t j = 0; j < eta; ++j)
        z[j] = 0.0;
    for (int32_t i = 0; i < eta; ++i) {
        const double *w = m->emission_w + (int64_t)i * N * eta + (int64_t)k * eta;
        for (int32_t j = 0; j < eta; ++j)
            z[j] += f[i] * w[j];
    }
    double sq = 0.0;
    for (int32_t j = 0; j < eta; ++j) {
        double v = z[j] - m->emission_mu_w[(int64_t)k * eta + j];
        sq += v * v;
    }
    return m->emission_log_norm[k] - 0.5 * sq;
}

#define MAX_EMISSION_COLUMNS 2048

static int32_t most_likely_state(const hm_filter_model *m, const double *f)
{
    const int64_t columns = (int64_t)m->n_states * m->eta;
    int32_t best = 0;
    double best_value;
    if (columns > MAX_EMISSION_COLUMNS) {     /* one state at a time: same sums, less memory */
        best_value = log_emission(m, f, 0);
        for (int32_t k = 1; k < m->n_states && !isnan(best_value); ++k) {
            double value = log_emission(m, f, k);
            if (value > best_value || isnan(value)) {   /* numpy's argmax: the first NaN wins */
                best = k;
                best_value = value;
            }
        }
        return best;
    }
    /* f W_all for every state at once, as numpy computes it in one (n, d) @ (d, N d) product: row
     * i of W_all scaled by f_i and added to the running sums, i in order, so each column sums
     * as in log_emission. */
    double z[MAX_EMISSION_COLUMNS];
    for (int64_t c = 0; c < columns; ++c)
        z[c] = 0.0;
    for (int32_t i = 0; i < m->eta; ++i) {
        const double *w = m->emission_w + (int64_t)i * columns;
        const double fi = f[i];
        for (int64_t c = 0; c < columns; ++c)
            z[c] += fi * w[c];
    }
    for (int64_t c = 0; c < columns; ++c)
        z[c] -= m->emission_mu_w[c];
    best_value = NAN;
    for (int32_t k = 0; k < m->n_states; ++k) {
        double sq = 0.0;
        for (int32_t j = 0; j < m->eta; ++j)
            sq += z[(int64_t)k * m->eta + j] * z[(int64_t)k * m->eta + j];
        double value = m->emission_log_norm[k] - 0.5 * sq;
        if (k == 0 || value > best_value || (isnan(value) && !isnan(best_value))) {
            best = k;
            best_value = value;
        }
        if (isnan(best_value))
            break;                                      /* numpy's argmax: the first NaN wins */
    }
    return best;
}

/* propagation.diffuse for one particle: x + z * sqrt(scale) P^(1/2), the translation's
 * (forward, left, up) noise turned into the world by the particle's heading. */
static void diffuse_row(const double *x, const double *z, const double *std_scaled, int32_t d,
                        double *out)
{
    double noise[N_DOF];
    for (int32_t j = 0; j < d; ++j)
        noise[j] = z[j] * std_scaled[j];
    double c = cos(x[HEADING_INDEX]), s = sin(x[HEADING_INDEX]);
    double forward = noise[TRANSLATION_START], left = noise[TRANSLATION_START + 1];
    noise[TRANSLATION_START] = c * forward - s * left;
    noise[TRANSLATION_START + 1] = s * forward + c * left;
    for (int32_t j = 0; j < d; ++j)
        out[j] = x[j] + noise[j];
}

/* FeatureStateSpace.to_poses (Eqs. 1, 3 plus the mean pose): omega' in place, the learned
 * angles mean + epsilon_bar + Phi f, not wrapped. */
static void state_to_pose(const hm_filter_model *m, const double *x, double *pose)
{
    if (!m->hmm) {
        memcpy(pose, x, sizeof(double) * N_DOF);
        return;
    }
    for (int32_t j = 0; j < m->n_free; ++j)
        pose[m->free_index[j]] = x[j];
    const double *f = x + m->n_free;
    for (int32_t l = 0; l < m->n_learned; ++l) {
        double dot = 0.0;
        for (int32_t i = 0; i < m->eta; ++i)
            dot += f[i] * m->components[(int64_t)l * m->eta + i];
        int32_t p = m->learned_index[l];
        pose[p] = (m->mean_pose[p] + m->epsilon_mean[l]) + dot;
    }
}

/*
 * One layer before its weighting: resample n particles from states_in by log_weights, apply
 * crossover, propagate at the layer factor scale = tau ** (R - r) (Eqs. 10-12) and rebuild the
 * poses. Writes states_out (n, d), poses_out (n, 31), hmm_states_out (n,) (the state s_j each
 * particle was emitted from; -1 for the APF) and seconds_out[2] (resampling with crossover,
 * propagation with reconstruction). scratch holds n doubles. Returns 0, or -1 if no weight is
 * finite and no indices were given, -2 for inconsistent sizes.
 */
int hmmapf_filter_layer(int64_t n, const hm_filter_model *m, const double *states_in,
                        const double *log_weights, const hm_layer_draws *draws,
                        int32_t n_groups, const uint8_t *group_masks, double crossover_rate,
                        double scale, double *scratch, double *states_out, double *poses_out,
                        int64_t *hmm_states_out, double *seconds_out)
{
    const int32_t d = m->dim;
    if (n < 1 || d > 64 || m->n_free > N_DOF || m->n_free < TRANSLATION_START + 3 ||
        (m->hmm && (m->n_free + m->eta != d || m->n_states < 1 || m->n_learned + m->n_free !=
                    N_DOF)) || (!m->hmm && (d != N_DOF || m->n_free != d)))
        return -2;
    double t0 = seconds_now();
    int64_t *index = hmm_states_out;      /* the resampled indices, until the walk's states */
    if (draws->u_resample) {
        if (resample(n, log_weights, draws->u_resample, scratch, index) != 0)
            return -1;
    } else {
        memcpy(index, draws->indices, sizeof(int64_t) * n);
    }
    for (int64_t i = 0; i < n; ++i)
        memcpy(states_out + i * d, states_in + index[i] * d, sizeof(double) * d);
    if (draws->order && n >= 2 && n_groups > 0 && crossover_rate > 0.0) {
        for (int64_t p = 0; p < n / 2; ++p) {
            if (!(draws->u_swap[p] < crossover_rate))
                continue;
            const uint8_t *mask = group_masks + draws->group[p] * d;
            double *a = states_out + draws->order[2 * p] * d;
            double *b = states_out + draws->order[2 * p + 1] * d;
            for (int32_t j = 0; j < d; ++j)
                if (mask[j]) {
                    double t = a[j];
                    a[j] = b[j];
                    b[j] = t;
                }
        }
    }
    double t1 = seconds_now();
    double root = sqrt(scale);
    double std_scaled[N_DOF];
    for (int32_t j = 0; j < m->n_free; ++j)
        std_scaled[j] = root * m->free_noise_std[j];
    for (int64_t i = 0; i < n; ++i) {
        double *x = states_out + i * d;
        double old[64];
        memcpy(old, x, sizeof(double) * d);
        diffuse_row(old, draws->z_free + i * m->n_free, std_scaled, m->n_free, x);
        if (m->hmm) {
            const int32_t N = m->n_states, eta = m->eta;
            const double *f = old + m->n_free;
            int32_t start = most_likely_state(m, f);                          /* step 1 */
            const double *cdf = m->walk_cdf + (int64_t)start * N;             /* step 2 */
            int32_t final = 0;
            for (int32_t k = 0; k < N; ++k)
                final += cdf[k] <= draws->u_walk[i];
            if (final > N - 1)
                final = N - 1;
            const double *centre = final == start ? f : m->means + (int64_t)final * eta;
            const double *L = m->chol + (int64_t)final * eta * eta;
            const double *z = draws->z_features + i * eta;
            for (int32_t r = 0; r < eta; ++r) {
                double dot = 0.0;
                for (int32_t c = 0; c < eta; ++c)
                    dot += L[r * eta + c] * z[c];
                x[m->n_free + r] = centre[r] + root * dot;
            }
            hmm_states_out[i] = final;
        } else {
            hmm_states_out[i] = -1;
        }
        state_to_pose(m, x, poses_out + i * N_DOF);
    }
    seconds_out[0] = t1 - t0;
    seconds_out[1] = seconds_now() - t1;
    return 0;
}

/* ------------------------------------------------------------------ annealing */

/*
 * Eqs. 6-7 after a layer's weighting: NaN log-weights become -inf (in place), beta is chosen
 * for the survival rate target (annealing.find_beta) and log_weights_out receives
 * log(w ** beta / sum w ** beta) (annealing.normalised_log_weights; uniform if no weight is
 * finite). scratch holds n doubles. Returns beta.
 */
double hmmapf_filter_anneal(int64_t n, double *log_w, double target, double beta_max,
                            double tolerance, int32_t max_rounds, int32_t grid_points,
                            double *scratch, double *log_weights_out)
{
    int64_t m = 0;
    double top = -INFINITY;
    for (int64_t i = 0; i < n; ++i) {
        if (isnan(log_w[i]))
            log_w[i] = -INFINITY;
        if (isfinite(log_w[i])) {
            if (m == 0 || log_w[i] > top)
                top = log_w[i];
            scratch[m++] = log_w[i];
        }
    }
    if (m == 0) {
        for (int64_t i = 0; i < n; ++i)
            log_weights_out[i] = -log((double)n);
        return 0.0;
    }
    double beta = 0.0;
    if ((double)m / (double)n > target) {
        for (int64_t k = 0; k < m; ++k)
            scratch[k] -= top;
        beta = hmmapf_find_beta(m, scratch, n, target, beta_max, tolerance, max_rounds,
                                grid_points);
    }
    double scaled_top = -INFINITY;
    m = 0;
    for (int64_t i = 0; i < n; ++i)
        if (isfinite(log_w[i])) {
            double v = beta * log_w[i];
            if (m == 0 || v > scaled_top)
                scaled_top = v;
            ++m;
        }
    m = 0;
    for (int64_t i = 0; i < n; ++i)
        if (isfinite(log_w[i]))
            scratch[m++] = exp(beta * log_w[i] - scaled_top);
    double norm = scaled_top + log(pairwise_sum(scratch, m));
    for (int64_t i = 0; i < n; ++i)
        log_weights_out[i] = isfinite(log_w[i]) ? beta * log_w[i] - norm : -INFINITY;
    return beta;
}

/* ------------------------------------------------------------------ the estimate */

/*
 * The estimate's weights and mean: weights_out = exp(log_weights) / their sum, mean_state_out
 * the weighted mean of the states (atan2 of the weighted sines and cosines where angle_mask is
 * set), mean_pose_out its pose. scratch holds n doubles.
 */
void hmmapf_filter_mean(int64_t n, const hm_filter_model *m, const double *states,
                        const double *log_weights, const uint8_t *angle_mask, double *scratch,
                        double *weights_out, double *mean_state_out, double *mean_pose_out)
{
    const int32_t d = m->dim;
    for (int64_t i = 0; i < n; ++i)
        scratch[i] = exp(log_weights[i]);
    double total = pairwise_sum(scratch, n);
    for (int64_t i = 0; i < n; ++i)
        weights_out[i] = scratch[i] / total;
    for (int32_t j = 0; j < d; ++j) {
        if (angle_mask[j]) {
            double s = 0.0, c = 0.0;
            for (int64_t i = 0; i < n; ++i) {
                s += weights_out[i] * sin(states[i * d + j]);
                c += weights_out[i] * cos(states[i * d + j]);
            }
            mean_state_out[j] = atan2(s, c);
        } else {
            double v = 0.0;
            for (int64_t i = 0; i < n; ++i)
                v += weights_out[i] * states[i * d + j];
            mean_state_out[j] = v;
        }
    }
    state_to_pose(m, mean_state_out, mean_pose_out);
}

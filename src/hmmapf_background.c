/*
 * hmmapf_background: the per-pixel Gaussian mixture background model in C.
 *
 * The model and its update are Zivkovic's ("Improved adaptive Gaussian mixture model for
 * background subtraction", ICPR 2004; with van der Heijden, Pattern Recognition Letters 27(7),
 * 2006): up to K Gaussians per pixel, each a weight, a mean per channel and one variance, kept
 * in order of decreasing weight. This is the model OpenCV's BackgroundSubtractorMOG2 learns, with
 * the same parameters and decisions, and the tests hold the two to the same foreground masks
 * (hmmapf_ros/evidence/background.py says which one runs). The paper's silhouettes come from
 * such a model, learned per pixel over background images (Darby et al. 2008, section 6.1).
 *
 * Why C: the tracker learns the model from empty-room frames and then keeps it fixed (learning
 * rate 0). A fixed model needs only the classification, which here is a short pass per pixel
 * that stops at the first mode that explains it; the general update (any learning rate) costs
 * about as much as OpenCV's. Called through ctypes, which releases the GIL.
 *
 * Per pixel i (n pixels, C channels, K modes): weights[i*K + k], variances[i*K + k],
 * means[(i*K + k)*C + c], n_modes[i]; image[i*C + c] is 8-bit. No allocation, no global state.
 */

#include <stdint.h>

#define MAX_CHANNELS 4

#if defined(__GNUC__)
#define ALWAYS_INLINE inline __attribute__((always_inline))
#else
#define ALWAYS_INLINE inline
#endif

/* Keep in step with _BackgroundParams in hmmapf_ros/native.py. */
typedef struct {
    float var_threshold;       /* Tb: squared Mahalanobis distance below which a pixel is
                                  explained by a background mode */
    float var_threshold_gen;   /* Tg: ... below which a sample updates a mode (else a new one) */
    float background_ratio;    /* TB: the first modes whose weights sum to this are background */
    float var_init, var_min, var_max;
    float complexity;          /* cT: modes whose weight decays below alpha * cT are removed */
    float shadow_threshold;    /* tau: a shadow is at least this fraction of the background */
    int32_t detect_shadows;
    int32_t shadow_value;      /* the mask value of a shadow (foreground is 255, background 0) */
} hm_background_params;

/* A pixel darker than a background mode by a factor in [tau, 1], with the same colour up to
 * that factor, is a shadow. */
static int is_shadow(const float *x, int channels, int n_modes, const float *w,
                     const float *var, const float *mean, const hm_background_params *p)
{
    float weight = 0.0f;
    for (int k = 0; k < n_modes; k++) {
        const float *mu = mean + k * channels;
        float num = 0.0f, den = 0.0f;
        for (int c = 0; c < channels; c++) {
            num += x[c] * mu[c];
            den += mu[c] * mu[c];
        }
        if (den == 0.0f)
            return 0;
        if (num <= den && num >= p->shadow_threshold * den) {
            float a = num / den, dist2 = 0.0f;
            for (int c = 0; c < channels; c++) {
                float d = a * mu[c] - x[c];
                dist2 += d * d;
            }
            if (dist2 < p->var_threshold * var[k] * a * a)
                return 1;
        }
        weight += w[k];
        if (weight > p->background_ratio)
            return 0;
    }
    return 0;
}

static void swap_modes(int j, int channels, float *w, float *var, float *mean)
{
    float t = w[j]; w[j] = w[j - 1]; w[j - 1] = t;
    t = var[j]; var[j] = var[j - 1]; var[j - 1] = t;
    for (int c = 0; c < channels; c++) {
        t = mean[j * channels + c];
        mean[j * channels + c] = mean[(j - 1) * channels + c];
        mean[(j - 1) * channels + c] = t;
    }
}

/* Learn one frame with learning rate alpha in (0, 1] and write its mask (may be NULL). */
int hmmapf_background_update(int64_t n, int32_t channels, int32_t n_mixtures,
                             const uint8_t *image, float alpha,
                             const hm_background_params *p, float *weights, float *variances,
                             float *means, uint8_t *n_modes, uint8_t *mask)
{
    if (n < 0 || channels < 1 || channels > MAX_CHANNELS || n_mixtures < 1 ||
        n_mixtures > 255 || !(alpha > 0.0f && alpha <= 1.0f))
        return 1;
    const int K = n_mixtures;
    const float keep = 1.0f - alpha, prune = -alpha * p->complexity;
    for (int64_t i = 0; i < n; i++) {
        float *w = weights + i * K, *var = variances + i * K, *mean = means + i * K * channels;
        float x[MAX_CHANNELS];
        for (int c = 0; c < channels; c++)
            x[c] = (float)image[i * channels + c];
        int modes = n_modes[i], background = 0, fits = 0;
        float total = 0.0f;
        for (int k = 0; k < modes; k++) {
            float weight = keep * w[k] + prune;
            int moved = 0;
            if (!fits) {
                float d[MAX_CHANNELS], dist2 = 0.0f;
                for (int c = 0; c < channels; c++) {
                    d[c] = mean[k * channels + c] - x[c];
                    dist2 += d[c] * d[c];
                }
                if (total < p->background_ratio && dist2 < p->var_threshold * var[k])
                    background = 1;
                if (dist2 < p->var_threshold_gen * var[k]) {
                    /* The sample updates this mode, which may then move up the order. */
                    fits = 1;
                    weight += alpha;
                    float g = alpha / weight;
                    for (int c = 0; c < channels; c++)
                        mean[k * channels + c] -= g * d[c];
                    float v = var[k] + g * (dist2 - var[k]);
                    v = v < p->var_min ? p->var_min : v;
                    var[k] = v > p->var_max ? p->var_max : v;
                    for (int j = k; j > 0 && !(weight < w[j - 1]); j--, moved++)
                        swap_modes(j, channels, w, var, mean);
                }
            }
            if (weight < -prune) {     /* too rare to keep */
                weight = 0.0f;
                modes--;
            }
            w[k - moved] = weight;
            total += weight;
        }
        float scale = 1.0f / total;
        for (int k = 0; k < modes; k++)
            w[k] *= scale;
        if (!fits) {
            /* A new mode at the sample, replacing the weakest when all K are in use. */
            int k = modes == K ? K - 1 : modes++;
            if (modes == 1) {
                w[k] = 1.0f;
            } else {
                w[k] = alpha;
                for (int j = 0; j < modes - 1; j++)
                    w[j] *= keep;
            }
            for (int c = 0; c < channels; c++)
                mean[k * channels + c] = x[c];
            var[k] = p->var_init;
            for (int j = modes - 1; j > 0 && !(alpha < w[j - 1]); j--)
                swap_modes(j, channels, w, var, mean);
        }
        n_modes[i] = (uint8_t)modes;
        if (mask)
            mask[i] = background ? 0 : (p->detect_shadows &&
                                         is_shadow(x, channels, modes, w, var, mean, p))
                                            ? (uint8_t)p->shadow_value : 255;
    }
    return 0;
}

/* The mask of a frame under the fixed model: the decisions of the update at learning rate 0,
 * which changes no mode. Most pixels are explained by their first mode. */
static ALWAYS_INLINE void classify(int64_t n, const int channels, int K,
                                   const uint8_t *image, const hm_background_params *p,
                                   const float *weights, const float *variances,
                                   const float *means, const uint8_t *n_modes, uint8_t *mask)
{
    const float Tb = p->var_threshold, Tg = p->var_threshold_gen, TB = p->background_ratio;
    for (int64_t i = 0; i < n; i++) {
        const float *w = weights + i * K, *var = variances + i * K;
        const float *mean = means + i * K * channels;
        float x[MAX_CHANNELS];
        for (int c = 0; c < channels; c++)
            x[c] = (float)image[i * channels + c];
        if (n_modes[i] > 0) {
            /* The common case first: the first mode explains the pixel as background. */
            float dist2 = 0.0f;
            for (int c = 0; c < channels; c++) {
                float d = mean[c] - x[c];
                dist2 += d * d;
            }
            if (dist2 < Tg * var[0] && dist2 < Tb * var[0] && 0.0f < TB) {
                mask[i] = 0;
                continue;
            }
        }
        int background = 0;
        float total = 0.0f;
        for (int k = 0; k < n_modes[i]; k++) {
            float dist2 = 0.0f;
            for (int c = 0; c < channels; c++) {
                float d = mean[k * channels + c] - x[c];
                dist2 += d * d;
            }
            if (total < TB && dist2 < Tb * var[k])
                background = 1;
            if (dist2 < Tg * var[k])
                break;                  /* the mode that explains it: no later mode counts */
            total += w[k];
        }
        mask[i] = background ? 0 : (p->detect_shadows &&
                                     is_shadow(x, channels, n_modes[i], w, var, mean, p))
                                        ? (uint8_t)p->shadow_value : 255;
    }
}

/* classify() for 3 channels, written out: a colour pixel that the first mode explains, the
 * common case, costs a few operations. */
static void classify_colour(int64_t n, int K, const uint8_t *image,
                            const hm_background_params *p, const float *weights,
                            const float *variances, const float *means,
                            const uint8_t *n_modes, uint8_t *mask)
{
    const float Tb = p->var_threshold, Tg = p->var_threshold_gen, TB = p->background_ratio;
    for (int64_t i = 0; i < n; i++) {
        const float *var = variances + i * K, *mean = means + i * K * 3;
        const uint8_t *px = image + i * 3;
        const float x0 = px[0], x1 = px[1], x2 = px[2];
        if (n_modes[i] > 0) {
            float d0 = mean[0] - x0, d1 = mean[1] - x1, d2 = mean[2] - x2;
            float dist2 = d0 * d0 + d1 * d1 + d2 * d2;
            if (dist2 < Tg * var[0] && dist2 < Tb * var[0] && 0.0f < TB) {
                mask[i] = 0;
                continue;
            }
        }
        classify(1, 3, K, px, p, weights + i * K, var, mean, n_modes + i, mask + i);
    }
}

int hmmapf_background_classify(int64_t n, int32_t channels, int32_t n_mixtures,
                               const uint8_t *image, const hm_background_params *p,
                               const float *weights, const float *variances,
                               const float *means, const uint8_t *n_modes, uint8_t *mask)
{
    if (n < 0 || channels < 1 || channels > MAX_CHANNELS || n_mixtures < 1 || n_mixtures > 255)
        return 1;
    /* Constant channel counts let the compiler unroll the inner loops. */
    if (channels == 3)
        classify_colour(n, n_mixtures, image, p, weights, variances, means, n_modes, mask);
    else if (channels == 1)
        classify(n, 1, n_mixtures, image, p, weights, variances, means, n_modes, mask);
    else
        classify(n, channels, n_mixtures, image, p, weights, variances, means, n_modes, mask);
    return 0;
}

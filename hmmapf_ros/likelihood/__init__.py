"""The weighting function of the annealed particle filter (paper section 6.1, Eqs. 8 and 9).

Eq. 8 scores a pose x against image evidence V (a silhouette map and an edge map, both in
[0, 1]) through points {xi} sampled on the projected body model::

    -log p(z | x)  ~  1 / (W |{xi}|) * sum_xi (1 - V(xi))^2                       (Eq. 8)

and, for monocular tracking, the foreground-ratio factor::

    W = (1 - |g_z - g_x| / max(g_z, g_x))^gamma                                    (Eq. 9)

where g_z is the foreground fraction of the silhouette map and g_x that of the pose's
projection; gamma = 0 gives W = 1 (standard APF weighting).

**Projection of a cone (as the reference, PARSEC bodytrack).** Each truncated elliptical cone
is drawn as a quadrilateral: at the cone's mid-point the line of sight from the camera centre is
expressed in the cone frame, the cross-section is mapped to a unit circle (x / s_x, y / s_y) and
the direction perpendicular to the line of sight within it, ``u``, picks the two outline points
``+-r (s_x u_x, s_y u_y)`` of each end section. The four 3D corners (proximal -u, distal -u,
distal +u, proximal +u) are projected with the full camera model (distortion included) and the
quad between them is the cone's image. This was chosen over projecting sampled surface points
because it needs four projections per cone instead of dozens, its samples are evenly spread in
the image, and its two long sides are the cone's silhouette edges, which is what the edge term
samples. It slightly misplaces the outline of a cone seen nearly end-on.

**Samples.** On each quad, with ``a`` the fraction along the axis and ``b`` across it, a point
is the bilinear blend of the corners. The silhouette term uses an ``n_axial x n_across`` grid
of cell centres, ``a = (i + 1/2) / n_axial``, ``b = (j + 1/2) / n_across`` (interior points);
the edge term uses ``n_edge`` points ``a = i / (n_edge - 1)`` on each of the two long sides
(b = 0 and b = 1). Every cone gets the same number of samples (so each cone weighs equally,
unlike the reference's fixed pixel step, which lets the torso dominate). Maps are read by
nearest pixel (the reference's rounding) or bilinearly, at 256 levels: V is taken as
``rint(255 V) / 255`` (within 1/510; the reference keeps its maps as bytes too), so that a map
takes a byte a pixel (:mod:`hmmapf_ros.likelihood.prepared`); a sample outside the image reads
FG = 0 / E = 0, i.e. costs 1 (the reference skips such samples, which rewards leaving the
image). A cone with any corner behind the camera is wholly outside.

**Normalisation.** Per camera c, with all 10 cones' samples pooled,

    e_sil,c  = mean over silhouette samples of (1 - FG)^2
    e_edge,c = mean over edge samples of (1 - E)^2           (0 if ``use_edges`` is False)
    log w    = -(1 / C) * sum_c (e_sil,c + e_edge,c) / W_c

so log w lies in [-2, 0] when W = 1, and it is -inf when W_c = 0. Eq. 8 divides by W, which
has no effect on a pose whose error is exactly 0 (the model wholly inside the silhouette, the
"sitting back" of the paper's section 8); ``ratio_mode='multiply'`` uses instead
``log w = -(1 / C) * sum_c (e_c - log W_c)``, i.e. ``w = W exp(-e)`` per camera.
Annealing raises w to a power beta (Eq. 6), so the overall scale is immaterial.

**g_x.** The foreground fraction of the pose's own silhouette, the union of its cones'
images (``g_x_method='union'``, the default): the sum over cones of the quad's area (half the
cross product of its diagonals) times the fraction of its silhouette samples that fall inside
the image and in no quad of cones 0..k-1, divided by the image area and clipped to 1 (45 quad
tests per sample set, about ten times the cost of a camera's weighting; only computed when
gamma > 0). ``g_x_method='area'`` skips the overlap test and so counts overlapping cones twice,
an overestimate where limbs cross the torso.

**Zero weights.** Non-finite poses (or a pelvis farther than ``MAX_TRANSLATION_M``), poses
outside ``limits`` (when given and ``use_limits``), and self-intersecting poses
(``reject_self_intersection``) get log w = -inf; no NaN is ever returned.

:func:`log_weights` runs one of two implementations that agree to rounding: the C port of
:mod:`hmmapf_ros.native` (one pass per particle, the particles split over
``WeightingSettings.n_threads`` threads; the default when it is built) and a numpy version
vectorised over particles (one Python loop over cameras only). :func:`log_weights_loop` is a
plain per-particle, per-camera, per-sample version for tests, and
:func:`hmmapf_ros.likelihood.reference.dense_log_weights` the dense reference (every pixel of
each cone) that the sampled likelihood's ranking of poses is measured against. :class:`FrameWeighting`
prepares one frame's evidence once for the several calls of an annealing step.
"""

from hmmapf_ros.likelihood.numpy_backend import foreground_ratio_factor
from hmmapf_ros.likelihood.prepared import padded_cost, padded_map
from hmmapf_ros.likelihood.projection import cone_quads
from hmmapf_ros.likelihood.reference import log_weights_loop
from hmmapf_ros.likelihood.settings import (
    BACKENDS, G_X_METHODS, INTERPOLATIONS, MAX_TRANSLATION_M, RATIO_MODES, WeightingSettings,
    WeightingTerms)
from hmmapf_ros.likelihood.weighting import (
    FrameWeighting, log_weights, prepare_evidence, resolve_backend, weighting_terms)

__all__ = ['BACKENDS', 'cone_quads', 'foreground_ratio_factor', 'FrameWeighting', 'G_X_METHODS',
           'INTERPOLATIONS', 'log_weights', 'log_weights_loop', 'MAX_TRANSLATION_M',
           'padded_cost', 'padded_map', 'prepare_evidence', 'RATIO_MODES', 'resolve_backend',
           'weighting_terms', 'WeightingSettings', 'WeightingTerms']

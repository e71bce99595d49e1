"""The numpy implementation of the weighting function, vectorised over particles (Eqs. 8, 9)."""

import numpy as np

from hmmapf_ros.body import forward_kinematics, N_CONES, self_intersecting
from hmmapf_ros.likelihood.prepared import padded_cost, padded_map, VALUE_OF_LEVEL
from hmmapf_ros.likelihood.projection import (
    _bilinear_weights, _ConeFrames, _FAR_PX, _project_quads, _quad_areas)
from hmmapf_ros.likelihood.settings import MAX_TRANSLATION_M, WeightingTerms

def _nearest(cost, uv, width, height, want_inside=True, in_image=False):
    """Nearest-pixel lookup of a padded cost map at shifted sample coordinates.

    Parameters
    ----------
    cost : numpy.ndarray, (H + 2, W + 2)
        Cost map, padded with the cost of an out-of-image sample.
    uv : numpy.ndarray, (2, N, S) float64
        Sample coordinates plus 1.5 (so that the padded pixel is their floor); clobbered.
    width, height : int
        Image size.
    want_inside : bool
        Compute ``inside`` (else it is None).
    in_image : bool
        The caller knows every sample is inside the image (no clipping needed).

    Returns
    -------
    values : numpy.ndarray, (N, S)
        Cost at each sample.
    inside : numpy.ndarray, (N, S) bool or None
        Whether the sample's pixel lies in the image.
    """
    u, v = uv[0], uv[1]
    if not in_image:
        # Clipping keeps far samples on the border and makes the truncating cast a floor.
        np.clip(u, 0.0, width + 1.0, out=u)
        np.clip(v, 0.0, height + 1.0, out=v)
    col = u.astype(np.intp)
    row = v.astype(np.intp)
    inside = None
    if want_inside:
        inside = (col >= 1) & (col <= width) & (row >= 1) & (row <= height)
    row *= width + 2
    row += col
    return np.take(cost.ravel(), row), inside


def _bilinear_cost(padded, uv, width, height):
    """Bilinear lookup of a padded level map at (2, N, S) samples -> ((1 - V)^2, inside)."""
    u, v = uv[0], uv[1]
    inside = (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)
    value = _lookup(padded, u, v, width, height)
    return (1.0 - value) ** 2, inside


def _lookup(padded, u, v, width, height):
    """Read a padded level map (H + 2, W + 2) uint8 bilinearly as V; outside the image is 0."""
    flat = padded.ravel()
    stride = width + 2
    uc = np.clip(u, -1.0, width)
    vc = np.clip(v, -1.0, height)
    u0 = np.floor(uc)
    v0 = np.floor(vc)
    fu = uc - u0
    fv = vc - v0
    i00 = ((v0 + 1.0) * stride + (u0 + 1.0)).astype(np.intp)
    # At the far clip (u0 = W or v0 = H) the fraction is 0, so the neighbour is only guarded.
    du = (u0 < width).astype(np.intp)
    dv = (v0 < height).astype(np.intp) * stride
    m00 = VALUE_OF_LEVEL[flat[i00]]
    m01 = VALUE_OF_LEVEL[flat[i00 + du]]
    m10 = VALUE_OF_LEVEL[flat[i00 + dv]]
    m11 = VALUE_OF_LEVEL[flat[i00 + dv + du]]
    return (1 - fv) * ((1 - fu) * m00 + fu * m01) + fv * ((1 - fu) * m10 + fu * m11)


def _inside_quads(u, v, quads):
    """Whether points (n, P) lie in each convex quad (n, Q, 4, 2) -> (n, P, Q) bool."""
    x0 = quads[:, None, :, :, 0]
    y0 = quads[:, None, :, :, 1]
    x1 = np.roll(x0, -1, axis=-1)
    y1 = np.roll(y0, -1, axis=-1)
    cross = (x1 - x0) * (v[:, :, None, None] - y0) - (y1 - y0) * (u[:, :, None, None] - x0)
    return np.all(cross >= 0, axis=-1) | np.all(cross <= 0, axis=-1)


def foreground_ratio_factor(g_z, g_x, gamma):
    """W of Eq. 9: ``(1 - |g_z - g_x| / max(g_z, g_x))^gamma``.

    Parameters
    ----------
    g_z : float or numpy.ndarray
        Foreground fraction of the image evidence, in [0, 1].
    g_x : float or numpy.ndarray
        Foreground fraction of the pose's projection, in [0, 1] (broadcast with g_z).
    gamma : float
        Exponent >= 0; gamma = 0 gives W = 1 everywhere.

    Returns
    -------
    numpy.ndarray, float64
        W in [0, 1]; 1 where both fractions are 0.
    """
    g_z = np.asarray(g_z, dtype=np.float64)
    g_x = np.asarray(g_x, dtype=np.float64)
    if gamma == 0.0:
        return np.ones(np.broadcast_shapes(g_z.shape, g_x.shape))
    top = np.maximum(g_z, g_x)
    safe = np.where(top > 0.0, top, 1.0)
    ratio = np.where(top > 0.0, np.abs(g_z - g_x) / safe, 0.0)
    return np.clip(1.0 - ratio, 0.0, 1.0) ** gamma


def _combine(e_sil, e_edge, W, use_edges, ratio_mode):
    """log w = -(1 / C) sum_c e_c / W_c (or e_c - log W_c); -inf where any W_c is 0."""
    err = e_sil + e_edge if use_edges else e_sil
    zero = W <= 0.0
    safe_w = np.where(zero, 1.0, W)
    if ratio_mode == 'divide':
        per_camera = err / safe_w
    else:
        per_camera = err - np.log(safe_w)
    out = -np.mean(per_camera, axis=1)
    out[np.any(zero, axis=1)] = -np.inf
    return out


def _weighting_terms_numpy(q, shape, evidence, s, limits):
    """The vectorised numpy implementation of :func:`weighting_terms` (inputs checked)."""
    n = q.shape[0]
    valid = np.all(np.isfinite(q), axis=1)
    valid &= np.all(np.abs(np.where(valid[:, None], q[:, 3:6], 0.0)) <= MAX_TRANSLATION_M, axis=1)
    q = np.where(valid[:, None], q, 0.0)
    geometry = forward_kinematics(q, shape)
    if limits is not None and s.use_limits:
        valid &= limits.contains(q)
    if s.reject_self_intersection:
        valid &= ~self_intersecting(geometry, shape)

    w_sil = _bilinear_weights(*s.silhouette_fractions)
    w_edge = _bilinear_weights(*s.edge_fractions)
    n_cam = len(evidence)
    e_sil = np.empty((n, n_cam))
    e_edge = np.empty((n, n_cam))
    g_x = np.empty((n, n_cam))
    g_z = np.empty(n_cam)
    n_sil = w_sil.shape[0]
    w_sil_t = np.ascontiguousarray(w_sil.T)                       # (4, S_sil)
    w_edge_t = np.ascontiguousarray(w_edge.T)                     # (4, S_edge)
    nearest = s.interpolation == 'nearest'
    union = s.gamma > 0.0 and s.g_x_method == 'union'
    frames = _ConeFrames(geometry, shape)
    for c, ev in enumerate(evidence):
        cam = ev.camera
        uvq, visible = _project_quads(frames, cam)                    # (2, n, 10, 4)
        if not visible.all():
            uvq = np.where(visible[None, :, :, None], uvq, _FAR_PX)
        quads = np.moveaxis(uvq, 0, -1)                               # (n, 10, 4, 2) view
        # Corners as (2, n * 10, 4): u and v blocks, so samples come out contiguous per axis.
        # For nearest lookup the padded pixel is floor(u + 1/2) + 1; as the sample weights sum
        # to 1, the shift is added to the corners.
        corners = (uvq + 1.5 if nearest else uvq).reshape(2, n * N_CONES, 4)
        # Samples are convex blends of the corners: if every corner lies well inside the image,
        # so does every sample, and the lookup needs no clipping (the common case).
        in_image = nearest and corners.size > 0 and \
            1.0 <= corners[0].min() and corners[0].max() < cam.width + 0.5 and \
            1.0 <= corners[1].min() and corners[1].max() < cam.height + 0.5
        uv_sil = corners @ w_sil_t                                   # (2, n * 10, S_sil)
        if union:
            shift = 1.5 if nearest else 0.0
            u_sil = uv_sil[0].reshape(n, N_CONES, n_sil) - shift
            v_sil = uv_sil[1].reshape(n, N_CONES, n_sil) - shift
        if nearest:
            cost, inside = _nearest(padded_cost(ev, 'silhouette'), uv_sil, cam.width, cam.height,
                                    s.gamma > 0.0, in_image)
        else:
            cost, inside = _bilinear_cost(padded_map(ev, 'silhouette'), uv_sil, cam.width,
                                          cam.height)
        e_sil[:, c] = cost.reshape(n, N_CONES * cost.shape[-1]).mean(axis=1)
        if s.use_edges:
            uv_edge = corners @ w_edge_t
            if nearest:
                cost, _ = _nearest(padded_cost(ev, 'edges'), uv_edge, cam.width, cam.height,
                                   False, in_image)
            else:
                cost, _ = _bilinear_cost(padded_map(ev, 'edges'), uv_edge, cam.width, cam.height)
            e_edge[:, c] = cost.reshape(n, N_CONES * cost.shape[-1]).mean(axis=1)
        else:
            e_edge[:, c] = 0.0
        g_z[c] = ev.foreground_fraction
        if s.gamma > 0.0:
            inside = inside.reshape(n, N_CONES, n_sil)
            if union:
                # Drop samples already covered by an earlier cone: count the union once.
                for k in range(1, N_CONES):
                    cover = _inside_quads(u_sil[:, k], v_sil[:, k], quads[:, :k])
                    inside[:, k] &= ~np.any(cover & visible[:, None, :k], axis=-1)
            fraction = np.mean(inside, axis=2)
            with np.errstate(over='ignore', invalid='ignore'):
                area = np.where(fraction > 0.0, _quad_areas(quads) * fraction, 0.0)
            g_x[:, c] = np.minimum(np.sum(area, axis=1) / (cam.width * cam.height), 1.0)
        else:
            g_x[:, c] = np.nan
    W = foreground_ratio_factor(g_z[None, :], np.nan_to_num(g_x), s.gamma)
    out = _combine(e_sil, e_edge, W, s.use_edges, s.ratio_mode)
    out[~valid] = -np.inf
    return WeightingTerms(out, e_sil, e_edge, g_x, g_z, W, valid)

"""A plain per-particle, per-camera, per-sample version of the weighting function, for tests.

It follows the module docstring of :mod:`hmmapf_ros.likelihood` step by step with Python
loops, sharing no code with the vectorised implementations it checks.
"""

import math

import numpy as np

from hmmapf_ros.body import forward_kinematics_loop, N_CONES, self_intersecting
from hmmapf_ros.likelihood.projection import _END_ON_TOL
from hmmapf_ros.likelihood.settings import MAX_TRANSLATION_M
from hmmapf_ros.likelihood.weighting import _check_inputs

# ---------------------------------------------------------------------------- loop version


def _loop_quad(R, t, length, r_prox, r_dist, sx, sy, camera):
    mid = t + R[:, 2] * (0.5 * length)
    sight = R.T @ (mid - camera.t_world_cam)
    dx, dy = sight[0] / sx, sight[1] / sy
    norm = math.hypot(dx, dy)
    if norm > _END_ON_TOL:
        ux, uy = -dy / norm, dx / norm
    else:
        ux, uy = 1.0, 0.0
    side = R[:, 0] * (sx * ux) + R[:, 1] * (sy * uy)
    far = t + R[:, 2] * length
    corners = [t - r_prox * side, far - r_dist * side, far + r_dist * side, t + r_prox * side]
    quad = []
    for p in corners:
        with np.errstate(over='ignore', invalid='ignore'):
            uv, in_front = camera.project(p)
        if not in_front or not (math.isfinite(uv[0]) and math.isfinite(uv[1])):
            return None
        quad.append((float(uv[0]), float(uv[1])))
    return quad


def _loop_point(quad, a, b):
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = quad
    u = (1 - a) * (1 - b) * x0 + a * (1 - b) * x1 + a * b * x2 + (1 - a) * b * x3
    v = (1 - a) * (1 - b) * y0 + a * (1 - b) * y1 + a * b * y2 + (1 - a) * b * y3
    return u, v


def _loop_levels(image):
    """The map as the weighting reads it: 256 levels, V rounded to the nearest multiple of
    1/255 (written out here apart from :func:`hmmapf_ros.likelihood.prepared.levels`)."""
    out = np.empty(image.shape)
    for index, value in np.ndenumerate(image):
        out[index] = round(min(max(float(value), 0.0), 1.0) * 255.0) / 255.0
    return out


def _loop_read(image, u, v, interpolation):
    height, width = image.shape

    def pixel(x, y):
        if 0 <= x < width and 0 <= y < height:
            return float(image[y, x])
        return 0.0

    if interpolation == 'nearest':
        return pixel(math.floor(u + 0.5), math.floor(v + 0.5))
    u = min(max(u, -1.0), float(width))
    v = min(max(v, -1.0), float(height))
    x, y = math.floor(u), math.floor(v)
    fu, fv = u - x, v - y
    return ((1 - fv) * ((1 - fu) * pixel(x, y) + fu * pixel(x + 1, y))
            + fv * ((1 - fu) * pixel(x, y + 1) + fu * pixel(x + 1, y + 1)))


def _loop_inside(u, v, quad):
    signs = []
    for k in range(4):
        x0, y0 = quad[k]
        x1, y1 = quad[(k + 1) % 4]
        signs.append((x1 - x0) * (v - y0) - (y1 - y0) * (u - x0))
    return all(s >= 0 for s in signs) or all(s <= 0 for s in signs)


def log_weights_loop(poses, shape, evidence, settings=None, limits=None):
    """Plain-loop reference version of :func:`log_weights` (slow; for tests).

    Loops over particles, cameras, cones and samples one at a time, using the per-pose
    forward kinematics of :func:`hmmapf_ros.body.forward_kinematics_loop`.

    Parameters
    ----------
    poses, shape, evidence, settings, limits
        As for :func:`log_weights`.

    Returns
    -------
    numpy.ndarray, (n,) float64
    """
    q, evidence, s = _check_inputs(poses, evidence, settings, limits)
    sil_a, sil_b = s.silhouette_fractions
    edge_a, edge_b = s.edge_fractions
    lengths = shape.cone_axis_lengths_m
    out = np.empty(q.shape[0])
    maps = [(_loop_levels(ev.silhouette), _loop_levels(ev.edges)) for ev in evidence]
    for i, pose in enumerate(q):
        if not all(math.isfinite(x) for x in pose) or \
                any(abs(x) > MAX_TRANSLATION_M for x in pose[3:6]):
            out[i] = -math.inf
            continue
        if limits is not None and s.use_limits and not limits.contains(pose)[0]:
            out[i] = -math.inf
            continue
        geometry = forward_kinematics_loop(pose, shape)
        if s.reject_self_intersection and self_intersecting(geometry, shape)[0]:
            out[i] = -math.inf
            continue
        total = 0.0
        rejected = False
        for ev, (silhouette, edges) in zip(evidence, maps):
            cam = ev.camera
            sil_sum, sil_count, edge_sum, edge_count = 0.0, 0, 0.0, 0
            area_sum = 0.0
            quads = []
            for k in range(N_CONES):
                quads.append(_loop_quad(
                    geometry.R_world_part[0, k], geometry.t_world_part[0, k], lengths[k],
                    shape.radii_m[k, 0], shape.radii_m[k, 1], shape.scales[k, 0],
                    shape.scales[k, 1], cam))
            for k, quad in enumerate(quads):
                n_inside = 0
                for a, b in zip(sil_a, sil_b):
                    sil_count += 1
                    if quad is None:
                        sil_sum += 1.0
                        continue
                    u, v = _loop_point(quad, a, b)
                    fg = _loop_read(silhouette, u, v, s.interpolation)
                    sil_sum += (1.0 - fg) ** 2
                    if -0.5 <= u < cam.width - 0.5 and -0.5 <= v < cam.height - 0.5:
                        if s.g_x_method == 'union' and any(
                                quads[j] is not None and _loop_inside(u, v, quads[j])
                                for j in range(k)):
                            continue
                        n_inside += 1
                for a, b in zip(edge_a, edge_b):
                    edge_count += 1
                    if quad is None:
                        edge_sum += 1.0
                        continue
                    u, v = _loop_point(quad, a, b)
                    e = _loop_read(edges, u, v, s.interpolation)
                    edge_sum += (1.0 - e) ** 2
                if quad is not None:
                    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = quad
                    area = 0.5 * abs((x2 - x0) * (y3 - y1) - (y2 - y0) * (x3 - x1))
                    area_sum += area * n_inside / len(sil_a)
            err = sil_sum / sil_count
            if s.use_edges:
                err += edge_sum / edge_count
            w = 1.0
            if s.gamma > 0.0:
                g_x = min(area_sum / (cam.width * cam.height), 1.0)
                g_z = ev.foreground_fraction
                top = max(g_z, g_x)
                ratio = abs(g_z - g_x) / top if top > 0.0 else 0.0
                w = min(max(1.0 - ratio, 0.0), 1.0) ** s.gamma
            if w <= 0.0:
                rejected = True
            elif s.ratio_mode == 'divide':
                total += err / w
            else:
                total += err - math.log(w)
        out[i] = -math.inf if rejected else -total / len(evidence)
    return out


# ---------------------------------------------------------------------------- dense version


def _dense_cone_costs(sil_cost, edge_cost, quad, width, height):
    """Mean silhouette cost over every pixel of one quad and mean edge cost along its sides.

    ``sil_cost`` and ``edge_cost`` are (H, W) maps of (1 - V)^2; a pixel outside the image
    costs 1. The pixels are those whose centre lies in the quad (its centroid's pixel when none
    does); the sides are the two long ones (corners 0-1 and 3-2), read every half pixel.
    """
    q = np.asarray(quad)
    x0, y0 = np.floor(q.min(axis=0)).astype(int)
    x1, y1 = np.ceil(q.max(axis=0)).astype(int)
    # A quad far larger than the image (a cone grazing the camera) is clipped to a margin.
    x0, x1 = max(x0, -width), min(x1, 2 * width)
    y0, y1 = max(y0, -height), min(y1, 2 * height)
    xs, ys = np.meshgrid(np.arange(x0, x1 + 1), np.arange(y0, y1 + 1))
    xs, ys = xs.ravel(), ys.ravel()
    cross = [(q[(k + 1) % 4, 0] - q[k, 0]) * (ys - q[k, 1])
             - (q[(k + 1) % 4, 1] - q[k, 1]) * (xs - q[k, 0]) for k in range(4)]
    cross = np.stack(cross)
    inside = np.all(cross >= 0, axis=0) | np.all(cross <= 0, axis=0)
    if not inside.any():
        centre = q.mean(axis=0)
        xs, ys = np.floor(centre + 0.5).astype(int)[:, None]
        inside = np.ones(1, bool)

    def read(cost, x, y):
        out = np.ones(x.shape)
        ok = (x >= 0) & (x < width) & (y >= 0) & (y < height)
        out[ok] = cost[y[ok], x[ok]]
        return out

    e_sil = float(read(sil_cost, xs[inside], ys[inside]).mean())
    side_costs = []
    for a, b in ((q[0], q[1]), (q[3], q[2])):
        steps = max(int(np.ceil(2.0 * np.hypot(*(b - a)))), 1)
        f = np.linspace(0.0, 1.0, steps + 1)[:, None]
        p = np.floor(a + f * (b - a) + 0.5).astype(int)
        side_costs.append(read(edge_cost, p[:, 0], p[:, 1]))
    return e_sil, float(np.concatenate(side_costs).mean())


def dense_log_weights(poses, shape, evidence):
    """The weighting function with every pixel of each projected cone: the dense reference.

    Where the weighting function reads ``(1 - V)^2`` at a few samples per cone, this reads it
    at every pixel of each cone's quad (silhouette term) and every half pixel along its two
    long sides (edge term), by nearest pixel; each cone weighs equally, as in the sampled
    version, and a cone that is not wholly in front of the camera costs 1. With W = 1 (no
    foreground-ratio factor) and no rejection of poses::

        log w = -(1 / C) sum_c (mean_k e_sil,c,k + mean_k e_edge,c,k)    (Eq. 8, dense)

    The sampled likelihood estimates this; how well it ranks poses as this does is what the
    benchmark ``benchmarks/bench_weighting.py`` and the rank test measure.

    Parameters
    ----------
    poses : array_like, (n, 31) or (31,)
    shape : BodyShape
    evidence : sequence of CameraEvidence

    Returns
    -------
    numpy.ndarray, (n,) float64
        log w in [-2, 0] (finite poses only; others get -inf).
    """
    from hmmapf_ros.body import forward_kinematics
    from hmmapf_ros.likelihood.projection import cone_quads
    q, evidence, _ = _check_inputs(poses, evidence, None, None)
    ok = np.all(np.isfinite(q), axis=1)
    geometry = forward_kinematics(np.where(ok[:, None], q, 0.0), shape)
    total = np.zeros(q.shape[0])
    for ev in evidence:
        cam = ev.camera
        sil_cost = (1.0 - ev.silhouette.astype(np.float64)) ** 2
        edge_cost = (1.0 - ev.edges.astype(np.float64)) ** 2
        quads, visible = cone_quads(geometry, shape, cam)
        for i in range(q.shape[0]):
            err = 0.0
            for k in range(N_CONES):
                if not visible[i, k]:
                    err += 2.0
                    continue
                e_sil, e_edge = _dense_cone_costs(sil_cost, edge_cost, quads[i, k], cam.width,
                                                  cam.height)
                err += e_sil + e_edge
            total[i] += err / N_CONES
    out = -total / len(evidence)
    out[~ok] = -np.inf
    return out

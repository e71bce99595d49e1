"""Per-particle cost of the native weighting function, side by side with an older build.

    python -P benchmarks/bench_weighting.py --old-commit c4e5521 [--repeats 9]
    python -P benchmarks/bench_weighting.py --old-library /tmp/old/libhmmapf_native.so

Setting: the shipped 4-camera rig (``config/rig_4cam.yaml``, 640x480) around frame 0 of
held-out trial 07_01, cone-model evidence (rasterised silhouette, edge map of a flat rendering)
at evidence scale 0.5 (the tracker's default, 320x240 maps) and 1.0; particles are the true pose
plus the tracker-like spread of ``particles()``. For each scale and particle count, calls of the
old library (ABI 4, its own argument layout, its default settings: 8 x 4 silhouette and 2 x 10
edge samples a cone) and of the current one (the current defaults, one thread and
``--threads``) are interleaved, ``--repeats`` rounds; the figure is the median over rounds of
microseconds per particle evaluation (4 cameras). ``--old-commit`` builds that commit's
``src/hmmapf_native.c`` into a temporary directory with the flags of its CMakeLists.txt
(``-O2 -fno-fast-math``, C99).

Then the likelihood's rank agreement with the dense reference
(:func:`hmmapf_ros.likelihood.reference.dense_log_weights`: every pixel of each projected cone
and of its two outline sides) on ``--rank-poses`` perturbed poses of 3 frames, Spearman's rho,
old and new, at each scale.
"""

import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

import argparse  # noqa: E402
import ctypes  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402

from hmmapf_ros import native  # noqa: E402
from hmmapf_ros.body import default_body_shape, JointLimits  # noqa: E402
from hmmapf_ros.camera.rig import load_rig  # noqa: E402
from hmmapf_ros.evaluation.experiments import cpu_model, git_commit  # noqa: E402
from hmmapf_ros.evidence import CameraEvidence, edge_map  # noqa: E402
from hmmapf_ros.likelihood import FrameWeighting, WeightingSettings  # noqa: E402
from hmmapf_ros.likelihood.reference import dense_log_weights  # noqa: E402
from hmmapf_ros.mocap.dataset import load_motion_dataset  # noqa: E402
from hmmapf_ros.render.cone_raster import rasterise_silhouette, render_cone_image  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
N_DOF, N_CONES = 31, 10


# ---------------------------------------------------------------- the old library (ABI 4)

class _OldBody(ctypes.Structure):
    _fields_ = [('lengths_m', ctypes.c_double * 18),
                ('cone_axis_lengths_m', ctypes.c_double * N_CONES),
                ('radii_m', ctypes.c_double * (2 * N_CONES)),
                ('scales', ctypes.c_double * (2 * N_CONES))]


class _OldCamera(ctypes.Structure):
    _fields_ = [('R_world_cam', ctypes.c_double * 9), ('t_world_cam', ctypes.c_double * 3),
                ('K', ctypes.c_double * 9), ('D', ctypes.c_double * 8),
                ('n_distortion', ctypes.c_int32), ('width', ctypes.c_int32),
                ('height', ctypes.c_int32), ('reserved', ctypes.c_int32),
                ('g_z', ctypes.c_double), ('silhouette', ctypes.c_void_p),
                ('edges', ctypes.c_void_p)]


class _OldSettings(ctypes.Structure):
    _fields_ = [(name, ctypes.c_int32) for name in (
        'n_sil', 'n_edge_samples', 'use_edges', 'bilinear', 'union_g_x', 'divide', 'use_limits',
        'reject_self_intersection')] + [
        ('gamma', ctypes.c_double), ('sil_weights', ctypes.c_void_p),
        ('edge_weights', ctypes.c_void_p), ('lower', ctypes.c_double * N_DOF),
        ('upper', ctypes.c_double * N_DOF)]


def _corner_weights(a, b):
    return np.ascontiguousarray(np.stack([(1 - a) * (1 - b), a * (1 - b), a * b, (1 - a) * b],
                                         axis=1))


class OldWeighting:
    """The ABI-4 library's hmmapf_weighting_terms with its defaults (8 x 4, 2 x 10 samples)."""

    def __init__(self, path, shape, evidence, limits):
        self.lib = ctypes.CDLL(path)
        self.lib.hmmapf_native_abi.restype = ctypes.c_int
        if self.lib.hmmapf_native_abi() != 4:
            raise SystemExit(f'{path} is not ABI 4')
        p = ctypes.c_void_p
        self.lib.hmmapf_weighting_terms.restype = ctypes.c_int
        self.lib.hmmapf_weighting_terms.argtypes = [
            ctypes.c_int64, p, ctypes.POINTER(_OldBody), ctypes.POINTER(_OldSettings),
            ctypes.c_int32, ctypes.POINTER(_OldCamera)] + [p] * 6
        body = _OldBody()
        body.lengths_m[:] = [float(x) for x in shape.lengths_m]
        body.cone_axis_lengths_m[:] = [float(x) for x in shape.cone_axis_lengths_m]
        body.radii_m[:] = [float(x) for x in np.ravel(shape.radii_m)]
        body.scales[:] = [float(x) for x in np.ravel(shape.scales)]
        a, b = np.meshgrid((np.arange(8) + 0.5) / 8, (np.arange(4) + 0.5) / 4, indexing='ij')
        self.keep = [_corner_weights(a.ravel(), b.ravel()),
                     _corner_weights(np.tile(np.linspace(0, 1, 10), 2), np.repeat([0.0, 1.0], 10))]
        s = _OldSettings(n_sil=32, n_edge_samples=20, use_edges=1, bilinear=0, union_g_x=1,
                         divide=1, use_limits=1, reject_self_intersection=1, gamma=0.0,
                         sil_weights=self.keep[0].ctypes.data,
                         edge_weights=self.keep[1].ctypes.data)
        s.lower[:] = [float(x) for x in limits.lower]
        s.upper[:] = [float(x) for x in limits.upper]
        cams = (_OldCamera * len(evidence))()
        for c, ev in enumerate(evidence):
            cam = ev.camera
            item = cams[c]
            item.R_world_cam[:] = [float(x) for x in np.ravel(cam.R_world_cam)]
            item.t_world_cam[:] = [float(x) for x in cam.t_world_cam]
            item.K[:] = [float(x) for x in np.ravel(cam.K)]
            d = np.zeros(8)
            d[:cam.D.size] = cam.D
            item.D[:] = [float(x) for x in d]
            item.n_distortion, item.width, item.height = cam.D.size, cam.width, cam.height
            item.g_z = float(ev.foreground_fraction)
            maps = []
            for name in ('silhouette', 'edges'):      # ABI 4: float32, padded with 0
                value = getattr(ev, name)
                padded = np.zeros((value.shape[0] + 2, value.shape[1] + 2), np.float32)
                padded[1:-1, 1:-1] = value
                maps.append(padded)
            self.keep.extend(maps)
            item.silhouette, item.edges = maps[0].ctypes.data, maps[1].ctypes.data
        self.body, self.settings, self.cams, self.n_cameras = body, s, cams, len(evidence)

    def __call__(self, q):
        q = np.ascontiguousarray(q, dtype=np.float64)
        n = q.shape[0]
        log_w, valid = np.empty(n), np.empty(n, np.uint8)
        terms = np.empty((4, n, self.n_cameras))
        status = self.lib.hmmapf_weighting_terms(
            n, q.ctypes.data, ctypes.byref(self.body), ctypes.byref(self.settings),
            self.n_cameras, self.cams, log_w.ctypes.data, valid.ctypes.data,
            *(t.ctypes.data for t in terms))
        if status != 0:
            raise RuntimeError(f'old library refused its input ({status})')
        return log_w


def build_old(commit, directory):
    """Build ``commit``'s native library as its CMakeLists.txt does; return the .so path."""
    subprocess.run(f'git -C {ROOT} archive {commit} src | tar -x -C {directory}', shell=True,
                   check=True)
    sources = [os.path.join(directory, 'src', name) for name in
               ('hmmapf_native.c', 'hmmapf_background.c')]
    out = os.path.join(directory, 'libhmmapf_native_old.so')
    subprocess.run(['cc', '-std=c99', '-O2', '-fno-fast-math', '-fPIC', '-shared', '-o', out,
                    *sources, '-lm'], check=True)
    return out


# ---------------------------------------------------------------- the scene

def scene(scale, frames=(0,)):
    """(shape, poses of the frames, [evidence per frame]) for the 4-camera rig at ``scale``."""
    dataset = load_motion_dataset()
    trial = dataset.trials['07_01']
    shape = default_body_shape().with_lengths(dataset.limb_lengths_m(trial.subject))
    rig = load_rig(None)
    cameras = [c.scaled(scale) for c in rig.cameras]
    poses = trial.poses.copy()
    # Put the walk's start where the rig looks (the middle of the room, on the floor).
    poses[:, 3:5] -= poses[0, 3:5]
    out = []
    for f in frames:
        pose = poses[f]
        evidence = []
        for cam in cameras:
            background = np.full((cam.height, cam.width, 3), 90, np.uint8)
            gray = cv2.cvtColor(render_cone_image(pose, shape, cam, background),
                                cv2.COLOR_BGR2GRAY)
            evidence.append(CameraEvidence(
                cam, rasterise_silhouette(pose, shape, cam).astype(np.float32), edge_map(gray)))
        out.append(evidence)
    return shape, poses[list(frames)], out


def particles(rng, pose, n, angle_sd=0.08, position_sd_m=0.04):
    """``n`` poses around ``pose``: the spread of a tracker's particle set."""
    q = pose + rng.normal(scale=angle_sd, size=(n, N_DOF))
    q[:, 3:6] = pose[3:6] + rng.normal(scale=position_sd_m, size=(n, 3))
    return q


def limits_around(pose):
    return JointLimits(lower=pose - 3.0, upper=pose + 3.0)


# ---------------------------------------------------------------- the measurements

def per_particle_us(call, q):
    t0 = time.perf_counter()
    call(q)
    return 1e6 * (time.perf_counter() - t0) / len(q)


def speed_table(old_path, scales, counts, threads, repeats, rng):
    print('per particle evaluation, 4 cameras, microseconds (median of '
          f'{repeats} interleaved rounds)')
    print(f'{"scale":>5} {"maps":>8} {"particles":>9} {"old":>8} {"new":>8} {"new/old":>8}'
          + ''.join(f' {f"{t} thr":>8} {"/1 thr":>7}' for t in threads))
    for scale in scales:
        shape, poses, (evidence,) = scene(scale)
        limits = limits_around(poses[0])
        old = OldWeighting(old_path, shape, evidence, limits)
        new = {t: FrameWeighting(shape, evidence, WeightingSettings(n_threads=t), limits,
                                 backend='native') for t in [1] + list(threads)}
        for n in counts:
            q = particles(rng, poses[0], n)
            old(q), new[1](q)                      # warm-up (page faults, caches)
            times = {'old': [], **{t: [] for t in new}}
            for _ in range(repeats):
                times['old'].append(per_particle_us(old, q))
                for t, call in new.items():
                    times[t].append(per_particle_us(call, q))
            med = {k: float(np.median(v)) for k, v in times.items()}
            cam = evidence[0].camera
            line = (f'{scale:5.2f} {f"{cam.width}x{cam.height}":>8} {n:9d} {med["old"]:8.2f} '
                    f'{med[1]:8.2f} {med[1] / med["old"]:8.3f}')
            for t in threads:
                line += f' {med[t]:8.2f} {med[t] / med[1]:7.3f}'
            print(line)
            sys.stdout.flush()


def rank_table(old_path, scales, n_poses, rng):
    print(f"\nrank agreement with the dense reference: Spearman's rho over {n_poses} poses "
          'per frame (frames 0, 40, 80), old / new')
    print(f'{"scale":>5} {"frame":>5} {"old":>7} {"new":>7}')
    for scale in scales:
        shape, poses, frames = scene(scale, (0, 40, 80))
        for f, (pose, evidence) in enumerate(zip(poses, frames)):
            # A range of errors, from near the truth to a limb's width off.
            spread = np.exp(rng.uniform(np.log(0.005), np.log(0.08), size=(n_poses, 1)))
            q = pose + rng.normal(size=(n_poses, N_DOF)) * spread
            q[:, 3:6] = pose[3:6] + rng.normal(size=(n_poses, 3)) * spread * 0.5
            limits = limits_around(pose)
            dense = dense_log_weights(q, shape, evidence)
            old = OldWeighting(old_path, shape, evidence, limits)(q)
            new = FrameWeighting(shape, evidence, WeightingSettings(), limits,
                                 backend='native')(q)
            ok = np.isfinite(old) & np.isfinite(new)
            rho_old = spearmanr(dense[ok], old[ok]).statistic
            rho_new = spearmanr(dense[ok], new[ok]).statistic
            print(f'{scale:5.2f} {40 * f:5d} {rho_old:7.4f} {rho_new:7.4f}')
            sys.stdout.flush()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument('--old-library', help='an ABI-4 libhmmapf_native.so')
    group.add_argument('--old-commit', help='build this commit\'s library to compare with')
    parser.add_argument('--repeats', type=int, default=9)
    parser.add_argument('--particles', type=int, nargs='+', default=[1000, 4000])
    parser.add_argument('--scales', type=float, nargs='+', default=[0.5, 1.0])
    parser.add_argument('--threads', type=int, nargs='*', default=[2])
    parser.add_argument('--rank-poses', type=int, default=300, help='0 skips the rank table')
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(argv)
    if not native.available():
        raise SystemExit(f'native library unavailable: {native.unavailable_reason()}')
    rng = np.random.default_rng(args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        old_path = args.old_library or build_old(args.old_commit, tmp)
        print(f'CPU: {cpu_model()}, {os.cpu_count()} cores; new: {native.library_path()} at '
              f'{git_commit(ROOT)}; old: {args.old_commit or old_path}')
        speed_table(old_path, args.scales, args.particles, args.threads, args.repeats, rng)
        if args.rank_poses:
            rank_table(old_path, args.scales, args.rank_poses, rng)
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""Benchmark of the measurement stage: image evidence per camera and the weighting function.

Prints, on one core (BLAS and OpenCV limited to one thread):
* one call of ``hmmapf_ros.likelihood.log_weights`` for 200 and 1000 particles with 1, 2 and 4
  cameras of 640x480 (default settings: edges + silhouette, nearest lookup, self-intersection
  check on), with a breakdown of its parts;
* evidence extraction (background-model silhouette + edge map) per camera for 640x480 frames
  at full resolution and at scale 0.5 (320x240 maps), for rgb8 and mono8, with OpenCV's MOG2
  and with the C background model (when the library is found: run from an install, or with
  ``HMMAPF_NATIVE_LIBRARY`` naming it), and the background model's own call alone.

Run: ``/work/main/.venv/bin/python benchmarks/bench_measurement.py [--repeats N]``.
"""

import os

for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

import argparse  # noqa: E402
import itertools  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from hmmapf_ros import native  # noqa: E402
from hmmapf_ros.body import default_body_shape, forward_kinematics, self_intersecting  # noqa
from hmmapf_ros.camera import Camera  # noqa: E402
from hmmapf_ros.evaluation.experiments import cpu_model  # noqa: E402
from hmmapf_ros.evidence import CameraEvidence, edge_map, EvidenceExtractor, \
    EvidenceSettings  # noqa: E402
from hmmapf_ros.likelihood import (  # noqa: E402
    cone_quads, log_weights, prepare_evidence, WeightingSettings)
from hmmapf_ros.render.cone_raster import render_cone_image  # noqa: E402

POSE = np.array([0.0, 0.0, 0.3, 0.1, -0.05, 0.95, 0.0, 0.3, 0.0, -0.5, 0.0, -0.2, 0.0, -0.2,
                 0.0, 0.0, 0.25, -1.466, 0.0, -0.4, 0.0, 0.0, 0.25, 1.466, 0.0, -0.3, 0.0,
                 0.0, 0.0, 0.0, 0.0])




def timed(fn, repeats):
    """Median and minimum wall time of ``fn()`` over ``repeats`` calls, milliseconds."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times)), 1e3 * float(np.min(times))


def cameras(n, width=640, height=480):
    """n cameras on a circle of radius 4 m around the person, 1.3 m high."""
    k = [[520.0, 0.0, width / 2], [0.0, 520.0, height / 2], [0.0, 0.0, 1.0]]
    out = []
    for i in range(n):
        a = 2 * np.pi * i / n + 0.3
        out.append(Camera.look_at(f'cam{i}', k, [0.03, -0.01, 0.0, 0.0, 0.0], width, height,
                                  eye=(4 * np.cos(a), 4 * np.sin(a), 1.3),
                                  target=(0.1, -0.05, 0.9)))
    return out


def synthetic_evidence(cams, shape):
    """Evidence rendered from the cone model at POSE (silhouette = mask, edges from image)."""
    out = []
    for cam in cams:
        image = render_cone_image(POSE, shape, cam)
        sil = image.any(axis=2).astype(np.float32)
        out.append(CameraEvidence(cam, sil, edge_map(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))))
    return out


def bench_weighting(repeats, rng):
    shape = default_body_shape()
    settings = WeightingSettings()
    print(f'weighting function (log_weights), default settings: n_axial={settings.n_axial} '
          f'n_across={settings.n_across} n_edge={settings.n_edge}, '
          f'{settings.interpolation} lookup, edges on, self-intersection on')
    print(f'  {"particles":>9} {"cameras":>7} {"median ms":>10} {"min ms":>8} '
          f'{"us/particle/camera":>19}')
    # Warm up (caches, clock) for about half a second before the first figure.
    warm_poses = POSE + rng.normal(scale=0.05, size=(200, 31))
    warm_ev = synthetic_evidence(cameras(2), shape)
    t_end = time.perf_counter() + 0.5
    while time.perf_counter() < t_end:
        log_weights(warm_poses, shape, warm_ev, settings)
    for n in (200, 1000):
        poses = POSE + rng.normal(scale=0.05, size=(n, 31))
        for n_cam in (1, 2, 4):
            ev = synthetic_evidence(cameras(n_cam), shape)
            med, best = timed(lambda: log_weights(poses, shape, ev, settings), repeats)
            print(f'  {n:9d} {n_cam:7d} {med:10.2f} {best:8.2f} {1e3 * med / (n * n_cam):19.2f}')
    poses = POSE + rng.normal(scale=0.05, size=(200, 31))
    geometry = forward_kinematics(poses, shape)
    cam = cameras(1)[0]
    print('  parts, 200 particles:')
    for name, fn in (('forward_kinematics', lambda: forward_kinematics(poses, shape)),
                     ('self_intersecting', lambda: self_intersecting(geometry, shape)),
                     ('cone_quads (1 camera)', lambda: cone_quads(geometry, shape, cam))):
        med, best = timed(fn, repeats)
        print(f'    {name:24s} median {med:6.2f} ms  min {best:6.2f} ms')
    ev = synthetic_evidence([cam], shape)
    no_si = WeightingSettings(reject_self_intersection=False)
    med, best = timed(lambda: log_weights(poses, shape, ev, no_si), repeats)
    print(f'    {"1 camera, no self-int.":24s} median {med:6.2f} ms  min {best:6.2f} ms')


def bench_evidence(repeats, rng):
    print('evidence per camera (background-model silhouette + clean-up + edge map), 640x480 '
          'input frames;')
    print('  "+cost" adds the two padded (1 - V)^2 maps the weighting function builds once per '
          'frame; "model" is the background model\'s call alone (learning rate 0)')
    print(f'  {"model":>7} {"encoding":>8} {"maps":>9} {"median ms":>10} {"min ms":>8} '
          f'{"+cost med":>10} {"+cost min":>10} {"model med":>10}')
    backends = ['opencv'] + (['native'] if native.available() else [])
    cam = cameras(1)[0]
    background = cv2.resize(rng.uniform(40, 215, (30, 40, 3)), (640, 480),
                            interpolation=cv2.INTER_CUBIC)
    frame = render_cone_image(POSE, default_body_shape(), cam, background.astype(np.uint8))
    for backend, encoding, scale in itertools.product(backends, ('rgb8', 'mono8'), (1.0, 0.5)):
        extractor = EvidenceExtractor([cam], EvidenceSettings(scale=scale,
                                                              background_backend=backend))
        # The grey background as the grey frame is made (not the channels' mean, which left
        # every pixel of the mono8 frames foreground).
        bg = background if encoding == 'rgb8' else cv2.cvtColor(
            background.astype(np.uint8), cv2.COLOR_BGR2GRAY).astype(np.float64)
        img = frame if encoding == 'rgb8' else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        for _ in range(20):
            noisy = np.clip(bg + rng.normal(scale=3.0, size=bg.shape), 0, 255)
            extractor.add_background_frame(cam.name, noisy.astype(np.uint8), encoding)
        med, best = timed(lambda: extractor.extract(cam.name, img, encoding), repeats)

        def with_cost():
            ev = extractor.extract(cam.name, img, encoding)
            prepare_evidence(ev, 'numpy')

        med_c, best_c = timed(with_cost, repeats)
        model = extractor._states[cam.name].model
        small = cv2.resize(img, (int(640 * scale), int(480 * scale)),
                           interpolation=cv2.INTER_AREA)
        med_m, _ = timed(lambda: model.apply(small, 0.0), repeats)
        size = f'{int(640 * scale)}x{int(480 * scale)}'
        print(f'  {backend:>7} {encoding:>8} {size:>9} {med:10.2f} {best:8.2f} {med_c:10.2f} '
              f'{best_c:10.2f} {med_m:10.2f}')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=30, help='timed calls per figure')
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    print(f'CPU: {cpu_model()}; Python {platform.python_version()}, numpy {np.__version__}, '
          f'OpenCV {cv2.__version__}; 1 thread')
    rng = np.random.default_rng(0)
    bench_weighting(args.repeats, rng)
    bench_evidence(args.repeats, rng)
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""Per-frame time of one filter step, split by stage.

    python benchmarks/bench_filters.py [--frames 30] [--repeats 3] [--backend both]
                                       [--filter-backend both]

Setting: 2 cameras with 640x480 evidence of a cone-model rendering of held-out trial 07_01,
the shipped unknown-subject model, HMM-APF and standard APF at 40 x 5, 200 x 5 and 1000 x 5
particles. Evidence extraction is excluded (it is measured by bench_measurement.py). The
stages: propagation (HMM walk or diffusion), kinematics/projection (forward kinematics and the
cones' image quads, measured on the same poses), weighting (the rest of Eq. 8: sampling the maps,
limits, self-intersection), resampling (resampling, crossover, the beta bisection), estimate.
Each weighting backend is measured: 'native' (the C port, the default) and 'numpy'; the
kinematics/projection figure comes from the same backend (hmmapf_ros.native.cone_quads or
forward_kinematics + likelihood.cone_quads). Each filter backend (FilterSettings.backend: the
layers in C, 'native', or in numpy) is measured too, the two one after the other for every
setting, so their ratio is measured back to back. Single-threaded numpy (OPENBLAS/OMP threads
pinned to 1 by this script), one process.
"""

import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

import argparse  # noqa: E402
from pathlib import Path  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from hmmapf_ros import native  # noqa: E402
from hmmapf_ros.activity.model_file import ActivityModel  # noqa: E402
from hmmapf_ros.body import default_body_shape  # noqa: E402
from hmmapf_ros.camera import Camera  # noqa: E402
from hmmapf_ros.evaluation.experiments import cpu_model  # noqa: E402
from hmmapf_ros.evaluation.benchmark import time_filter_steps  # noqa: E402
from hmmapf_ros.evidence import CameraEvidence, edge_map  # noqa: E402
from hmmapf_ros.filters import FilterSettings  # noqa: E402
from hmmapf_ros.likelihood import prepare_evidence  # noqa: E402
from hmmapf_ros.mocap.dataset import load_motion_dataset  # noqa: E402
from hmmapf_ros.render.cone_raster import rasterise_silhouette, render_cone_image  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / 'hmmapf_ros' / 'data'


def scene(n_frames):
    dataset = load_motion_dataset()
    trial = dataset.trials['07_01']
    poses = trial.poses[:n_frames]
    shape = default_body_shape().with_lengths(dataset.limb_lengths_m(trial.subject))
    centre = poses[:, 3:6].mean(axis=0)
    centre[2] = 0.9
    k = [[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]]
    cameras = [Camera.look_at(f'cam{i}', k, np.zeros(5), 640, 480, eye=centre + eye,
                              target=centre)
               for i, eye in enumerate((np.array([3.5, 0.5, 1.2]), np.array([-0.5, 3.5, 1.2])))]
    background = np.full((480, 640, 3), 90, np.uint8)
    frames = []
    for pose in poses:
        evidence = [CameraEvidence(
            c, rasterise_silhouette(pose, shape, c).astype(np.float32),
            edge_map(cv2.cvtColor(render_cone_image(pose, shape, c, background),
                                  cv2.COLOR_BGR2GRAY))) for c in cameras]
        for item in evidence:
            # the per-frame cost maps are part of evidence preparation (the live tracker
            # makes them in its evidence threads), not of the filter step
            prepare_evidence(item, 'numpy')
            if native.available():
                prepare_evidence(item, 'native')
        frames.append(evidence)
    return poses, shape, cameras, frames


def run(kind, n_particles, model, poses, shape, frames, repeats, backend, filter_backend='auto'):
    """Median ms per step and per stage (hmmapf_ros.evaluation.benchmark.time_filter_steps)."""
    settings = FilterSettings(kind=kind, n_particles=n_particles, n_layers=5,
                              backend=filter_backend)
    return time_filter_steps(model, shape, poses, frames, settings, backend, repeats)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--frames', type=int, default=30)
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--backend', choices=('both', 'native', 'numpy'), default='both',
                        help='weighting implementation(s) to measure')
    parser.add_argument('--filter-backend', choices=('both', 'native', 'numpy'),
                        default='both', help="the filter layers' implementation(s) to measure")
    args = parser.parse_args(argv)
    backends = ('native', 'numpy') if args.backend == 'both' else (args.backend,)
    filter_backends = (('native', 'numpy') if args.filter_backend == 'both'
                       else (args.filter_backend,))
    if not native.available():
        print(f'native backend unavailable: {native.unavailable_reason()}')
        backends = tuple(b for b in backends if b != 'native')
        filter_backends = tuple(b for b in filter_backends if b != 'native')
    model = ActivityModel.load(DATA / 'walk_unknown.npz')
    poses, shape, cameras, frames = scene(args.frames)
    print(f'CPU: {cpu_model()}, {os.cpu_count()} cores; single-threaded numpy')
    print(f'{args.frames} frames x {args.repeats} runs, 2 cameras of 640x480 evidence; '
          'median ms per frame (evidence extraction excluded)')
    print(f'{"backend":>7} {"layers":>7} {"filter":>8} {"B x R":>9} {"step":>7} '
          f'{"propag.":>8} {"kin/proj":>9} {"weight":>7} {"resamp.":>8} {"estim.":>7}')
    # Warm-up, untimed: the first configuration measured in a fresh process was ~30 % slower
    # in every stage, resampling included (page faults, caches, the CPU clock ramping up).
    for backend in backends:
        for layers in filter_backends:
            run('hmm_apf', 40, model, poses, shape, frames[:10], 1, backend, layers)
    for backend in backends:
        for kind in ('hmm_apf', 'apf'):
            for n in (40, 200, 1000):
                for layers in filter_backends:
                    m = run(kind, n, model, poses, shape, frames, args.repeats, backend,
                            layers)
                    print(f'{backend:>7} {layers:>7} {kind:>8} {f"{n} x 5":>9} '
                          f'{m["step"]:7.2f} {m["propagation"]:8.2f} '
                          f'{m["kinematics/projection"]:9.2f} {m["weighting (rest)"]:7.2f} '
                          f'{m["resampling"]:8.2f} {m["estimate"]:7.2f}')
                    sys.stdout.flush()
    return 0


if __name__ == '__main__':
    sys.exit(main())

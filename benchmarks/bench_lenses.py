"""Cost of each lens model in the native weighting function, on the same scene and maps.

    python -P benchmarks/bench_lenses.py [--repeats 9] [--particles 4000]

Setting: the scene of ``bench_weighting.py`` (the shipped 4-camera rig at evidence scale 0.5,
frame 0 of trial 07_01, cone-model evidence) with every camera's lens replaced by each model's
``TYPICAL_LENSES`` entry (``hmmapf_ros/camera/rig.py``), the maps kept, so only the projection
of the cones' corners differs (plumb_bob and rational_polynomial: Horner polynomials;
equidistant: an arctangent a corner). Calls of the three are interleaved, ``--repeats``
rounds, one thread; the figure is the median over rounds of microseconds per particle
evaluation (4 cameras), and its ratio to plumb_bob's.
"""

import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

import argparse  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))   # python -P: bench_weighting
from bench_weighting import limits_around, particles, per_particle_us, scene  # noqa: E402
from hmmapf_ros import native  # noqa: E402
from hmmapf_ros.camera import Camera  # noqa: E402
from hmmapf_ros.camera.rig import TYPICAL_LENSES  # noqa: E402
from hmmapf_ros.evidence import CameraEvidence  # noqa: E402
from hmmapf_ros.likelihood import FrameWeighting, WeightingSettings  # noqa: E402


def with_lens(evidence, model):
    """The evidence with every camera's lens replaced (same K, pose and maps)."""
    return [CameraEvidence(Camera(ev.camera.name, ev.camera.K, TYPICAL_LENSES[model],
                                  ev.camera.width, ev.camera.height, ev.camera.R_world_cam,
                                  ev.camera.t_world_cam, model), ev.silhouette, ev.edges)
            for ev in evidence]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=9)
    parser.add_argument('--particles', type=int, default=4000)
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(argv)
    if not native.available():
        print(f'bench_lenses: no native library: {native.unavailable_reason()}',
              file=sys.stderr)
        return 1
    shape, poses, (evidence,) = scene(0.5)
    limits = limits_around(poses[0])
    calls = {model: FrameWeighting(shape, with_lens(evidence, model),
                                   WeightingSettings(n_threads=1), limits, backend='native')
             for model in TYPICAL_LENSES}
    q = particles(np.random.default_rng(args.seed), poses[0], args.particles)
    for call in calls.values():
        call(q)                                    # warm-up (page faults, caches)
    times = {model: [] for model in calls}
    for _ in range(args.repeats):
        for model, call in calls.items():
            times[model].append(per_particle_us(call, q))
    med = {model: float(np.median(v)) for model, v in times.items()}
    cam = evidence[0].camera
    print(f'per particle evaluation, 4 cameras ({cam.width}x{cam.height} maps), '
          f'{args.particles} particles, microseconds (median of {args.repeats} interleaved '
          'rounds, one thread)')
    print(f'{"lens":>20} {"us":>8} {"/plumb_bob":>10}')
    for model, value in med.items():
        print(f'{model:>20} {value:8.2f} {value / med["plumb_bob"]:10.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

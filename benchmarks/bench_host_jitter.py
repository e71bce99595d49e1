"""How much the machine itself slows identical filter steps.

    python -P benchmarks/bench_host_jitter.py [--runs 2] [--frames 250] [--cameras 2]

Renders a walk (held-out trial 07_05, the 2- or 4-camera rig at 640x480) and tracks it with
LiveTracker (HMM-APF 40 x 5, automatic initialisation, one process, no ROS), ``--runs`` times
from the same seed. The runs do exactly the same work: the script checks that every estimate
agrees to the last bit between runs. Then for each run it prints the filter steps that took
more than 3 times the median, with their wall and thread CPU time (``time.thread_time``).

A slow step that is slow in every run is work (e.g. an initialisation). A step slow in one run
only is the machine: on a virtual machine whose host does not report steal time, the time a
virtual CPU was stopped while the thread ran counts as the thread's CPU time, so wall and CPU
time both grow. Such steps are what the ROS benchmark (bench_ros_pipeline.py) sees as sudden
40-130 ms filter steps near its dropped sets.
Run from the repository after scripts/build.sh, with scripts/env.sh sourced.
"""

import argparse
import sys


def track_once(scene, model, seed):
    """[(status, wall s, CPU s, mean pose or None)] per person frame."""
    import numpy as np
    from hmmapf_ros.evidence import EvidenceSettings
    from hmmapf_ros.tracking.live import LiveSettings, LiveTracker
    from hmmapf_ros.tracking import TrackerSettings
    settings = LiveSettings(background_frames=len(scene.background),
                            evidence=EvidenceSettings(scale=0.5), tracker=TrackerSettings())
    live = LiveTracker(model, scene.shape, settings, np.random.default_rng(seed))
    rows = []
    try:
        for frames in scene.background:
            live.process(frames)
        for frames in scene.frames:
            result = live.process(frames)
            estimate = result.frame.estimate if result.frame is not None else None
            rows.append((result.status, result.timing_s.get('tracking', 0.0),
                         result.timing_s.get('tracking_cpu', 0.0),
                         None if estimate is None else estimate.mean_pose.copy()))
    finally:
        live.close()
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=2)
    parser.add_argument('--frames', type=int, default=250, help='person frames')
    parser.add_argument('--cameras', type=int, choices=(1, 2, 4), default=2)
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(argv)
    if args.runs < 2 or args.frames < 2:
        parser.error('--runs and --frames must be >= 2 (the runs are compared)')
    import cv2
    import numpy as np
    from hmmapf_ros.activity.model_file import ActivityModel
    from hmmapf_ros.evaluation.benchmark import DATA_DIR, RenderedScene
    from hmmapf_ros.evaluation.experiments import cpu_model
    cv2.setNumThreads(1)
    scene = RenderedScene(args.cameras, (640, 480), 30, args.frames, trial='07_05',
                          seed=args.seed)
    model = ActivityModel.load(DATA_DIR / 'walk_known_07.npz')
    runs = [track_once(scene, model, args.seed) for _ in range(args.runs)]
    print(f'CPU: {cpu_model()}; {args.cameras} cameras 640x480, HMM-APF 40 x 5, '
          f'{len(scene.frames)} person frames, {args.runs} runs from seed {args.seed}')
    same = all(len(r) == len(runs[0]) and all(
        a[0] == b[0] and (a[3] is None) == (b[3] is None) and
        (a[3] is None or np.array_equal(a[3], b[3])) for a, b in zip(r, runs[0]))
        for r in runs[1:])
    print('the runs ' + ('agree in every status and estimate, bit for bit: the same work'
                         if same else 'DIFFER: the comparison below does not hold'))
    slow_in = []
    for number, rows in enumerate(runs, 1):
        wall = np.array([row[1] for row in rows]) * 1000
        cpu = np.array([row[2] for row in rows]) * 1000
        median = float(np.median(wall))
        slow = [i for i in range(len(rows)) if wall[i] > 3 * median]
        slow_in.append(set(slow))
        print(f'run {number}: filter step median {median:.1f} ms (CPU {np.median(cpu):.1f}), '
              f'99th percentile {np.percentile(wall, 99):.1f}, max {wall.max():.1f}; '
              f'steps over 3x the median (frame: wall / CPU ms, status): '
              + (', '.join(f'{i}: {wall[i]:.0f} / {cpu[i]:.0f}, {rows[i][0]}' for i in slow)
                 or 'none'))
    every = set.intersection(*slow_in)
    some = set.union(*slow_in) - every
    print(f'slow in every run (work): {sorted(every) or "none"}; slow in some runs only (the '
          f'machine): {sorted(some) or "none"}')
    return 0 if same else 1


if __name__ == '__main__':
    sys.exit(main())

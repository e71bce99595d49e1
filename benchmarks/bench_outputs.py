"""The tracker's per-set output work: the body's TF frames and MarkerArray, two ways.

    python -P benchmarks/bench_outputs.py [--sets 2000]

Per set, microseconds (median over sets, the two ways interleaved set by set, so that a busy
host slows both alike): the per-element messages (:func:`outputs.transforms` of
:func:`part_frames`, :func:`outputs.body_markers`) and their conversion to bytes
(``serialize_message``, the work ``Publisher.publish`` does with a message object), against
:class:`outputs.BodyFrames` / :class:`outputs.BodyMarkerArray`, which write the arrays into
serialised bytes (what the node publishes). The pose, forward kinematics and markers are the
same for both and not timed. Last, what the executor thread spent per set when the tracker
read all of /tf (before ``moving_cameras``): deserialising its own 25-frame TFMessage
(``deserialize_message``, as rclpy does before a callback) and storing each transform in its
TransformTree, as ``TrackerNode._on_tf`` did. Run from the repository after scripts/build.sh, with
scripts/env.sh sourced.
"""

import argparse
import sys
import time


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sets', type=int, default=2000)
    args = parser.parse_args(argv)
    import numpy as np
    from rclpy.serialization import deserialize_message, serialize_message
    from tf2_msgs.msg import TFMessage
    from hmmapf_ros.camera.transforms import TransformTree
    from hmmapf_ros.body import default_body_shape, forward_kinematics
    from hmmapf_ros.body.urdf import part_frames
    from hmmapf_ros.evaluation.experiments import cpu_model
    from hmmapf_ros.ros import outputs

    rng = np.random.default_rng(0)
    shape = default_body_shape()
    frames, markers = outputs.BodyFrames(), outputs.BodyMarkerArray()
    ways = {
        'tf per element': lambda g, m, s: serialize_message(
            outputs.transforms(part_frames(g), s)),
        'tf from arrays': lambda g, m, s: frames.serialize(g, s),
        'markers per element': lambda g, m, s: serialize_message(outputs.body_markers(
            type('E', (), {'mean_markers': m})(), shape, s, geometry=g)),
        'markers from arrays': lambda g, m, s: markers.serialize(g, m, shape, s),
    }
    tree = TransformTree()

    def take_in(data):
        for item in deserialize_message(data, TFMessage).transforms:
            t, q = item.transform.translation, item.transform.rotation
            tree.set(item.header.frame_id, item.child_frame_id, [t.x, t.y, t.z],
                     [q.x, q.y, q.z, q.w])

    times = {name: [] for name in ways}
    times['own /tf taken in'] = []
    for k in range(args.sets):
        pose = np.zeros(31)
        pose[3:6] = rng.uniform(-1.0, 1.0, 3) + [0.0, 0.0, 0.9]
        pose[6:] = rng.uniform(-0.4, 0.4, 25)
        geometry = forward_kinematics(pose, shape)
        stamp_ns = 10**18 + k * 16_666_667
        for name, way in ways.items():
            began = time.perf_counter()
            way(geometry, geometry.markers[0], stamp_ns)
            times[name].append(time.perf_counter() - began)
        data = frames.serialize(geometry, stamp_ns)
        began = time.perf_counter()
        take_in(data)
        times['own /tf taken in'].append(time.perf_counter() - began)
    print(f'CPU: {cpu_model()}; {args.sets} sets, microseconds per set (median / 95th '
          'percentile), the ways interleaved set by set')
    medians = {}
    for name, values in times.items():
        values = np.array(values) * 1e6
        medians[name] = float(np.median(values))
        print(f'  {name:20s} {medians[name]:8.1f} / {np.percentile(values, 95):8.1f}')
    for what in ('tf', 'markers'):
        ratio = medians[f'{what} from arrays'] / medians[f'{what} per element']
        print(f'{what}: from arrays takes {ratio:.3f} of the per-element time')
    return 0


if __name__ == '__main__':
    sys.exit(main())

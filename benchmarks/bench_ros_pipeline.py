"""End-to-end speed through ROS (issue: the tracker node): player -> tracker over DDS.

    python -P benchmarks/bench_ros_pipeline.py [--cameras 2] [--particles 40] [--frames 120]

Renders (or reuses, in artifacts/bench/) a bag of held-out trial 07_05 seen by the 2- or 4-camera
rig at 640x480, 60 fps; plays it in real time with header stamps restamped to the current time
(stamp_mode now), so that latency = (receive time of /hmmapf/estimate) - (input set's stamp);
the tracker runs HMM-APF with its default parameters and the given particles. Prints the
processing rate, median and 95th-percentile latency, the tracker process's CPU use (user +
system time over wall time, in cores) and the dropped sets from its /diagnostics.
Run from the repository after scripts/build.sh, with scripts/env.sh sourced.
"""

import argparse
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import time

REPO = Path(__file__).resolve().parents[1]


def cpu_model():
    for line in Path('/proc/cpuinfo').read_text().splitlines():
        if line.startswith('model name'):
            return line.split(':', 1)[1].strip()
    return 'unknown'


def cpu_seconds(pid):
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


LISTENER = r'''
import json, sys, time, rclpy
from rclpy.qos import QoSProfile
from diagnostic_msgs.msg import DiagnosticArray
from hmmapf_ros.msg import PoseEstimate
rclpy.init()
node = rclpy.create_node('bench_listener')
latencies, statuses, received, diag = [], [], [], {}
def on_estimate(m):
    stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
    now = time.time()
    latencies.append(now - stamp); statuses.append(m.status); received.append(now)
def on_diag(m):
    for s in m.status:
        if s.name.startswith('hmmapf_tracker'):
            diag.update({kv.key: kv.value for kv in s.values})
node.create_subscription(PoseEstimate, '/hmmapf/estimate', on_estimate, QoSProfile(depth=100))
node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, QoSProfile(depth=10))
end = time.time() + float(sys.argv[1])
while time.time() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps({'latencies': latencies, 'statuses': statuses, 'received': received,
                  'diag': diag}))
'''


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cameras', type=int, choices=(1, 2, 4), default=2)
    parser.add_argument('--particles', type=int, default=40)
    parser.add_argument('--frames', type=int, default=120, help='person frames')
    parser.add_argument('--evidence-scale', type=float, default=0.5)
    args = parser.parse_args(argv)
    import json
    import numpy as np
    bag = REPO / 'artifacts' / 'bench' / f'07_05_{args.cameras}cam_{args.frames}'
    if not (bag / 'metadata.yaml').exists():
        subprocess.run([sys.executable, '-m', 'hmmapf_ros.cli.render_dataset', '--trial',
                        '07_05', '--rig', str(REPO / 'config' / f'rig_{args.cameras}cam.yaml'),
                        '--out', str(bag), '--frames', str(args.frames),
                        '--background-frames', '40', '--quiet'], check=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(1, 100)))
    exe = REPO / 'install' / 'hmmapf_ros' / 'lib' / 'hmmapf_ros'
    cameras = '[' + ', '.join(f'cam{i}' for i in range(args.cameras)) + ']'
    tracker = subprocess.Popen(
        [str(exe / 'tracker'), '--ros-args', '-p', f'cameras:={cameras}',
         '-p', f'n_particles:={args.particles}', '-p', 'background_frames:=30',
         '-p', f'evidence_scale:={args.evidence_scale}', '-p', 'diagnostics_period_s:=0.5'],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    duration = (args.frames + 40) / 60.0
    listener = subprocess.Popen([sys.executable, '-P', '-c', LISTENER, str(duration + 12)], env=env,
                                stdout=subprocess.PIPE, text=True)
    time.sleep(3)
    player = subprocess.Popen([str(exe / 'player'), '--ros-args', '-p', f'bag:={bag}',
                               '-p', 'stamp_mode:=now', '-p', 'wait_for_subscribers_s:=10.0'],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    samples = []                         # (wall clock, tracker CPU seconds)
    while player.poll() is None:
        samples.append((time.time(), cpu_seconds(tracker.pid)))
        time.sleep(0.1)
    time.sleep(1.0)
    samples.append((time.time(), cpu_seconds(tracker.pid)))
    out, _ = listener.communicate(timeout=60)
    tracker.send_signal(signal.SIGINT)
    tracker.wait(timeout=20)
    result = json.loads(out)
    latency = np.array(result['latencies'][40:]) * 1000     # the tracked frames
    sets = args.frames + 40
    print(f'CPU: {cpu_model()}, {os.cpu_count()} cores')
    print(f'{args.cameras} cameras 640x480 at 60 fps, HMM-APF {args.particles} x 5, evidence '
          f'scale {args.evidence_scale}: {len(result["latencies"])} estimates of {sets} sets '
          f'played; dropped sets (tracker diagnostics): {result["diag"].get("dropped_sets")}')
    received = np.array(result['received'])
    tracked = received[40:] if len(received) > 41 else received
    window = [(t, c) for t, c in samples if tracked[0] <= t <= tracked[-1]]
    cpu_use = ((window[-1][1] - window[0][1]) / (window[-1][0] - window[0][0])
               if len(window) > 1 else float('nan'))
    rate = (len(received) - 1) / (received[-1] - received[0]) if len(received) > 1 else 0.0
    print(f'processing rate {rate:.1f} Hz (estimates over their span); latency median '
          f'{np.median(latency):.1f} ms, 95th percentile {np.percentile(latency, 95):.1f} ms; '
          f'tracker CPU {cpu_use:.2f} cores (while tracking)')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""Soak: the tracker for a long stretch of looped playback at 60 fps, reported every minute.

    python -P benchmarks/soak_tracker.py [--minutes 60] [--cameras 2] [--particles 40]

Renders (or reuses, in artifacts/bench/) a bag of held-out trial 07_05 seen by the 2- or 4-camera
rig at 640x480, 60 fps (40 empty-room frames, then 120 of the person walking), and plays it with
``loop:=true`` and its recorded stamps, so every pass starts with the stamps jumping back: the
tracker must notice, start its track again (keeping the background) and track each pass. Every
minute it prints one line: the tracker's resident memory (VmRSS), the estimates per second and
their statuses over the minute, the mean marker error against the bag's ground truth of the
tracked estimates, and the tracker's own counts from /diagnostics (sets, dropped, errors, time
jumps); at the end the first and last minute side by side and the largest RSS. It asserts
nothing: it prints figures. Run from the repository after scripts/build.sh, with
scripts/env.sh sourced.
"""

import argparse
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import threading
import time

REPO = Path(__file__).resolve().parents[1]


def rss_mib(pid):
    """Resident memory of a process, MiB (VmRSS of /proc/<pid>/status)."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    return float('nan')


class Listener:
    """Counts the tracker's estimates and keeps its latest diagnostics (rclpy, own thread)."""

    def __init__(self, truth):
        import rclpy
        from rclpy.qos import QoSProfile
        from diagnostic_msgs.msg import DiagnosticArray
        from hmmapf_ros.msg import PoseEstimate
        import numpy as np
        self._np = np
        self.truth = truth            # stamp ns -> (15, 3) markers
        self.lock = threading.Lock()
        self.window = self._empty()
        self.diag = {}
        rclpy.init()
        self.node = rclpy.create_node('soak_listener')
        self.node.create_subscription(PoseEstimate, '/hmmapf/estimate', self._on_estimate,
                                      QoSProfile(depth=100))
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag,
                                      QoSProfile(depth=10))
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    @staticmethod
    def _empty():
        return {'estimates': 0, 'statuses': {}, 'errors_mm': [], 'non_finite': 0}

    def _spin(self):
        import rclpy
        try:
            rclpy.spin(self.node)
        except Exception:  # noqa: BLE001 - shut down under the spinner
            pass

    def _on_estimate(self, msg):
        np = self._np
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        markers = np.array([[p.x, p.y, p.z] for p in msg.markers.positions])
        with self.lock:
            self.window['estimates'] += 1
            self.window['statuses'][msg.status] = self.window['statuses'].get(msg.status, 0) + 1
            if msg.joint_positions and not np.all(np.isfinite(msg.joint_positions)):
                self.window['non_finite'] += 1
            truth = self.truth.get(stamp)
            if msg.status == 3 and truth is not None and markers.shape == truth.shape:
                self.window['errors_mm'].append(
                    1000 * float(np.linalg.norm(markers - truth, axis=1).mean()))

    def _on_diag(self, msg):
        for status in msg.status:
            if status.name.endswith(': tracking'):
                with self.lock:
                    self.diag = {kv.key: kv.value for kv in status.values}

    def take(self):
        """The minute's counts (and reset them) with the latest diagnostics."""
        with self.lock:
            window, self.window = self.window, self._empty()
            return window, dict(self.diag)

    def close(self):
        import rclpy
        rclpy.try_shutdown()            # ends the spin, then the node goes
        self.thread.join(timeout=5)
        self.node.destroy_node()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=60.0)
    parser.add_argument('--cameras', type=int, choices=(1, 2, 4), default=2)
    parser.add_argument('--particles', type=int, default=40)
    parser.add_argument('--report-s', type=float, default=60.0,
                        help='seconds between report lines (default 60)')
    args = parser.parse_args(argv)
    import numpy as np
    from hmmapf_ros.bags.dataset_reader import open_dataset_bag
    from hmmapf_ros.evaluation.experiments import cpu_model
    frames = 120
    bag = REPO / 'artifacts' / 'bench' / f'07_05_{args.cameras}cam_{frames}'
    if not (bag / 'metadata.yaml').exists():
        subprocess.run([sys.executable, '-m', 'hmmapf_ros.cli.render_dataset', '--trial',
                        '07_05', '--rig', str(REPO / 'config' / f'rig_{args.cameras}cam.yaml'),
                        '--out', str(bag), '--frames', str(frames),
                        '--background-frames', '40', '--quiet'], check=True)
    with open_dataset_bag(bag) as dataset:
        truth = dict(zip(dataset.ground_truth.stamps_ns.tolist(), dataset.ground_truth.markers))
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 100)))
    exe = REPO / 'install' / 'hmmapf_ros' / 'lib' / 'hmmapf_ros'
    cameras = '[' + ', '.join(f'cam{i}' for i in range(args.cameras)) + ']'
    listener = Listener(truth)
    log_path = bag.parent / f'soak_tracker_{os.getpid()}.log'
    log = open(log_path, 'w')
    tracker = subprocess.Popen(
        [str(exe / 'tracker'), '--ros-args', '-p', f'cameras:={cameras}',
         '-p', f'n_particles:={args.particles}', '-p', 'background_frames:=30',
         '-p', 'diagnostics_period_s:=1.0'],
        stdout=log, stderr=subprocess.STDOUT)
    time.sleep(3)
    player = subprocess.Popen([str(exe / 'player'), '--ros-args', '-p', f'bag:={bag}',
                               '-p', 'loop:=true', '-p', 'wait_for_subscribers_s:=10.0'],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    print(f'CPU: {cpu_model()}, {os.cpu_count()} cores; {args.cameras} cameras 640x480 at '
          f'60 fps, HMM-APF {args.particles} x 5, bag {bag.name} looped ({frames + 40} sets a '
          f'pass, recorded stamps) for {args.minutes:g} min', flush=True)
    print(f'ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}; tracker log {log_path}', flush=True)
    print('min  RSS MiB  est/s  tracking  lost  no_person  init  err mm  non-finite  '
          'sets  dropped  errors  time_jumps', flush=True)
    rows = []
    start = time.monotonic()
    end = start + args.minutes * 60.0
    next_report = start + args.report_s
    try:
        while time.monotonic() < end:
            time.sleep(max(0.0, min(next_report, end) - time.monotonic()))
            if tracker.poll() is not None or player.poll() is not None:
                print(f'a process ended: tracker {tracker.poll()}, player {player.poll()}',
                      flush=True)
                break
            window, diag = listener.take()
            elapsed = time.monotonic() - start
            span = args.report_s if time.monotonic() < end else elapsed - (len(rows) *
                                                                          args.report_s)
            statuses = window['statuses']
            errors = window['errors_mm']
            row = (elapsed / 60.0, rss_mib(tracker.pid), window['estimates'] / span,
                   statuses.get(3, 0), statuses.get(4, 0), statuses.get(1, 0),
                   statuses.get(2, 0), float(np.mean(errors)) if errors else float('nan'),
                   window['non_finite'], diag.get('sets', '-'), diag.get('dropped_sets', '-'),
                   diag.get('errors', '-'), diag.get('time_jumps', '-'))
            rows.append(row)
            print(f'{row[0]:4.1f}  {row[1]:7.1f}  {row[2]:5.1f}  {row[3]:8d}  {row[4]:4d}  '
                  f'{row[5]:9d}  {row[6]:4d}  {row[7]:6.1f}  {row[8]:10d}  {row[9]:>5}  '
                  f'{row[10]:>7}  {row[11]:>6}  {row[12]:>10}', flush=True)
            next_report += args.report_s
    except KeyboardInterrupt:
        print('interrupted', flush=True)
    finally:
        player.send_signal(signal.SIGINT)
        player.wait(timeout=20)
        tracker.send_signal(signal.SIGINT)
        try:
            tracker.wait(timeout=30)
        except subprocess.TimeoutExpired:
            tracker.kill()
            tracker.wait()
        log.close()
        listener.close()
    text = log_path.read_text()
    if rows:
        first, last = rows[0], rows[-1]
        print(f'first report: RSS {first[1]:.1f} MiB, {first[2]:.1f} estimates/s, error '
              f'{first[7]:.1f} mm; last: RSS {last[1]:.1f} MiB, {last[2]:.1f} estimates/s, '
              f'error {last[7]:.1f} mm; largest RSS {max(r[1] for r in rows):.1f} MiB; '
              f'tracker exit status {tracker.returncode}; its log ({log_path}): '
              f'{text.count("Traceback")} tracebacks, {text.count("time jumped back")} time '
              f'jumps logged', flush=True)


if __name__ == '__main__':
    sys.exit(main())

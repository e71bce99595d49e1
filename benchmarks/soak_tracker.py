"""Soak: the tracker for a long stretch of looped playback at 60 fps, reported every minute.

    python -P benchmarks/soak_tracker.py [--minutes 60] [--cameras 2] [--particles 40]
        [--stray-info-hz 5]

Renders (or reuses, in artifacts/bench/) a bag of held-out trial 07_05 seen by the 2- or 4-camera
rig at 640x480, 60 fps (40 empty-room frames, then 120 of the person walking), and plays it with
``loop:=true`` and its recorded stamps, so every pass starts with the stamps jumping back: the
tracker must notice, start its track again (keeping the background) and track each pass. Every
minute it prints one line: the tracker's resident memory (VmRSS), the estimates per second and
their statuses over the minute, the mean marker error against the bag's ground truth of the
tracked estimates, its open file descriptors, and the tracker's own counts from /diagnostics
(sets, dropped, errors, time jumps, messages stamped 0 refused, stray stamps dropped); at the end
the first and last minute side by side and the largest RSS. With ``--stray-info-hz`` a second,
static camera_info publisher runs beside the player on /cam0/camera_info (cam0's calibration,
stamped 0: a common misconfiguration), which must cost no frame and no reset. It asserts
nothing: it prints figures. Run from the repository after scripts/build.sh, with
scripts/env.sh sourced.
"""

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

REPO = Path(__file__).resolve().parents[1]


def open_fds(pid):
    """Open file descriptors of a process (entries of /proc/<pid>/fd)."""
    return len(os.listdir(f'/proc/{pid}/fd'))


def rss_mib(pid):
    """Resident memory of a process, MiB (VmRSS of /proc/<pid>/status)."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    return float('nan')


class Listener:
    """Counts the tracker's estimates and keeps its latest diagnostics (rclpy, own thread)."""

    def __init__(self, truth, stray_info=None, stray_hz=0.0):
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
        self.stray_sent = 0
        if stray_hz > 0:
            from sensor_msgs.msg import CameraInfo
            stray = self.node.create_publisher(CameraInfo, '/cam0/camera_info',
                                               QoSProfile(depth=10))

            def publish_stray():
                stray.publish(stray_info)
                self.stray_sent += 1

            self.node.create_timer(1.0 / stray_hz, publish_stray)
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


def _interrupt(signal_number, frame):
    raise KeyboardInterrupt


def main(argv=None):
    # SIGTERM ends the soak as Ctrl-C does (its processes stopped, the summary printed): a run
    # started in the background ignores SIGINT.
    signal.signal(signal.SIGTERM, _interrupt)
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=60.0)
    parser.add_argument('--cameras', type=int, choices=(1, 2, 4), default=2)
    parser.add_argument('--particles', type=int, default=40)
    parser.add_argument('--report-s', type=float, default=60.0,
                        help='seconds between report lines (default 60)')
    parser.add_argument('--stray-info-hz', type=float, default=0.0,
                        help='a second camera_info publisher on /cam0/camera_info, stamped 0, '
                        'at this rate (default 0: none)')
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
    # Outside 1-100, where the graph tests pick their domains (helpers/ros.py): a test run
    # beside the soak would otherwise, now and then, play its bag into the soak's tracker.
    os.environ.setdefault('ROS_DOMAIN_ID', '101')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    exe = REPO / 'install' / 'hmmapf_ros' / 'lib' / 'hmmapf_ros'
    cameras = '[' + ', '.join(f'cam{i}' for i in range(args.cameras)) + ']'
    stray_info = None
    if args.stray_info_hz > 0:
        from hmmapf_ros.camera.rig import load_rig
        from hmmapf_ros.ros import conversions
        rig = load_rig(REPO / 'config' / f'rig_{args.cameras}cam.yaml')
        stray_info, _ = conversions.camera_to_messages(rig.cameras[0], 0)
    listener = Listener(truth, stray_info, args.stray_info_hz)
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
          f'pass, recorded stamps) for {args.minutes:g} min' +
          (f'; a stray camera_info publisher (stamp 0) at {args.stray_info_hz:g} Hz on '
           f'/cam0/camera_info' if args.stray_info_hz > 0 else ''), flush=True)
    print(f'ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}; tracker log {log_path}', flush=True)
    print('min  RSS MiB  fds  est/s  tracking  lost  no_person  init  err mm  non-finite  '
          'sets  dropped  errors  time_jumps  refused  outliers  strays_sent', flush=True)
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
                   diag.get('errors', '-'), diag.get('time_jumps', '-'),
                   open_fds(tracker.pid), diag.get('stamps_refused', '-'),
                   diag.get('stamp_outliers', '-'), listener.stray_sent)
            rows.append(row)
            print(f'{row[0]:4.1f}  {row[1]:7.1f}  {row[13]:3d}  {row[2]:5.1f}  {row[3]:8d}  '
                  f'{row[4]:4d}  {row[5]:9d}  {row[6]:4d}  {row[7]:6.1f}  {row[8]:10d}  '
                  f'{row[9]:>5}  {row[10]:>7}  {row[11]:>6}  {row[12]:>10}  {row[14]:>7}  '
                  f'{row[15]:>8}  {row[16]:>11}', flush=True)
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
              f'fds {first[13]} then {last[13]} (largest {max(r[13] for r in rows)}); '
              f'tracker exit status {tracker.returncode}; its log ({log_path}): '
              f'{text.count("Traceback")} tracebacks, {text.count("time jumped back")} jumps '
              f'back and {text.count("time jumped forward")} forward logged, '
              f'{text.count("stamped 0 refused")} stamp-0 warnings', flush=True)


if __name__ == '__main__':
    sys.exit(main())

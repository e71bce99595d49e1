"""End-to-end speed through ROS: player -> tracker over DDS.

    python -P benchmarks/bench_ros_pipeline.py [--cameras 2] [--particles 40] [--frames 120]

Renders (or reuses, in artifacts/bench/) a bag of held-out trial 07_05 seen by the 2- or 4-camera
rig at 640x480, 60 fps; plays it in real time with header stamps restamped to the current time
(stamp_mode now), so that latency = (receive time of /hmmapf/estimate) - (input set's stamp);
the tracker runs HMM-APF with its default parameters and the given particles. Prints the
processing rate, median and 95th-percentile latency, the tracker process's CPU use (user +
system time over wall time, in cores) and the dropped sets from its /diagnostics, split into
those during initialisation and those while tracking.

This machine stalls now and then under load (its 2 virtual cores are shared with the host): an
idle probe process pinned to each CPU, which only sleeps 10 ms at a time, runs beside the
pipeline and reports every wake-up more than 20 ms late (a 1 ms probe was seen to slow the
pipeline itself). The listener also takes cam0's camera_info, so it knows every input set
and when the player published it (stamp_mode now): each set without an estimate is reported
as near a stall of the player (it published more than 20 ms late within 3 sets of it: the
whole machine stalled, not only the tracker) or of a probe, or near neither (the tracker's
own). A stall's burst takes 150-250 ms to drain (``--stall``), so for each lost set it also
prints how long before the set was published the last machine stall of 40 ms or more ended.

``--viewer`` makes the listener subscribe to ``/hmmapf/visualization`` too, as RViz would, so
that the tracker builds its MarkerArray (at its ``visualization_rate_hz``). The tracker's own
figure of its publish path (every output of a set built and sent, median CPU ms per set, from
its /diagnostics ``publish_ms``) is printed with the CPU per thread; ``tracker`` is the executor
thread's name.

``--evidence-nodes`` runs one ``evidence`` node per camera and the tracker with
``input_mode:=evidence``, so the per-camera work is in other processes (no shared GIL).

``--stall MS`` makes such stalls on purpose, the same every run: every ``--stall-period``
seconds while the person is tracked, the tracker process is stopped (SIGSTOP) for MS ms and
continued (SIGCONT), as a busy host stops a virtual CPU. The sets that arrive meanwhile wait in
DDS and reach the tracker as one burst; the figures then say whether it caught up.
Run from the repository after scripts/build.sh, with scripts/env.sh sourced.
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




def steal_seconds():
    """Time the hypervisor ran something else while this machine's CPUs wanted to run (all
    CPUs, seconds; the 8th field of the cpu line of /proc/stat)."""
    fields = Path('/proc/stat').read_text().split('\n', 1)[0].split()
    return int(fields[8]) / os.sysconf('SC_CLK_TCK')


def _stat_cpu_seconds(stat_path):
    """User + system CPU seconds from a /proc .../stat file (a process's or a thread's)."""
    fields = Path(stat_path).read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid):
    return _stat_cpu_seconds(f'/proc/{pid}/stat')


def thread_cpu_seconds(pid):
    """CPU seconds of a process's threads, summed by thread name (dict; {} once it is gone)."""
    per_name = {}
    for task in Path(f'/proc/{pid}/task').glob('*'):
        try:
            name = (task / 'comm').read_text().strip()
            seconds = _stat_cpu_seconds(task / 'stat')
        except OSError:                  # the thread ended meanwhile
            continue
        per_name[name] = per_name.get(name, 0.0) + seconds
    return per_name


def stall_process(pid, stall_s, period_s, start_s, stop, done):
    """Stop process ``pid`` for ``stall_s`` every ``period_s`` from ``start_s`` (wall clock, s)
    until the event ``stop`` is set; appends each stall's (start, end) to ``done``."""
    next_stall = start_s
    while not stop.wait(max(0.0, next_stall - time.time())):
        began = time.time()
        os.kill(pid, signal.SIGSTOP)
        try:
            time.sleep(stall_s)
        finally:
            os.kill(pid, signal.SIGCONT)
        done.append((began, time.time()))
        next_stall += period_s


def catch_up(injected, first, result, caught_up_s):
    """Per injected stall after the first tracked estimate: (how long after the stall's end the
    latency of an estimate was first back under ``caught_up_s`` (ms), estimates per second
    until then, input sets stamped from the stall's start to that estimate without one)."""
    received, latencies, stamps = (result[key] for key in ('received', 'latencies', 'stamps'))
    estimated = {round(stamp, 6) for stamp in stamps}
    rows = []
    for began, ended in injected:
        if began <= first:
            continue
        after = [i for i, t in enumerate(received) if t > ended]
        done = next((i for i in after if latencies[i] < caught_up_s), None)
        if done is None:
            continue
        span = received[done] - ended
        count = done - after[0] + 1
        lost = sum(1 for stamp, _ in result['inputs']
                   if began - 0.02 <= stamp <= stamps[done] and round(stamp, 6) not in estimated)
        rows.append((1000 * span, count / span if span > 0 else float('nan'), lost))
    return rows


PROBE = r'''
import json, os, sys, time
if len(sys.argv) > 2:
    os.sched_setaffinity(0, {int(sys.argv[2])})
stalls, end = [], time.time() + float(sys.argv[1])
last = time.time()
while last < end:
    time.sleep(0.01)
    now = time.time()
    if now - last > 0.03:
        stalls.append((last, now))
    last = now
print(json.dumps(stalls))
'''

LISTENER = r'''
import json, sys, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import CameraInfo
from hmmapf_ros.msg import PoseEstimate
rclpy.init()
node = rclpy.create_node('bench_listener')
latencies, statuses, received, diag, timing, stamps = [], [], [], {}, [], []
def on_estimate(m):
    stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
    now = time.time()
    latencies.append(now - stamp); statuses.append(m.status); received.append(now)
    stamps.append(stamp)
    timing.append(dict(zip(m.timing_names, m.timing_s)))
drops = []
def on_diag(m):
    for s in m.status:
        if 'hmmapf_tracker' in s.name:
            diag.update({kv.key: kv.value for kv in s.values})
            if 'dropped_sets' in diag:
                drops.append((time.time(), int(diag['dropped_sets'])))
inputs = []
def on_input(m):
    inputs.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, time.time()))
node.create_subscription(PoseEstimate, '/hmmapf/estimate', on_estimate, QoSProfile(depth=100))
node.create_subscription(CameraInfo, '/cam0/camera_info', on_input,
                         QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, QoSProfile(depth=10))
if len(sys.argv) > 2 and sys.argv[2] == 'viewer':
    from visualization_msgs.msg import MarkerArray
    node.create_subscription(MarkerArray, '/hmmapf/visualization', lambda m: None,
                             QoSProfile(depth=10))
end = time.time() + float(sys.argv[1])
while time.time() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps({'latencies': latencies, 'statuses': statuses, 'received': received,
                  'diag': diag, 'timing': timing, 'drops': drops, 'stamps': stamps,
                  'inputs': inputs}))
'''


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cameras', type=int, choices=(1, 2, 4), default=2)
    parser.add_argument('--particles', type=int, default=40)
    parser.add_argument('--frames', type=int, default=120, help='person frames')
    parser.add_argument('--evidence-scale', type=float, default=0.5)
    parser.add_argument('--evidence-threads', type=int, default=None,
                        help='the tracker\'s evidence_threads parameter (default: its default)')
    parser.add_argument('--max-wait', type=float, default=None,
                        help='the tracker\'s max_wait_s parameter (default: its default)')
    parser.add_argument('--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='another tracker parameter (repeatable), e.g. '
                             'image_transport:=compressed')
    parser.add_argument('--stall', type=float, default=0.0, metavar='MS',
                        help='stop the tracker process for MS ms every --stall-period s while '
                             'the person is tracked (default: no stalls)')
    parser.add_argument('--stall-period', type=float, default=1.0, metavar='S')
    parser.add_argument('--viewer', action='store_true',
                        help='the listener also subscribes to /hmmapf/visualization (as RViz)')
    parser.add_argument('--evidence-nodes', action='store_true',
                        help='one evidence node per camera, the tracker with '
                             'input_mode:=evidence (it only filters)')
    args = parser.parse_args(argv)
    if args.stall < 0 or args.stall_period <= args.stall / 1000.0:
        parser.error('--stall must be >= 0 ms and shorter than --stall-period')
    import json
    import numpy as np
    from hmmapf_ros.evaluation.experiments import cpu_model
    bag = REPO / 'artifacts' / 'bench' / f'07_05_{args.cameras}cam_{args.frames}'
    if not (bag / 'metadata.yaml').exists():
        subprocess.run([sys.executable, '-m', 'hmmapf_ros.cli.render_dataset', '--trial',
                        '07_05', '--rig', str(REPO / 'config' / f'rig_{args.cameras}cam.yaml'),
                        '--out', str(bag), '--frames', str(args.frames),
                        '--background-frames', '40', '--quiet'], check=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(1, 100)))
    exe = REPO / 'install' / 'hmmapf_ros' / 'lib' / 'hmmapf_ros'
    cameras = '[' + ', '.join(f'cam{i}' for i in range(args.cameras)) + ']'
    evidence_nodes = [subprocess.Popen(
        [str(exe / 'evidence'), '--ros-args', '-p', f'camera:=cam{i}', '-p',
         'background_frames:=30', '-p', f'evidence_scale:={args.evidence_scale}'],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for i in range(args.cameras)] if args.evidence_nodes else []
    tracker = subprocess.Popen(
        [str(exe / 'tracker'), '--ros-args', '-p', f'cameras:={cameras}',
         '-p', f'n_particles:={args.particles}', '-p', 'background_frames:=30',
         '-p', f'evidence_scale:={args.evidence_scale}', '-p', 'diagnostics_period_s:=0.5']
        + (['-p', f'evidence_threads:={args.evidence_threads}'] if args.evidence_threads else [])
        + (['-p', f'max_wait_s:={args.max_wait}'] if args.max_wait is not None else [])
        + [arg for param in args.param for arg in ('-p', param)]
        + (['-p', 'input_mode:=evidence'] if args.evidence_nodes else []),
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    duration = (args.frames + 40) / 60.0
    listener = subprocess.Popen([sys.executable, '-P', '-c', LISTENER, str(duration + 12)]
                                + (['viewer'] if args.viewer else []),
                                env=env, stdout=subprocess.PIPE, text=True)
    # One probe pinned to each CPU: a stall of one virtual CPU delays the probe on it.
    cpus = sorted(os.sched_getaffinity(0))
    probes = [subprocess.Popen([sys.executable, '-c', PROBE, str(duration + 10), str(cpu)],
                               stdout=subprocess.PIPE, text=True) for cpu in cpus]
    time.sleep(3)
    player = subprocess.Popen([str(exe / 'player'), '--ros-args', '-p', f'bag:={bag}',
                               '-p', 'stamp_mode:=now', '-p', 'wait_for_subscribers_s:=10.0'],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    steal_before = steal_seconds()
    injected, stop_stalls = [], threading.Event()
    if args.stall > 0:
        # From 3 s on (the player's start-up and the 40 empty frames take about 2.5 s) until
        # the playback ends; only the stalls after the first tracked estimate are counted.
        threading.Thread(target=stall_process, daemon=True,
                         args=(tracker.pid, args.stall / 1000.0, args.stall_period,
                               time.time() + 3.0, stop_stalls, injected)).start()
    samples = []                         # (wall clock, tracker CPU seconds, per thread name)
    player_cpu = listener_cpu = 0.0
    evidence_cpu = [0.0] * len(evidence_nodes)
    while player.poll() is None:
        samples.append((time.time(), cpu_seconds(tracker.pid),
                        thread_cpu_seconds(tracker.pid)))
        try:
            player_cpu = cpu_seconds(player.pid)
            listener_cpu = cpu_seconds(listener.pid)
            evidence_cpu = [cpu_seconds(p.pid) for p in evidence_nodes]
        except OSError:
            pass
        time.sleep(0.1)
    stop_stalls.set()
    time.sleep(1.0)
    samples.append((time.time(), cpu_seconds(tracker.pid), thread_cpu_seconds(tracker.pid)))
    out, _ = listener.communicate(timeout=60)
    tracker.send_signal(signal.SIGINT)
    tracker.wait(timeout=20)
    for process in evidence_nodes:
        process.send_signal(signal.SIGINT)
        process.wait(timeout=20)
    result = json.loads(out)
    latency = np.array(result['latencies'][40:]) * 1000     # the tracked frames
    if latency.size == 0:           # a host too busy to answer a tracked set: say so, go on
        latency = np.array([float('nan')])
    sets = args.frames + 40
    print(f'CPU: {cpu_model()}, {os.cpu_count()} cores')
    print(f'{args.cameras} cameras 640x480 at 60 fps, HMM-APF {args.particles} x 5, evidence '
          f'scale {args.evidence_scale}: {len(result["latencies"])} estimates of {sets} sets '
          f'played; dropped sets (tracker diagnostics): {result["diag"].get("dropped_sets")}')
    received = np.array(result['received'])
    tracked = received[40:] if len(received) > 41 else received
    window = [sample for sample in samples if tracked[0] <= sample[0] <= tracked[-1]]
    cpu_use = ((window[-1][1] - window[0][1]) / (window[-1][0] - window[0][0])
               if len(window) > 1 else float('nan'))
    rate = (len(received) - 1) / (received[-1] - received[0]) if len(received) > 1 else 0.0
    print(f'processing rate {rate:.1f} Hz (estimates over their span); latency median '
          f'{np.median(latency):.1f} ms, 95th percentile {np.percentile(latency, 95):.1f} ms; '
          f'tracker CPU {cpu_use:.2f} cores (while tracking)')
    if len(window) > 1:
        span = window[-1][0] - window[0][0]
        first_threads, last_threads = window[0][2], window[-1][2]
        threads = sorted(((last_threads[name] - first_threads.get(name, 0.0)) / span, name)
                         for name in last_threads)
        print('tracker CPU by thread while tracking (cores; threads of one name summed): '
              + ', '.join(f'{name} {cores:.2f}' for cores, name in reversed(threads)
                          if cores >= 0.005))
    # The executor thread's CPU time over the playback, per set
    # played: it takes every set's messages in, processed or not, so this is less moved by a
    # busy host than the cores while tracking.
    executor_s = samples[-1][2].get('tracker', 0.0) - samples[0][2].get('tracker', 0.0)
    print(f'executor thread (\'tracker\') CPU over the playback: {executor_s:.2f} s, '
          f'{1000 * executor_s / sets:.2f} ms per set played')
    diag = result['diag']
    print(f'publish path (tracker /diagnostics publish_ms, median CPU time per set): '
          f'{diag.get("publish_ms", "not reported")} ms; MarkerArrays published: '
          f'{diag.get("visualizations_published", "not reported")}')
    played_s = samples[-1][0] - samples[0][0]
    steal = steal_seconds() - steal_before
    print(f'on the same machine meanwhile: player CPU {player_cpu / played_s:.2f} cores, '
          f'listener {listener_cpu / played_s:.2f} cores (averaged over the playback, '
          f'{played_s:.1f} s); CPU time stolen by the hypervisor (/proc/stat steal, all CPUs): '
          f'{steal:.2f} s')
    if evidence_nodes:
        print('evidence nodes (input_mode evidence) CPU, averaged over the playback: ' +
              ', '.join(f'cam{i} {c / played_s:.2f} cores' for i, c in enumerate(evidence_cpu)))
    stages = {}
    for entry in result['timing'][40:]:
        for key, value in entry.items():
            if key == 'evidence' or key == 'tracking' or key.startswith('filter/') and \
                    '/' not in key[len('filter/'):]:
                stages.setdefault(key, []).append(1000 * value)
    # Drops while tracking: from the first tracked estimate on (initialisation from the
    # silhouettes is a longer step, whose drops are expected).
    first = next((t for t, st in zip(result['received'], result['statuses']) if st == 3), None)
    if first is not None and result['drops']:
        before = max([d for t, d in result['drops'] if t <= first] or [0])
        after = result['drops'][-1][1]
        print(f'dropped sets while tracking (after the first tracked estimate): '
              f'{after - before}')
    if args.stall > 0 and first is not None:
        tracked_stalls = [b - a for a, b in injected if a > first]
        print(f'stalls injected while tracking: {len(tracked_stalls)} of {args.stall:.0f} ms '
              f'(SIGSTOP of the tracker), one every {args.stall_period:g} s (longest '
              f'{1000 * max(tracked_stalls, default=0.0):.0f} ms); {len(injected)} in all')
        print('catch-up after each (ms until the latency is back under the median + 10 ms; '
              'estimates per second meanwhile; input sets lost): ' + '; '.join(
                  f'{ms:.0f} ms, {rate:.0f}/s, {lost}' for ms, rate, lost in
                  catch_up(injected, first, result, np.median(latency) / 1000 + 0.01)))
    per_cpu = [json.loads(probe.communicate(timeout=60)[0]) for probe in probes]
    stalls = [stall for found in per_cpu for stall in found]
    worst = max((b - a for a, b in stalls), default=0.0)
    print(f'machine stalls seen by idle probe processes pinned to CPUs {cpus} (> 20 ms late): '
          f'{[len(found) for found in per_cpu]}, longest {1000 * worst:.0f} ms')
    # Every input set, from the player's camera_info of cam0 (stamped when published): the
    # sets without an estimate, and how late the player itself published (its lateness
    # against the bag's 60 fps schedule, relative to its least late message).
    inputs = result['inputs']
    if first is not None and inputs:
        period = 1.0 / 60.0
        stamps = np.array([stamp for stamp, _ in inputs])
        late = stamps - stamps[0] - period * np.arange(len(stamps))
        late -= late.min()
        estimated = {round(stamp, 6) for stamp in result['stamps']}
        missing = [i for i, (stamp, received) in enumerate(inputs)
                   if received > first and round(stamp, 6) not in estimated]
        near_player = [i for i in missing if late[max(0, i - 3):i + 4].max() > 0.02]
        near_probe = [i for i in missing if any(a < inputs[i][1] + 0.05 and
                                                b > inputs[i][0] - 0.05 for a, b in stalls)]
        either = sorted(set(near_player) | set(near_probe))
        print(f'input sets while tracking without an estimate: {len(missing)}; of which '
              f'{len(near_player)} within 3 sets of the player publishing > 20 ms late '
              f'(it was, {int((late > 0.02).sum())} times, at most '
              f'{1000 * late.max():.0f} ms), {len(near_probe)} near a probe stall, '
              f'{len(missing) - len(either)} near neither')
        if missing:
            # A stall's burst takes 150-250 ms to drain (--stall), and sets are lost during
            # the drain, not only next to the stall: how long before each lost set was
            # published did the last machine stall (probe or player) of >= 40 ms end?
            machine = sorted([(a, b) for a, b in stalls if b - a >= 0.04] + [
                (inputs[i][1] - late[i], inputs[i][1]) for i in range(len(inputs))
                if late[i] >= 0.04])
            gaps = []
            for i in missing:
                ends = [b for a, b in machine if a <= inputs[i][1] + 0.02]
                gaps.append(1000 * (inputs[i][1] - max(ends)) if ends else float('inf'))
            print('lost sets, ms since the end of the last machine stall of >= 40 ms (probe '
                  'or player) when each was published: ' + ', '.join(
                      'none before' if g == float('inf') else 'during' if g <= 0 else
                      f'{g:.0f}' for g in gaps)
                  + f'; {sum(g <= 300 for g in gaps)} of {len(gaps)} within 300 ms')
            # A filter step whose wall time far exceeds its thread's CPU time waited: for the
            # GIL, or for a CPU the machine did not give it (the probes, which sleep and wake
            # with priority, need not see that).
            slowest = []
            for i in missing:
                near = [k for k, t in enumerate(result['received'])
                        if abs(t - inputs[i][1]) <= 0.3]
                k = max(near, key=lambda k: result['timing'][k].get('tracking', 0.0),
                        default=None)
                slowest.append('none' if k is None else '{:.0f} / {:.0f}'.format(
                    *(1000 * result['timing'][k].get(key, float('nan'))
                      for key in ('tracking', 'tracking_cpu'))))
            print('lost sets, the slowest filter step received within 300 ms of when each '
                  'was published (ms of wall / CPU time of its thread): '
                  + ', '.join(slowest))
    slow = sorted(((1000 * e.get('tracking', 0.0), i) for i, e in enumerate(result['timing'])),
                  reverse=True)[:5]
    print('slowest filter steps (ms of wall / CPU time, estimate index, status): ' + ', '.join(
        f'{ms:.0f} / {1000 * result["timing"][i].get("tracking_cpu", float("nan")):.0f} '
        f'(#{i}, {result["statuses"][i]})' for ms, i in slow))
    waited = [1000 * (e['tracking'] - e['tracking_cpu']) for e in result['timing'][40:]
              if 'tracking_cpu' in e]
    if waited:
        print(f'filter steps while tracking whose thread waited (wall - CPU time) more than '
              f'10 ms: {sum(w > 10 for w in waited)} of {len(waited)}; more than 30 ms: '
              f'{sum(w > 30 for w in waited)}; median wait {np.median(waited):.1f} ms')
    for ms, i in slow[:2]:
        print('   ', {k: round(1000 * v, 1) for k, v in result['timing'][i].items()})
    print('tracker stages, ms per set (median / 95th percentile): ' + ', '.join(
        f'{k} {np.median(v):.1f} / {np.percentile(v, 95):.1f}' for k, v in stages.items()))
    return 0


if __name__ == '__main__':
    sys.exit(main())

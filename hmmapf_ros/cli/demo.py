"""demo: track a walking person on embedded data, end to end over DDS (``scripts/demo.sh``).

1. Renders the demo dataset bag from the shipped CMU motion capture (by default the held-out
   trial 07_01 seen by the 2-camera rig ``config/rig_2cam.yaml``, JPEG), or reuses the one
   rendered before with the same trial, rig, frames, seed and package version.
2. Starts the ``recorder``, the ``tracker`` and the ``player`` as separate processes that talk
   over DDS on loopback in a private ROS domain; the recorder stores the tracker's outputs and
   diagnostics (and the ground truth as played) in a bag.
3. Prints a summary: sets processed, processing rate, latency, dropped sets, error against the
   ground truth; writes an overlay grid and an error plot (PNG).

Every process it starts is stopped (SIGINT, then SIGKILL if it hangs) whatever happens; any
failed step ends the demo with a message and exit status 1 (2 for bad arguments).
"""

import argparse
import hashlib
import json
import math
import os
from pathlib import Path
import random
import re
import shutil
import signal
import subprocess
import sys
import time

from hmmapf_ros.errors import HmmapfError

DEFAULT_TRIAL = '07_01'
DEFAULT_RIG = 'config/rig_2cam.yaml'
DEFAULT_FRAMES = 120
DEFAULT_BACKGROUND_FRAMES = 30
# Replay rate by default: 0.25 for 2 cameras (15 sets/s), proportionally slower for more
# cameras: slow enough that a busy shared 2-core machine processes every set, so the demo's
# summary is the same from run to run. The tracker keeps up with 2 cameras at 60 sets/s too
# (``--rate 1``; docs/tracking.md, Speed).
DEFAULT_RATE_TIMES_CAMERAS = 0.5
DEFAULT_INIT = 'ground_truth'
DEFAULT_OUT = 'artifacts/demo'
# The tracker learns its background from fewer sets than the bag has empty-room frames: it
# ignores the sets of its first ~0.25 s of input (until its camera watchdog first runs), and a
# person frame must never enter the background model.
BACKGROUND_MARGIN = 3
IGNORED_AT_START_S = 0.35
RECORDED_TOPICS = (
    '/hmmapf/estimate:hmmapf_ros/msg/PoseEstimate',
    '/hmmapf/joint_states:sensor_msgs/msg/JointState',
    '/hmmapf/markers:hmmapf_ros/msg/MarkerSet',
    '/diagnostics:diagnostic_msgs/msg/DiagnosticArray',
    '/ground_truth/markers:hmmapf_ros/msg/MarkerSet',
)
STARTUP_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 15.0
# After the player ends: time for the tracker's last set and two more diagnostics periods.
SETTLE_S = 2.5


class DemoError(HmmapfError):
    """A step of the demo failed (the message says which and why)."""


def _parser():
    parser = argparse.ArgumentParser(
        prog='demo',
        description='Render the embedded demo bag (or reuse it), replay it to the tracker '
                    'over DDS on loopback, record the outputs, print a summary and write '
                    'pictures of the result.')
    parser.add_argument('--trial', default=DEFAULT_TRIAL,
                        help=f'trial of the shipped CMU dataset, or synthetic '
                             f'(default {DEFAULT_TRIAL}, a held-out test trial: not in the '
                             f'training of the shipped models)')
    parser.add_argument('--rig', default=DEFAULT_RIG,
                        help=f'rig YAML (default {DEFAULT_RIG}; a bare name is looked up in '
                             f'the shipped config/)')
    parser.add_argument('--frames', type=int, default=DEFAULT_FRAMES,
                        help=f'person frames at 60 fps (default {DEFAULT_FRAMES})')
    parser.add_argument('--background-frames', type=int, default=DEFAULT_BACKGROUND_FRAMES,
                        help=f'empty-room frames first (default {DEFAULT_BACKGROUND_FRAMES})')
    parser.add_argument('--rate', type=float, default=None,
                        help=f'playback speed factor (default {DEFAULT_RATE_TIMES_CAMERAS:g} '
                             f'/ number of cameras, 0.25 for 2: slow enough for a 2-core '
                             f'machine to process nearly every set)')
    parser.add_argument('--filter', choices=('hmm_apf', 'apf'), default='hmm_apf',
                        help='HMM-guided or standard APF (default hmm_apf)')
    parser.add_argument('--init', choices=('auto', 'ground_truth'), default=DEFAULT_INIT,
                        help=f'tracker initialisation: from ground truth or automatic from '
                             f'silhouettes (default {DEFAULT_INIT})')
    parser.add_argument('--seed', type=int, default=0,
                        help='seed of the rendering and of the filter (default 0)')
    parser.add_argument('--out', default=DEFAULT_OUT,
                        help=f'output directory (default {DEFAULT_OUT})')
    return parser


def _check_args(args):
    if args.frames < 1:
        raise DemoError(f'--frames must be >= 1, got {args.frames}')
    if args.background_frames < 10:
        raise DemoError(f'--background-frames must be >= 10, got {args.background_frames}')
    if args.rate is not None and not 0.001 <= args.rate <= 1000.0:
        raise DemoError(f'--rate must be in [0.001, 1000], got {args.rate}')


def _say(text):
    print(f'demo: {text}', flush=True)


# ------------------------------------------------------------------------ step 1: the dataset

def _resolve_rig(name):
    from hmmapf_ros.camera.rig import config_dir
    path = Path(name)
    if not path.is_file() and (config_dir() / path.name).is_file():
        path = config_dir() / path.name
    if not path.is_file():
        raise DemoError(f'rig file {name} does not exist (nor {config_dir() / path.name})')
    return path.resolve()


def dataset_key(trial, rig_path, frames, background_frames, seed, version):
    """Return the identity of a demo dataset bag: what makes two renderings identical.

    Parameters
    ----------
    trial : str
    rig_path : pathlib.Path
        The rig YAML; its content counts, not its name.
    frames, background_frames, seed : int
    version : str
        The package version (a new renderer may render differently).

    Returns
    -------
    dict
        JSON-able.
    """
    return {'trial': trial, 'rig': rig_path.name,
            'rig_sha256': hashlib.sha256(rig_path.read_bytes()).hexdigest(),
            'frames': int(frames), 'background_frames': int(background_frames),
            'seed': int(seed), 'compression': 'jpeg', 'version': version}


def ensure_dataset(args, out_dir):
    """Return (bag path, reused) of the demo dataset bag, rendering it if needed."""
    from hmmapf_ros import __version__
    from hmmapf_ros.cli import render_dataset
    rig_path = _resolve_rig(args.rig)
    key = dataset_key(args.trial, rig_path, args.frames, args.background_frames, args.seed,
                      __version__)
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]
    bag = out_dir / f'dataset_{args.trial}_{rig_path.stem}_{digest}'
    key_file = bag / 'demo_key.json'
    if key_file.is_file() and (bag / 'metadata.yaml').is_file():
        try:
            if json.loads(key_file.read_text()) == key:
                return bag, True
        except ValueError:
            pass
    if bag.exists():
        _say(f'removing {bag}: an interrupted or other rendering (no matching demo_key.json)')
        shutil.rmtree(bag, ignore_errors=True)
    # Rendered under its final name in a staging directory, so that its .mcap file (named
    # after the bag directory) is <bag name>.mcap once moved into place.
    staging = out_dir / f'.{bag.name}.rendering'
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    partial = staging / bag.name
    _say(f'rendering the demo bag: trial {args.trial}, {args.frames} frames after '
         f'{args.background_frames} empty-room frames, rig {rig_path.name}, JPEG')
    status = render_dataset.main([
        '--trial', args.trial, '--rig', str(rig_path), '--out', str(partial),
        '--frames', str(args.frames), '--background-frames', str(args.background_frames),
        '--seed', str(args.seed), '--compression', 'jpeg', '--quiet'])
    if status != 0:
        shutil.rmtree(staging, ignore_errors=True)
        raise DemoError(f'rendering the demo bag failed (render_dataset exit status {status})')
    # The key is written last: a bag without it is an interrupted rendering, never reused.
    (partial / 'demo_key.json').write_text(json.dumps(key, indent=1, sort_keys=True) + '\n')
    partial.rename(bag)
    staging.rmdir()
    return bag, False


# ------------------------------------------------------------------------ step 2: processes

def _executable(name):
    try:
        from ament_index_python.packages import get_package_prefix
        import hmmapf_ros.msg  # noqa: F401 - the generated messages: a colcon-built package
        path = Path(get_package_prefix('hmmapf_ros')) / 'lib' / 'hmmapf_ros' / name
    except Exception as error:  # noqa: BLE001
        raise DemoError(f'the ROS package is not built or not sourced ({error}): run '
                        f'scripts/build.sh, then source scripts/env.sh (scripts/demo.sh does '
                        f'both)') from None
    if not os.access(path, os.X_OK):
        raise DemoError(f'no executable {path}: rebuild with scripts/build.sh')
    return str(path)


def ros_environment(log_dir):
    """Return the environment of the demo's processes: a private ROS domain on loopback."""
    from hmmapf_ros.camera.rig import config_dir
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 100))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_LOCALHOST_ONLY', None)
    profile = config_dir() / 'fastdds_loopback.xml'
    if 'FASTRTPS_DEFAULT_PROFILES_FILE' not in env and profile.is_file():
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
    env.setdefault('ROS_LOG_DIR', str(log_dir / 'ros'))
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    return env


class Processes:
    """The processes of a run: started with their output in log files, always stopped.

    A context manager: on leaving, every process still running gets SIGINT, then SIGKILL
    after ``STOP_TIMEOUT_S``.
    """

    def __init__(self, env, log_dir):
        self.env = env
        self.log_dir = Path(log_dir)
        self.procs = {}
        self.logs = {}

    def start(self, name, argv):
        """Start ``argv`` as process ``name`` (its own session: a Ctrl-C reaches the demo)."""
        log = self.log_dir / f'{name}.log'
        handle = open(log, 'w')
        try:
            self.procs[name] = subprocess.Popen(argv, env=self.env, stdout=handle,
                                                stderr=subprocess.STDOUT,
                                                stdin=subprocess.DEVNULL,
                                                start_new_session=True)
        finally:
            handle.close()
        self.logs[name] = log
        return self.procs[name]

    def log_text(self, name):
        """Return the output of process ``name`` so far."""
        try:
            return self.logs[name].read_text(errors='replace')
        except OSError:
            return ''

    def tail(self, name, lines=15):
        """Return the last lines of a process's output, indented."""
        text = self.log_text(name).rstrip().splitlines()[-lines:]
        return '\n'.join(f'    {line}' for line in text) or '    (no output)'

    def wait_for_output(self, name, pattern, timeout_s):
        """Wait until process ``name`` prints ``pattern`` (a regex); DemoError if it does not."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        proc = self.procs[name]
        while time.monotonic() < deadline:
            if regex.search(self.log_text(name)):
                return
            if proc.poll() is not None:
                raise DemoError(f'the {name} exited with status {proc.returncode} while '
                                f'starting; its output ({self.logs[name]}):\n{self.tail(name)}')
            time.sleep(0.05)
        raise DemoError(f'the {name} did not get ready in {timeout_s:g} s; its output '
                        f'({self.logs[name]}):\n{self.tail(name)}')

    def wait(self, name, timeout_s):
        """Wait for process ``name`` to exit; return its status (DemoError on time-out)."""
        try:
            return self.procs[name].wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise DemoError(f'the {name} did not finish in {timeout_s:.0f} s; its output '
                            f'({self.logs[name]}):\n{self.tail(name)}') from None

    def interrupt(self, name, timeout_s=STOP_TIMEOUT_S):
        """SIGINT process ``name`` and wait; SIGKILL if it hangs. Return its status."""
        proc = self.procs[name]
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
                raise DemoError(f'the {name} did not stop within {timeout_s:g} s of SIGINT '
                                f'and was killed; its output ({self.logs[name]}):\n'
                                f'{self.tail(name)}') from None
        return proc.returncode

    def stop_all(self):
        """Stop every process still running, the last started first."""
        for name in reversed(list(self.procs)):
            try:
                self.interrupt(name)
            except DemoError:
                pass

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.stop_all()
        return False


def tracker_background_frames(args):
    """Return the tracker's ``background_frames`` for the bag's empty-room frames and rate."""
    lost = math.ceil(IGNORED_AT_START_S * 60.0 * args.rate) + BACKGROUND_MARGIN
    return max(3, args.background_frames - lost)


def run_nodes(procs, bag, recorded, tracker_params, player_params, player_timeout_s,
              on_play=None):
    """Run recorder, tracker and player on ``bag`` in ``procs``, in the order that loses least.

    The recorder starts first, then the tracker; the player starts only once the recorder is
    matched with the tracker's outputs, so no estimate is lost. The player waits for the
    tracker's image subscriptions before it plays; the recorder's match with the player's
    ``/ground_truth/markers`` happens meanwhile, and has the bag's empty-room frames (no ground
    truth) as a head start. (DDS discovery on these machines takes from milliseconds to about
    3 s per pair of processes.) After the player ends, the tracker gets ``SETTLE_S`` for its
    last set and final diagnostics; then tracker and recorder are stopped with SIGINT.

    Parameters
    ----------
    procs : Processes
    bag, recorded : pathlib.Path
        The bag to play, and the bag directory the recorder creates.
    tracker_params, player_params : dict of str to str
        ``-p name:=value`` parameters (the player's ``bag`` is set here).
    player_timeout_s : float
        How long the player may take once started (plus a minute).
    on_play : callable, optional
        Called when the player starts (to report that playback begins).

    Returns
    -------
    tuple
        The player's wall time of playback in s (NaN if its log does not say) and when it
        began to play, ns since the epoch (None if its log does not say).

    Raises
    ------
    DemoError
        If a process fails to start, fails, hangs, or prints a traceback.
    """
    def params(values):
        out = []
        for name, value in values.items():
            out += ['-p', f'{name}:={value}']
        return out

    topics = '[' + ', '.join(f"'{t}'" for t in RECORDED_TOPICS) + ']'
    procs.start('recorder', [_executable('recorder'), '--ros-args', '-p', f'out:={recorded}',
                             '-p', f'topics:={topics}'])
    procs.wait_for_output('recorder', r'recording \d+ topics', STARTUP_TIMEOUT_S)
    procs.start('tracker', [_executable('tracker'), '--ros-args'] + params(tracker_params))
    procs.wait_for_output('tracker', r'learning the background', STARTUP_TIMEOUT_S)
    for topic in ('/hmmapf/estimate', '/diagnostics'):
        procs.wait_for_output('recorder', re.escape(topic) + r': [1-9]\d* publisher',
                              STARTUP_TIMEOUT_S)
    procs.start('player', [_executable('player'), '--ros-args'] + params(
        {'bag': str(bag), 'wait_for_subscribers_s': '60.0',
         # the recorder records the ground truth the player publishes: no message may go
         # out before its subscription has matched
         'wait_for_topics': "['/ground_truth/markers']", **player_params}))
    if on_play is not None:
        on_play()
    status = procs.wait('player', player_timeout_s + 60.0)
    if status != 0:
        raise DemoError(f'the player failed (exit status {status}); its output:\n'
                        f'{procs.tail("player")}')
    time.sleep(SETTLE_S)
    for name in ('tracker', 'recorder'):
        if procs.procs[name].poll() is not None:
            raise DemoError(f'the {name} ended during the run (exit status '
                            f'{procs.procs[name].returncode}); its output:\n{procs.tail(name)}')
    for name in ('tracker', 'recorder'):
        status = procs.interrupt(name)
        if status != 0:
            raise DemoError(f'the {name} exited with status {status} on SIGINT; its '
                            f'output:\n{procs.tail(name)}')
    for name in ('player', 'tracker', 'recorder'):
        if 'Traceback' in procs.log_text(name):
            raise DemoError(f'the {name} printed a traceback; its output:\n'
                            f'{procs.tail(name, 30)}')
    return _player_timing(procs.log_text('player'))


def _player_timing(log):
    """Return (wall time of playback s or NaN, playback start ns or None) from a player log."""
    done = re.search(r'done: \d+ messages in ([0-9.]+) s of wall time', log)
    # The player plays right after saying that its subscribers are there (log times in ns).
    start = re.search(r'\[(\d+)\.(\d{9})\] \[player\]: every image topic has a subscriber',
                      log)
    return (float(done.group(1)) if done else float('nan'),
            int(start.group(1)) * 10**9 + int(start.group(2)) if start else None)


def run_pipeline(bag, run_dir, cameras, args, n_sets, bag_span_s):
    """Run recorder, tracker and player on ``bag``; return (recorded bag, player timing)."""
    recorded = run_dir / 'tracker_outputs'
    env = ros_environment(run_dir)
    _say(f'starting recorder, tracker and player (ROS_DOMAIN_ID {env["ROS_DOMAIN_ID"]}, '
         f'loopback only; logs in {run_dir})')
    tracker_params = {
        'cameras': '[' + ', '.join(cameras) + ']',
        'background_frames': str(tracker_background_frames(args)),
        'init_mode': args.init, 'filter': args.filter, 'seed': str(args.seed),
        'publish_visualization': 'false'}
    player_params = {'rate': str(args.rate), 'stamp_mode': 'now', 'publish_clock': 'false'}

    def on_play():
        _say(f'playing {n_sets} sets ({bag_span_s:.2f} s of bag) at rate {args.rate:g} '
             f'({60.0 * args.rate:.1f} sets/s)')

    with Processes(env, run_dir) as procs:
        timing = run_nodes(procs, bag, recorded, tracker_params, player_params,
                           bag_span_s / args.rate, on_play)
    return recorded, timing


# ------------------------------------------------------------------------ step 3: summary

def _bag_facts(bag):
    from hmmapf_ros.bags.reader import BagReader
    import yaml
    with BagReader(bag) as reader:
        description = {}
        for message in reader.messages(topics=['/dataset/description']):
            description = yaml.safe_load(reader.deserialize(message).data) or {}
        return description, reader.duration_s


def summary_lines(analysis, args, play_s, init_label):
    """Return the summary as lines of text."""
    import numpy as np
    n_est = len(analysis.estimates)
    person = analysis.person_estimates
    tracked = analysis.tracked
    diag = analysis.diagnostics
    lat = analysis.latencies_ms()
    errors = analysis.errors_mm()
    counts = analysis.status_counts()
    lines = [
        f'filter {args.filter}, initialisation {init_label}, {len(analysis.cameras)} camera(s) '
        f'({", ".join(analysis.cameras)}), trial {args.trial}',
        f'replay rate        {args.rate:g}{args.rate_note} ({60.0 * args.rate:.1f} sets/s '
        f'offered; {play_s:.1f} s of playback)',
        f'frames processed   {n_est} of {analysis.n_sets_played} sets played '
        f'({analysis.n_background_frames} empty-room, {analysis.n_person_frames} with the '
        f'person: {len(person)} of them processed, {len(tracked)} tracked)',
        'track status       ' + ', '.join(f'{k} {v}' for k, v in counts.items()),
    ]
    rate = analysis.processing_rate_hz()
    running = analysis.diagnostics_while_running
    lines.append(f'processing rate    {rate:.1f} sets/s over the person frames'
                 + (f' (tracker diagnostics before its last estimate: '
                    f'{running["processing_rate_hz"]} Hz)'
                    if 'processing_rate_hz' in running else ''))
    if lat.size:
        lines.append(f'latency            median {np.median(lat):.0f} ms, 95th percentile '
                     f'{np.percentile(lat, 95):.0f} ms (set published -> estimate received, '
                     f'{lat.size} person frames)')
    if diag:
        lines.append(f'tracker diagnostics latency {diag.get("latency_ms", "?")} ms, '
                     f'processing {diag.get("processing_latency_ms", "?")} ms (medians), '
                     f'sets {diag.get("sets", "?")}, processed {diag.get("processed", "?")}, '
                     f'errors {diag.get("errors", "?")}')
    if diag.get('processed', '').isdigit() and int(diag['processed']) > n_est:
        lines.append(f'note               the recorder missed {int(diag["processed"]) - n_est} '
                     f'of the tracker\'s {diag["processed"]} estimates')
    if analysis.gt_matched < analysis.n_person_frames:
        lines.append(f'note               the recorder got the ground truth of '
                     f'{analysis.gt_matched} of {analysis.n_person_frames} person frames; '
                     f'{analysis.n_frames_by_time} estimates placed by their stamps\' timing')
    dropped = diag.get('dropped_sets', '?')
    lines.append(f'dropped sets       {dropped} (tracker); '
                 f'{analysis.n_sets_played - n_est} sets played without an estimate')
    if errors.size:
        lines.append(f'error vs truth     mean {errors.mean():.1f} mm over {errors.size} tracked '
                     f'frames (median {np.median(errors):.1f}, max {errors.max():.1f}; first '
                     f'{errors[0]:.1f}, last {errors[-1]:.1f})')
    else:
        lines.append('error vs truth     no tracked frame')
    return lines


def main(argv=None):
    """Run the demo.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 1 if a step failed, 2 for bad arguments.
    """
    args = _parser().parse_args(argv)
    try:
        _check_args(args)
    except DemoError as error:
        print(f'demo: error: {error}', file=sys.stderr)
        return 2
    start = time.monotonic()
    out_dir = Path(args.out)

    def on_sigterm(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    # Started in the background by a non-interactive shell, SIGINT comes in ignored: Ctrl-C
    # (or SIGINT from a supervisor) must still stop the demo and every process it started.
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        _executable('tracker')   # fail early, before rendering, if nothing is built
        bag, reused = ensure_dataset(args, out_dir)
        description, span_s = _bag_facts(bag)
        cameras = list(description['cameras'])
        args.rate_note = ''
        if args.rate is None:
            args.rate = DEFAULT_RATE_TIMES_CAMERAS / len(cameras)
            args.rate_note = f', the default for {len(cameras)} camera(s)'
        n_sets = int(description['n_frames'])
        _say(('reusing' if reused else 'rendered') + f' {bag}')
        run_dir = out_dir / 'run'
        if run_dir.exists():
            _say(f'replacing {run_dir} (the outputs of the previous demo run)')
            shutil.rmtree(run_dir, ignore_errors=True)
        run_dir.mkdir(parents=True)
        recorded, (play_s, play_start_ns) = run_pipeline(bag, run_dir, cameras, args, n_sets,
                                                         span_s)

        from hmmapf_ros.evaluation.recorded_run import analyse_run, error_plot, overlay_grid
        analysis = analyse_run(bag, recorded, play_start_ns, args.rate)
        if not analysis.estimates:
            raise DemoError(f'the tracker published no estimate; its output is in '
                            f'{run_dir / "tracker.log"}')
        init_label = ('ground truth (init_mode ground_truth: the first person frame starts '
                      'from the true pose)' if args.init == 'ground_truth'
                      else 'automatic from silhouettes (init_mode auto)')
        lines = summary_lines(analysis, args, play_s, init_label)
        title = (f'{args.trial}, {args.filter}, {len(cameras)} cameras, init {args.init}, '
                 f'rate {args.rate:g}')
        plot_path = run_dir / 'error_over_time.png'
        error_plot(analysis, plot_path, title)
        grid_path = run_dir / 'overlay.png'
        if analysis.tracked:
            frames = overlay_grid(bag, analysis, grid_path)
            lines.append(f'overlay            {grid_path} (frames '
                         f'{", ".join(str(f - analysis.n_background_frames) for f in frames)}'
                         f'; green: estimated model, red: true markers)')
        else:
            lines.append('overlay            none (no tracked frame)')
        lines.append(f'error plot         {plot_path}')
        lines.append(f'recorded outputs   {recorded}')
        lines.append(f'demo bag           {bag}' + (' (reused)' if reused else ''))
        lines.append(f'run time           {time.monotonic() - start:.1f} s')
        text = '\n'.join(lines)
        (run_dir / 'summary.txt').write_text(text + '\n')
        print('\n=== hmmapf_ros demo summary ===\n' + text, flush=True)
        if not analysis.tracked:
            raise DemoError('no frame was tracked (see the summary above and '
                            f'{run_dir / "tracker.log"})')
    except KeyboardInterrupt:
        print('demo: interrupted; every process it started has been stopped', file=sys.stderr)
        return 1
    except (HmmapfError, OSError) as error:
        print(f'demo: error: {error}', file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)
    return 0


if __name__ == '__main__':
    sys.exit(main())

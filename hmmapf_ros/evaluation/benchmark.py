"""Speed of the tracking pipeline: per-stage time per frame, real-time factor, scaling, memory.

The scene is the rendered held-out trial 07_01 (:class:`hmmapf_ros.render.sequence.
SequenceRenderer`, the default 4-camera rig or a subset, at 320x240, 640x480 or 1280x960),
tracked by :class:`hmmapf_ros.tracking.live.LiveTracker` exactly as the node does (background learned
from empty-room frames, evidence in worker threads, then the filter), started from the ground
truth. Per frame it records:

* evidence per camera (background-model silhouette, clean-up, edge map, cost maps) and for the
  whole set,
* the filter step's stages (``Estimate.timing_s``): propagation (HMM walk or diffusion),
  weighting (Eq. 8: kinematics, projection, map lookups, limits, self-intersection), resampling
  (resampling, crossover, the beta bisection), estimate,
* kinematics/projection alone: forward kinematics and the cones' image quads of the same number
  of poses, R layers' worth, timed after the step (so "weighting (rest)" = weighting minus it),
  by the weighting backend in use (the C port of :mod:`hmmapf_ros.native` when it is built),
* the end-to-end wall time of ``LiveTracker.process``; the real-time factor is the video's
  frame period (1/60 s) over the median of it (> 1: faster than real time),
* for the per-stage rows also the throughput over the whole run (:func:`time_live_wall`:
  wall time over the frames divided by their number), one set at a time and with the node's
  overlap (set n + 1's evidence in the worker threads while set n is filtered, as
  :mod:`hmmapf_ros.tracking.scheduler` schedules a busy node).

Medians over frames are reported (the machine is shared, so means would carry other work's
noise). Peak memory: ``resource.getrusage`` (the process's maximum resident set) and the
``tracemalloc`` peak of Python allocations during one filter step.
"""

from dataclasses import dataclass
import resource
import time
import tracemalloc

import numpy as np

from hmmapf_ros import native
from hmmapf_ros.activity.model_file import ActivityModel
from hmmapf_ros.body import default_body_shape, forward_kinematics
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.evaluation.offline import DATA_DIR
from hmmapf_ros.evidence import EvidenceSettings
from hmmapf_ros.filters import FilterSettings
from hmmapf_ros.likelihood import cone_quads, resolve_backend, WeightingSettings
from hmmapf_ros.tracking import TrackerSettings

BASE_SIZE = (640, 480)
STAGES = ('propagation', 'kinematics/projection', 'weighting (rest)', 'resampling', 'estimate')


@dataclass(frozen=True)
class BenchmarkSettings:
    """What to measure.

    Attributes
    ----------
    frames : int
        Person frames timed per setting.
    background_frames : int
        Empty-room frames the background is learned from.
    particles : tuple of int
        Particles per layer of the particle-scaling table.
    cameras : tuple of int
        Camera counts of the camera-scaling table (subsets of the 4-camera rig).
    resolutions : tuple of (int, int)
        Image sizes of the resolution table.
    evidence_scale : float
        Evidence resize factor (the node's default 0.5).
    trial : str
        The rendered trial.
    """

    frames: int = 20
    background_frames: int = 10
    particles: tuple = (40, 200, 1000, 4000)
    cameras: tuple = (1, 2, 4)
    resolutions: tuple = ((320, 240), (640, 480), (1280, 960))
    evidence_scale: float = 0.5
    trial: str = '07_01'

    def __post_init__(self):
        if self.frames < 2 or self.background_frames < 1:
            raise ConfigError(f'need frames >= 2 and background_frames >= 1, got '
                              f'{self.frames}, {self.background_frames}')
        if any(n < 2 for n in self.particles) or any(not 1 <= c <= 4 for c in self.cameras):
            raise ConfigError('particles must be >= 2 and cameras in 1..4')


class RenderedScene:
    """The trial rendered for some cameras at one size: background frames, then the person.

    Attributes
    ----------
    background : list of list of CameraFrame
    frames : list of list of CameraFrame
    poses : numpy.ndarray, (F, 31)
        Ground truth of the person frames.
    shape : BodyShape
        The subject's.
    fps : float
    """

    def __init__(self, n_cameras, size, n_background, n_frames, trial='07_01', seed=0):
        from hmmapf_ros.tracking.live import CameraFrame
        from hmmapf_ros.mocap.dataset import load_motion_dataset
        from hmmapf_ros.camera.rig import load_rig
        from hmmapf_ros.render.sequence import centre_trial, SequenceRenderer
        rig = load_rig(None)
        rig = rig.subset([c.name for c in rig.cameras[:n_cameras]])
        if tuple(size) != BASE_SIZE:
            rig = rig.scaled(size[0] / BASE_SIZE[0])
        dataset = load_motion_dataset()
        motion = dataset.trials[trial]
        self.shape = default_body_shape().with_lengths(dataset.limb_lengths_m(motion.subject))
        self.fps = float(motion.fps)
        sequence = SequenceRenderer(centre_trial(motion, n_frames), rig.cameras,
                                    rng=np.random.default_rng(seed),
                                    n_background_frames=n_background)
        self.background, self.frames, poses = [], [], []
        for index in range(sequence.n_frames):
            frame = sequence.render(index)
            views = [CameraFrame(cam, view.image, 'rgb8', index)
                     for cam, view in zip(rig.cameras, frame.views)]
            if frame.has_person:
                self.frames.append(views)
                poses.append(frame.pose)
            else:
                self.background.append(views)
        self.poses = np.array(poses)
        self.cameras = list(rig.cameras)


def _median_ms(values):
    return 1000.0 * float(np.median(values)) if len(values) else float('nan')


def kinematics_projection_s(poses, shape, cameras, n_layers, backend):
    """Seconds for forward kinematics and the cones' image quads of ``poses`` in every camera,
    ``n_layers`` times: the part of a step's weighting that projects the model, timed apart.

    Parameters
    ----------
    poses : numpy.ndarray, (n, 31)
    shape : hmmapf_ros.body.BodyShape
    cameras : sequence of hmmapf_ros.camera.Camera
        At the evidence's resolution.
    n_layers : int
    backend : {'native', 'numpy'}
        The weighting backend whose projection to time (:mod:`hmmapf_ros.native` or
        :func:`hmmapf_ros.likelihood.cone_quads`).
    """
    t0 = time.perf_counter()
    for _ in range(n_layers):
        if backend == 'native':
            for camera in cameras:
                native.cone_quads(poses, shape, camera)
        else:
            geometry = forward_kinematics(poses, shape)
            for camera in cameras:
                cone_quads(geometry, shape, camera)
    return time.perf_counter() - t0


def step_stages_ms(estimates, kinematics_s):
    """Median ms per step of each stage of :data:`STAGES`, and of the whole step.

    Parameters
    ----------
    estimates : sequence of hmmapf_ros.filters.Estimate
    kinematics_s : sequence of float
        :func:`kinematics_projection_s` of each estimate's particles.

    Returns
    -------
    dict
        ``'step'``, ``'weighting'`` and the :data:`STAGES` (``'weighting (rest)'`` is the
        weighting less its kinematics/projection).
    """
    samples = {}
    for estimate, kin in zip(estimates, kinematics_s):
        timing = estimate.timing_s
        samples.setdefault('step', []).append(sum(timing.get(s, 0.0) for s in (
            'resampling', 'propagation', 'weighting', 'estimate')))
        for key in ('propagation', 'resampling', 'estimate', 'weighting'):
            samples.setdefault(key, []).append(timing.get(key, 0.0))
        samples.setdefault('kinematics/projection', []).append(kin)
        samples.setdefault('weighting (rest)', []).append(
            max(timing.get('weighting', 0.0) - kin, 0.0))
    return {key: _median_ms(values) for key, values in samples.items()}


def time_filter_steps(model, shape, poses, frames, filter_settings, backend='auto', repeats=1):
    """Time the filter step alone on prepared evidence (no evidence extraction).

    Parameters
    ----------
    model : hmmapf_ros.activity.model_file.ActivityModel
    shape : hmmapf_ros.body.BodyShape
    poses : numpy.ndarray, (F, 31)
        The first is the start pose.
    frames : sequence of list of hmmapf_ros.evidence.CameraEvidence
    filter_settings : hmmapf_ros.filters.FilterSettings
    backend : {'auto', 'native', 'numpy'}
    repeats : int
        Runs over the frames, seeds 0 .. repeats - 1.

    Returns
    -------
    dict
        :func:`step_stages_ms` over every step of every run.
    """
    from hmmapf_ros.filters import make_filter
    from hmmapf_ros.tracking import FrameLikelihood
    backend = resolve_backend(backend)
    estimates, kinematics = [], []
    for repeat in range(repeats):
        filt = make_filter(model, shape, filter_settings, np.random.default_rng(repeat),
                           n_cameras=len(frames[0]))
        filt.initialise(poses[0])
        for evidence in frames:
            estimate = filt.step(FrameLikelihood(shape, evidence, WeightingSettings(),
                                                 backend=backend))
            estimates.append(estimate)
            kinematics.append(kinematics_projection_s(
                estimate.particle_poses, shape, [e.camera for e in evidence],
                filter_settings.n_layers, backend))
    return step_stages_ms(estimates, kinematics)


def _live_tracker(scene, filter_settings, evidence_scale, weighting, seed):
    """The LiveTracker the timings run: the shipped known-subject model, the scene's
    background frame count, evidence at ``evidence_scale``."""
    from hmmapf_ros.tracking.live import LiveSettings, LiveTracker
    model = ActivityModel.load(DATA_DIR / 'walk_known_07.npz')
    settings = LiveSettings(
        background_frames=len(scene.background),
        evidence=EvidenceSettings(scale=evidence_scale),
        tracker=TrackerSettings(filter=filter_settings,
                                weighting=weighting or WeightingSettings()))
    return LiveTracker(model, scene.shape, settings, np.random.default_rng(seed))


def time_live(scene, filter_settings, evidence_scale=0.5, weighting=None, seed=0,
              n_frames=None):
    """Track a rendered scene with LiveTracker and time every stage.

    Parameters
    ----------
    scene : RenderedScene
    filter_settings : FilterSettings
    evidence_scale : float
    weighting : WeightingSettings, optional
    seed : int
    n_frames : int, optional
        Person frames to time (default all of the scene's).

    Returns
    -------
    dict
        Median milliseconds per frame: ``evidence/<cam>``, ``evidence`` (the set, wall),
        the filter stages of :data:`STAGES`, ``step`` (the filter), ``tracking``
        (Tracker.process), ``total`` (LiveTracker.process); and ``frames`` timed.
    """
    live = _live_tracker(scene, filter_settings, evidence_scale, weighting, seed)
    samples, estimates, kinematics = {}, [], []

    def add(key, seconds):
        samples.setdefault(key, []).append(seconds)
    try:
        for frames in scene.background:
            live.process(frames)
        frames_list = scene.frames[:n_frames] if n_frames else scene.frames
        scaled = [c.scaled(evidence_scale) for c in scene.cameras]
        native_backend = resolve_backend('auto') == 'native'
        for k, frames in enumerate(frames_list):
            t0 = time.perf_counter()
            result = live.process(frames, scene.poses[0] if k == 0 else None)
            total = time.perf_counter() - t0
            if k == 0:
                continue           # the first frame initialises: not a typical step
            estimate = result.frame.estimate if result.frame is not None else None
            if estimate is None:
                continue
            add('total', total)
            for key, value in result.timing_s.items():
                add(key, value)
            estimates.append(estimate)
            kinematics.append(kinematics_projection_s(
                estimate.particle_poses, scene.shape, scaled, filter_settings.n_layers,
                'native' if native_backend else 'numpy'))
    finally:
        live.close()
    out = {key: _median_ms(v) for key, v in samples.items()}
    out.update(step_stages_ms(estimates, kinematics))
    out['frames'] = len(samples.get('total', []))
    return out


def time_live_wall(scene, filter_settings, evidence_scale=0.5, seed=0, overlap=False):
    """Track a rendered scene and return the wall time over the run per frame (ms).

    With ``overlap``, :meth:`LiveTracker.prepare` of set n + 1 is called before
    :meth:`LiveTracker.finish` of set n, so the next set's evidence (C background model and
    OpenCV, which release the GIL) runs in the worker threads while the filter step runs in
    this thread: the node's schedule when sets arrive faster than it finishes them
    (:mod:`hmmapf_ros.tracking.scheduler`). Without, one set at a time (``process``).

    Parameters
    ----------
    scene : RenderedScene
    filter_settings : FilterSettings
    evidence_scale : float
    seed : int
    overlap : bool

    Returns
    -------
    float
        Wall milliseconds from the second person frame's prepare to the last finish, divided
        by the frames in between (the first person frame initialises and is not timed).
    """
    live = _live_tracker(scene, filter_settings, evidence_scale, None, seed)
    try:
        for frames in scene.background:
            live.process(frames)
        live.process(scene.frames[0], scene.poses[0])
        timed = scene.frames[1:]
        if not timed:
            return float('nan')
        start = time.perf_counter()
        if overlap:
            pending = live.prepare(timed[0])
            for frames in timed[1:]:
                following = live.prepare(frames)
                live.finish(pending)
                pending = following
            live.finish(pending)
        else:
            for frames in timed:
                live.process(frames)
        return 1000.0 * (time.perf_counter() - start) / len(timed)
    finally:
        live.close()


def step_peak_memory(scene, filter_settings, evidence_scale=0.5):
    """tracemalloc peak (MiB) of Python allocations during one filter step of a scene."""
    from hmmapf_ros.tracking import Tracker
    from hmmapf_ros.tracking.live import LiveSettings, RigEvidence
    rig = RigEvidence(LiveSettings(background_frames=len(scene.background),
                                   evidence=EvidenceSettings(scale=evidence_scale)))
    try:
        for frames in scene.background:
            rig.collect(rig.prepare(frames))
        evidence = [e for _, e in rig.collect(rig.prepare(scene.frames[0])).evidence]
    finally:
        rig.close()
    model = ActivityModel.load(DATA_DIR / 'walk_known_07.npz')
    tracker = Tracker(model, scene.shape, TrackerSettings(filter=filter_settings),
                      np.random.default_rng(0))
    tracker.process(evidence, scene.poses[0])
    tracemalloc.start()
    try:
        tracker.process(evidence)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2**20


def max_rss_mib():
    """float: the process's peak resident set size so far, MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_benchmark(settings=None, progress=None):
    """Measure everything of the module docstring.

    Parameters
    ----------
    settings : BenchmarkSettings, optional
    progress : callable, optional
        ``progress(message)``.

    Returns
    -------
    dict
        ``stages`` (HMM-APF and APF 40x5 and APF 200x5, 2 cameras 640x480), ``particles``,
        ``cameras``, ``resolutions`` (lists of rows), ``memory``, ``fps``.
    """
    s = settings or BenchmarkSettings()
    note = progress or (lambda message: None)
    scenes = {}

    def scene(n_cam, size):
        key = (n_cam, tuple(size))
        if key not in scenes:
            note(f'rendering {n_cam} camera(s) at {size[0]}x{size[1]}')
            scenes[key] = RenderedScene(n_cam, size, s.background_frames, s.frames, s.trial)
        return scenes[key]

    base = scene(2, BASE_SIZE)
    out = {'fps': base.fps, 'settings': s, 'stages': [], 'particles': [], 'cameras': [],
           'resolutions': [], 'memory': {}}
    # Untimed warm-up: the first configuration timed in a fresh process was ~30 % slower in
    # every stage (page faults, caches, the CPU clock ramping up).
    note('warm-up (untimed)')
    time_live(base, FilterSettings(kind='hmm_apf', n_particles=40), s.evidence_scale,
              n_frames=min(s.frames, 10))
    for kind, n in (('hmm_apf', 40), ('apf', 40), ('apf', 200)):
        note(f'stages: {kind} {n}x5')
        row = time_live(base, FilterSettings(kind=kind, n_particles=n), s.evidence_scale)
        for key, overlap in (('wall', False), ('overlapped', True)):
            row[key] = time_live_wall(base, FilterSettings(kind=kind, n_particles=n),
                                      s.evidence_scale, overlap=overlap)
        out['stages'].append({'filter': kind, 'particles': n, **row})
    for n in s.particles:
        for kind in ('hmm_apf', 'apf'):
            note(f'particles: {kind} {n}x5')
            # Few frames for the largest sets: the step time hardly varies from frame to frame.
            frames = max(4, min(s.frames, int(s.frames * 200 / n))) if n > 200 else None
            row = time_live(base, FilterSettings(kind=kind, n_particles=n), s.evidence_scale,
                            n_frames=frames)
            out['particles'].append({'filter': kind, 'particles': n, **row})
    for n_cam in s.cameras:
        note(f'cameras: {n_cam}')
        row = time_live(scene(n_cam, BASE_SIZE), FilterSettings(), s.evidence_scale)
        out['cameras'].append({'cameras': n_cam, **row})
    for size in s.resolutions:
        note(f'resolution: {size[0]}x{size[1]}')
        row = time_live(scene(2, size), FilterSettings(), s.evidence_scale)
        out['resolutions'].append({'size': f'{size[0]}x{size[1]}', **row})
    note('memory')
    for n in sorted({40, max(s.particles)}):
        key = f'tracemalloc peak of Python allocations, one HMM-APF step, {n}x5'
        out['memory'][key] = step_peak_memory(base, FilterSettings(n_particles=n),
                                              s.evidence_scale)
    key = 'peak resident set (getrusage ru_maxrss) of the benchmark process'
    out['memory'][key] = max_rss_mib()
    return out


def _fmt(value, digits=1):
    return 'n/a' if value is None or not np.isfinite(value) else f'{value:.{digits}f}'


def markdown_report(results, metadata):
    """The benchmark as Markdown (docs/benchmarks.md).

    Parameters
    ----------
    results : dict
        :func:`run_benchmark`'s.
    metadata : dict
        ``utc``, ``cpu``, ``cores``, ``commit``, ``command``, ``threads`` etc.

    Returns
    -------
    str
    """
    s = results['settings']
    period = 1000.0 / results['fps']
    lines = ['# Benchmarks', '',
             f'Produced {metadata["utc"]} on {metadata["cpu"]}, {metadata["cores"]} cores (shared '
             f'with other engineers\' work: every figure is a **median** over frames, so a '
             f'busy neighbour shifts it less than a mean), from commit `{metadata["commit"]}`, '
             f'Python {metadata["python"]}, numpy {metadata["numpy"]}, weighting backend '
             f'{metadata.get("weighting_backend", "numpy")}, background model '
             f'{metadata.get("background_backend", "opencv")}, filter layers '
             f'{metadata.get("filter_backend", "numpy")} (see hmmapf_ros/native.py). '
             f'numpy/BLAS and OpenCV '
             f'pinned to **1 thread** (OMP/OPENBLAS/MKL_NUM_THREADS=1, cv2.setNumThreads(1); '
             f'OPENBLAS_CORETYPE={metadata.get("openblas_coretype", "unset")}): per-core figures. '
             f'LiveTracker still extracts the cameras\' evidence in its 2 worker threads, so the '
             f'"evidence (set)" column can be below the sum of the per-camera ones.', '',
             f'Scene: trial {s.trial} rendered by the project\'s renderer (default rig), '
             f'{s.background_frames} background frames, then {s.frames} person frames tracked '
             f'from the ground truth (first frame not timed); evidence at scale '
             f'{s.evidence_scale} of the image (the node\'s default). All times in ms per frame.',
             '']
    if metadata.get('command'):
        lines += ['```bash', metadata['command'], '```', '']
    lines += ['## Per-stage time per frame (2 cameras, 640x480)', '',
              '| filter | B x R | evidence / camera | evidence (set) | ' +
              ' | '.join(STAGES) + ' | filter step | end to end | real-time factor | '
              'run / frame | run / frame, overlapped | real-time factor, overlapped |',
              '|' + '---|' * (12 + len(STAGES) - 2)]
    for row in results['stages']:
        cams = [k for k in row if k.startswith('evidence/')]
        per_cam = ', '.join(_fmt(row[k]) for k in sorted(cams))
        lines.append(f'| {row["filter"]} | {row["particles"]} x 5 | {per_cam} | '
                     f'{_fmt(row.get("evidence"))} | ' +
                     ' | '.join(_fmt(row.get(k), 2) for k in STAGES) +
                     f' | {_fmt(row.get("step"))} | {_fmt(row.get("total"))} | '
                     f'{_fmt(period / row.get("total", np.nan), 2)} | '
                     f'{_fmt(row.get("wall"))} | {_fmt(row.get("overlapped"))} | '
                     f'{_fmt(period / row.get("overlapped", np.nan), 2)} |')
    lines += ['', f'Real-time factor = frame period ({period:.1f} ms at {results["fps"]:g} '
              'fps) / end-to-end time per frame (LiveTracker.process on decoded images: '
              'evidence + filter); above 1 is faster than real time. Decoding the bag\'s JPEG '
              'images is not included. "Run / frame": the wall time of a whole run of the '
              'frames over their number (a mean, stalls included), one set at a time; '
              '"overlapped": the same run as the node schedules it when it is busy (the next '
              'set\'s evidence in the worker threads while this set is filtered, '
              'LiveTracker.prepare before finish), so it shows what the two cores give '
              'together.', '',
              '## Scaling with particles per layer (2 cameras, 640x480, 5 layers)', '',
              '| filter | B x R | evaluations / frame | filter step | weighting | '
              'propagation | end to end | real-time factor | frames timed |',
              '|---|---|---|---|---|---|---|---|---|']
    for row in results['particles']:
        lines.append(f'| {row["filter"]} | {row["particles"]} x 5 | {5 * row["particles"]} | '
                     f'{_fmt(row.get("step"))} | {_fmt(row.get("weighting"))} | '
                     f'{_fmt(row.get("propagation"), 2)} | {_fmt(row.get("total"))} | '
                     f'{_fmt(period / row.get("total", np.nan), 2)} | {row["frames"]} |')
    lines += ['', '## Scaling with cameras (HMM-APF 40 x 5, 640x480)', '',
              '| cameras | evidence / camera (median over cameras) | evidence (set) | '
              'filter step | weighting | end to end | real-time factor |',
              '|---|---|---|---|---|---|---|']
    for row in results['cameras']:
        cams = [row[k] for k in row if k.startswith('evidence/')] or [np.nan]
        lines.append(f'| {row["cameras"]} | {_fmt(float(np.median(cams)))} | '
                     f'{_fmt(row.get("evidence"))} | {_fmt(row.get("step"))} | '
                     f'{_fmt(row.get("weighting"))} | {_fmt(row.get("total"))} | '
                     f'{_fmt(period / row.get("total", np.nan), 2)} |')
    lines += ['', '## Scaling with resolution (HMM-APF 40 x 5, 2 cameras)', '',
              f'Evidence maps at scale {s.evidence_scale} of the image.', '',
              '| image size | evidence / camera (median over cameras) | evidence (set) | '
              'filter step | end to end | real-time factor |', '|---|---|---|---|---|---|']
    for row in results['resolutions']:
        cams = [row[k] for k in row if k.startswith('evidence/')] or [np.nan]
        lines.append(f'| {row["size"]} | {_fmt(float(np.median(cams)))} | '
                     f'{_fmt(row.get("evidence"))} | {_fmt(row.get("step"))} | '
                     f'{_fmt(row.get("total"))} | {_fmt(period / row.get("total", np.nan), 2)} |')
    lines += ['', '## Memory', '', '| what | MiB |', '|---|---|']
    for key, value in results['memory'].items():
        lines.append(f'| {key} | {_fmt(value)} |')
    lines += ['', 'The resident set includes the rendered scenes held for the benchmark '
              '(every setting\'s images in memory) and the libraries (numpy, OpenCV, '
              'rosbags).', '']
    return '\n'.join(lines)

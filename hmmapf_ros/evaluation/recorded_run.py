"""Evaluating a recorded tracker run against its dataset bag: figures, an overlay, a plot.

The inputs are two bags: the dataset bag that was played (docs/interfaces.md, "Dataset bags")
and a bag recorded during the run (the ``recorder`` node) holding the tracker's
``/hmmapf/estimate`` and ``/diagnostics``, and ``/ground_truth/markers`` as the player
published it. Every recorded message's log time is its receive time, so an estimate's latency
is its log time minus its header stamp (with the player's ``stamp_mode`` ``now`` the stamp is
the time its camera set was published).

Estimates are tied to the dataset's frames through the ground truth: an estimate's stamp equals
its set's stamp, which is the stamp of the ground-truth markers published with that set; those
markers' positions (CDR float64, exact) identify the frame in the dataset bag whatever the
stamps were rewritten to. The error of a tracked frame is the absolute error of Sec. 7 of the
paper (mean Euclidean distance over the 15 virtual markers, mm;
:func:`hmmapf_ros.evaluation.errors.absolute_error_mm`).
"""

from dataclasses import dataclass, field

import numpy as np

from hmmapf_ros.errors import BagError
from hmmapf_ros.tracking import TrackStatus

ESTIMATE_TOPIC = '/hmmapf/estimate'
DIAGNOSTICS_TOPIC = '/diagnostics'
GROUND_TRUTH_TOPIC = '/ground_truth/markers'
# The tracker's status is named '<its fully qualified node name>: tracking'.
TRACKER_DIAGNOSTIC_SUFFIX = 'hmmapf_tracker: tracking'


@dataclass
class EstimateRecord:
    """One received ``/hmmapf/estimate``.

    Attributes
    ----------
    stamp_ns, receive_ns : int
        Header stamp and receive (log) time, nanoseconds.
    status : int
        Track status (:attr:`hmmapf_ros.tracking.TrackStatus.code`).
    pose : numpy.ndarray (31,) or None
        Weighted-mean pose, when the estimate has one.
    markers : numpy.ndarray (15, 3) or None
        Its markers, metres, world frame.
    frame : int or None
        The dataset frame (0-based over the whole sequence, background included) it belongs
        to, when known (frames with ground truth).
    error_mm : float or None
        Absolute marker error against the ground truth (tracked frames only).
    """

    stamp_ns: int
    receive_ns: int
    status: int
    pose: object = None
    markers: object = None
    frame: object = None
    error_mm: object = None

    @property
    def latency_s(self):
        """float: receive time minus stamp, seconds."""
        return (self.receive_ns - self.stamp_ns) * 1e-9


@dataclass
class RunAnalysis:
    """What a recorded run shows.

    Attributes
    ----------
    n_sets_played : int
        Camera sets in the dataset bag (frames, background included).
    n_person_frames : int
        Frames of the dataset with ground truth.
    n_background_frames : int
    estimates : list of EstimateRecord
        In receive order.
    diagnostics : dict of str to str
        The key-values of the tracker's last diagnostic status ({} if none arrived).
    diagnostics_while_running : dict of str to str
        Those of its last status recorded before its last estimate was: its rates and
        latencies while sets still arrived (the last status, sent after the playback ended,
        reports no sets in its window). {} if none was recorded by then.
    diagnostics_level : int or None
        Its level (0 OK, 1 WARN, 2 ERROR).
    cameras : list of str
    fps : float
        The dataset's frame rate.
    gt_matched : int
        Ground-truth messages in the recorded bag that were found in the dataset.
    n_frames_by_time : int
        Estimates whose frame was inferred from their stamp's timing (see
        :func:`_frames_by_time`) rather than matched exactly.
    """

    n_sets_played: int
    n_person_frames: int
    n_background_frames: int
    estimates: list
    diagnostics: dict
    diagnostics_level: object
    cameras: list
    fps: float
    gt_matched: int = 0
    n_frames_by_time: int = 0
    diagnostics_while_running: dict = field(default_factory=dict)

    @property
    def tracked(self):
        """list of EstimateRecord: tracked estimates with an error, in frame order."""
        return sorted((e for e in self.estimates if e.error_mm is not None),
                      key=lambda e: e.frame)

    @property
    def person_estimates(self):
        """list of EstimateRecord: estimates of frames that show the person."""
        return [e for e in self.estimates if e.frame is not None]

    def status_counts(self):
        """dict of str to int: estimates per track status."""
        counts = {}
        for e in self.estimates:
            name = TrackStatus.from_code(e.status).value if e.status < len(TrackStatus) \
                else str(e.status)
            counts[name] = counts.get(name, 0) + 1
        return counts

    def latencies_ms(self, person_only=True):
        """numpy.ndarray: receive minus stamp of the (person) estimates, ms."""
        chosen = self.person_estimates if person_only else self.estimates
        return np.array([e.latency_s * 1e3 for e in chosen])

    def processing_rate_hz(self):
        """float: person estimates per second of receive time (NaN with fewer than two)."""
        times = sorted(e.receive_ns for e in self.person_estimates)
        if len(times) < 2 or times[-1] == times[0]:
            return float('nan')
        return (len(times) - 1) / ((times[-1] - times[0]) * 1e-9)

    def errors_mm(self):
        """numpy.ndarray: the absolute error of every tracked frame, in frame order, mm."""
        return np.array([e.error_mm for e in self.tracked], dtype=float)


def _markers(msg):
    return np.array([[p.x, p.y, p.z] for p in msg.positions], dtype=np.float64).reshape(-1, 3)


def _key(markers):
    return np.ascontiguousarray(markers, dtype=np.float64).tobytes()


def _stamp(header):
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _frames_by_time(anchors, tolerance=0.3):
    """Return a function stamp -> frame from (stamp, frame) anchors, or None with < 2 of them.

    A player restamping with the current time publishes frame k at about ``t0 + k * period``
    (period = 1 / (fps * rate)), so a stamp between or near the anchors gives its frame by
    rounding; a stamp further than ``tolerance`` periods from a whole frame gives None. This
    covers sets whose ground truth the recorder did not receive (its discovery of the player
    can come late) and the empty-room frames, which have none.
    """
    if len(anchors) < 2:
        return None
    stamps = np.array(sorted(anchors), dtype=np.float64)
    frames = np.array([anchors[s] for s in sorted(anchors)], dtype=np.float64)
    if np.ptp(frames) == 0:
        return None
    period, t0 = np.polyfit(frames, stamps, 1)
    if not period > 0:
        return None

    def to_frame(stamp_ns):
        # Relative to the nearest anchor: the local timing is what counts.
        i = int(np.argmin(np.abs(stamps - stamp_ns)))
        offset = (stamp_ns - stamps[i]) / period
        k = int(round(offset))
        if abs(offset - k) > tolerance or frames[i] + k < 0:
            return None
        return int(frames[i]) + k

    return to_frame


def read_dataset_index(dataset_bag):
    """Return what :func:`analyse_run` needs of a dataset bag.

    Returns
    -------
    dict
        ``frame_stamps`` (sorted recorded set stamps, ns), ``truth`` (stamp -> (15, 3)),
        ``by_markers`` (marker bytes -> frame), ``cameras``, ``fps``, ``n_background``.
    """
    import yaml
    from hmmapf_ros.bags.reader import BagReader
    with BagReader(dataset_bag) as reader:
        topics = reader.topics
        description = {}
        if '/dataset/description' in topics:
            for message in reader.messages(topics=['/dataset/description']):
                description = yaml.safe_load(reader.deserialize(message).data) or {}
        cameras = list(description.get('cameras') or sorted(
            t.split('/')[1] for t in topics if t.endswith('/camera_info')))
        info_topic = f'/{cameras[0]}/camera_info'
        stamps = sorted(_stamp(reader.deserialize(m).header)
                        for m in reader.messages(topics=[info_topic]))
        index = {s: k for k, s in enumerate(stamps)}
        truth, by_markers = {}, {}
        if GROUND_TRUTH_TOPIC in topics:
            for message in reader.messages(topics=[GROUND_TRUTH_TOPIC]):
                msg = reader.deserialize(message)
                stamp = _stamp(msg.header)
                markers = _markers(msg)
                truth[stamp] = markers
                if stamp in index:
                    by_markers[_key(markers)] = index[stamp]
    return {'frame_stamps': stamps, 'truth': truth, 'by_markers': by_markers,
            'cameras': cameras, 'fps': float(description.get('fps', 60.0)),
            'n_background': int(description.get('n_background_frames', len(stamps) -
                                                 len(truth)))}


def analyse_run(dataset_bag, recorded_bag, playback_start_ns=None, rate=None):
    """Read a dataset bag and the bag recorded while it was tracked; match and measure.

    Parameters
    ----------
    dataset_bag, recorded_bag : str or os.PathLike
        Bag directories (see the module docstring for what the recorded one must hold).
    playback_start_ns, rate : int and float, optional
        When a restamping player began to play (wall clock, ns) and at what rate: with fewer
        than two ground-truth messages recorded, the frames of the estimates are then placed by
        the schedule ``playback_start_ns + (recorded stamp - bag start) / rate``.

    Returns
    -------
    RunAnalysis

    Raises
    ------
    BagError
        If a bag cannot be read or the recorded bag has no ``/hmmapf/estimate`` topic.
    """
    from hmmapf_ros.bags.reader import BagReader
    from hmmapf_ros.evaluation.errors import absolute_error_mm
    dataset = read_dataset_index(dataset_bag)
    stamps = dataset['frame_stamps']
    frame_of_stamp = {s: k for k, s in enumerate(stamps)}
    with BagReader(recorded_bag) as reader:
        topics = reader.topics
        if ESTIMATE_TOPIC not in topics:
            raise BagError(f'bag {recorded_bag}: no {ESTIMATE_TOPIC} recorded (it has '
                           f'{", ".join(topics) or "no topics"})')
        # The stamps ground truth was published with, tied to dataset frames by content.
        gt_frame = {}
        if GROUND_TRUTH_TOPIC in topics:
            for message in reader.messages(topics=[GROUND_TRUTH_TOPIC]):
                msg = reader.deserialize(message)
                frame = dataset['by_markers'].get(_key(_markers(msg)))
                if frame is not None:
                    gt_frame[_stamp(msg.header)] = frame
        anchors = gt_frame
        if len(anchors) < 2 and playback_start_ns is not None and rate:
            with BagReader(dataset_bag) as dataset_reader:
                bag_start_ns = dataset_reader.start_time_ns
            anchors = {int(playback_start_ns + (s - bag_start_ns) / rate): k
                       for k, s in enumerate(stamps)}
        to_frame = _frames_by_time(anchors)
        n_by_time = 0
        estimates = []
        for message in reader.messages(topics=[ESTIMATE_TOPIC]):
            msg = reader.deserialize(message)
            record = EstimateRecord(stamp_ns=_stamp(msg.header),
                                    receive_ns=message.log_time_ns, status=int(msg.status))
            if len(msg.joint_positions) == 31:
                record.pose = np.asarray(msg.joint_positions, dtype=np.float64)
                record.markers = _markers(msg.markers)
            # Played with recorded stamps, the stamp is the dataset's own.
            record.frame = gt_frame.get(record.stamp_ns, frame_of_stamp.get(record.stamp_ns))
            if record.frame is None and to_frame is not None:
                record.frame = to_frame(record.stamp_ns)
                n_by_time += record.frame is not None
            if record.frame is not None and record.frame >= len(stamps):
                record.frame = None
            if record.frame is not None:
                truth = dataset['truth'].get(stamps[record.frame])
                if truth is None:
                    record.frame = None   # a background frame (no ground truth)
                elif record.status == TrackStatus.TRACKING.code and record.markers is not None and \
                        record.markers.shape == truth.shape:
                    record.error_mm = float(absolute_error_mm(record.markers, truth))
            estimates.append(record)
        diagnostics, level, while_running = {}, None, {}
        last_estimate_ns = max((e.receive_ns for e in estimates), default=None)
        if DIAGNOSTICS_TOPIC in topics:
            for message in reader.messages(topics=[DIAGNOSTICS_TOPIC]):
                for status in reader.deserialize(message).status:
                    if status.name.endswith(TRACKER_DIAGNOSTIC_SUFFIX):
                        diagnostics = {kv.key: kv.value for kv in status.values}
                        level = int(status.level)
                        if last_estimate_ns is not None and \
                                message.log_time_ns <= last_estimate_ns:
                            while_running = diagnostics
    estimates.sort(key=lambda e: e.receive_ns)
    return RunAnalysis(n_sets_played=len(stamps), n_person_frames=len(dataset['truth']),
                       n_background_frames=dataset['n_background'], estimates=estimates,
                       diagnostics=diagnostics, diagnostics_level=level,
                       cameras=dataset['cameras'], fps=dataset['fps'],
                       gt_matched=len(gt_frame), n_frames_by_time=n_by_time,
                       diagnostics_while_running=while_running)


def _cameras_from_bag(reader, names):
    """Return {name: Camera} from a dataset bag's first camera_info and camera_pose."""
    from hmmapf_ros.message_fields import camera_from_messages
    cameras = {}
    for name in names:
        info = pose = None
        for message in reader.messages(topics=[f'/{name}/camera_pose']):
            pose = reader.deserialize(message)
            break
        for message in reader.messages(topics=[f'/{name}/camera_info']):
            info = reader.deserialize(message)
            break
        if info is None or pose is None:
            raise BagError(f'bag {reader.path}: camera {name} has no camera_info or camera_pose')
        cameras[name] = camera_from_messages(name, info, pose)
    return cameras


def _decode(reader, message):
    from hmmapf_ros.message_fields import compressed_to_image, msg_to_image
    msg = reader.deserialize(message)
    if message.type_name == 'sensor_msgs/msg/CompressedImage':
        return compressed_to_image(msg, 'rgb8')
    return msg_to_image(msg, 'rgb8')


def overlay_grid(dataset_bag, analysis, path, n_frames=4, shape=None, scale=0.5):
    """Write a PNG grid: for a few tracked frames (rows), every camera's image (columns) with
    the estimated model's cone outlines (green) and the ground-truth markers (red dots).

    Parameters
    ----------
    dataset_bag : str or os.PathLike
    analysis : RunAnalysis
    path : str or os.PathLike
        The PNG to write.
    n_frames : int
        Rows: tracked frames spread evenly over the run.
    shape : hmmapf_ros.body.BodyShape, optional
        The tracker's body shape (default: the shipped default shape, the tracker's default).
    scale : float
        Resize factor of each tile.

    Returns
    -------
    list of int
        The dataset frames shown.
    """
    import cv2
    from hmmapf_ros.bags.reader import BagReader
    from hmmapf_ros.body import default_body_shape
    from hmmapf_ros.render.cone_raster import draw_cone_outlines
    from hmmapf_ros.render.sheet import contact_sheet, write_png
    shape = default_body_shape() if shape is None else shape
    tracked = analysis.tracked
    if not tracked:
        raise BagError('no tracked frame to draw')
    picks = sorted({int(round(i)) for i in np.linspace(0, len(tracked) - 1,
                                                        min(n_frames, len(tracked)))})
    chosen = [tracked[i] for i in picks]
    dataset = read_dataset_index(dataset_bag)
    stamps = dataset['frame_stamps']
    first_person = dataset['n_background']
    tiles, labels = [], []
    with BagReader(dataset_bag) as reader:
        cameras = _cameras_from_bag(reader, analysis.cameras)
        topics = reader.topics
        for record in chosen:
            stamp = stamps[record.frame]
            truth = dataset['truth'][stamp]
            for name in analysis.cameras:
                topic = (f'/{name}/image_raw/compressed'
                         if f'/{name}/image_raw/compressed' in topics else f'/{name}/image_raw')
                image = None
                for message in reader.messages(topics=[topic], start_ns=stamp,
                                               stop_ns=stamp + 1):
                    image = np.ascontiguousarray(_decode(reader, message))
                if image is None:
                    raise BagError(f'bag {dataset_bag}: no {topic} at {stamp} ns')
                camera = cameras[name]
                draw_cone_outlines(image, record.pose, shape, camera, colour=(0, 255, 0),
                                   thickness=2)
                uv, in_front = camera.project(truth)
                for (u, v), ok in zip(uv, in_front):
                    if ok:
                        cv2.circle(image, (int(round(u)), int(round(v))), 4, (255, 40, 40), -1,
                                   lineType=cv2.LINE_AA)
                tiles.append(image)
                labels.append(f'{name}  frame {record.frame - first_person}  '
                              f'{record.error_mm:.0f} mm')
    write_png(path, contact_sheet(tiles, labels, columns=len(analysis.cameras), scale=scale))
    return [r.frame for r in chosen]


def error_plot(analysis, path, title=''):
    """Write a PNG plot of the absolute marker error over the tracked frames (matplotlib Agg).

    Parameters
    ----------
    analysis : RunAnalysis
    path : str or os.PathLike
    title : str
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure
    tracked = analysis.tracked
    figure = Figure(figsize=(7.0, 3.6), dpi=110)
    axes = figure.add_subplot(1, 1, 1)
    if tracked:
        first_person = analysis.n_background_frames
        frames = np.array([e.frame - first_person for e in tracked])
        errors = np.array([e.error_mm for e in tracked])
        t = frames / analysis.fps
        axes.plot(t, errors, '-o', markersize=2.5, linewidth=1.2, color='tab:blue',
                  label='mean marker error')
        axes.axhline(float(np.mean(errors)), color='tab:red', linestyle='--', linewidth=1.0,
                     label=f'mean {np.mean(errors):.0f} mm')
        axes.set_xlim(0.0, max(t.max(), 1.0 / analysis.fps))
        axes.set_ylim(0.0, max(errors.max() * 1.1, 10.0))
        axes.legend(loc='upper right', fontsize=8)
    else:
        axes.text(0.5, 0.5, 'no tracked frame', ha='center', va='center',
                  transform=axes.transAxes)
    axes.set_xlabel('time since the person appeared (s)')
    axes.set_ylabel('absolute error (mm)')
    axes.grid(True, alpha=0.3)
    if title:
        axes.set_title(title, fontsize=9)
    figure.tight_layout()
    figure.savefig(str(path))

"""The ``player`` node (``ros2 run hmmapf_ros player``): replays a rosbag2 MCAP bag.

It republishes the bag's topics (all, or the selected ones, optionally remapped) with their
recorded relative timing scaled by ``rate``, as the raw CDR bytes stored in the bag (no
per-message deserialisation), with the QoS of docs/interfaces.md (``/<cam>/camera_pose`` and
``/dataset/description`` transient local), and ``/clock`` from the bag's log time for nodes
with ``use_sim_time``. Parameters are documented in config/player.yaml and mapped onto
:class:`hmmapf_ros.bags.playback.PlayerSettings`.

Types that cannot be published: a topic whose type has no Python message class here (a
package not installed), or whose definition in the bag differs from the installed one, is
skipped with a warning (an error if it was selected explicitly with ``topics``). A missing,
truncated or corrupt bag, or a type defined nowhere, ends the node with an error message and
exit status 1; bad parameters with status 2; SIGINT with status 0.
"""

import importlib
import signal
import sys
import threading
import time

from hmmapf_ros.nodes._startup import report_bad_ros_arguments, wants_help

USAGE = """usage: ros2 run hmmapf_ros player --ros-args -p bag:=PATH [-p rate:=1.0] ...
       ros2 run hmmapf_ros player --ros-args --params-file config/player.yaml -p bag:=PATH

Republishes a rosbag2 MCAP bag (a bag directory or a .mcap file) with its recorded timing,
and /clock from the bag's log time. Parameters (see config/player.yaml):
  bag                     path of the bag (required)
  rate                    playback speed factor, > 0 (default 1.0)
  start_offset_s          start this many seconds into the bag (default 0)
  duration_s              play this many seconds, 0 = to the end (default 0)
  loop                    replay from the start when done, until Ctrl-C (default false)
  topics                  bag topics to play, [] = all (default [])
  remap                   topic renames, ["/from:=/to", ...] (default [])
  stamp_mode              "recorded" keeps header stamps, "now" restamps them (default recorded)
  publish_clock           publish /clock (default true)
  wait_for_subscribers_s  wait up to this long for subscribers of every image topic (default 0)
  wait_for_topics         other published topics to wait for too, [] = none (default [])
  pace_on_topic           publish each set of images once the one before is answered on this
                          topic, e.g. /hmmapf/estimate; "" = recorded timing only (default "")
  pace_timeout_s          the longest wait for an answer, s (default 10)
Exit status: 0 at the end of the bag or on Ctrl-C, 1 for a bad bag, 2 for bad parameters.
"""

EXIT_OK = 0
EXIT_BAD_BAG = 1
EXIT_BAD_PARAMETERS = 2
PROGRESS_PERIOD_S = 5.0
ACK_TIMEOUT_S = 3.0


def check_parameter(name, value):
    """Validate one parameter by the rules of PlayerSettings.

    Parameters
    ----------
    name : str
    value : object

    Returns
    -------
    str or None
        The reason it is refused, or None if it is acceptable.
    """
    from hmmapf_ros.bags.playback import check_topic_name, parse_remaps, STAMP_MODES
    from hmmapf_ros.errors import ConfigError
    try:
        if name == 'rate' and not value > 0.0:
            return f'rate must be > 0, got {value}'
        if name in ('start_offset_s', 'duration_s', 'wait_for_subscribers_s', 'max_gap_s') and (
                not value >= 0.0):
            return f'{name} must be >= 0, got {value}'
        if name == 'pace_timeout_s' and not value > 0.0:
            return f'pace_timeout_s must be > 0, got {value}'
        if name == 'pace_on_topic' and value:
            check_topic_name(value, 'pace_on_topic')
        if name == 'stamp_mode' and value not in STAMP_MODES:
            return f'stamp_mode must be one of {", ".join(STAMP_MODES)}, got {value!r}'
        if name in ('topics', 'wait_for_topics') and value:
            for topic in value:
                check_topic_name(topic, f'every entry of {name}')
        if name == 'remap' and value:
            parse_remaps(value)
    except ConfigError as error:
        return str(error)
    return None


def _valid_topic_name(name):
    """Return True if rcl accepts ``name`` as a fully qualified topic name."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name
    try:
        validate_full_topic_name(name)
    except InvalidTopicNameException:
        return False
    return True


def _message_class(type_name):
    """Return the Python message class of ``'pkg/msg/Name'``, or None if not importable."""
    parts = type_name.split('/')
    if len(parts) != 3:
        return None
    package, kind, name = parts
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError):
        return None


def _definition_differs(reader, type_name):
    """Return True if the bag defines ``type_name`` differently from the installed type."""
    from hmmapf_ros.bags.types import project_typestore
    local = project_typestore()
    if type_name not in local.fielddefs:
        return False
    try:
        return reader.typestore.hash_rihs01(type_name) != local.hash_rihs01(type_name)
    except Exception:  # noqa: BLE001 - a hash that cannot be computed is no evidence
        return False


class Player:
    """The player: a node, its publishers, and the playback loop (run in the main thread).

    Parameters
    ----------
    node : rclpy.node.Node
        The node with the parameters declared.
    settings : hmmapf_ros.bags.playback.PlayerSettings
    """

    def __init__(self, node, settings):
        self.node = node
        self.settings = settings
        self.latched = []
        self._bag_time_s_pass = 0.0
        self.log = node.get_logger()
        self.publishers = {}
        self.clock_publisher = None
        self.counts = {}
        self.skipped = {}
        self.pacer = None
        self._pace_subscription = None

    def _make_publishers(self, reader):
        from hmmapf_ros.bags.playback import IMAGE_TYPES
        from hmmapf_ros.errors import ConfigError
        from hmmapf_ros.ros.qos import clock_qos, is_latched_topic, qos_for_topic
        settings = self.settings
        bag_topics = reader.topics
        missing = [t for t in settings.topics if t not in bag_topics]
        if missing:
            raise ConfigError(f'topics: {", ".join(missing)} not in the bag (it has '
                              f'{", ".join(bag_topics)})')
        unused = [t for t in settings.remaps if t not in bag_topics]
        if unused:
            self.log.warning(f'remap: {", ".join(unused)} not in the bag; ignored')
        selected = list(settings.topics) or list(bag_topics)
        for topic in selected:
            info = bag_topics[topic]
            cls = _message_class(info.type_name)
            out = settings.output_topic(topic)
            reason = None
            if not _valid_topic_name(out):
                reason = f'{out!r} is not a valid ROS topic name'
            elif cls is None:
                reason = (f'its type {info.type_name} has no Python message class here '
                          f'(package not installed)')
            elif _definition_differs(reader, info.type_name):
                reason = f'the bag defines {info.type_name} differently from the installed type'
            if reason:
                if settings.topics:
                    raise ConfigError(f'topic {topic} cannot be played: {reason}')
                self.skipped[topic] = reason
                self.log.warning(f'skipping {topic}: {reason}')
                continue
            self.publishers[topic] = (self.node.create_publisher(
                cls, out, qos_for_topic(out, info.transient_local)), out,
                info.type_name in IMAGE_TYPES)
        outputs = [p[1] for p in self.publishers.values()]
        doubled = sorted({o for o in outputs if outputs.count(o) > 1})
        if doubled:
            raise ConfigError(f'remap: several topics would publish on {", ".join(doubled)}')
        if settings.publish_clock:
            from rosgraph_msgs.msg import Clock
            if '/clock' in outputs:
                raise ConfigError('the bag has a /clock topic: set publish_clock false or '
                                  'remap it')
            self.clock_publisher = self.node.create_publisher(Clock, '/clock', clock_qos())
        self.latched = [t for t, (_, out, _) in self.publishers.items()
                        if bag_topics[t].transient_local or is_latched_topic(out)]

    def _subscribe_answers(self):
        """Subscribe pace_on_topic once its publisher (and so its type) is known; True if so."""
        if self._pace_subscription is not None:
            return True
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from hmmapf_ros.bags.reader import header_stamp_ns
        from hmmapf_ros.errors import ConfigError
        topic = self.node.resolve_topic_name(self.settings.pace_on_topic)
        types = dict(self.node.get_topic_names_and_types()).get(topic)
        publishers = self.node.get_publishers_info_by_topic(topic)
        if not types or not publishers:
            return False
        cls = _message_class(types[0])
        fields = list(cls.get_fields_and_field_types().items()) if cls is not None else []
        if not fields or fields[0] != ('header', 'std_msgs/Header'):
            raise ConfigError(f'pace_on_topic: {topic} carries {types[0]}, which has no '
                              f'std_msgs/Header as its first field to match answers by')
        reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                       for p in publishers)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE if reliable
                         else ReliabilityPolicy.BEST_EFFORT)
        pacer = self.pacer
        self._pace_subscription = self.node.create_subscription(
            cls, topic, lambda data: pacer.answer(header_stamp_ns(data)), qos, raw=True)
        self.log.info(f'pacing on {topic} ({types[0]}): each set of images waits for the answer '
                      f'to the one before, at most {self.settings.pace_timeout_s:g} s')
        return True

    def _wait_for_subscribers(self):
        timeout_s = self.settings.wait_for_subscribers_s
        wanted = set(self.settings.wait_for_topics)
        published = {out for _, out, _ in self.publishers.values()}
        for topic in sorted(wanted - published):
            self.log.warning(f'wait_for_topics: {topic} is not published from this bag')
        images = [(pub, out) for pub, out, is_image in self.publishers.values()
                  if is_image or out in wanted]
        if timeout_s <= 0 or not images:
            return
        deadline = time.monotonic() + timeout_s
        waiting = images
        while (waiting or (self.pacer is not None and not self._subscribe_answers())) and \
                time.monotonic() < deadline:
            waiting = [(pub, out) for pub, out in waiting if pub.get_subscription_count() == 0]
            time.sleep(0.02)
        if self.pacer is not None and not self._subscribe_answers():
            self.log.warning(f'pace_on_topic: no publisher of {self.settings.pace_on_topic} '
                             f'after {timeout_s:g} s; each set waits pace_timeout_s until one '
                             f'appears')
        if waiting:
            self.log.warning(f'no subscriber on {", ".join(out for _, out in waiting)} after '
                             f'{timeout_s:g} s; playing anyway')
        else:
            self.log.info('every image topic has a subscriber')

    def _clock(self, log_time_ns):
        from rosgraph_msgs.msg import Clock
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(log_time_ns, 1_000_000_000)
        self.clock_publisher.publish(msg)

    def run(self, reader):
        """Play the bag; return the exit status."""
        from hmmapf_ros.bags.playback import Restamper
        settings = self.settings
        self._make_publishers(reader)
        if settings.pace_on_topic:
            from hmmapf_ros.bags.playback import AnswerPacer
            self.pacer = AnswerPacer(settings.pace_timeout_s)
        if not self.publishers:
            self.log.warning('nothing to play: no publishable topic selected')
            return EXIT_OK
        self.log.info(
            f'playing {reader.path}: {len(self.publishers)} topics, bag span '
            f'{reader.duration_s:.3f} s, rate {settings.rate:g}, stamp_mode '
            f'{settings.stamp_mode}' + (', loop' if settings.loop else ''))
        for line in reader.warnings:
            self.log.warning(line)
        if settings.start_offset_s > reader.duration_s:
            self.log.warning(f'start_offset_s {settings.start_offset_s:g} s is beyond the end '
                             f'of the bag ({reader.duration_s:.3f} s after its start)')
        self._report_gaps(reader)
        self._wait_for_subscribers()
        restamper = None
        if settings.stamp_mode == 'now':
            restamper = Restamper(reader, lambda: self.node.get_clock().now().nanoseconds)
        topics = list(self.publishers)
        self._wall_start = time.monotonic()
        self._n_passes = 0
        self._total = 0
        self._bag_time_s = 0.0
        try:
            while True:
                self._n_passes += 1
                if restamper is not None:
                    restamper.reset()
                n_published = self._play_pass(reader, topics, restamper)
                if n_published == 0:
                    self.log.warning('the time window holds no message of the selected topics')
                    break
                if not settings.loop:
                    break
        except KeyboardInterrupt:
            self._bag_time_s += self._bag_time_s_pass
            self._summary('interrupted')
            raise
        for publisher, _, _ in self.publishers.values():
            publisher.wait_for_all_acked(_duration(ACK_TIMEOUT_S))
        self._summary('done')
        return EXIT_OK

    def _report_gaps(self, reader):
        """Warn of every recorded gap of at least max_gap_s inside the played window."""
        settings = self.settings
        if not settings.max_gap_s > 0.0:
            return
        start_ns, stop_ns = reader.time_window_ns(settings.start_offset_s, settings.duration_s)
        for before, after in reader.gaps(settings.max_gap_s):
            if after <= start_ns or (stop_ns is not None and before >= stop_ns):
                continue
            self.log.warning(
                f'the bag has no message for {(after - before) * 1e-9:.3f} s from '
                f'{(before - reader.start_time_ns) * 1e-9:.3f} s after its start' +
                (': skipped (skip_gaps)' if settings.skip_gaps else
                 f': the player waits {(after - before) * 1e-9 / settings.rate:.3f} s there '
                 f'(skip_gaps:=true plays on at once)'))

    def _play_pass(self, reader, topics, restamper):
        """Play the window once; return the number of messages published."""
        from hmmapf_ros.bags.playback import playback_schedule
        from hmmapf_ros.bags.reader import header_stamp_ns
        pass_start = time.monotonic()
        last_clock_ns = None
        last_progress = pass_start
        first_ns = None
        n_published = 0
        self._bag_time_s_pass = 0.0
        on_corrupt = self.log.warning if self.settings.skip_corrupt else None
        pacer = self.pacer

        def stopping():
            return not self.node.context.ok()

        for due in playback_schedule(reader, self.settings, topics, self.latched,
                                     on_corrupt=on_corrupt):
            message = due.message
            paced = pacer is not None and self.publishers[message.topic][2] and not due.preamble
            if paced:
                self._subscribe_answers()
                pass_start += pacer.before_image(message.topic, stopping)
            delay = pass_start + due.wall_offset_s - time.monotonic()
            if self.settings.max_gap_s > 0.0 and delay >= self.settings.max_gap_s:
                self.log.info(f'waiting {delay:.3f} s for the next message (bag time '
                              f'{(message.log_time_ns - reader.start_time_ns) * 1e-9:.3f} s)')
            while delay > 0:
                time.sleep(min(delay, 0.05))
                delay = pass_start + due.wall_offset_s - time.monotonic()
            if not self.node.context.ok():
                raise KeyboardInterrupt  # SIGINT shut the context down
            if self.clock_publisher is not None and message.log_time_ns != last_clock_ns \
                    and not due.preamble:
                self._clock(message.log_time_ns)
                last_clock_ns = message.log_time_ns
            data = message.data if restamper is None else restamper.restamp(message)
            self.publishers[message.topic][0].publish(data)
            if paced:
                pacer.published(message.topic, header_stamp_ns(data))
            n_published += 1
            self._total += 1
            self.counts[message.topic] = self.counts.get(message.topic, 0) + 1
            if not due.preamble:
                first_ns = message.log_time_ns if first_ns is None else first_ns
                self._bag_time_s_pass = (message.log_time_ns - first_ns) * 1e-9
            now = time.monotonic()
            if now - last_progress >= PROGRESS_PERIOD_S:
                last_progress = now
                self.log.info(f'pass {self._n_passes}: {self._total} messages, bag time '
                              f'{(message.log_time_ns - reader.start_time_ns) * 1e-9:.2f} / '
                              f'{reader.duration_s:.2f} s')
        if pacer is not None:
            pacer.finish_set(stopping)
        self._bag_time_s += self._bag_time_s_pass
        self._bag_time_s_pass = 0.0
        return n_published

    def _summary(self, what):
        wall_s = time.monotonic() - self._wall_start
        per_topic = ', '.join(f'{self.publishers[t][1]} {n}' for t, n in self.counts.items())
        passes = f' in {self._n_passes} passes' if self._n_passes > 1 else ''
        self.log.info(f'{what}: {self._total} messages{passes} in {wall_s:.2f} s of wall time '
                      f'for {self._bag_time_s:.2f} s of bag time (rate '
                      f'{self.settings.rate:g}); {per_topic or "nothing published"}' +
                      (f'; skipped {", ".join(self.skipped)}' if self.skipped else '') +
                      (f'; paced on {self.settings.pace_on_topic}: {self.pacer.n_sets} sets, '
                       f'{self.pacer.n_answered} answered, {self.pacer.n_timed_out} timed out'
                       if self.pacer is not None else ''))


def _duration(seconds):
    from rclpy.duration import Duration
    return Duration(nanoseconds=int(seconds * 1e9))


def _declare(node):
    """Declare the parameters (validated) and return PlayerSettings."""
    from hmmapf_ros.bags.playback import PlayerSettings
    from hmmapf_ros.ros.node_parameters import PLAYER_PARAMETERS
    from hmmapf_ros.ros.parameters import build, declare
    values = declare(node, PLAYER_PARAMETERS,
                     on_set=lambda spec, value: check_parameter(spec.name, value))
    return build(PlayerSettings, PLAYER_PARAMETERS, values)


def main(argv=None):
    """Run the player node; ``-h``/``--help`` prints the usage.

    Parameters
    ----------
    argv : list of str, optional
        Arguments after the program name (default ``sys.argv[1:]``), ROS arguments included.

    Returns
    -------
    int
        The exit status.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    if wants_help(argv):
        print(USAGE, end='')
        return EXIT_OK

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.signals import SignalHandlerOptions
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from hmmapf_ros.bags.reader import BagReader
    from hmmapf_ros.errors import BagError, ConfigError, HmmapfError

    try:
        # SIGINT and SIGTERM raise KeyboardInterrupt in this thread while the context stays
        # valid, so the summary is still logged (to /rosout too) and the node is destroyed
        # cleanly. Restore SIGINT's handler: a shell's `cmd &` starts it ignored.
        rclpy.init(args=['player', *argv], signal_handler_options=SignalHandlerOptions.NO)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    except Exception as error:  # noqa: BLE001 - rcl refuses malformed --ros-args
        report_bad_ros_arguments('player', error)
        return EXIT_BAD_PARAMETERS
    node = None
    executor = None
    spinner = None
    status = EXIT_OK
    try:
        node = rclpy.create_node('player')
        try:
            settings = _declare(node)
        except (ParameterException, ConfigError) as error:
            node.get_logger().error(f'bad parameter: {error}')
            return EXIT_BAD_PARAMETERS
        # Parameter services answer from a background executor; playback is in this thread.
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spinner = threading.Thread(target=_spin, args=(executor,), daemon=True)
        spinner.start()
        try:
            with BagReader(settings.bag) as reader:
                status = Player(node, settings).run(reader)
        except BagError as error:
            node.get_logger().error(str(error))
            status = EXIT_BAD_BAG
        except ConfigError as error:
            node.get_logger().error(f'bad parameter: {error}')
            status = EXIT_BAD_PARAMETERS
        except HmmapfError as error:
            node.get_logger().error(str(error))
            status = EXIT_BAD_BAG
    except (KeyboardInterrupt, ExternalShutdownException):
        status = EXIT_OK
    except Exception:  # noqa: BLE001
        if rclpy.ok():
            raise
        # Publishing raced with the shutdown of the context by SIGINT.
        status = EXIT_OK
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        if spinner is not None:
            spinner.join(timeout=1.0)
    return status


def _raise_keyboard_interrupt(signum, frame):
    raise KeyboardInterrupt


def _spin(executor):
    from rclpy.executors import ExternalShutdownException
    try:
        executor.spin()
    except (ExternalShutdownException, KeyboardInterrupt):
        pass
    except Exception:  # noqa: BLE001, S110 - the context was shut down under the executor
        pass

"""The ``recorder`` node (``ros2 run hmmapf_ros recorder``): records topics to a rosbag2 bag.

It subscribes to the chosen topics with ``raw=True`` and stores every message's CDR bytes as
they arrive, with the time the middleware received it as log time (the header stamps inside
the messages are untouched), in a rosbag2 MCAP bag (:class:`hmmapf_ros.bags.recording.
BagRecorder`, format version 9, types from ``hmmapf_ros.bags.types.project_typestore()``).

A topic's type is given as ``/topic:pkg/msg/Type`` or, for a bare ``/topic``, taken from the ROS
graph as soon as a publisher appears. The subscription's QoS follows the publishers seen when
it is made (best effort if any publisher is, transient local if all are), or for a topic with
no publisher yet the topic's QoS of docs/interfaces.md; depth 100.

Exit status: 0 when the duration is over or on SIGINT/SIGTERM (the bag is closed properly and
readable); 1 if the bag cannot be created, or cannot be written on (a full disk: one error line
with the number of messages in its complete chunks and the ``recover_bag`` command that
completes it; a warning comes first when the disk's free space falls below
``StorageSettings.low_space_bytes``); 2 for bad parameters.
"""

import importlib
import sys
import time

from hmmapf_ros.nodes._startup import report_bad_ros_arguments, wants_help

USAGE = """usage: ros2 run hmmapf_ros recorder --ros-args -p out:=DIR \\
           -p topics:="['/a', '/b:pkg/msg/T']" [-p duration_s:=0.0]

Records topics as raw CDR into a rosbag2 MCAP bag directory (receive time as log time).
Parameters:
  out         the bag directory to create (required; must not exist)
  topics      topics to record, each "/topic" (type from the ROS graph) or
              "/topic:pkg/msg/Type" (required)
  duration_s  seconds to record, 0 = until Ctrl-C (default 0)
Exit status: 0 at the end or on Ctrl-C (bag closed), 1 if the bag cannot be created
or written (disk full: run recover_bag on it), 2 for bad parameters.
"""

EXIT_OK = 0
EXIT_BAD_BAG = 1
EXIT_BAD_PARAMETERS = 2
RESOLVE_PERIOD_S = 0.1
QUEUE_DEPTH = 100


def _message_class(type_name):
    """Return the Python class of ``'pkg/msg/Name'``, or None if it cannot be imported."""
    package, kind, name = type_name.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError):
        return None


def _subscription_qos(node, topic):
    """Return (QoSProfile, transient_local) that matches the publishers of ``topic``."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from hmmapf_ros.ros.qos import clock_qos, is_latched_topic
    publishers = node.get_publishers_info_by_topic(topic)
    if publishers:
        best_effort = any(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
                          for p in publishers)
        latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                      for p in publishers)
    elif topic == '/clock':
        return clock_qos(), False
    else:
        best_effort, latched = False, is_latched_topic(topic)
    qos = QoSProfile(
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH)
    return qos, latched


class Recorder:
    """The subscriptions of a recording and the bag they write into.

    Parameters
    ----------
    node : rclpy.node.Node
    settings : hmmapf_ros.bags.recording.RecorderSettings
    bag : hmmapf_ros.bags.recording.BagRecorder
        Open.
    """

    def __init__(self, node, settings, bag):
        self.node = node
        self.bag = bag
        self.log = node.get_logger()
        self.pending = settings.topic_types     # topic -> type (None: from the graph)
        self.subscriptions = {}
        self.skipped = {}
        self._announced = False
        self._publisher_counts = {}

    def check_explicit_types(self):
        """Raise ConfigError for a topic whose given type cannot be recorded here."""
        from hmmapf_ros.errors import ConfigError
        for topic, type_name in self.pending.items():
            if type_name is None:
                continue
            if not self.bag.knows_type(type_name):
                raise ConfigError(f'topics: {topic}: no definition of {type_name} (only '
                                  f'ROS 2 Jazzy and hmmapf_ros types can be recorded)')
            if _message_class(type_name) is None:
                raise ConfigError(f'topics: {topic}: {type_name} has no Python message class '
                                  f'here (package not installed)')

    def resolve(self):
        """Subscribe to every pending topic whose type is now known."""
        if not self.pending:
            return
        graph = None
        for topic, type_name in list(self.pending.items()):
            if type_name is None:
                if graph is None:
                    graph = dict(self.node.get_topic_names_and_types())
                types = graph.get(topic, [])
                if not types:
                    continue
                if len(types) > 1:
                    self._skip(topic, f'publishers of several types ({", ".join(types)}); '
                               f'give one as {topic}:pkg/msg/Type')
                    continue
                type_name = types[0]
                if not self.bag.knows_type(type_name) or _message_class(type_name) is None:
                    self._skip(topic, f'its type {type_name} is not a ROS 2 Jazzy or '
                               f'hmmapf_ros type installed here')
                    continue
            self._subscribe(topic, type_name)
        if not self.pending and not self._announced:
            self._announced = True
            self.log.info(f'recording {len(self.subscriptions)} topics into {self.bag.path}: '
                          + ', '.join(self.subscriptions))

    def tick(self):
        """Subscribe to topics whose type became known; log changes of publisher counts.

        ``<topic>: <n> publisher(s)`` tells a launcher when the recorder is matched with a
        publisher, i.e. from when on nothing that publisher sends is lost.
        """
        self.resolve()
        for topic, subscription in self.subscriptions.items():
            count = subscription.get_publisher_count()
            if self._publisher_counts.get(topic, 0) != count:
                self._publisher_counts[topic] = count
                self.log.info(f'{topic}: {count} publisher(s)')

    def _skip(self, topic, reason):
        self.pending.pop(topic)
        self.skipped[topic] = reason
        self.log.warning(f'not recording {topic}: {reason}')

    def _subscribe(self, topic, type_name):
        from hmmapf_ros.errors import BagError
        qos, latched = _subscription_qos(self.node, topic)
        self.bag.add_topic(topic, type_name, transient_local=latched)
        bag = self.bag

        def on_message(data, info):
            if bag.failure is not None:
                return          # the recording is over; the main loop reports why
            received = info.get('received_timestamp', 0) if isinstance(info, dict) else 0
            try:
                bag.write(topic, received if received > 0 else time.time_ns(), data)
            except BagError:
                if bag.failure is None:
                    raise

        self.subscriptions[topic] = self.node.create_subscription(
            _message_class(type_name), topic, on_message, qos, raw=True)
        self.pending.pop(topic)
        self.log.debug(f'subscribed to {topic} ({type_name})')

    def summary(self):
        """Return a one-line account of what was recorded."""
        counts = ', '.join(f'{t} {n}' for t, n in self.bag.counts.items()) or 'nothing'
        text = f'recorded {sum(self.bag.counts.values())} messages into {self.bag.path}: {counts}'
        if self.pending:
            text += f'; never published: {", ".join(self.pending)}'
        if self.skipped:
            text += f'; skipped: {", ".join(self.skipped)}'
        return text


def _declare(node):
    """Declare the parameters and return RecorderSettings (ConfigError if they are bad)."""
    from hmmapf_ros.bags.recording import RecorderSettings
    from hmmapf_ros.ros.node_parameters import RECORDER_PARAMETERS
    from hmmapf_ros.ros.parameters import build, declare
    return build(RecorderSettings, RECORDER_PARAMETERS, declare(node, RECORDER_PARAMETERS))


def main(argv=None):
    """Run the recorder node; ``-h``/``--help`` prints the usage.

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
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from hmmapf_ros.bags.recording import BagRecorder
    from hmmapf_ros.errors import BagError, ConfigError

    try:
        rclpy.init(args=['recorder', *argv])
    except Exception as error:  # noqa: BLE001 - rcl refuses malformed --ros-args
        report_bad_ros_arguments('recorder', error)
        return EXIT_BAD_PARAMETERS
    node = None
    bag = None
    recorder = None
    status = EXIT_OK
    try:
        node = rclpy.create_node('recorder')
        try:
            settings = _declare(node)
        except (ParameterException, ConfigError, TypeError) as error:
            node.get_logger().error(f'bad parameter: {error}')
            return EXIT_BAD_PARAMETERS
        bag = BagRecorder(settings.out, storage=settings.storage,
                          on_warning=node.get_logger().warning)
        recorder = Recorder(node, settings, bag)
        try:
            recorder.check_explicit_types()
        except ConfigError as error:
            node.get_logger().error(f'bad parameter: {error}')
            return EXIT_BAD_PARAMETERS
        try:
            bag.open()
        except BagError as error:
            node.get_logger().error(str(error))
            return EXIT_BAD_BAG
        recorder.resolve()
        if recorder.pending:
            node.get_logger().info(f'waiting for publishers of {", ".join(recorder.pending)} '
                                   f'to learn their types')
        node.create_timer(RESOLVE_PERIOD_S, recorder.tick)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        start = time.monotonic()
        while rclpy.ok():
            if settings.duration_s > 0:
                left = settings.duration_s - (time.monotonic() - start)
                if left <= 0:
                    break
                executor.spin_once(timeout_sec=min(0.1, left))
            else:
                executor.spin_once(timeout_sec=0.1)
            # The bound of StorageSettings.flush_period_s also when no message arrives.
            try:
                bag.flush_due()
            except BagError:
                pass            # bag.failure says why
            if bag.failure is not None:
                node.get_logger().error(bag.failure)
                status = EXIT_BAD_BAG
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        status = EXIT_OK
    except Exception:  # noqa: BLE001
        if rclpy.ok():
            raise
        status = EXIT_OK  # the executor raced with the shutdown of the context by a signal
    finally:
        if bag is not None and bag.is_open:
            # After a signal the context is shut down: plain stderr rather than the logger.
            try:
                bag.close()
                print(f'[recorder] {recorder.summary()}', file=sys.stderr, flush=True)
            except BagError as error:       # the summary did not fit on a full disk
                print(f'[recorder] {error}', file=sys.stderr, flush=True)
                status = EXIT_BAD_BAG
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status

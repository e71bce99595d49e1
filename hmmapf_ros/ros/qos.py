"""The QoS profiles of docs/interfaces.md, and the profile a topic gets by its name.

| topics | reliability | durability | history |
|---|---|---|---|
| images, compressed images, camera_info, ground truth (published) | reliable | volatile | keep last 10 |
| images, compressed images, camera_info (the tracker's subscriptions) | best effort | volatile | keep last 10 |
| ``/<cam>/camera_pose``, ``/dataset/description`` | reliable | transient local | keep last 1 |
| ``/clock`` | best effort | volatile | keep last 1 |
| tracker outputs, ``/diagnostics`` | reliable | volatile | keep last 10 |
| ``/tf`` | reliable | volatile | keep last 100 (tf2's) |
| ``/tf_static`` | reliable | transient local | keep last 100 (tf2's) |
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LATCHED_TOPICS = ('/dataset/description', '/tf_static')
LATCHED_SUFFIXES = ('/camera_pose',)


def sensor_qos():
    """Return the QoS of images, compressed images, camera_info and ground truth.

    Reliable, volatile, keep last 10: a reliable publisher serves both reliable and best-effort
    subscribers.
    """
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST, depth=10)


def camera_input_qos():
    """Return the QoS the tracker subscribes camera images and camera_info with.

    Best effort, volatile, keep last 10 (the sensor-data profile with a deeper queue): a
    best-effort subscription matches both reliable and best-effort publishers, so camera
    drivers that publish with the sensor-data QoS are received too. The tracker creates these
    subscriptions with ``QoSOverridingOptions.with_default_policies()``, so
    ``qos_overrides.<topic>.subscription.*`` parameters can change them.
    """
    return QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST, depth=10)


def latched_qos():
    """Return the QoS of ``/<cam>/camera_pose`` and ``/dataset/description``.

    Reliable, transient local, keep last 1: a subscriber that joins late still gets the last
    message.
    """
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      history=HistoryPolicy.KEEP_LAST, depth=1)


def clock_qos():
    """Return the QoS of ``/clock``: best effort, volatile, keep last 1."""
    return QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST, depth=1)


def output_qos():
    """Return the QoS of the tracker's outputs and ``/diagnostics``: reliable, keep last 10."""
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST, depth=10)


def tf_qos():
    """Return the QoS of ``/tf``: reliable, volatile, keep last 100, as tf2's broadcasters."""
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST, depth=100)


def tf_static_qos():
    """Return the QoS of ``/tf_static``: reliable, transient local, keep last 100 (tf2's)."""
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      history=HistoryPolicy.KEEP_LAST, depth=100)


def is_latched_topic(topic):
    """Return True for the topics that docs/interfaces.md publishes transient local."""
    return topic in LATCHED_TOPICS or topic.endswith(LATCHED_SUFFIXES)


def qos_for_topic(topic, transient_local=False):
    """Return the QoS the player publishes ``topic`` with.

    Parameters
    ----------
    topic : str
        The (output) topic name.
    transient_local : bool
        True if the bag recorded the topic's publisher as transient local: then it is
        republished latched too, whatever its name.

    Returns
    -------
    rclpy.qos.QoSProfile
    """
    if topic == '/clock':
        return clock_qos()
    if transient_local or is_latched_topic(topic):
        return latched_qos()
    return sensor_qos()

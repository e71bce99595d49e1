"""The nodes' executables: a signal at any moment of a node's start-up ends it with status 0.

A node's module imports numpy, OpenCV, rclpy and the message packages, which takes seconds on
a busy machine. ``ros2 run hmmapf_ros tracker`` and a pip install's ``tracker`` (both from
resource/executables.txt) call :func:`tracker` here, which imports the node's module (and the
modules its ``main()`` imports late) with SIGINT and SIGTERM only noted: a KeyboardInterrupt
raised inside an extension module's initialisation can come out as an ImportError (numpy's
"PyCapsule_Import could not import module" is one), with a traceback. If a signal came, the
process then ends with status 0; if not, SIGTERM, like SIGINT, raises KeyboardInterrupt from
then on, the node's ``main()`` runs and handles the signals itself (stop the node, destroy it,
shut down), and a KeyboardInterrupt that still reaches here ends the process with status 0.

This module imports nothing but the standard library and ``_startup`` (which imports ``sys``),
and importing ``hmmapf_ros`` costs nothing either (its ``__version__`` is read when asked for),
so the unguarded moments are only the Python interpreter's own start-up (site-packages).
"""

import importlib
import signal
import sys

from hmmapf_ros.nodes._startup import wants_help

# What the nodes' main() functions import only once they run (so that --help is quick).
PLAYER_IMPORTS = (
    'rclpy', 'rclpy.duration', 'rclpy.exceptions', 'rclpy.executors', 'rclpy.signals',
    'rosgraph_msgs.msg', 'hmmapf_ros.bags.playback', 'hmmapf_ros.bags.reader',
    'hmmapf_ros.bags.types', 'hmmapf_ros.ros.node_parameters', 'hmmapf_ros.ros.parameters',
    'hmmapf_ros.ros.qos')
RECORDER_IMPORTS = (
    'rclpy', 'rclpy.exceptions', 'rclpy.executors', 'rclpy.qos', 'hmmapf_ros.bags.recording',
    'hmmapf_ros.ros.node_parameters', 'hmmapf_ros.ros.parameters', 'hmmapf_ros.ros.qos')


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def run(target, imports=()):
    """Import and run ``'module:function'``; a SIGINT or SIGTERM meanwhile gives status 0.

    Parameters
    ----------
    target : str
        The node's main function, e.g. ``'hmmapf_ros.nodes.tracker:main'``.
    imports : sequence of str
        Modules the function imports late, imported here first (not for ``--help``).

    Returns
    -------
    int
        The function's exit status, or 0 after a signal.
    """
    module_name, function_name = target.split(':')
    received = []
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, lambda signum, frame: received.append(signum))
    main = getattr(importlib.import_module(module_name), function_name)
    if not wants_help(sys.argv[1:]):
        for name in imports:
            if received:
                break
            importlib.import_module(name)
    # A shell's `cmd &` starts a process with SIGINT ignored: restored here, as in the
    # foreground, since the handler was replaced above anyway.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        if received:                # noted before the handlers above took over
            return 0
        return main()
    except KeyboardInterrupt:
        return 0


def tracker():
    """``ros2 run hmmapf_ros tracker``: :func:`hmmapf_ros.nodes.tracker.main`."""
    return run('hmmapf_ros.nodes.tracker:main')


def player():
    """``ros2 run hmmapf_ros player``: :func:`hmmapf_ros.nodes.player.main`."""
    return run('hmmapf_ros.nodes.player:main', PLAYER_IMPORTS)


def recorder():
    """``ros2 run hmmapf_ros recorder``: :func:`hmmapf_ros.nodes.recorder.main`."""
    return run('hmmapf_ros.nodes.recorder:main', RECORDER_IMPORTS)


def evidence():
    """``ros2 run hmmapf_ros evidence``: :func:`hmmapf_ros.nodes.evidence.main`."""
    return run('hmmapf_ros.nodes.evidence:main')

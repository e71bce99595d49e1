"""Start-up pieces the nodes share: ``--help``, refused ROS arguments, spinning one node."""

import sys


def wants_help(argv):
    """bool: whether ``-h``/``--help`` comes before ``--ros-args`` in the arguments."""
    ros_start = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    return '-h' in argv[:ros_start] or '--help' in argv[:ros_start]


def report_bad_ros_arguments(program, error):
    """Say on stderr, in one line and without a traceback, why rcl refused the arguments."""
    message = str(error).splitlines()[0] if str(error) else type(error).__name__
    print(f'{program}: bad ROS arguments: {message}', file=sys.stderr)


class StartupError(Exception):
    """A parameter or file a node cannot start with (reported in one line, exit status 2)."""


def spin_node(program, argv, make_node, before_spin=None):
    """Run one node in a single-threaded executor until Ctrl-C, SIGTERM or shutdown.

    Parameters
    ----------
    program : str
        The executable's name, for messages (``tracker``).
    argv : list of str
        The arguments after the program name, ROS arguments included.
    make_node : callable
        Returns the node; may raise :class:`StartupError`. The node's ``stop()`` is called,
        then ``destroy_node()``, when spinning ends.
    before_spin : callable, optional
        Called once the node is in the executor (the tracker freezes the garbage collector).

    Returns
    -------
    int
        0, or 2 for refused ROS arguments or a StartupError.
    """
    import signal
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    try:
        rclpy.init(args=[program, *argv])
    except Exception as error:  # noqa: BLE001 - malformed --ros-args: say so, no traceback
        report_bad_ros_arguments(program, error)
        return 2
    node = None
    code = 0
    try:
        # The executor first: built on a context a signal has shut down, it leaves a traceback
        # in its __del__ (rclpy's SIGTERM handler shuts the context down and raises nothing).
        executor = SingleThreadedExecutor()
        node = make_node()
        executor.add_node(node)
        if before_spin is not None:
            before_spin()
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as error:
        print(f'{program}: {error}', file=sys.stderr)
        code = 2
    except Exception:  # noqa: BLE001
        if rclpy.ok():
            raise
        # A signal shut the context down while the node was being built.
    finally:
        # A second signal must not interrupt the clean-up with a traceback.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if node is not None:
            node.stop()
            node.destroy_node()
        rclpy.try_shutdown()
    return code

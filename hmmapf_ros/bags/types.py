"""Message types for bags: the ROS 2 Jazzy types plus this package's own (msg/*.msg).

rosbags serialises CDR from type definitions, not from generated ROS classes, so bags can be
written and read without rclpy. Our definitions are read from the same ``msg/*.msg`` files that
rosidl builds, so a bag's type hash (RIHS01, in metadata.yaml) equals the one rclpy sees.
"""

from functools import lru_cache
from pathlib import Path

from hmmapf_ros.errors import BagError

PACKAGE = 'hmmapf_ros'


def msg_dir():
    """Return the directory holding this package's ``.msg`` files.

    Returns
    -------
    pathlib.Path
        ``share/hmmapf_ros/msg`` of an installed package if the ament index knows it, else
        ``msg/`` of the source tree this module sits in.

    Raises
    ------
    BagError
        If neither exists.
    """
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(PACKAGE)) / 'msg')
    except Exception:  # noqa: BLE001 - not installed through colcon: use the source tree
        pass
    candidates.append(Path(__file__).resolve().parents[2] / 'msg')
    for path in candidates:
        if path.is_dir() and any(path.glob('*.msg')):
            return path
    raise BagError(f'no msg/ directory of {PACKAGE} found (looked in {candidates})')


def message_definitions():
    """Return this package's message definitions.

    Returns
    -------
    dict of str to str
        ``'hmmapf_ros/msg/<Name>'`` -> the text of ``<Name>.msg``.
    """
    return {f'{PACKAGE}/msg/{path.stem}': path.read_text()
            for path in sorted(msg_dir().glob('*.msg'))}


@lru_cache(maxsize=1)
def project_typestore():
    """Return a rosbags typestore of ROS 2 Jazzy with this package's types registered.

    Returns
    -------
    rosbags.typesys.store.Typestore
    """
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in message_definitions().items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store

"""hmmapf_ros: tracking a walking person with activity-guided annealed particle filtering.

The package is a ROS-free algorithm library (body model, cameras, image evidence, the
weighting function, the activity model, the filters, data import, rendering, evaluation) with
ROS 2 at its edges (``hmmapf_ros.ros``, ``hmmapf_ros.nodes`` and the generated
``hmmapf_ros.msg``). Importing this package or any library module never imports rclpy.

Reference: J. Darby, B. Li and N. Costen, "Tracking a walking person using activity-guided
annealed particle filtering", FG 2008.
"""

__all__ = ['__version__']


def __getattr__(name):
    """``__version__``, read when first asked for: importing the package stays instant, so a
    node's executable is guarded against signals from its first moments (nodes/entry_points)."""
    if name == '__version__':
        globals()['__version__'] = version = _read_version()
        return version
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')


def _read_version():
    """Return the version from package.xml, the single source of the package's version.

    A pip install records it in its metadata; a colcon install has package.xml in its share
    directory; a source checkout has it at the repository root.
    """
    from importlib import metadata
    from pathlib import Path
    import xml.etree.ElementTree as ElementTree
    try:
        return metadata.version('hmmapf_ros')
    except metadata.PackageNotFoundError:
        pass
    candidates = [Path(__file__).resolve().parent.parent / 'package.xml']
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.insert(0, Path(get_package_share_directory('hmmapf_ros')) / 'package.xml')
    except Exception:  # noqa: BLE001 - no ament index: fall back to the source tree
        pass
    for path in candidates:
        if path.is_file():
            return ElementTree.parse(path).getroot().findtext('version', default='unknown')
    return 'unknown'


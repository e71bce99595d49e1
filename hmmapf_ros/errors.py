"""The exception hierarchy of hmmapf_ros.

Every error the library raises on bad input derives from :class:`HmmapfError`, so a node can
catch one base class at its callback boundary, log what was wrong, and keep running.
"""


class HmmapfError(Exception):
    """Base class of every error raised by hmmapf_ros on bad input or bad files."""


class ConfigError(HmmapfError, ValueError):
    """A setting, shape or parameter value is out of range or malformed."""


class CalibrationError(HmmapfError, ValueError):
    """A camera calibration (K, D, size, pose) is unusable."""


class ModelFileError(HmmapfError):
    """An activity-model or data file is missing, truncated, corrupt or of a foreign format."""


class MocapFormatError(HmmapfError):
    """A motion-capture file (ASF/AMC, BVH) cannot be parsed."""


class BagError(HmmapfError):
    """A rosbag2 MCAP bag is missing, truncated, corrupt or holds an unknown type."""


class EvidenceError(HmmapfError, ValueError):
    """An image cannot be turned into evidence (encoding, size or content is wrong)."""


class NativeError(HmmapfError, RuntimeError):
    """The C library is not available where it is asked for, or refused a call's input."""

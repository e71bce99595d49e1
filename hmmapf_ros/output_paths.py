"""Checks of output paths, made before any work whose result would be written there.

A command that trains, renders or records for minutes must refuse an output it cannot write at
once, not after the work (train_model's model, a recorder's bag, a rendered dataset).
"""

import os
from pathlib import Path

from hmmapf_ros.errors import ConfigError


def _nearest_existing(path):
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent


def check_output_file(path, what='output file'):
    """Raise ConfigError unless a file can be written (created or replaced) at ``path``.

    Parameters
    ----------
    path : str or os.PathLike
    what : str
        What the file is, for the message (``'--out'``).

    Raises
    ------
    ConfigError
        If ``path`` is a directory, its parent is missing or not a writable directory, or a
        component of the name is too long.
    """
    path = Path(path)
    try:
        if path.is_dir():
            raise ConfigError(f'{what} {path} is a directory; give a file name')
        parent = path.parent
        if not parent.is_dir():
            where = _nearest_existing(path)
            raise ConfigError(f'{what} {path}: its directory {parent} does not exist (nearest '
                              f'existing: {where})')
        limit = os.pathconf(parent, 'PC_NAME_MAX')
    except OSError as error:
        raise ConfigError(f'{what} {path}: {error.strerror}') from None
    if len(os.fsencode(path.name)) + 8 > limit:   # + the temporary file's prefix and suffix
        raise ConfigError(f'{what} {path}: the file name is too long (at most {limit - 8} '
                          f'bytes here)')
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f'{what} {path}: directory {parent} is not writable')
    if path.exists() and not os.access(path, os.W_OK):
        raise ConfigError(f'{what} {path}: exists and is not writable')

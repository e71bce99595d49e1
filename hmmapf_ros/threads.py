"""Operating-system names for the package's threads (so ``top -H`` and ``ps -L`` tell them apart).

Python names its threads only for itself: the kernel sees every thread of the tracker as
``tracker`` (the process name), which makes per-thread CPU counters (``/proc/<pid>/task``)
useless for finding where the time goes. :func:`name_native_thread` gives the calling thread's
kernel name its Python name. It only asks the C library (``prctl(PR_SET_NAME)``, Linux); where
that is not available it does nothing.
"""

import ctypes
import sys
import threading

_PR_SET_NAME = 15            # from <linux/prctl.h>
_MAX_NAME_BYTES = 15         # the kernel keeps 16 bytes, the last one a NUL


def name_native_thread(name=None):
    """Set the calling thread's kernel name (truncated to 15 bytes).

    Parameters
    ----------
    name : str, optional
        Defaults to the Python name of the calling thread.

    Returns
    -------
    bool
        Whether the name was set (False off Linux or if the C library refused).

    Examples
    --------
    >>> import concurrent.futures
    >>> pool = concurrent.futures.ThreadPoolExecutor(2, thread_name_prefix='evidence',
    ...                                              initializer=name_native_thread)
    """
    if not sys.platform.startswith('linux'):
        return False
    if name is None:
        name = threading.current_thread().name
    encoded = name.encode('utf-8', 'replace')[:_MAX_NAME_BYTES]
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_NAME, ctypes.c_char_p(encoded), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False

"""hmmapf_ros.threads: the kernel sees the names given to the package's threads."""

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
import sys
import threading

import pytest

from hmmapf_ros.threads import name_native_thread

pytestmark = pytest.mark.skipif(not sys.platform.startswith('linux'), reason='Linux /proc')


def _kernel_name():
    return Path(f'/proc/self/task/{threading.get_native_id()}/comm').read_text().strip()


def _in_thread(function, name):
    out = {}
    thread = threading.Thread(target=lambda: out.update(result=function()), name=name)
    thread.start()
    thread.join()
    return out['result']


def test_a_thread_gets_its_python_name():
    assert _in_thread(lambda: (name_native_thread(), _kernel_name()), 'tracker-worker') == \
        (True, 'tracker-worker')


def test_a_long_name_is_cut_to_15_bytes_and_the_main_thread_keeps_its_own():
    main = _kernel_name()
    ok, name = _in_thread(lambda: (name_native_thread('a-very-long-thread-name'),
                                   _kernel_name()), 'x')
    assert ok and name == 'a-very-long-thr'
    assert _kernel_name() == main


def test_pool_threads_are_named_by_the_initializer():
    with ThreadPoolExecutor(2, thread_name_prefix='evidence',
                            initializer=name_native_thread) as pool:
        names = set(pool.map(lambda _: _kernel_name(), range(8)))
    assert names <= {'evidence_0', 'evidence_1'} and names

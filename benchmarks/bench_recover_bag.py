"""Memory and throughput of recover_bag on a large bag, with figures printed (no pass/fail).

    source scripts/env.sh && python -P benchmarks/bench_recover_bag.py [--mb 300] [--damage]

Records a bag of about ``--mb`` MiB (one /cam0/image_raw topic of 640x480 rgb8 images of
random, incompressible content, zstd chunks of 1 MiB, as the recorder writes them), cuts off
its summary as a killed recorder would, optionally flips one byte in every 50th chunk from the
second on (``--damage``), then runs recover_bag in a fresh subprocess and prints its peak
resident set (``VmHWM`` of /proc/self/status; also ``resource.getrusage(RUSAGE_SELF)
.ru_maxrss``, which Linux carries over from the forking process, so it cannot go below this
benchmark's own peak) next to that of a subprocess that only imports the same modules, the
wall time and MiB/s. recover_bag reads the chunks one at a time, so the peak should stay near
the import baseline whatever the bag's size.
"""

import argparse
from pathlib import Path
import subprocess
import sys
import tempfile
import time

WIDTH, HEIGHT = 640, 480
T0_NS = 1_700_000_000 * 10**9

_CHILD = '''
import resource, sys, time
from hmmapf_ros.bags.salvage import recover_bag
from hmmapf_ros.bags.reader import BagReader
import hmmapf_ros.bags.mcap_storage, mcap.records, mcap.stream_reader, rosbags.rosbag2
if sys.argv[1] == 'recover':
    start = time.monotonic()
    recovery = recover_bag(sys.argv[2], sys.argv[3])
    print(sum(recovery.counts.values()), len(recovery.skipped), time.monotonic() - start)
else:
    print(0, 0, 0.0)
# ru_maxrss survives execve (it starts at the forking parent's peak); VmHWM starts afresh.
hwm = [line.split()[1] for line in open('/proc/self/status') if line.startswith('VmHWM:')]
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, hwm[0] if hwm else -1)
'''


def write_bag(path, mib):
    """Record about ``mib`` MiB of images; return the number of messages."""
    import numpy as np
    from hmmapf_ros.bags.recording import BagRecorder
    from hmmapf_ros.bags.types import project_typestore
    store = project_typestore()
    t = store.types
    rng = np.random.default_rng(1)
    n = max(1, int(mib * 2**20 / (WIDTH * HEIGHT * 3)))
    with BagRecorder(path) as bag:
        bag.add_topic('/cam0/image_raw', 'sensor_msgs/msg/Image')
        for k in range(n):
            stamp_ns = T0_NS + k * 16_666_667
            header = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](
                sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id='cam0_optical')
            pixels = rng.integers(0, 256, size=(HEIGHT, WIDTH, 3), dtype=np.uint8)
            image = t['sensor_msgs/msg/Image'](
                header=header, height=HEIGHT, width=WIDTH, encoding='rgb8', is_bigendian=0,
                step=WIDTH * 3, data=pixels.reshape(-1))
            bag.write('/cam0/image_raw', stamp_ns,
                      store.serialize_cdr(image, 'sensor_msgs/msg/Image'))
    return n


def cut_and_damage(path, damage):
    """Cut the summary off (a killed recording); flip a byte in every 50th chunk if asked."""
    from mcap.reader import make_reader
    mcap = next(Path(path).glob('*.mcap'))
    with open(mcap, 'rb') as stream:
        chunks = sorted(make_reader(stream).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    last = chunks[-1]
    with open(mcap, 'r+b') as stream:
        stream.truncate(last.chunk_start_offset + last.chunk_length + last.message_index_length)
        flipped = 0
        for chunk in chunks[1::50] if damage else []:
            stream.seek(chunk.chunk_start_offset + chunk.chunk_length // 2)
            byte = stream.read(1)
            stream.seek(-1, 1)
            stream.write(bytes([byte[0] ^ 0x10]))
            flipped += 1
    return len(chunks), flipped, mcap.stat().st_size


def child(*args):
    result = subprocess.run([sys.executable, '-P', '-c', _CHILD, *args], check=True,
                            capture_output=True, text=True)
    first, peaks = result.stdout.strip().splitlines()
    n, skipped, seconds = first.split()
    maxrss, hwm = peaks.split()
    return int(n), int(skipped), float(seconds), int(maxrss) / 1024.0, int(hwm) / 1024.0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--mb', type=float, default=300.0, help='bag size in MiB (300)')
    parser.add_argument('--damage', action='store_true',
                        help='flip one byte in every 50th chunk')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='bench_recover_') as tmp:
        bag = Path(tmp) / 'bag'
        start = time.monotonic()
        n_written = write_bag(bag, args.mb)
        n_chunks, flipped, size = cut_and_damage(bag, args.damage)
        print(f'bag: {size / 2**20:.1f} MiB, {n_written} images, {n_chunks} chunks, summary cut '
              f'off, {flipped} chunks damaged (written in {time.monotonic() - start:.1f} s)')
        _, _, _, base_maxrss, base_hwm = child('imports')
        n, skipped, seconds, maxrss, hwm = child('recover', str(bag), str(Path(tmp) / 'out'))
        print(f'recover_bag: {n} messages recovered, {skipped} skipped, {seconds:.1f} s '
              f'({size / 2**20 / seconds:.0f} MiB/s)')
        print(f'peak resident set (VmHWM): {hwm:.1f} MiB; a process that only imports the '
              f'modules: {base_hwm:.1f} MiB; difference {hwm - base_hwm:.1f} MiB')
        print(f'getrusage ru_maxrss: {maxrss:.1f} MiB (imports only: {base_maxrss:.1f} MiB; '
              f'it starts from the forking benchmark process\'s own peak)')


if __name__ == '__main__':
    main()

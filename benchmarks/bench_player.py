"""Throughput of bag reading and of the player node, with figures printed (no pass/fail).

    source scripts/env.sh && python -P benchmarks/bench_player.py [--cameras 2] [--frames 60]

Writes a bag of N cameras x F frames of 640x480 rgb8 images (smooth, compressible content)
plus camera_info into a temporary directory, then measures:
1. BagReader: raw CDR iteration (messages/s, MB/s) and, for comparison, rosbags
   deserialisation of every image;
2. the player at rate 1000 (as fast as it goes) into a raw subscriber over DDS on loopback:
   images/s and MB/s received, and whether every image arrived;
3. the player at rate 1.0 at 60 fps: the achieved frame rate at the subscriber.
"""

import argparse
import os
from pathlib import Path
import random
import subprocess
import sys
import tempfile
import time

import numpy as np

WIDTH, HEIGHT = 640, 480


def write_bag(path, n_cameras, n_frames, fps):
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    from hmmapf_ros.bags.types import project_typestore
    store = project_typestore()
    t = store.types
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    x = np.arange(WIDTH, dtype=np.float64)[None, :]
    y = np.arange(HEIGHT, dtype=np.float64)[:, None]
    with writer:
        connections = {}
        for cam in range(n_cameras):
            connections[cam] = (
                writer.add_connection(f'/cam{cam}/image_raw', 'sensor_msgs/msg/Image',
                                      typestore=store),
                writer.add_connection(f'/cam{cam}/camera_info', 'sensor_msgs/msg/CameraInfo',
                                      typestore=store))
        for frame in range(n_frames):
            stamp_ns = 1_700_000_000 * 10**9 + int(frame * 1e9 / fps)
            header = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](
                sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id='')
            for cam in range(n_cameras):
                value = 127 + 120 * np.sin((x + 5 * frame + 40 * cam) / 30.0) * np.cos(y / 40.0)
                pixels = np.repeat(value[:, :, None], 3, axis=2).astype(np.uint8)
                image = t['sensor_msgs/msg/Image'](
                    header=header, height=HEIGHT, width=WIDTH, encoding='rgb8',
                    is_bigendian=0, step=WIDTH * 3, data=pixels.reshape(-1))
                info = t['sensor_msgs/msg/CameraInfo'](
                    header=header, height=HEIGHT, width=WIDTH, distortion_model='plumb_bob',
                    d=np.zeros(5), k=np.eye(3).reshape(-1), r=np.eye(3).reshape(-1),
                    p=np.zeros(12), binning_x=0, binning_y=0,
                    roi=t['sensor_msgs/msg/RegionOfInterest'](
                        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
                writer.write(connections[cam][0], stamp_ns,
                             store.serialize_cdr(image, 'sensor_msgs/msg/Image'))
                writer.write(connections[cam][1], stamp_ns,
                             store.serialize_cdr(info, 'sensor_msgs/msg/CameraInfo'))


def bench_reader(path):
    from hmmapf_ros.bags.reader import BagReader
    with BagReader(path) as reader:
        start = time.perf_counter()
        n_bytes = n = 0
        for message in reader.messages():
            n += 1
            n_bytes += len(message.data)
        raw_s = time.perf_counter() - start
        images = [m for m in reader.messages() if m.type_name == 'sensor_msgs/msg/Image']
        start = time.perf_counter()
        for message in images:
            reader.deserialize(message)
        deserialise_s = time.perf_counter() - start
    print(f'reader: {n} messages, {n_bytes / 1e6:.1f} MB in {raw_s:.3f} s: '
          f'{n / raw_s:.0f} messages/s, {n_bytes / 1e6 / raw_s:.0f} MB/s (raw CDR)')
    print(f'reader: rosbags deserialisation of {len(images)} images: '
          f'{deserialise_s / len(images) * 1e3:.2f} ms per image')


def bench_player(path, n_images, rate, label):
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image
    from ament_index_python.packages import get_package_prefix
    os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(101, 200))
    rclpy.init()
    node = rclpy.create_node('bench_subscriber')
    arrivals = []
    sizes = []

    def on_image(data):
        arrivals.append(time.perf_counter())
        sizes.append(len(data))

    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    topics = sorted({f'/cam{i}/image_raw' for i in range(64)} & set(_bag_topics(path)))
    for topic in topics:
        node.create_subscription(Image, topic, on_image, qos, raw=True)
    player = subprocess.Popen(
        [str(Path(get_package_prefix('hmmapf_ros')) / 'lib' / 'hmmapf_ros' / 'player'),
         '--ros-args', '-p', f'bag:={path}', '-p', f'rate:={rate}',
         '-p', 'wait_for_subscribers_s:=20.0', '-p', 'publish_clock:=false'],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.perf_counter() + 120
    while len(arrivals) < n_images and time.perf_counter() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        if player.poll() is not None and len(arrivals) < n_images:
            end = time.perf_counter() + 2.0
            while len(arrivals) < n_images and time.perf_counter() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
            break
    _, err = player.communicate(timeout=60)
    node.destroy_node()
    rclpy.try_shutdown()
    span = arrivals[-1] - arrivals[0] if len(arrivals) > 1 else float('nan')
    per_camera = (len(arrivals) - len(topics)) / span / len(topics) if span > 0 else 0
    print(f'player {label}: {len(arrivals)}/{n_images} images received over {span:.3f} s: '
          f'{(len(arrivals) - 1) / span:.0f} images/s ({per_camera:.1f} frames/s per camera), '
          f'{sum(sizes) / 1e6 / span:.0f} MB/s; player exit {player.returncode}')
    done = [line for line in err.splitlines() if 'done:' in line]
    if done:
        print('   ', done[-1].split('] ', 2)[-1][:160])


def _bag_topics(path):
    from hmmapf_ros.bags.reader import BagReader
    with BagReader(path) as reader:
        return list(reader.topics)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cameras', type=int, default=2)
    parser.add_argument('--frames', type=int, default=60)
    parser.add_argument('--fps', type=float, default=60.0)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'bench_bag'
        start = time.perf_counter()
        write_bag(path, args.cameras, args.frames, args.fps)
        size = sum(f.stat().st_size for f in path.iterdir())
        print(f'bag: {args.cameras} cameras x {args.frames} frames of {WIDTH}x{HEIGHT} rgb8 at '
              f'{args.fps:g} fps, {size / 1e6:.1f} MB on disk (zstd), written in '
              f'{time.perf_counter() - start:.1f} s')
        bench_reader(path)
        n_images = args.cameras * args.frames
        bench_player(path, n_images, 1000.0, 'at rate 1000')
        bench_player(path, n_images, 1.0, f'at rate 1 ({args.fps:g} fps recorded)')
    return 0


if __name__ == '__main__':
    sys.exit(main())

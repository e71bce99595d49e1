"""hmmapf_ros.bags.reader: topics, counts, order, content, windows, and bad bags."""

import shutil
import zlib

import numpy as np
import pytest
import yaml

from helpers.bags import (CUSTOM_TYPE, image_pixels, T0_NS, write_mcap_without_schemas,
                          write_test_bag)
from hmmapf_ros.bags.reader import BagReader, header_stamp_ns, with_header_stamp
from hmmapf_ros.errors import BagError


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return write_test_bag(tmp_path_factory.mktemp('reader') / 'bag', n_frames=4)


def test_topics_types_and_counts(bag):
    with BagReader(bag.path) as reader:
        topics = reader.topics
        assert {name: (info.type_name, info.message_count) for name, info in topics.items()} \
            == bag.topics()
        assert reader.message_count == len(bag.messages)
        assert all(info.definition_format == 'ros2msg' for info in topics.values())
        latched = {name for name, info in topics.items() if info.transient_local}
        assert latched == {'/dataset/description', '/cam0/camera_pose', '/cam1/camera_pose'}
        assert reader.start_time_ns == T0_NS
        assert reader.end_time_ns == bag.frame_stamps_ns[-1]
        assert reader.duration_s == pytest.approx(3 / 30.0, abs=1e-9)


def test_messages_in_log_time_order_with_their_bytes(bag):
    with BagReader(bag.path) as reader:
        messages = list(reader.messages())
    assert [(m.topic, m.type_name, m.log_time_ns) for m in messages] == \
        [m[:3] for m in bag.messages]
    assert [zlib.crc32(m.data) for m in messages] == [m[3]['crc'] for m in bag.messages]
    times = [m.log_time_ns for m in messages]
    assert times == sorted(times)


def test_deserialised_content(bag):
    with BagReader(bag.path) as reader:
        by_topic = {}
        for message in reader.messages():
            by_topic.setdefault(message.topic, []).append(reader.deserialize(message))
    image = by_topic['/cam1/image_raw'][2]
    assert (image.height, image.width, image.encoding, image.step) == (24, 32, 'rgb8', 96)
    np.testing.assert_array_equal(image.data.reshape(24, 32, 3), image_pixels(1, 2, 24, 32))
    assert image.header.frame_id == 'cam1_optical'
    markers = by_topic['/ground_truth/markers'][3]
    expected = [m[3]['markers'] for m in bag.messages if m[0] == '/ground_truth/markers'][3]
    np.testing.assert_array_equal([[p.x, p.y, p.z] for p in markers.positions], expected)
    assert markers.names[0] == 'thorax' and markers.names[-1] == 'head'
    widgets = by_topic['/acme/widget']
    assert widgets[3].__msgtype__ == CUSTOM_TYPE
    assert [w.value for w in widgets] == [0.0, 0.5, 1.0, 1.5]
    assert widgets[3].label == 'widget 3'
    np.testing.assert_array_equal(widgets[3].counts, [0, 1, 2])
    assert by_topic['/dataset/description'][0].data.startswith('subject: test')


def test_topic_filter_and_time_window(bag):
    stamps = bag.frame_stamps_ns
    with BagReader(bag.path) as reader:
        images = list(reader.messages(topics=['/cam0/image_raw', '/cam1/camera_info']))
        assert {m.topic for m in images} == {'/cam0/image_raw', '/cam1/camera_info'}
        assert len(images) == 8
        # Offset 1/30 s (frame 1) for 1.5 frame periods: frames 1 and 2 only.
        window = list(reader.messages(topics=['/cam0/image_raw'], start_offset_s=1 / 30,
                                      duration_s=1.5 / 30))
        assert [m.log_time_ns for m in window] == list(stamps[1:3])
        with pytest.raises(BagError, match='no topic /nope'):
            list(reader.messages(topics=['/nope']))
        with pytest.raises(BagError, match='duration_s must be >= 0'):
            list(reader.messages(duration_s=-1.0))


def test_bare_mcap_file(tmp_path):
    bag = write_test_bag(tmp_path / 'bare', n_frames=2, bare_mcap=True, compressed=False)
    assert bag.path.suffix == '.mcap' and bag.path.is_file()
    with BagReader(bag.path) as reader:
        assert {n: (i.type_name, i.message_count) for n, i in reader.topics.items()} == \
            bag.topics()
        messages = list(reader.messages())
        assert [zlib.crc32(m.data) for m in messages] == [m[3]['crc'] for m in bag.messages]
        assert reader.deserialize(messages[-1]).label == 'widget 1'


def test_header_stamp_in_cdr_bytes(bag):
    with BagReader(bag.path) as reader:
        assert reader.header_is_first_field('sensor_msgs/msg/Image')
        assert reader.header_is_first_field(CUSTOM_TYPE)
        assert not reader.header_is_first_field('std_msgs/msg/String')
        assert reader.has_header('sensor_msgs/msg/CameraInfo')
        message = next(reader.messages(topics=['/cam0/camera_info'], start_offset_s=0.05))
        assert header_stamp_ns(message.data) == message.log_time_ns == bag.frame_stamps_ns[2]
        new = with_header_stamp(message.data, 42 * 10**9 + 7)
        decoded = reader.deserialize(message._replace(data=new))
        assert (decoded.header.stamp.sec, decoded.header.stamp.nanosec) == (42, 7)
        assert decoded.header.frame_id == 'cam0_optical'
        assert len(new) == len(message.data)


# -- bad bags ------------------------------------------------------------------------------

def _open_and_read(path):
    with BagReader(path) as reader:
        return list(reader.messages())


def test_missing_path(tmp_path):
    with pytest.raises(BagError, match=r'bag .*nothere: no such file or directory'):
        _open_and_read(tmp_path / 'nothere')


def test_directory_that_is_not_a_bag(tmp_path):
    with pytest.raises(BagError, match=r'not a rosbag2 MCAP bag directory \(no metadata.yaml, '
                                       r'and 0 .mcap files instead of one\)'):
        _open_and_read(tmp_path)


def test_directory_without_metadata_reads_its_mcap(tmp_path):
    bag = write_test_bag(tmp_path / 'crashed', n_frames=2, bare_mcap=True)
    assert not (tmp_path / 'crashed' / 'metadata.yaml').exists()
    assert len(_open_and_read(tmp_path / 'crashed')) == len(bag.messages)


def test_file_that_is_not_mcap(tmp_path):
    path = tmp_path / 'notes.txt'
    path.write_text('hello')
    with pytest.raises(BagError, match='notes.txt: not a bag'):
        _open_and_read(path)
    fake = tmp_path / 'fake.mcap'
    fake.write_bytes(b'this is not an mcap file at all' * 10)
    with pytest.raises(BagError, match=r'fake.mcap: cannot be read, not an MCAP file'):
        _open_and_read(fake)


@pytest.mark.parametrize('keep', [0.5, 0.9, 0.999])
def test_truncated_bag(tmp_path, bag, keep):
    copy = tmp_path / 'truncated'
    shutil.copytree(bag.path, copy)
    mcap = next(copy.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * keep)])
    with pytest.raises(BagError, match=rf'bag {copy}: .*truncated'):
        _open_and_read(copy)


def test_corrupt_chunk_data(tmp_path):
    bag = write_test_bag(tmp_path / 'bag', n_frames=3, width=64, height=48)
    mcap = next(bag.path.glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    zstd_magic = bytes.fromhex('28b52ffd')
    chunk_data = data.index(zstd_magic)
    data[chunk_data:chunk_data + 16] = b'\xff' * 16
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError, match=rf'bag {bag.path}: corrupt data: the chunk at byte \d+ '
                                       rf'\(log time .* /cam0/image_raw.*\) is corrupt'):
        _open_and_read(bag.path)


def test_corrupt_record_length(tmp_path):
    # A bag written by rosbags itself: its chunks carry no CRC, so only the records' own
    # structure can tell.
    bag = write_test_bag(tmp_path / 'bag', n_frames=2, compressed=False, bare_mcap=True)
    data = bytearray(bag.path.read_bytes())
    # The first chunk record (opcode 0x06) after the 8-byte magic and the header record.
    header_length = int.from_bytes(data[9:17], 'little')
    chunk = 8 + 9 + header_length
    assert data[chunk] == 0x06
    # Its records start after start, end, uncompressed size, crc, '' and compressed size;
    # the first message record (opcode 0x05) gets a length far beyond the chunk.
    record = chunk + 9 + 8 + 8 + 8 + 4 + 4 + 8
    while data[record] != 0x05:
        record += 9 + int.from_bytes(data[record + 1:record + 9], 'little')
    data[record + 1:record + 9] = (2**40).to_bytes(8, 'little')
    bag.path.write_bytes(bytes(data))
    with pytest.raises(BagError, match=rf'bag {bag.path}: (cannot be read|corrupt)'):
        _open_and_read(bag.path)


def test_metadata_that_disagrees_is_reported_and_the_file_trusted(tmp_path, bag):
    copy = tmp_path / 'badmeta'
    shutil.copytree(bag.path, copy)
    expected = [(m[0], m[2]) for m in bag.messages]
    meta = copy / 'metadata.yaml'
    original = meta.read_text()
    info = yaml.safe_load(original)
    block = info['rosbag2_bagfile_information']
    block['starting_time']['nanoseconds_since_epoch'] += 10**17
    block['message_count'] += 3
    first = block['topics_with_message_count'][0]
    first['topic_metadata']['type'] = 'std_msgs/msg/Empty'
    first['message_count'] += 3
    meta.write_text(yaml.safe_dump(info))
    with BagReader(copy) as reader:
        assert reader.start_time_ns == bag.messages[0][2]
        assert [(m.topic, m.log_time_ns) for m in reader.messages()] == expected
        # write_test_bag uses rosbags' writer: one line says its chunks carry no CRC
        found = [line for line in reader.warnings if 'carry no CRC' not in line]
        text = '\n'.join(found)
    topic = first['topic_metadata']['name']
    assert 'starting time' in text and '+100000000.000 s' in text
    assert f'{len(expected) + 3} messages, but the MCAP file holds {len(expected)}' in text
    assert f'{topic} is std_msgs/msg/Empty, but the MCAP file stores' in text
    assert all(line.endswith('the MCAP file is trusted') for line in found)
    assert len(found) == 4 and len(reader.warnings) == 5
    for broken in ('rosbag2_bagfile_information: {version: 9}\n', ': : [ not yaml'):
        meta.write_text(broken)
        with BagReader(copy) as reader:
            assert [(m.topic, m.log_time_ns) for m in reader.messages()] == expected
            assert len(reader.warnings) == 2 and 'metadata.yaml cannot be read' in \
                reader.warnings[1]
    meta.write_text(original)
    with BagReader(copy) as reader:
        assert len(reader.warnings) == 1 and 'carry no CRC' in reader.warnings[0]


def test_type_without_definition(tmp_path):
    from hmmapf_ros.bags.types import project_typestore
    store = project_typestore()
    hello = store.serialize_cdr(store.types['std_msgs/msg/String'](data='hello'),
                                'std_msgs/msg/String')
    path = tmp_path / 'mystery.mcap'
    write_mcap_without_schemas(path, CUSTOM_TYPE, hello)
    with pytest.raises(BagError, match=rf'mystery.mcap: no definition of the message type of '
                                       rf'/mystery \({CUSTOM_TYPE}\)'):
        _open_and_read(path)
    # A known type without a definition in the bag falls back to the Jazzy definitions.
    known = tmp_path / 'known.mcap'
    write_mcap_without_schemas(known, 'std_msgs/msg/String', hello)
    with BagReader(known) as reader:
        message = next(reader.messages(topics=['/chatter']))
        assert reader.topics['/chatter'].definition_format == ''
        assert reader.deserialize(message).data == 'hello'


def test_closed_reader_refuses(bag):
    reader = BagReader(bag.path)
    with pytest.raises(BagError, match='not open'):
        reader.topics


def test_type_defined_by_a_ros2idl_schema(tmp_path):
    from mcap.writer import Writer
    from rosbags.typesys import get_types_from_idl, get_typestore, Stores
    idl = ('module acme_msgs {\n  module msg {\n    struct Reading {\n      double value;\n'
           '      string label;\n      sequence<int32> counts;\n    };\n  };\n};\n')
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_idl(idl))
    Reading = store.types['acme_msgs/msg/Reading']
    path = tmp_path / 'idl.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema(name='acme_msgs/msg/Reading', encoding='ros2idl',
                                        data=idl.encode())
        channel = writer.register_channel(topic='/reading', message_encoding='cdr',
                                          schema_id=schema)
        for index in range(3):
            data = store.serialize_cdr(Reading(value=index * 1.5, label=f'r{index}',
                                               counts=np.arange(index, dtype=np.int32)),
                                       'acme_msgs/msg/Reading')
            writer.add_message(channel, log_time=T0_NS + index, publish_time=T0_NS + index,
                               data=bytes(data))
        writer.finish()
    with BagReader(path) as reader:
        assert reader.topics['/reading'].definition_format == 'ros2idl'
        decoded = [reader.deserialize(m) for m in reader.messages()]
    assert [d.value for d in decoded] == [0.0, 1.5, 3.0]
    assert decoded[2].label == 'r2'
    np.testing.assert_array_equal(decoded[2].counts, [0, 1])

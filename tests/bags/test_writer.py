"""The bag writer without DDS: the file is a readable bag after every message, a torn write is
repaired, bad use is refused."""
import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from vlpa_bringup.bag.errors import BagError
from vlpa_bringup.bag.qos import make_qos
from vlpa_bringup.bag.reader import open_bag, recover
from vlpa_bringup.bag.writer import BagWriter

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
LATCHED = make_qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, 1)
VOLATILE = make_qos(QosReliability.BEST_EFFORT, QosDurability.VOLATILE, 10)


def _string(text: str) -> bytes:
    msg = TYPESTORE.types['std_msgs/msg/String'](data=text)
    return bytes(TYPESTORE.serialize_cdr(msg, 'std_msgs/msg/String'))


def _mcap_messages(bag):
    with open(bag / f'{bag.name}_0.mcap', 'rb') as f:
        return [(c.topic, d.data, m.log_time) for _s, c, m, d in
                make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]


def _rosbags_messages(bag):
    with Reader(bag) as reader:
        return [(c.topic, TYPESTORE.deserialize_cdr(raw, c.msgtype).data, t)
                for c, t, raw in reader.messages()]


def test_the_file_is_a_complete_bag_after_every_message(tmp_path):
    bag = tmp_path / 'b'
    writer = BagWriter(bag)
    writer.add_topic('/v/a', 'std_msgs/msg/String', [LATCHED])
    writer.add_topic('/v/b', 'std_msgs/msg/String', [VOLATILE])
    sent = []
    for i in range(12):
        topic = '/v/a' if i % 3 else '/v/b'
        writer.write(topic, _string(f'm{i}'), log_time_ns=1000 + 10 * i)
        sent.append((topic, f'm{i}', 1000 + 10 * i))
        assert _mcap_messages(bag) == sent
        assert _rosbags_messages(bag) == sent
    writer.close()
    assert _mcap_messages(bag) == sent == _rosbags_messages(bag)
    with open(bag / 'b_0.mcap', 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count == 12
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['message_count'] == 12
    assert {t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']} == {'/v/a': 8, '/v/b': 4}
    assert info['duration']['nanoseconds'] == 110
    assert info['starting_time']['nanoseconds_since_epoch'] == 1000


def test_log_times_never_go_back(tmp_path):
    writer = BagWriter(tmp_path / 'b')
    writer.add_topic('/a', 'std_msgs/msg/String', [LATCHED])
    for t in (50, 40, 60, 10):
        writer.write('/a', _string(str(t)), log_time_ns=t)
    writer.close()
    assert [t for _topic, _data, t in _rosbags_messages(tmp_path / 'b')] == [50, 50, 60, 60]


def test_qos_and_project_types_round_trip_through_rosbags(tmp_path):
    writer = BagWriter(tmp_path / 'b', custom_data={'vlpa.namespace': '/vlpa'})
    writer.add_topic('/vlpa/g', 'vlpa_interfaces/msg/GeoReference', [LATCHED, LATCHED])
    store = writer.types.typestore
    geo = store.types['vlpa_interfaces/msg/GeoReference'](
        1.5, 2.5, 3.5, 4.5, 640, 480, 'EPSG:32616', np.arange(6, dtype=np.float64))
    writer.write('/vlpa/g', store.serialize_cdr(geo, 'vlpa_interfaces/msg/GeoReference'), 7)
    writer.close()
    with Reader(tmp_path / 'b') as reader:
        (connection,) = reader.connections
        assert connection.ext.offered_qos_profiles == [LATCHED, LATCHED]
        assert connection.digest.startswith('RIHS01_') and len(connection.digest) == 71
        (_c, _t, raw), = reader.messages()
    back = store.deserialize_cdr(raw, 'vlpa_interfaces/msg/GeoReference')
    assert (back.width_px, back.height_px, back.crs) == (640, 480, 'EPSG:32616')
    assert back.transform.tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]


def test_a_torn_last_write_is_repaired_keeping_every_complete_message(tmp_path):
    bag = tmp_path / 'b'
    writer = BagWriter(bag)
    writer.add_topic('/a', 'std_msgs/msg/String', [LATCHED])
    payloads = [f'{i}:' + 'x' * 10_000 for i in range(5)]
    for i, text in enumerate(payloads):
        writer.write('/a', _string(text), log_time_ns=i + 1)
    path = bag / 'b_0.mcap'
    with open(path, 'r+b') as f:
        f.truncate(path.stat().st_size - 3000)
    with pytest.raises(BagError, match='recover'):
        open_bag(bag)
    report = recover(bag)
    assert (report.messages, report.topics, report.rewritten, report.torn) == (4, 1, 1, 1)
    assert [d for _t, d, _l in _rosbags_messages(bag)] == payloads[:4]
    assert [d for _t, d, _l in _mcap_messages(bag)] == payloads[:4]
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == 4
    again = recover(bag)
    assert (again.messages, again.rewritten, again.torn) == (4, 0, 0)
    assert [d for _t, d, _l in _rosbags_messages(bag)] == payloads[:4]


def test_append_continues_a_crashed_bag_in_a_second_file(tmp_path):
    bag = tmp_path / 'b'
    first = BagWriter(bag, custom_data={'vlpa.namespace': '/v'})
    first.add_topic('/v/a', 'std_msgs/msg/String', [LATCHED])
    for i in range(3):
        first.write('/v/a', _string(f'first {i}'), log_time_ns=100 + i)
    # `first` is abandoned unclosed, as a killed recorder leaves it.
    second = BagWriter(bag, append=True)
    with pytest.raises(BagError, match='not added'):
        second.write('/v/a', _string('before add_topic'), 1)
    second.add_topic('/v/a', 'std_msgs/msg/String', [VOLATILE])
    second.add_topic('/v/b', 'std_msgs/msg/String', [VOLATILE])
    second.write('/v/a', _string('second 0'), log_time_ns=50)
    second.write('/v/b', _string('second 1'), log_time_ns=200)
    second.close()
    assert _rosbags_messages(bag) == [('/v/a', 'first 0', 100), ('/v/a', 'first 1', 101),
                                      ('/v/a', 'first 2', 102), ('/v/a', 'second 0', 102),
                                      ('/v/b', 'second 1', 200)]
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == ['b_0.mcap', 'b_1.mcap']
    assert [f['message_count'] for f in info['files']] == [3, 2]
    assert info['custom_data'] == {'vlpa.namespace': '/v'}
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert topics['/v/a']['message_count'] == 4 and topics['/v/b']['message_count'] == 1
    assert topics['/v/a']['topic_metadata']['offered_qos_profiles'][0]['durability'] == \
        'transient_local'
    with pytest.raises(BagError, match='already'):
        BagWriter(bag, append=True).add_topic('/v/a', 'std_msgs/msg/Int32', [LATCHED])


def test_bad_use_is_refused(tmp_path):
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'x').write_text('x')
    with pytest.raises(BagError, match='not an empty folder'):
        BagWriter(tmp_path / 'full')
    with pytest.raises(BagError, match='no bag to append to'):
        BagWriter(tmp_path / 'full', append=True)
    writer = BagWriter(tmp_path / 'b')
    with pytest.raises(BagError, match='not added'):
        writer.write('/nope', b'', 1)
    with pytest.raises(BagError, match='no_such_pkg'):
        writer.add_topic('/x', 'no_such_pkg/msg/Thing', [LATCHED])
    with pytest.raises(BagError, match='only message types'):
        writer.add_topic('/x', 'vlpa_interfaces/srv/ParseInstruction', [LATCHED])
    writer.add_topic('/a', 'std_msgs/msg/String', [LATCHED])
    with pytest.raises(BagError, match='already'):
        writer.add_topic('/a', 'std_msgs/msg/String', [LATCHED])
    writer.close()
    writer.close()

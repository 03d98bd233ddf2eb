"""Recording real DDS traffic from another process, reading it with independent readers, killing
the recorder, and replaying into subscribers of another process."""
import json
import threading
import time
import uuid

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

import bag_traffic
from bag_procs import recorder, traffic
from vlpa_bringup.bag.errors import BagError
from vlpa_bringup.bag.msgtypes import MessageTypes
from vlpa_bringup.bag.replay import replay

PROGRESS_TOTAL = bag_traffic.PROGRESS_COUNT + bag_traffic.BURST_COUNT
LATCHED = sorted(bag_traffic.BUILDERS)


def _plain(value):
    """A decoded mcap_ros2 message as plain data (the form bag_traffic.to_jsonable gives)."""
    if hasattr(value, '__slots__'):
        return {name: _plain(getattr(value, name)) for name in value.__slots__}
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _expected(topic):
    return bag_traffic.to_jsonable(bag_traffic.BUILDERS[topic]())


def _mcap(bag):
    with open(bag / f'{bag.name}_0.mcap', 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        messages = [(c, m, d) for _s, c, m, d in reader.iter_decoded_messages()]
        f.seek(0)
        return messages, make_reader(f).get_summary()


def _record(tmp_path, namespace, name, stop):
    """Publisher first (latched samples out before the recorder exists), then the recorder;
    `stop(publisher, recorder)` ends the recording."""
    bag = tmp_path / name
    publisher = traffic('publish', namespace)
    rec = None
    try:
        publisher.wait_for('latched')
        rec = recorder(namespace, bag)
        stop(publisher, rec)
    finally:
        if rec is not None and rec.process.poll() is None:
            rec.process.kill()
        publisher.close()
    return bag, rec


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    namespace = f'/bagt{uuid.uuid4().hex[:6]}'

    def stop(publisher, rec):
        publisher.wait_for('burst done', timeout=60)
        time.sleep(0.5)
        assert rec.interrupt() == 0, '\n'.join(rec.output())
    bag, rec = _record(tmp_path_factory.mktemp('rec'), namespace, 'run', stop)
    return namespace, bag, rec


def test_an_independent_mcap_reader_finds_every_topic_and_message(recorded):
    namespace, bag, _rec = recorded
    messages, summary = _mcap(bag)
    topics = {c.topic for c, _m, _d in messages}
    assert topics == {f'{namespace}/{t}' for t in LATCHED + ['mission/progress']}
    for topic in LATCHED:
        found = [_plain(d) for c, _m, d in messages if c.topic == f'{namespace}/{topic}']
        assert found == [_expected(topic)], topic
    progress = [d for c, _m, d in messages if c.topic.endswith('/mission/progress')]
    assert [p.current_seq for p in progress] == list(range(PROGRESS_TOTAL))
    assert _plain(progress[7]) == bag_traffic.to_jsonable(bag_traffic.make_progress(7))
    log_times = [m.log_time for _c, m, _d in messages]
    assert log_times == sorted(log_times)
    assert summary.statistics.message_count == len(LATCHED) + PROGRESS_TOTAL
    for schema in summary.schemas.values():
        assert schema.encoding == 'ros2msg' and b'=' * 80 in schema.data or \
            schema.name == 'vlpa_interfaces/msg/MissionProgress'
    for channel in summary.channels.values():
        assert channel.message_encoding == 'cdr'
        assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}


def test_metadata_is_rosbag2_version_9_with_the_offered_qos(recorded):
    namespace, bag, _rec = recorded
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['run_0.mcap']
    assert info['message_count'] == len(LATCHED) + PROGRESS_TOTAL
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    for topic, entry in topics.items():
        profiles = entry['topic_metadata']['offered_qos_profiles']
        assert len(profiles) == 1 and profiles[0]['reliability'] == 'reliable'
        latched = not topic.endswith('/mission/progress')
        assert profiles[0]['durability'] == ('transient_local' if latched else 'volatile')
        assert entry['message_count'] == (1 if latched else PROGRESS_TOTAL)
    path_hash = topics[f'{namespace}/path']['topic_metadata']['type_description_hash']
    assert path_hash == get_typestore(Stores.ROS2_JAZZY).hash_rihs01('nav_msgs/msg/Path')
    types = MessageTypes()
    for topic, entry in topics.items():
        meta = entry['topic_metadata']
        assert meta['type_description_hash'] == types.definition(meta['type'])[1], topic


def test_rosbags_reads_the_bag_with_the_project_types(recorded):
    namespace, bag, _rec = recorded
    store = MessageTypes().typestore
    with Reader(bag) as reader:
        by_topic = {}
        for connection, _t, raw in reader.messages():
            by_topic.setdefault(connection.topic, []).append(
                store.deserialize_cdr(raw, connection.msgtype))
    scene = by_topic[f'{namespace}/scene'][0]
    expected = bag_traffic.make_scene()
    assert [t.region.points[3].y for t in scene.targets] == [3.0, 3.0, 3.0]
    assert [t.x for t in scene.targets] == [t.x for t in expected.targets]
    assert scene.warnings == expected.warnings
    poses = by_topic[f'{namespace}/path'][0].poses
    assert [p.pose.position.y for p in poses] == [p.pose.position.y
                                                  for p in bag_traffic.make_path().poses]


def test_a_topic_outside_the_namespace_is_not_recorded(recorded):
    _ns, bag, rec = recorded
    assert '/other/chatter' not in (bag / 'metadata.yaml').read_text()
    assert not any('/other' in line for line in rec.output() if 'recording /' in line)


def test_a_publisher_with_an_incompatible_qos_is_reported(recorded):
    namespace, _bag, rec = recorded
    assert any(f'{namespace}/scene: a publisher joined with a QoS incompatible' in line
               and '(durability)' in line for line in rec.output())


def _wait_for_file(path, done, timeout=20.0):
    """Until the topics of the messages in the (growing) MCAP file satisfy `done`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists():
            with open(path, 'rb') as f:
                if done({c.topic for _s, c, _m in make_reader(f).iter_messages()}):
                    return
        time.sleep(0.1)
    raise AssertionError(f'{path}: expected messages not recorded in {timeout} s')


def test_sigkill_mid_burst_leaves_a_readable_bag_and_a_restart_continues_it(tmp_path):
    namespace = f'/bagk{uuid.uuid4().hex[:6]}'
    bag = tmp_path / 'killed'
    publisher = traffic('publish', namespace)
    first = second = None
    try:
        publisher.wait_for('latched')
        first = recorder(namespace, bag)
        publisher.wait_for('paused', timeout=60)
        time.sleep(0.3)
        first.process.kill()
        first.process.wait()
        messages, _summary = _mcap(bag)
        with Reader(bag) as reader:
            assert sum(1 for _ in reader.messages()) == len(messages)
        second = recorder(namespace, bag)
        publisher.wait_for('burst done', timeout=60)
        # Usually seconds; seen once to take over 20 s in a full run (likely: the publisher
        # still held the SIGKILLed recorder's participant, whose Fast DDS lease is 20 s).
        _wait_for_file(bag / 'killed_1.mcap', lambda topics: {
            f'{namespace}/{t}' for t in ('mission/status', 'mission_request', 'path')} <= topics,
            timeout=60.0)
        assert second.interrupt() == 0, '\n'.join(second.output())
    finally:
        for rec in (first, second):
            if rec is not None and rec.process.poll() is None:
                rec.process.kill()
        publisher.close()
    seqs = [d.current_seq for c, _m, d in messages if c.topic.endswith('/mission/progress')]
    # Sent >= 1 s before the kill: all there. Then a contiguous run, cut by the kill mid-burst.
    assert seqs == list(range(len(seqs)))
    assert bag_traffic.PROGRESS_COUNT <= len(seqs) < PROGRESS_TOTAL
    for topic in LATCHED:
        assert [_plain(d) for c, _m, d in messages
                if c.topic == f'{namespace}/{topic}'] == [_expected(topic)]
    with open(bag / 'killed_1.mcap', 'rb') as f:
        resumed = [(c.topic, d) for _s, c, _m, d in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    later = [d.current_seq for topic, d in resumed if topic.endswith('/mission/progress')]
    # The burst may be over before the restarted recorder is up; what it got is the tail.
    assert later == list(range(PROGRESS_TOTAL - len(later), PROGRESS_TOTAL))
    assert not later or later[0] >= len(seqs)
    # Latched samples come again; `scene` only if subscribed before its stray volatile
    # publisher appeared (with it, the topic is no longer latched for a new subscriber).
    again = {t[len(namespace) + 1:]: _plain(d) for t, d in resumed
             if not t.endswith('/mission/progress')}
    assert {'mission/status', 'mission_request', 'path'} <= set(again) <= set(LATCHED)
    assert all(again[t] == _expected(t) for t in again)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['relative_file_paths'] == ['killed_0.mcap', 'killed_1.mcap']
    assert info['message_count'] == len(messages) + len(resumed)
    with Reader(bag) as reader:
        assert sum(1 for _ in reader.messages()) == len(messages) + len(resumed)


def _received(listener, topic):
    found = []
    for line in listener.output():
        if line.startswith('{"topic"'):
            item = json.loads(line)
            if item['topic'] == topic:
                found.append(item['msg'])
    return found


def _offered(listener, topic):
    return [json.loads(line) for line in listener.output()
            if line.startswith('{"qos"') and json.loads(line)['qos'] == topic]


def test_replay_publishes_back_with_the_recorded_qos(recorded):
    _ns, bag, _rec = recorded
    target = f'/bagr{uuid.uuid4().hex[:6]}'
    early = traffic('listen', target, 'mission/progress:volatile', 'scene:latched')
    late = None
    try:
        early.wait_for('ready')
        result = {}
        player = threading.Thread(target=lambda: result.update(count=replay(
            bag, namespace=target, rate=1.0, linger_s=6.0)))
        player.start()
        early.wait_for(lambda _line: len(_received(early, 'mission/progress')) == PROGRESS_TOTAL,
                       timeout=30)
        late = traffic('listen', target, *(f'{t}:latched' for t in LATCHED))
        late.wait_for(lambda _line: all(_received(late, t) for t in LATCHED), timeout=20)
        player.join(timeout=30)
        assert result['count'] == len(LATCHED) + PROGRESS_TOTAL
        assert [p['current_seq'] for p in _received(early, 'mission/progress')] == \
            list(range(PROGRESS_TOTAL))
        assert _received(early, 'scene') == [_expected('scene')]
        for topic in LATCHED:
            assert _received(late, topic) == [_expected(topic)], topic
            assert {(q['reliability'], q['durability']) for q in _offered(late, topic)} == \
                {('RELIABLE', 'TRANSIENT_LOCAL')}
        assert {(q['reliability'], q['durability']) for q in _offered(early, 'mission/progress')
                } == {('RELIABLE', 'VOLATILE')}
    finally:
        early.close()
        if late is not None:
            late.close()


def test_replay_filters_topics_and_refuses_unknown_ones(recorded):
    _ns, bag, _rec = recorded
    assert replay(bag, topics=['scene', 'path'], rate=100.0, linger_s=0.0,
                  match_timeout_s=0.0) == 2
    with pytest.raises(BagError, match='not in the bag: .*/nope'):
        replay(bag, topics=['nope'], linger_s=0.0)
    with pytest.raises(ValueError, match='rate'):
        replay(bag, rate=0.0)
    with pytest.raises(BagError, match='does not exist'):
        replay(bag.parent / 'no_such_bag')

"""`vlpa watch` as a process, over real DDS, reading what a bridge publishes (published here by
a test node with the bridge's topics and QoS)."""
import math
import subprocess
import sys
import time
import uuid

import rclpy
from vlpa_interfaces.msg import ErrorCode, MissionProgress, MissionStatus, VehicleState

from vlpa_bringup.watch import format_progress, format_state, format_status
from vlpa_planning.ros_common import LATCHED


def progress(**fields) -> MissionProgress:
    base = dict(mission_id='tour', current_seq=5, item_count=40, last_reached_seq=4,
                targets_done=[2, 0], next_target=1, target_count=3, distance_flown_m=1234.0,
                distance_remaining_m=870.0, time_remaining_s=87.0)
    return MissionProgress(**{**base, **fields})


def test_lines_say_targets_distances_and_time():
    assert format_progress(progress()) == (
        'progress tour: row 5/40, targets 2/3 done, next target 1; 1.23 km flown, '
        '0.87 km left, ~1 min 27 s')
    done = format_progress(progress(targets_done=[2, 0, 1], next_target=-1,
                                    time_remaining_s=math.nan))
    assert 'targets 3/3 done, all done' in done and done.endswith('~?')
    bare = format_progress(progress(target_count=0, targets_done=[], next_target=-1))
    assert 'targets' not in bare
    failed = MissionStatus(mission_id='tour', state=MissionStatus.STATE_FAILED,
                           error=ErrorCode(code=ErrorCode.LINK_LOST, name='LINK_LOST',
                                           message='no heartbeat'))
    assert format_status(failed) == \
        'mission tour: failed (no vehicle link): LINK_LOST no heartbeat'
    assert format_state(VehicleState(link_up=True, armed=True, mode='AUTO', current_seq=3)) == \
        'vehicle: armed, mode AUTO, row 3'


def test_watch_prints_the_latched_status_and_each_progress_change():
    namespace = f'/watch_t{uuid.uuid4().hex[:8]}'
    rclpy.init()
    node = rclpy.create_node('fake_bridge', namespace=namespace)
    try:
        status_pub = node.create_publisher(MissionStatus, 'mission/status', LATCHED)
        progress_pub = node.create_publisher(MissionProgress, 'mission/progress', 10)
        status_pub.publish(MissionStatus(mission_id='tour', state=MissionStatus.STATE_ACTIVE,
                                         link_up=True))
        watch = subprocess.Popen(
            [sys.executable, '-m', 'vlpa_bringup.cli', 'watch', '--namespace', namespace,
             '--count', '3', '--timeout', '60'],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        sent = [progress(targets_done=[], next_target=2, distance_flown_m=0.0),
                progress(targets_done=[2], next_target=0),
                progress(targets_done=[2], next_target=0)]   # no change: no line
        deadline = time.monotonic() + 60
        while watch.poll() is None and time.monotonic() < deadline:
            # until the watcher has matched: a volatile publisher's messages before are lost
            if progress_pub.get_subscription_count():
                for msg in sent:
                    progress_pub.publish(msg)
                    time.sleep(0.2)
                break
            time.sleep(0.1)
        output, _ = watch.communicate(timeout=60)
        assert watch.returncode == 0, output
        lines = output.strip().splitlines()
        # the topics' lines interleave as they arrive; each topic's keep their order
        assert [line for line in lines if line.startswith('mission ')] == ['mission tour: active']
        assert [line for line in lines if line.startswith('progress ')] == \
            [format_progress(sent[0]), format_progress(sent[1])]
    finally:
        node.destroy_node()
        rclpy.shutdown()

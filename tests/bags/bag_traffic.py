"""Test traffic for the bag tests, run as its own process: `python bag_traffic.py MODE NAMESPACE`.

publish: latched scene, path, status and request (before anyone listens) and a volatile
  /other/chatter outside the namespace; prints 'latched'; once a subscriber matches
  mission/progress, sends PROGRESS_COUNT progress messages (printing 'sent I' for each), pauses
  PAUSE_S, prints 'paused', then sends BURST_COUNT more as fast as it can, then a scene from a
  volatile publisher (incompatible with a latched recording), prints 'burst done' and stays
  until stdin closes.
listen: subscribes (transient_local where asked) and prints one JSON line per message
  received, plus the QoS its publishers offered; stays until stdin closes.

The message builders are imported by the tests to know what must come back.
"""
import json
import sys
import threading
import time

import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point32, PoseStamped
from nav_msgs.msg import Path
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from vlpa_interfaces.msg import (GeoReference, MissionProgress, MissionRequest, MissionStatus,
                                 PointedObject, Scene)

PROGRESS_COUNT = 10
BURST_COUNT = 400
PAUSE_S = 1.0
LATCHED = {'scene': Scene, 'path': Path, 'mission/status': MissionStatus,
           'mission_request': MissionRequest}


def latched_qos(depth=1):
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def volatile_qos():
    return QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def georef():
    return GeoReference(nw_lat=42.8845, nw_lon=-85.4235, se_lat=42.8775, se_lon=-85.4143,
                        width_px=512, height_px=512, crs='EPSG:4326',
                        transform=[-85.4235, 1.8e-5, 0.0, 42.8845, 0.0, -1.37e-5])


def make_scene():
    scene = Scene(mission_id='m-17', instruction='Fly around each building at 100 m. Avoid lakes.',
                  georef=georef(), warnings=['home defaulted to (10 %, 10 %)', 'ünïcode ok'])
    scene.header.stamp = Time(sec=1_700_000_000, nanosec=123)
    scene.header.frame_id = 'map'
    for i in range(3):
        target = PointedObject(label='building', x=100.5 + i, y=200.25 * i,
                               latitude=42.88 + i * 1e-4, longitude=-85.42, score=0.5 + i / 8)
        target.region.points = [Point32(x=float(i), y=float(j), z=0.0) for j in range(4)]
        scene.targets.append(target)
    scene.obstacles.append(PointedObject(label='lake', x=300.0, y=310.0, score=1.0))
    scene.options.altitude_m = 100.0
    scene.options.fly_around = True
    scene.error.name = 'SUCCESS'
    return scene


def make_path():
    path = Path()
    path.header.frame_id = 'map'
    for i in range(25):
        pose = PoseStamped()
        pose.header.frame_id = 'map'
        pose.pose.position.x = 3.25 * i
        pose.pose.position.y = -1.5 * i * i
        pose.pose.position.z = 100.0
        pose.pose.orientation.w = 1.0
        path.poses.append(pose)
    return path


def make_status():
    return MissionStatus(mission_id='m-17', state=MissionStatus.STATE_FILES_WRITTEN,
                         item_count=9, plan_file='/tmp/m/mission.plan')


def make_request():
    request = MissionRequest(mission_id='m-17', instruction='survey', georef=georef())
    request.image.height, request.image.width, request.image.encoding = 4, 4, 'rgb8'
    request.image.step = 12
    request.image.data = bytes(range(48))
    return request


def make_progress(i):
    progress = MissionProgress(mission_id='m-17', current_seq=i, last_reached_seq=i - 1,
                               item_count=PROGRESS_COUNT + BURST_COUNT)
    progress.header.stamp = Time(sec=i, nanosec=i * 1000)
    return progress


BUILDERS = {'scene': make_scene, 'path': make_path, 'mission/status': make_status,
            'mission_request': make_request}


def say(*words):
    print(*words, flush=True)


def publish(node):
    latched = {name: node.create_publisher(LATCHED[name], name, latched_qos())
               for name in LATCHED}
    for name, publisher in latched.items():
        publisher.publish(BUILDERS[name]())
    chatter = node.create_publisher(String, '/other/chatter', latched_qos())
    chatter.publish(String(data='outside the namespace'))
    say('latched')
    progress = node.create_publisher(MissionProgress, 'mission/progress', volatile_qos())
    while progress.get_subscription_count() == 0:
        time.sleep(0.02)
    time.sleep(0.3)
    for i in range(PROGRESS_COUNT):
        progress.publish(make_progress(i))
        say('sent', i)
        time.sleep(0.05)
    time.sleep(PAUSE_S)
    say('paused')
    for i in range(PROGRESS_COUNT, PROGRESS_COUNT + BURST_COUNT):
        progress.publish(make_progress(i))
        time.sleep(0.002)
    stray = node.create_publisher(Scene, 'scene', volatile_qos())
    stray.publish(Scene(mission_id='volatile, not recordable'))
    time.sleep(1.0)
    say('burst done')


def to_jsonable(value):
    if hasattr(value, 'get_fields_and_field_types'):
        return {f: to_jsonable(getattr(value, f)) for f in value.get_fields_and_field_types()}
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        return [to_jsonable(v) for v in (value.tolist() if hasattr(value, 'tolist') else value)]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    return value


def listen(node, topics_and_durability):
    def callback(topic):
        def on_message(msg):
            say(json.dumps({'topic': topic, 'msg': to_jsonable(msg)}))
        return on_message
    types = dict(LATCHED, **{'mission/progress': MissionProgress})
    for topic, durability in topics_and_durability:
        qos = latched_qos(50) if durability == 'latched' else volatile_qos()
        node.create_subscription(types[topic], topic, callback(topic), qos)
    say('ready')
    seen = set()
    while rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.05)
        for topic, _durability in topics_and_durability:
            for info in node.get_publishers_info_by_topic(node.resolve_topic_name(topic)):
                if (topic, bytes(info.endpoint_gid)) not in seen:
                    seen.add((topic, bytes(info.endpoint_gid)))
                    say(json.dumps({'qos': topic, 'node': info.node_name,
                                    'reliability': info.qos_profile.reliability.name,
                                    'durability': info.qos_profile.durability.name}))


def main():
    mode, namespace, *topics = sys.argv[1:]
    rclpy.init()
    node = rclpy.create_node(f'traffic_{mode}', namespace=namespace)
    threading.Thread(target=lambda: (sys.stdin.read(), rclpy.try_shutdown()), daemon=True).start()
    try:
        if mode == 'publish':
            publish(node)
            while rclpy.ok():
                time.sleep(0.1)
        else:
            listen(node, [tuple(t.split(':')) for t in topics])
    except Exception:  # noqa: BLE001 - a shutdown from the stdin thread ends the spin
        if rclpy.ok():
            raise
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()

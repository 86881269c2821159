"""Write a bag "another way": messages built with rclpy classes, serialized by rclpy.

Run as a subprocess by test_bags.py (so rclpy never loads into the pytest process):
``python bag_rclpy_writer.py SPEC.json``; ``python bag_rclpy_writer.py --check BAG`` instead decodes
every message of a bag with rclpy's own deserializer and prints a JSON summary. The spec lists every
message; ``mode`` is ``'reencode'`` (rclpy bytes decoded by rosbags and re-serialized with rosbags'
serializer) or ``'raw'`` (rclpy's bytes stored as they are). Either way rosbags' Writer writes the bag.

rclpy's serialize_message may append padding after the CDR payload (8 bytes for a JointState
whose velocity/effort are empty), which rosbags' strict deserializer rejects ("CDR message size
mismatch"), so the re-encoding decodes with rosbags' per-type deserializer and ignores the tail.
"""

from __future__ import annotations

import json
import math
import sys

from geometry_msgs.msg import Point, PolygonStamped, Pose, PoseArray, PoseStamped, Quaternion
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import Int32MultiArray, String

CLASSES = {'geometry_msgs/msg/PoseArray': PoseArray, 'geometry_msgs/msg/PolygonStamped': PolygonStamped,
           'sensor_msgs/msg/JointState': JointState, 'std_msgs/msg/Int32MultiArray': Int32MultiArray,
           'std_msgs/msg/String': String}

TS = get_typestore(Stores.ROS2_JAZZY)
NS = 10**9


def stamp(msg, ns: int) -> None:
    msg.header.stamp.sec = ns // NS
    msg.header.stamp.nanosec = ns % NS


def contacts_msg(ns: int, points, normals, frame: str) -> PoseArray:
    msg = PoseArray()
    stamp(msg, ns)
    msg.header.frame_id = frame
    for (x, y), (nx, ny) in zip(points, normals, strict=True):
        t = math.atan2(ny, nx)
        msg.poses.append(Pose(position=Point(x=x, y=y, z=0.0),
                              orientation=Quaternion(x=0.0, y=0.0, z=math.sin(t / 2), w=math.cos(t / 2))))
    return msg


def joint_msg(ns: int, names, positions) -> JointState:
    msg = JointState()
    stamp(msg, ns)
    msg.name = list(names)
    msg.position = [float(v) for v in positions]
    return msg


def reencode(data: bytes, msgtype: str) -> bytes:
    msgdef = TS.get_msgdef(msgtype)
    message, _ = msgdef.deserialize_cdr_le(memoryview(data)[4:], 0, msgdef.cls, TS)
    return bytes(TS.serialize_cdr(message, msgtype))


def main(*spec_paths: str) -> int:
    """Write the bag of each spec file (one process for several bags: rclpy's import is paid once)."""
    for spec_path in spec_paths:
        write(spec_path)
    return 0


def write(spec_path: str) -> None:
    """Write the bag a spec file describes."""
    with open(spec_path, encoding='utf-8') as handle:
        spec = json.load(handle)
    entries = []
    for item in spec['messages']:
        kind = item['kind']
        if kind == 'contacts':
            msg = contacts_msg(item['stamp'], item['points'], item['normals'], item['frame'])
            msgtype = 'geometry_msgs/msg/PoseArray'
        elif kind == 'joints':
            msg = joint_msg(item['stamp'], item['names'], item['positions'])
            msgtype = 'sensor_msgs/msg/JointState'
        elif kind == 'string':
            msg, msgtype = String(data=item['data']), 'std_msgs/msg/String'
        elif kind == 'pose':
            msg = PoseStamped()
            stamp(msg, item['stamp'])
            msg.header.frame_id = 'map'
            msgtype = 'geometry_msgs/msg/PoseStamped'
        else:
            raise ValueError(kind)
        data = bytes(serialize_message(msg))
        if spec['mode'] == 'reencode':
            data = reencode(data, msgtype)
        entries.append((item['topic'], msgtype, item['log'], data))
    plugin = StoragePlugin.MCAP if spec['storage'] == 'mcap' else StoragePlugin.SQLITE3
    with Writer(spec['out'], version=9, storage_plugin=plugin) as writer:
        conns = {}
        for topic, msgtype, log, data in entries:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=TS)
            writer.write(conns[topic], log, data)


def check(bag: str) -> int:
    """Decode every message with rclpy; print counts per topic and the first contact set and joint state."""
    out = {'counts': {}, 'contacts': None, 'joints': None, 'assignment': None, 'info': None}
    with Reader(bag) as reader:
        for conn, log, data in reader.messages():
            msg = deserialize_message(bytes(data), CLASSES[conn.msgtype])
            out['counts'][conn.topic] = out['counts'].get(conn.topic, 0) + 1
            if conn.msgtype == 'geometry_msgs/msg/PoseArray' and out['contacts'] is None:
                out['contacts'] = {'stamp': [msg.header.stamp.sec, msg.header.stamp.nanosec], 'log': log,
                                   'frame': msg.header.frame_id,
                                   'points': [[p.position.x, p.position.y, p.position.z] for p in msg.poses]}
            elif conn.msgtype == 'sensor_msgs/msg/JointState' and out['joints'] is None:
                out['joints'] = dict(zip(msg.name, [float(v) for v in msg.position], strict=True))
            elif conn.msgtype == 'std_msgs/msg/Int32MultiArray' and out['assignment'] is None:
                out['assignment'] = [int(v) for v in msg.data]
            elif conn.msgtype == 'std_msgs/msg/String' and out['info'] is None:
                out['info'] = msg.data
    print(json.dumps(out))
    return 0


if __name__ == '__main__':
    sys.exit(check(sys.argv[2]) if sys.argv[1] == '--check' else main(*sys.argv[1:]))

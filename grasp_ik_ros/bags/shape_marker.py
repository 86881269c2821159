"""An object's shape in a bag: a ``visualization_msgs/msg/Marker`` TRIANGLE_LIST (what RViz and Foxglove draw).

Writing: the mesh's triangles as ``points`` (each consecutive three one triangle, counter-clockwise
seen from outside), ``header.frame_id`` the shape's frame, identity pose, unit scale, one grey
colour, ``ns`` ``'grasp_examples'``, ``id`` 0, action ADD. Reading: the message must be a TRIANGLE_LIST
with a multiple of three points; its pose and scale are applied to the points; the points are welded
into a :class:`~grasp_ik_ros.core.shapes.Shape` (``Shape.from_triangle_list``), which validates the
mesh (closed, no degenerate triangle, finite) and names what is wrong.

The bag code builds messages with rosbags; the node's conversions are the shapes helper's in
:mod:`grasp_ik_ros.ros.messages` (the field names are the same, so one reader serves both).
"""

from __future__ import annotations

import numpy as np

from grasp_ik_ros.core.shapes import Shape
from grasp_ik_ros.errors import GraspIKError

MARKER = 'visualization_msgs/msg/Marker'
#: ``visualization_msgs/msg/Marker.TRIANGLE_LIST``.
TRIANGLE_LIST = 11
#: ``visualization_msgs/msg/Marker.ADD``.
ADD = 0
#: The marker's colour (r, g, b, a).
COLOUR = (0.6, 0.6, 0.6, 1.0)


def _quaternion_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    q = np.array([x, y, z, w], dtype=float)
    norm = np.linalg.norm(q)
    if not np.isfinite(norm) or norm == 0.0:
        raise ValueError(f'the marker pose has an invalid quaternion {q.tolist()}')
    x, y, z, w = q / norm
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def marker_from_shape(shape: Shape, stamp, types):
    """The shape as a Marker TRIANGLE_LIST in its frame (``types``: :data:`grasp_ik_ros.bags.topics.ROSBAGS`)."""
    new = types.new
    points = [new('geometry_msgs/msg/Point', x=float(p[0]), y=float(p[1]), z=float(p[2]))
              for p in shape.triangle_list()]
    r, g, b, a = COLOUR
    return new(MARKER,
               header=new('std_msgs/msg/Header', stamp=stamp, frame_id=shape.frame_id),
               ns='grasp_examples', id=0, type=TRIANGLE_LIST, action=ADD,
               pose=new('geometry_msgs/msg/Pose',
                        position=new('geometry_msgs/msg/Point', x=0.0, y=0.0, z=0.0),
                        orientation=new('geometry_msgs/msg/Quaternion', x=0.0, y=0.0, z=0.0, w=1.0)),
               scale=new('geometry_msgs/msg/Vector3', x=1.0, y=1.0, z=1.0),
               color=new('std_msgs/msg/ColorRGBA', r=r, g=g, b=b, a=a),
               lifetime=new('builtin_interfaces/msg/Duration', sec=0, nanosec=0), frame_locked=False,
               points=points, colors=[], texture_resource='',
               texture=new('sensor_msgs/msg/CompressedImage',
                           header=new('std_msgs/msg/Header', stamp=stamp, frame_id=''), format='',
                           data=np.zeros(0, dtype=np.uint8)),
               uv_coordinates=[], text='', mesh_resource='',
               mesh_file=new('visualization_msgs/msg/MeshFile', filename='', data=np.zeros(0, dtype=np.uint8)),
               mesh_use_embedded_materials=False)


def shape_from_marker(msg) -> Shape:
    """The shape of a Marker TRIANGLE_LIST, pose and scale applied, in the header's frame.

    Raises:
        ValueError: not a TRIANGLE_LIST, a point count that is not a multiple of 3, NaN, a zero scale,
            or a mesh the shape validation refuses (the reason).
    """
    if int(msg.type) != TRIANGLE_LIST:
        raise ValueError(f'the shape marker has type {int(msg.type)}, not TRIANGLE_LIST ({TRIANGLE_LIST}): give '
                         'the mesh as a triangle list (each consecutive three points one triangle)')
    pts = np.array([[p.x, p.y, p.z] for p in msg.points], dtype=float).reshape(-1, 3)
    if len(pts) == 0 or len(pts) % 3:
        raise ValueError(f'the shape marker has {len(pts)} points: a triangle list needs a positive multiple of 3')
    scale = np.array([msg.scale.x, msg.scale.y, msg.scale.z], dtype=float)
    if not np.all(np.isfinite(scale)) or np.any(scale == 0.0):
        raise ValueError(f'the shape marker has scale {scale.tolist()}: every component must be finite and non-zero')
    o = msg.pose.orientation
    rot = _quaternion_matrix(o.x, o.y, o.z, o.w)
    p = msg.pose.position
    pts = (pts * scale) @ rot.T + np.array([p.x, p.y, p.z], dtype=float)
    try:
        return Shape.from_triangle_list(pts, frame_id=str(msg.header.frame_id))
    except GraspIKError as exc:
        raise ValueError(f'the shape marker is not a usable mesh: {exc}') from None

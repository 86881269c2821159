"""No key of a shape is silently ignored (issue 25 item 5): every level names the key, its path and the valid keys.

Before, ``{"box": {...}, "pose": {...}}`` (the pose beside the box instead of inside it) gave a box at the
origin without a word, and the distance check that followed blamed the contacts.
"""

import pytest

from grasp_ik_ros.core.keys import key_problem
from grasp_ik_ros.core.shapes import MAX_TRIANGLES, MAX_VERTICES, Shape, shape_from_dict
from grasp_ik_ros.errors import InvalidShapeError

BOX = {'size': [0.1, 0.1, 0.1]}
POSE = {'position': [0.5, 0.0, 0.2]}


@pytest.mark.parametrize('data, needle', [
    ({'box': BOX, 'pose': POSE}, 'shape.pose: "pose" belongs inside "box", not in "shape"'),
    ({'sphere': {'radius': 0.1}, 'segments': 16}, 'shape.segments: "segments" belongs inside "sphere"'),
    ({'box': BOX, 'position': [1, 2, 3]}, 'shape.position: "position" belongs inside "pose" (inside "box")'),
    ({'box': dict(BOX, position=[1, 2, 3])}, 'shape.box.position: "position" belongs inside "shape.box.pose"'),
    ({'box': dict(BOX, frame_id='obj')}, 'shape.box.frame_id: "frame_id" belongs in "shape", beside "box"'),
    ({'box': dict(BOX, pose=dict(POSE, size=[1, 1, 1]))},
     'shape.box.pose.size: "size" belongs inside "shape.box", beside "pose"'),
    ({'box': dict(BOX, pose={'postion': [0, 0, 0]})},
     'shape.box.pose.postion: unknown key "postion" (did you mean "position"?); valid in "shape.box.pose": '
     'position, orientation'),
    ({'box': {'sise': [0.1, 0.1, 0.1]}}, 'shape.box.sise: unknown key "sise" (did you mean "size"?); valid in '
                                         '"shape.box": size, pose'),
    ({'box': BOX, 'colour': 'red'}, 'shape.colour: unknown key "colour"; valid in "shape": frame_id, vertices, faces, '
                                    'box, cylinder, sphere, ellipsoid, capsule'),
    ({'box': dict(BOX, segments=8)}, 'shape.box.segments: a box is exact: it takes no "segments"'),
    ({'vertices': [[0, 0, 0]], 'faces': [[0, 0, 0]], 'pose': POSE}, 'shape.pose: "pose" belongs inside a primitive '
                                                                     'only: a mesh takes none'),
    ({'box': BOX, 'sphere': {'radius': 1}}, 'shape: a shape is a mesh or exactly one primitive, got 2 primitives'),
    ({'box': BOX, 'vertices': [], 'faces': []}, 'shape: a shape is a mesh or one primitive, not both'),
    ({'cylinder': {'radius': 0.1}}, 'shape.cylinder lacks length'),
])
def test_every_level_names_the_key_its_path_and_the_valid_keys(data, needle):
    with pytest.raises(InvalidShapeError) as info:
        shape_from_dict(data)
    assert needle in str(info.value) and '\n' not in str(info.value)


def test_the_path_is_the_callers():
    with pytest.raises(InvalidShapeError, match=r'^obstacles\[2\]\.pose: "pose" belongs inside "box"'):
        shape_from_dict({'box': BOX, 'pose': POSE}, path='obstacles[2]')


def test_the_valid_forms_are_still_read():
    shape = shape_from_dict({'box': dict(BOX, pose=POSE), 'frame_id': 'obj'})
    assert shape.frame_id == 'obj' and shape.centroid[0] == pytest.approx(0.5, rel=1e-12)


def test_key_problem_is_none_for_valid_keys_and_names_the_first_wrong_one():
    assert key_problem({'a': 1, 'b': 2}, ('a', 'b')) is None
    assert key_problem({'a': 1, 'c': 2}, ('a', 'b'), 'x') == 'x.c: unknown key "c"; valid in "x": a, b'
    assert key_problem({'c': 2}, ('a',), '', {'c': 'inside "y"'}) == \
        'c: "c" belongs inside "y", not in the top level (valid in the top level: a)'


def test_meshes_over_the_limits_are_refused_before_any_array_is_made():
    too_many = [[0, 1, 2]] * (MAX_TRIANGLES + 1)
    with pytest.raises(InvalidShapeError) as info:
        Shape.mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], too_many)
    assert f'{MAX_TRIANGLES + 1} triangles; at most {MAX_TRIANGLES} are accepted (MAX_TRIANGLES)' in str(info.value)
    with pytest.raises(InvalidShapeError, match=f'at most {MAX_VERTICES} are accepted .MAX_VERTICES.'):
        Shape.mesh([[0.0, 0.0, 0.0]] * (MAX_VERTICES + 1), [[0, 1, 2]] * 4)
    with pytest.raises(InvalidShapeError, match='MAX_TRIANGLES'):
        Shape.from_triangle_list([[0.0, 0.0, 0.0]] * (3 * MAX_TRIANGLES + 3))

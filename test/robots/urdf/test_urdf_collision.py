"""Collision geometry of URDF robots: the check against an independent reference on the real meshes, URIs, SRDF."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from urdf_helpers import example_robot, write

from grasp_ik_ros.bench.collisions import MeshReference, box_depth, shape_depth
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.shapes import Shape, pose_matrix
from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.robots.urdf.collision import OBJECT as OBJECT_NAME
from grasp_ik_ros.robots.urdf.collision import PAD_TOLERANCE
from grasp_ik_ros.robots.urdf.examples import example_files, example_robot_data_dir
from grasp_ik_ros.robots.urdf.packages import UnresolvedUri, resolve_uri
from grasp_ik_ros.robots.urdf.robot import UrdfRobot

SHARE = example_robot_data_dir().parents[1]


def reference(name: str) -> MeshReference:
    urdf, _hand = example_files(name)
    text = urdf if isinstance(urdf, str) else urdf.read_text()
    robot = example_robot(name)
    return MeshReference(text, SHARE, robot.base_frame)


@pytest.mark.parametrize('name, count, spread', [('panda', 60, 0.12), ('ur5_allegro', 30, 0.3)])
def test_obstacle_check_agrees_with_the_meshes(name, count, spread):
    """A box near the hand, random postures: every link the real meshes put > 0.5 mm inside is caught.

    The check's meshes are convex hulls (they contain the meshes), so it may also flag a link the
    mesh keeps clear, never the other way round; primitives (boxes, spheres) agree both ways.
    """
    robot = example_robot(name)
    ref = reference(name)
    rng = np.random.default_rng(3)
    caught = clear = 0
    for _ in range(count):
        q = rng.uniform(robot.lower, robot.upper)
        hand = robot.fingertips(q).points.mean(axis=0)
        size = rng.uniform(0.05, 0.3, 3)
        pose = pose_matrix(hand + rng.uniform(-spread, spread, 3))
        box = Shape.box(size, pose, frame_id=robot.base_frame)
        found = {h.first: h for h in robot.collision.check(q, obstacles=(box,), clearance=False).collisions
                 if h.second == 'obstacle 0'}
        depths: dict[str, float] = {}
        for link, _pose, pts, _mesh in ref.placed(robot.as_dict(q)):
            depths[link] = max(depths.get(link, -1.0), box_depth(pts, size, pose))
        for link, depth in depths.items():
            if depth > 5e-4:
                assert link in found, f'{link} is {depth * 1e3:.1f} mm inside the box by the meshes, not caught'
        caught += bool(found)
        clear += not found
        for link, hit in found.items():
            assert depths[link] <= -hit.distance + 1e-4, f'{link}: the mesh is deeper than its hull'
    assert caught >= count // 5 and clear >= count // 5, (caught, clear)  # both kinds of posture were met


def test_self_collisions_skip_adjacent_and_srdf_pairs():
    robot = example_robot('panda')
    model = robot.collision
    links = [(model.geometries[i].link, model.geometries[j].link) for i, j in model.self_pairs]
    assert ('panda_link6', 'panda_link7') not in links and ('panda_hand', 'panda_leftfinger') not in links
    assert ('panda_link0', 'panda_hand') in links and ('panda_link2', 'panda_leftfinger') in links
    assert model.check(robot.home()).collisions == []
    for name in ('panda', 'ur5_allegro'):
        r = example_robot(name)
        assert r.collision.check(r.home()).collisions == [], name
    found = False
    rng = np.random.default_rng(5)
    for _ in range(200):
        q = rng.uniform(robot.lower, robot.upper)
        hits = model.check(q, clearance=False).collisions
        if hits:
            found = True
            assert all(frozenset((h.first, h.second)) not in _srdf_pairs() for h in hits)
            assert robot.extra_violations(q, _far_contacts(robot), (0, 1))
    assert found


def _srdf_pairs():
    from grasp_ik_ros.robots.urdf.srdf import disabled_pairs

    return disabled_pairs(example_robot_data_dir() / 'panda_description/srdf/panda.srdf')


def _far_contacts(robot):
    return ContactSet.create(np.array([[5.0, 0, 0], [5.0, 0.1, 0]]), np.array([[0, 1.0, 0], [0, -1.0, 0]]),
                             frame_id=robot.base_frame, spatial=True)


def test_an_answer_keeps_clear_of_the_object_and_the_table():
    """Held-out objects of the 3-D demonstrator on a table: answers clear by the meshes, else a reason."""
    from grasp_ik_ros.bags.solver import load_solver
    from grasp_ik_ros.sim.demonstrator3d import Demonstrator3D

    robot = example_robot('panda')
    ref = reference('panda')
    solver, _report = load_solver(robot=robot)
    held = Demonstrator3D(robot, seed=0).held_out_queries(4, seed=1)
    solved = 0
    for h in held:
        contacts = h.contacts
        lo, hi = contacts.shape.bounds
        size = [hi[0] - lo[0] + 0.2, hi[1] - lo[1] + 0.2, 0.02]
        pose = pose_matrix([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2] - 0.01])
        contacts.meta['obstacles'] = (Shape.box(size, pose, frame_id=robot.base_frame),)
        result = solver.solve(contacts)
        if not result.success:
            assert 'inside' in result.reason or 'collide' in result.reason, result.reason
            continue
        solved += 1
        report = result.stats['collision']
        assert report['collisions'] == [] and report['clearance_m'] is not None and ' / ' in report['pair']
        q = np.array(result.positions)
        pads = {robot.fingers[i].tip_link: contacts.points[result.assignment[i]] for i in range(robot.n_fingers)}
        for link, _pose, pts, _mesh in ref.placed(robot.as_dict(q)):
            assert box_depth(pts, size, pose) <= 1e-3, f'{link} inside the table'
            depth = shape_depth(pts, contacts.shape)
            near_contact = link in pads and np.min(np.linalg.norm(pts - pads[link], axis=1)) < 0.02
            if not near_contact:
                assert depth <= 1e-3, f'{link} is {depth * 1e3:.1f} mm inside the object'
    assert solved >= 1


def test_every_candidate_colliding_names_the_pair():
    from grasp_ik_ros.bags.solver import load_solver
    from grasp_ik_ros.sim.demonstrator3d import Demonstrator3D

    robot = example_robot('panda')
    solver, _report = load_solver(robot=robot)
    h = Demonstrator3D(robot, seed=0).held_out_queries(1, seed=2)[0]
    centre = h.contacts.points.mean(axis=0)
    # a wall through the grasp, every contact kept outside it: the hand cannot reach round it
    h.contacts.meta['obstacles'] = (Shape.box([0.6, 0.6, 0.6], pose_matrix(centre + [0, 0, 0.33]),
                                              frame_id=robot.base_frame),
                                    Shape.box([0.6, 0.6, 0.6], pose_matrix(centre - [0, 0, 0.33]),
                                              frame_id=robot.base_frame))
    result = solver.solve(h.contacts)
    assert not result.success
    assert 'inside obstacle' in result.reason and 'panda_' in result.reason, result.reason


PANDA_LINK = ('<link name="{name}"><collision><origin xyz="0 0 0.1"/><geometry>{geometry}</geometry></collision>'
              '</link>')


def _two_links(tmp_path, geometry: str) -> str:
    body = (PANDA_LINK.format(name='base', geometry='<box size="0.1 0.1 0.1"/>')
            + PANDA_LINK.format(name='tip', geometry=geometry)
            + '<joint name="j" type="revolute"><parent link="base"/><child link="tip"/><origin xyz="0 0 0.3"/>'
              '<axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')
    hand = tmp_path / 'hand.yaml'
    hand.write_text('base_frame: base\nfingers:\n  - {name: f, tip_link: tip, contact_offset: [0, 0, 0.2]}\n')
    return str(write(tmp_path, body)), str(hand)


def _mesh(path):
    import trimesh

    trimesh.creation.box([0.02, 0.02, 0.02]).export(str(path))


def test_uris_resolve_the_ros_way(tmp_path, monkeypatch):
    pkg = tmp_path / 'pkgs' / 'my_robot' / 'meshes'
    pkg.mkdir(parents=True)
    for ext in ('stl', 'obj', 'dae'):
        _mesh(pkg / f'tip.{ext}')
    with pytest.raises(UnresolvedUri, match="package 'my_robot' not found.*--package-dir"):
        resolve_uri('package://my_robot/meshes/tip.stl')
    assert resolve_uri('package://my_robot/meshes/tip.stl', package_dirs=[tmp_path / 'pkgs']).is_file()
    monkeypatch.setenv('ROS_PACKAGE_PATH', str(tmp_path / 'pkgs'))
    assert resolve_uri('package://my_robot/meshes/tip.stl').is_file()
    monkeypatch.delenv('ROS_PACKAGE_PATH')
    prefix = tmp_path / 'install'
    (prefix / 'share').mkdir(parents=True)
    (prefix / 'share' / 'my_robot').symlink_to(tmp_path / 'pkgs' / 'my_robot')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))
    assert resolve_uri('package://my_robot/meshes/tip.obj').is_file()
    assert resolve_uri(f'file://{pkg}/tip.dae').is_file()
    assert resolve_uri('meshes/tip.stl', base_dir=tmp_path / 'pkgs' / 'my_robot').is_file()
    with pytest.raises(UnresolvedUri, match='unsupported URI scheme'):
        resolve_uri('http://example.com/tip.stl')
    for ext in ('stl', 'obj', 'dae'):
        urdf, hand = _two_links(tmp_path, f'<mesh filename="package://my_robot/meshes/tip.{ext}"/>')
        robot = UrdfRobot.from_files(urdf, hand)
        assert robot.collision.notes == () and robot.collision.links == ('base', 'tip'), ext
        g = robot.collision.geometries[1]
        assert g.radius == pytest.approx(np.sqrt(3) * 0.01, rel=1e-6), ext


def test_bad_geometry_leaves_its_link_unchecked_and_says_so(tmp_path):
    bad = tmp_path / 'bad.stl'
    bad.write_bytes(b'solid nothing\nfacet normal 0 0 1\nendsolid\n')
    for geometry, said in [('<mesh filename="package://nowhere/tip.stl"/>', "package 'nowhere' not found"),
                           (f'<mesh filename="file://{bad}"/>', 'bad.stl'),
                           ('<box size="0.1 -1 0.1"/>', 'box size'),
                           ('<capsule radius="1" length="2"/>', 'none of box, cylinder, sphere, mesh')]:
        urdf, hand = _two_links(tmp_path, geometry)
        robot = UrdfRobot.from_files(urdf, hand)
        assert robot.collision.links == ('base',)
        assert len(robot.collision.notes) >= 1 and said in robot.collision.notes[0], robot.collision.notes
        assert '\n' not in robot.collision.notes[0] and 'not checked' in robot.collision.notes[0]


def test_a_urdf_without_collision_elements_loads_and_says_so(tmp_path):
    body = ('<link name="base"/><link name="tip"/><joint name="j" type="revolute"><parent link="base"/>'
            '<child link="tip"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')
    hand = tmp_path / 'hand.yaml'
    hand.write_text('base_frame: base\nfingers:\n  - {name: f, tip_link: tip, contact_offset: [0, 0, 0.2]}\n')
    robot = UrdfRobot.from_files(write(tmp_path, body), hand)
    assert 'no usable <collision> elements: no collision check' in robot.collision.notes[0]
    contacts = ContactSet.create(np.array([[0, 0, 0.2]]), np.array([[0, 0, 1.0]]), frame_id='base', spatial=True)
    assert robot.check_report(np.zeros(1), contacts, (0,))['collision']['notes'] == list(robot.collision.notes)


def test_a_broken_srdf_is_one_clear_line(tmp_path):
    urdf, hand = _two_links(tmp_path, '<box size="0.02 0.02 0.02"/>')
    for text, said in [('<robot><disable_collisions link1="a"/></robot>', 'lacks link1 or link2'),
                       ('<robot><unclosed></robot>', 'not valid XML'),
                       ('<srdf/>', 'the root element is <srdf>')]:
        with pytest.raises(RobotDescriptionError, match=said) as info:
            UrdfRobot.from_files(urdf, hand, srdf=text)
        assert '\n' not in str(info.value)
    with pytest.raises(RobotDescriptionError, match='does not exist'):
        UrdfRobot.from_files(urdf, hand, srdf=tmp_path / 'missing.srdf')


def test_srdf_disables_a_pair(tmp_path):
    body = (PANDA_LINK.format(name='base', geometry='<box size="0.1 0.1 0.1"/>')
            + PANDA_LINK.format(name='mid', geometry='<box size="0.02 0.02 0.02"/>')
            + PANDA_LINK.format(name='tip', geometry='<sphere radius="0.05"/>')
            + '<joint name="j1" type="revolute"><parent link="base"/><child link="mid"/><origin xyz="0 0 0.3"/>'
              '<axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>'
            + '<joint name="j2" type="revolute"><parent link="mid"/><child link="tip"/><origin xyz="0 0 0.3"/>'
              '<axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>')
    hand = tmp_path / 'hand.yaml'
    hand.write_text('base_frame: base\nfingers:\n  - {name: f, tip_link: tip, contact_offset: [0, 0, 0.2]}\n')
    urdf = write(tmp_path, body)
    robot = UrdfRobot.from_files(urdf, hand)
    assert [(robot.collision.geometries[i].link, robot.collision.geometries[j].link)
            for i, j in robot.collision.self_pairs] == [('base', 'tip')]
    q = np.array([2.6, 2.6])  # the tip folded back onto the base
    assert robot.collision.violations(q) == [] or 'base and tip collide' in robot.collision.violations(q)[0]
    quiet = UrdfRobot.from_files(urdf, hand, srdf='<robot><disable_collisions link1="tip" link2="base"/></robot>')
    assert len(quiet.collision.self_pairs) == 0


def test_the_pads_may_touch_the_object_at_their_contacts_only():
    robot = example_robot('panda')
    q = robot.home().copy()
    tips = robot.fingertips(q)
    mid = tips.points.mean(axis=0)
    gap = float(np.linalg.norm(tips.points[0] - tips.points[1]))
    axis = (tips.points[0] - tips.points[1]) / gap
    # a cube between the pads, touching both at their contacts
    rot = np.linalg.qr(np.column_stack([axis, [0, 0, 1], [1, 0, 0]]))[0]
    cube = Shape.box([gap, gap, gap], np.block([[rot, mid[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]),
                     frame_id=robot.base_frame)
    contacts = ContactSet.create(tips.points, -tips.pressing, frame_id=robot.base_frame, spatial=True)
    contacts = contacts.with_shape(cube.to_dict(), 1e-3)
    assert robot.extra_violations(q, contacts, (0, 1)) == []
    # the same cube 3 mm wider: the pads are inside it by 1.5 mm, more than the pads' tolerance
    wide = Shape.box([gap + 3e-3, gap, gap], cube_pose(rot, mid), frame_id=robot.base_frame)
    pressed = ContactSet.create(tips.points, -tips.pressing, frame_id=robot.base_frame, spatial=True)
    pressed = pressed.with_shape(wide.to_dict(), 5e-3)
    found = robot.extra_violations(q, pressed, (0, 1))
    assert any('panda_leftfinger is 1.5 mm inside the object' in v for v in found), found
    assert PAD_TOLERANCE == pytest.approx(1e-3)


def cube_pose(rot, mid):
    return np.block([[rot, mid[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]])


def _l_shape(robot, center) -> Shape:
    """A non-convex L-shaped block (two boxes welded: 12 vertices) around ``center``."""
    x = [0.0, 0.06, 0.12]
    y = [0.0, 0.06, 0.12]
    verts, faces = [], []
    # an L in the xy plane extruded along z: the outline, then two caps (triangulated by hand)
    outline = [(x[0], y[0]), (x[2], y[0]), (x[2], y[1]), (x[1], y[1]), (x[1], y[2]), (x[0], y[2])]
    for z in (0.0, 0.08):
        verts += [(px, py, z) for px, py in outline]
    bottom = [(0, 2, 1), (0, 3, 2), (0, 4, 3), (0, 5, 4)]
    faces += bottom + [(a + 6, c + 6, b + 6) for a, b, c in bottom]
    for i in range(6):
        j = (i + 1) % 6
        faces += [(i, j, j + 6), (i, j + 6, i + 6)]
    v = np.array(verts) - [0.06, 0.06, 0.04] + center
    return Shape.mesh(v, np.array(faces), frame_id=robot.base_frame)


@pytest.mark.parametrize('name', ['panda', 'ur5_allegro'])
def test_the_broad_phase_skips_no_pair_the_distances_find(name):
    """The check finds the collisions fcl finds on every pair (convex and L-shaped objects, a table near the hand).

    The bounds are at most the signed distances: each geometry's bounding box against a convex shape's face
    planes, two geometries' boxes by their separating axes. The same table as another Shape object is one cached
    geometry.
    """
    import fcl

    robot = example_robot(name)
    model = robot.collision
    rng = np.random.default_rng(11)
    found = 0
    for trial in range(30):
        q = rng.uniform(robot.lower, robot.upper)
        hand = robot.fingertips(q).points.mean(axis=0)
        where = hand + rng.uniform(-0.08, 0.08, 3)
        shape = (_l_shape(robot, where) if trial % 2 else
                 Shape.cylinder(rng.uniform(0.02, 0.08), rng.uniform(0.05, 0.2), pose_matrix(where),
                                frame_id=robot.base_frame))
        table = Shape.box([1.5, 1.5, 0.02], pose_matrix([0.3, 0.0, hand[2] - rng.uniform(-0.05, 0.2)]),
                          frame_id=robot.base_frame)
        placed = model.placements(q)
        brute = set()
        for label, sh in ((OBJECT_NAME, shape), ('obstacle 0', table)):
            obj, convex, _c, _r, planes = model._shape_entry(sh)
            assert convex == (sh is table or trial % 2 == 0) and (planes is None) == (not convex)
            bound = model._plane_gaps(placed, planes) if convex else None
            for g, geometry in enumerate(model.geometries):
                pose = placed[g]
                geometry.fcl.setTransform(fcl.Transform(pose[:3, :3], pose[:3, 3]))
                d = model._shape_distance(geometry.fcl, obj, convex, sh, pose)
                assert bound is None or bound[g] <= d + 1e-9 * max(1.0, abs(d)), (geometry.link, label, bound[g], d)
                allowed = PAD_TOLERANCE if label == OBJECT_NAME and model.pad[g] else 1e-6
                if d < -allowed:
                    brute.add((geometry.link, label))
        i, j = model.self_pairs[:, 0], model.self_pairs[:, 1]
        boxes = model._box_gaps(placed, i, j)
        for k, (a, b) in enumerate(zip(i.tolist(), j.tolist())):
            d = fcl.distance(model.geometries[a].fcl, model.geometries[b].fcl,
                             fcl.DistanceRequest(enable_signed_distance=True), fcl.DistanceResult())
            assert boxes[k] <= d + 1e-9 * max(1.0, abs(d)), (model.geometries[a].link, model.geometries[b].link)
            if d < -1e-6:
                brute.add((model.geometries[a].link, model.geometries[b].link))
        hits = model.check(q, shape, (table,), clearance=False, pads={}).collisions
        assert {(h.first, h.second) for h in hits} == brute
        found += bool(brute)
    assert found >= 5, found
    a = Shape.box([1.0, 1.0, 0.02], pose_matrix([0.4, 0, -0.01]), frame_id=robot.base_frame)
    b = Shape.box([1.0, 1.0, 0.02], pose_matrix([0.4, 0, -0.01]), frame_id=robot.base_frame)
    assert model._shape_entry(a)[0] is model._shape_entry(b)[0]



def test_a_pad_touches_at_its_contact_only_beyond_that_it_keeps_to_the_tolerance(monkeypatch):
    """The Allegro's distal box (the ring finger's pad with its tip sphere) against a face tilted about the pad.

    (The answer of bench.collisions's UR5 + Allegro with the ring finger's distal box 1.2 mm inside.)

    Tilted by 8 degrees the box's far end is 1.5 mm inside the object 20 mm or more from the contact: the pad's
    tilt allowance (1 mm + its bounding radius times the tilt's sine) alone would pass it, the rule does not, and
    the independent mesh check (its pads' dense samples beyond PAD_REACH) agrees. At 3 degrees, the face even
    pressed 1.5 mm further in (the pad deeper than 1 mm near its contact, within its allowance), it passes: the
    reference finds its points beyond the reach at most 0.7 mm inside.
    """
    from grasp_ik_ros.robots.urdf import collision

    robot = example_robot('ur5_allegro')
    urdf, _hand = example_files('ur5_allegro')
    text = urdf if isinstance(urdf, str) else urdf.read_text()
    ref = MeshReference(text, SHARE, robot.base_frame, dense=robot.collision.pad_bodies())
    q = robot.home().copy()
    q[robot.index('joint_11.0')] = robot.lower[robot.index('joint_11.0')]  # the middle phalanx away from the face
    tips = robot.fingertips(q)
    k = [f.tip_link for f in robot.fingers].index('link_11.0_tip')
    model = robot.collision
    box = next(i for i, g in enumerate(model.geometries) if g.link == 'link_11.0')
    axes = model.placements(q)[box][:3, :3]  # the pad presses along the box's x
    assert np.allclose(axes[:, 0], tips.pressing[k], atol=1e-9)
    verdicts = {}
    for degrees, push in ((3.0, 0.0), (3.0, 1.5e-3), (8.0, 0.0)):
        a = np.radians(degrees)
        inward = np.cos(a) * axes[:, 0] - np.sin(a) * axes[:, 2]  # the box's far end (its -z) comes closer
        rot = np.column_stack([inward, axes[:, 1], np.cross(inward, axes[:, 1])])
        pose = cube_pose(rot, tips.points[k] + (0.05 - push) * inward)  # the object's -x face through the contact
        obj = Shape.box([0.1, 0.034, 0.1], pose, frame_id=robot.base_frame)  # no wider than the finger
        normals = -tips.pressing
        normals[k] = -inward
        contacts = ContactSet.create(tips.points, normals, frame_id=robot.base_frame, spatial=True)
        contacts = contacts.with_shape(obj.to_dict())  # (the other fingers' contacts are not on it)
        found = [v for v in robot.extra_violations(q, contacts, tuple(range(robot.n_fingers)))
                 if v.startswith('link_11.0 ')]
        parts = [np.vstack([pts, more @ t[:3, :3].T + t[:3, 3]])  # the pad: the distal box and its tip sphere
                 for (link, t, pts, _mesh), more in zip(ref.placed(robot.as_dict(q)), ref.dense)
                 if link in ('link_11.0', 'link_11.0_tip')]
        pts = np.vstack(parts)
        near = np.linalg.norm(pts - tips.points[k], axis=1) <= collision.PAD_REACH
        verdicts[degrees, push] = (found, shape_depth(pts[~near], obj), shape_depth(pts[near], obj))
        with monkeypatch.context() as m:
            m.setattr(collision, 'PAD_REACH', 1.0)  # the tilt allowance alone
            verdicts[degrees, push] += ([v for v in robot.extra_violations(q, contacts, tuple(range(robot.n_fingers)))
                                         if v.startswith('link_11.0 ')],)
    for key in ((3.0, 0.0), (3.0, 1.5e-3)):
        found, far, _near, alone = verdicts[key]
        assert found == [] and alone == [] and far <= 0.8e-3, (key, verdicts[key])
    assert verdicts[3.0, 1.5e-3][2] > 1.5e-3  # near its contact the pad is deeper than PAD_TOLERANCE
    tilted, far, _near, alone = verdicts[8.0, 0.0]
    assert far > 1.3e-3 and alone == [], verdicts[8.0, 0.0]
    assert len(tilted) == 1 and tilted[0].startswith('link_11.0 is 1.5 mm inside the object 20 mm or more from '
                                                     'its contact'), tilted


def _dense_box_surface(size, spacing):
    half, out = 0.5 * np.asarray(size, dtype=float), []
    for axis in range(3):
        u, v = (a for a in range(3) if a != axis)
        gu, gv = np.meshgrid(np.linspace(-half[u], half[u], int(2 * half[u] / spacing) + 2),
                             np.linspace(-half[v], half[v], int(2 * half[v] / spacing) + 2), indexing='ij')
        for sign in (-1.0, 1.0):
            p = np.zeros((gu.size, 3))
            p[:, axis], p[:, u], p[:, v] = sign * half[axis], gu.ravel(), gv.ravel()
            out.append(p)
    return np.vstack(out)


def _dense_sphere_surface(radius, spacing):
    count = int(4 * np.pi * radius ** 2 / spacing ** 2)
    k = np.arange(count) + 0.5
    z = 1.0 - 2.0 * k / count
    phi = np.pi * (1.0 + 5 ** 0.5) * k
    rho = np.sqrt(1.0 - z * z)
    return radius * np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def test_the_depth_beyond_the_reach_is_exact_where_dense_samples_can_tell():
    """depth_beyond against 0.2 mm samples of the surface: the same verdicts, a refusal's depth a surface point's.

    (Wherever the samples' deepest point beyond the reach is more than their spacing from the limit.)

    The Allegro's distal box and tip sphere near a box's face, random poses, the contact a point of the pad's
    surface: d2f8ea4's case, a pad deep near its contact whose deepest point beyond the reach is on the reach's
    sphere (within 0.5 mm of it; on a strip there 300 random samples may miss), is 13 of the 54 refusals.
    """
    from grasp_ik_ros.robots.urdf.collision import _planes, _surface_cells, depth_beyond

    rng = np.random.default_rng(5)
    obj = Shape.box([0.1, 0.08, 0.06], np.eye(4))
    planes = _planes(np.asarray(obj.vertices, dtype=float), np.asarray(obj.faces))

    def depth(points):
        return -np.max(points @ planes[:, :3].T - planes[:, 3], axis=1)

    spacing, limit, counts = 2e-4, 1e-3, {'refused': 0, 'passed': 0, 'close': 0, 'at the reach': 0}
    for trial in range(90):
        drawing = ('sphere', 0.012) if trial % 3 == 0 else ('box', (0.0196, 0.0275, 0.0267))
        local = _dense_box_surface(drawing[1], spacing) if drawing[0] == 'box' else \
            _dense_sphere_surface(drawing[1], spacing)
        rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        pose = cube_pose(rot, np.array([0.05 + rng.uniform(0.004, 0.02), rng.uniform(-0.03, 0.03),
                                        rng.uniform(-0.02, 0.02)]))
        contact = pose[:3, :3] @ local[rng.integers(len(local))] + pose[:3, 3]  # on its surface
        reach = 0.02 if drawing[0] == 'box' else 0.015
        got = depth_beyond(_surface_cells(drawing), pose, contact, reach, limit, depth)
        pts = local @ rot.T + pose[:3, 3]
        far = np.linalg.norm(pts - contact, axis=1)
        beyond = pts[far > reach]
        dense = float(np.max(depth(beyond))) if len(beyond) else -np.inf
        if dense > limit + spacing:  # refused: is its deepest point beyond the reach on the reach's sphere?
            counts['at the reach'] += far[far > reach][np.argmax(depth(beyond))] < reach + 5e-4
        if abs(dense - limit) <= spacing:
            counts['close'] += 1
            continue
        assert (got > limit) == (dense > limit), (trial, got, dense)
        if got > limit:
            assert abs(got - dense) <= 2 * spacing, (trial, got, dense)
        counts['refused' if got > limit else 'passed'] += 1
    assert counts['refused'] >= 15 and counts['passed'] >= 15 and counts['at the reach'] >= 5, counts


@pytest.mark.parametrize('module, pypi', [('fcl', 'python-fcl'), ('trimesh', 'trimesh')])
def test_a_missing_collision_library_is_one_clear_error(monkeypatch, module, pypi):
    """A workspace without python-fcl or trimesh (colcon installs no pip dependency): what to install, no traceback."""
    from grasp_ik_ros.errors import MissingDependencyError
    from grasp_ik_ros.robots.urdf import collision, mesh_hulls

    monkeypatch.setitem(sys.modules, module, None)  # (an import of it fails)
    with pytest.raises(MissingDependencyError, match=f'needs {pypi}.*pip install python-fcl trimesh'):
        collision._fcl() if module == 'fcl' else mesh_hulls.hull(np.eye(4)[:, :3], 'link')


def test_two_links_in_collision_say_how_to_disable_the_pair(tmp_path):
    """The first collision of two links says how to disable the pair, once; an SRDF pair then clears it.

    The Allegro hand alone at mid-range: its palm's hull holds the thumb's link_13.0.
    """
    from grasp_ik_ros.robots.urdf.collision import SELF_PAIR_HINT

    hand = tmp_path / 'hand.yaml'
    hand.write_text('base_frame: palm_link\nfingers:\n'
                    '  - {name: index, tip_link: link_3.0_tip, contact_offset: [0.012, 0, 0]}\n'
                    '  - {name: thumb, tip_link: link_15.0_tip, contact_offset: [0.012, 0, 0]}\n')
    urdf = example_robot_data_dir() / 'allegro_hand_description' / 'urdf' / 'allegro_right_hand.urdf'
    robot = UrdfRobot.from_files(urdf, hand)
    q = 0.5 * (robot.lower + robot.upper)
    found = robot.collision.violations(q)
    assert found and found[0].startswith('palm_link and link_13.0 collide') and found[0].endswith(SELF_PAIR_HINT)
    assert sum(line.endswith(SELF_PAIR_HINT) for line in found) == 1
    srdf = '<robot name="r"><disable_collisions link1="palm_link" link2="link_13.0" reason="Default"/></robot>'
    assert UrdfRobot.from_files(urdf, hand, srdf=srdf).collision.violations(q) == []

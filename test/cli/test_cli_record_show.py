"""``grasp-ik record`` and ``grasp-ik show``, the shipped default bag, and imitation on held-out objects."""

import hashlib
import json
import subprocess
import sys

import numpy as np
import pytest

from grasp_ik_ros.bags.reader import load_examples
from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.cli.main import main
from grasp_ik_ros.resources import default_examples_bag
from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.sim.demonstrator import Demonstrator

ROBOT = RobotModel.from_urdf()
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def cli(*args, env=None, timeout=120):
    """The real command in its own process."""
    return subprocess.run([sys.executable, '-m', 'grasp_ik_ros.cli.main', *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, env=env)


def in_process(capsys, *args):
    """The command's main() in this process (no interpreter start-up): ``(status, stdout, stderr)``."""
    capsys.readouterr()
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def digest(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


@pytest.fixture(scope='module')
def solver():
    return load_solver()  # the shipped default bag and the shipped URDF


@pytest.fixture(scope='module')
def held_out():
    return Demonstrator(ROBOT, seed=0).held_out_queries(30, seed=1)


def test_default_bag_is_small_loads_in_the_solver_and_is_current(solver):
    solv, report = solver
    bag = default_examples_bag()
    size = sum(p.stat().st_size for p in bag.rglob('*') if p.is_file())
    assert size < 400 * 1024, f'{bag} is {size / 1024:.0f} KB'
    assert len(report.examples) == 50 and not report.warnings and not report.skipped
    assert len(solv.database) == 50
    # it is what the documented command makes with the current code, robot and object database:
    # grasp-ik record --objects 50 --seed 0 --out examples/default_examples --force
    fresh = Demonstrator(ROBOT, seed=0).record(50, seed=0, id_prefix='default_examples')
    for old, new in zip(report.examples, fresh):
        assert old.source.id == new.source.id and old.source.object_name == new.source.object_name, \
            'the shipped bag is stale: regenerate it (see grasp_ik_ros/cli_record.py)'
        # to rounding: numpy's sin/cos and sums differ in the last bits between CPUs (3.6e-15 rad seen)
        assert old.assignment == new.assignment and old.joints.keys() == new.joints.keys()
        assert max(abs(old.joints[k] - new.joints[k]) for k in old.joints) < 1e-9
        assert np.allclose(old.contacts.points, new.contacts.points, rtol=0.0, atol=1e-12)
        assert np.allclose(old.contacts.normals, new.contacts.normals, rtol=0.0, atol=1e-12)
        q = old.joint_vector(ROBOT.joint_names)
        assert ROBOT.violations(q, old.contacts, old.assignment, friction=0.5, tol=1e-9) == []


def test_solve_cli_answers_a_held_out_object_with_the_default_bag(tmp_path, held_out, ros_env):
    obj, contacts, truth = held_out[0]
    query = tmp_path / 'held_out.json'
    query.write_text(json.dumps(contacts.to_dict()))
    out = cli('solve', '--contacts', query, '--json', env=ros_env)
    assert out.returncode == 0, out.stderr
    answer = json.loads(out.stdout)
    assert answer['success'], answer['reason']
    assert answer['max_error'] < 1e-9
    q = np.array([answer['joints'][n] for n in ROBOT.joint_names])
    assert ROBOT.violations(q, contacts, answer['assignment'], friction=0.5, tol=1e-9) == []


def test_record_shows_progress_refuses_to_overwrite_and_writes_both_storages(tmp_path, ros_env, capsys):
    bag = tmp_path / 'bag'
    out = cli('record', '--objects', 3, '--seed', 2, '--out', bag, env=ros_env)
    assert out.returncode == 0, out.stderr
    assert 'recorded 1/3' in out.stderr and 'recorded 3/3' in out.stderr
    assert 'wrote 3 examples' in out.stdout
    before = digest(bag)
    # the other runs through main() in this process: the command's code without another interpreter's start-up
    code, _, err = in_process(capsys, 'record', '--objects', 2, '--seed', 5, '--out', bag)
    assert code == 1 and 'refusing to overwrite' in err and '--force' in err
    assert digest(bag) == before
    code, _, err = in_process(capsys, 'record', '--objects', 2, '--seed', 5, '--out', bag, '--force', '--quiet')
    assert code == 0, err
    assert 'recorded' not in err
    assert len(load_examples(bag, ROBOT).examples) == 2
    sq = tmp_path / 'sq'
    code, _, err = in_process(capsys, 'record', '--objects', 2, '--seed', 2, '--out', sq, '--storage', 'sqlite3',
                              '--classes', 'ellipse', '--quiet')
    assert code == 0, err
    assert list(sq.glob('*.db3'))
    loaded = load_examples(sq, ROBOT).examples
    assert [ex.source.object_class for ex in loaded] == ['ellipse', 'ellipse']
    assert not list(tmp_path.glob('.*'))  # no temporary bag left behind


def test_show_draws_a_png(tmp_path, ros_env, capsys):
    png = tmp_path / 'grid.png'
    out = cli('show', default_examples_bag(), '--index', 0, 1, '--index', 2, 3, '--out', png, env=ros_env)
    assert out.returncode == 0, out.stderr
    data = png.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 20_000
    one = tmp_path / 'one.png'
    assert in_process(capsys, 'show', default_examples_bag(), '--out', one)[0] == 0
    assert one.read_bytes()[:8] == PNG_MAGIC
    code, _, err = in_process(capsys, 'show', default_examples_bag(), '--index', 50, '--out', tmp_path / 'x.png')
    assert code == 1 and 'out of range' in err and not (tmp_path / 'x.png').exists()
    code, _, err = in_process(capsys, 'show', tmp_path / 'nope', '--out', tmp_path / 'y.png')
    assert code == 1 and 'nope' in err


def test_draw_grasp_draws_a_solved_grasp(tmp_path, solver, held_out):
    from matplotlib.figure import Figure

    from grasp_ik_ros.sim.plotting import draw_grasp

    solv, _ = solver
    obj, contacts, _ = held_out[1]
    res = solv.solve(contacts)
    assert res.success
    fig = Figure(figsize=(4, 4))
    ax = fig.subplots()
    draw_grasp(ax, ROBOT, res.positions, contacts, 'solved', overview=True, legend=True)
    assert ax.get_title() == 'solved'
    assert len(ax.lines) >= 3 + ROBOT.n_fingers  # arm, plate, fingers, contacts
    fig.savefig(tmp_path / 'solved.png')
    assert (tmp_path / 'solved.png').read_bytes()[:8] == PNG_MAGIC


def test_imitation_of_the_demonstrator_on_held_out_objects(solver, held_out):
    """Measured, not a tight bound: how often the hybrid solver reproduces the demonstrator."""
    solv, _ = solver
    success = same_assignment = same_posture = 0
    abduction_error = []
    for _, contacts, truth in held_out:
        res = solv.solve(contacts)
        if not res.success:
            continue
        success += 1
        q = np.array(res.positions)
        same_assignment += res.assignment == truth.assignment
        same_posture += (q[1] < 0) == (truth.joints['elbow'] < 0)
        abduction_error.append(abs(q[3] - truth.joints['abduction']))
    n = len(held_out)
    print(f'\nimitation on {n} held-out objects (default bag, hybrid): solved {success}/{n}, same assignment '
          f'{same_assignment}/{n}, same elbow posture {same_posture}/{n}, mean |abduction error| '
          f'{np.mean(abduction_error):.3f} rad')
    assert success >= 0.9 * n
    assert same_assignment >= 0.6 * n and same_posture >= 0.6 * n

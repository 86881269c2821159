"""``grasp-ik record`` and ``grasp-ik show`` for the 3-D robots (issue 13)."""

from grasp_ik_ros.bags.reader import load_examples
from grasp_ik_ros.cli.main import main
from grasp_ik_ros.robots.urdf.examples import example_files, example_robot

PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def test_record_writes_a_3d_bag_with_urdf_and_hand_and_show_draws_it(tmp_path, capsys):
    urdf, hand = example_files('panda')
    out = tmp_path / 'panda_bag'
    assert main(['record', '--robot', str(urdf), '--hand', str(hand), '--objects', '2', '--seed', '4',
                 '--storage', 'sqlite3', '--out', str(out), '--quiet']) == 0
    text = capsys.readouterr().out
    assert 'wrote 2 examples' in text and 'self-consistency' in text
    assert list(out.glob('*.db3'))
    report = load_examples(out, example_robot('panda'))
    assert len(report.examples) == 2 and all(ex.contacts.shape is not None for ex in report.examples)
    picture = tmp_path / 'panda.png'
    assert main(['show', str(out), '--robot', 'panda', '-i', '0', '1', '--out', str(picture)]) == 0
    assert picture.read_bytes()[:8] == PNG_MAGIC


def test_record_refuses_planar_classes_for_a_3d_robot(tmp_path, capsys):
    assert main(['record', '--robot', 'ur5_allegro', '--objects', '1', '--classes', 'circle', '--out',
                 str(tmp_path / 'x')]) != 0
    assert "unknown object classes ['circle']; choose from box, cylinder" in capsys.readouterr().err
    assert not (tmp_path / 'x').exists()


def test_show_draws_a_3d_solve_answer(tmp_path, capsys):
    import json

    from grasp_ik_ros.sim.demonstrator3d import Demonstrator3D

    robot = example_robot('panda')
    query = Demonstrator3D(robot, seed=0).held_out_queries(1, seed=9)[0]
    doc = query.contacts.to_dict()
    doc['shape'] = query.contacts.shape.to_dict()
    contacts = tmp_path / 'q.json'
    contacts.write_text(json.dumps(doc))
    urdf, hand = example_files('panda')
    capsys.readouterr()
    assert main(['solve', '--robot', str(urdf), '--hand', str(hand), '--contacts', str(contacts), '--json']) == 0
    answer = tmp_path / 'answer.json'
    answer.write_text(capsys.readouterr().out)
    assert json.loads(answer.read_text())['shape'].startswith('used')
    picture = tmp_path / 'answer.png'
    assert main(['show', '--answer', str(answer), '--contacts', str(contacts), '--robot', 'panda',
                 '--out', str(picture)]) == 0
    assert picture.read_bytes()[:8] == PNG_MAGIC
    # an answer of another robot is refused with the reason
    assert main(['show', '--answer', str(answer), '--contacts', str(contacts), '--robot', 'ur5_allegro',
                 '--out', str(picture)]) != 0
    assert 'its joints lack' in capsys.readouterr().err

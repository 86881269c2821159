"""bench.imitation3d's matches over all queries and its paired counts against imitate."""

from grasp_ik_ros.bench.imitation3d import CHECK_SEEDS, _matches, _paired, _vs, print_check


def _rec(success, assignment, posture):
    return {'success': success, 'assignment_match': assignment if success else None,
            'posture_match': posture if success else None}


def test_an_unsolved_query_is_a_miss():
    records = [_rec(True, True, False), _rec(False, None, None), _rec(True, False, True)]
    assert _matches(records, 'assignment_match') == [True, False, False]
    assert _matches(records, 'posture_match') == [False, False, True]


def test_paired_counts_each_side_of_the_disagreements():
    rows = {'imitate': {'assignment_all': [True, True, False, True], 'posture_all': [True, False, False, True]},
            'copy': {'assignment_all': [True, False, True, False], 'posture_all': [True, True, False, True]}}
    _paired(rows)
    assert rows['imitate']['paired'] == {}
    assert rows['copy']['paired'] == {'assignment': (1, 2), 'posture': (1, 0)}
    assert _vs(rows['copy']['paired']) == 'a +1 -2 p +1 -0'
    assert _vs(rows['imitate']['paired']) == '-'


def test_without_imitate_there_is_nothing_to_pair():
    rows = {'copy': {'assignment_all': [True], 'posture_all': [False]}}
    _paired(rows)
    assert rows['copy']['paired'] == {}


def test_the_blind_check_prints_the_summed_counts_and_uses_seeds_of_its_own(capsys):
    print_check('panda', {'(demonstrator: preferred posture)': {'assignment': None, 'posture': 151, 'queries': 180},
                          'imitate': {'assignment': 170, 'posture': 150, 'queries': 180}}, (5, 6))
    out = capsys.readouterr().out.splitlines()
    assert 'seeds 5, 6' in out[1] and 'assignment' not in out[2] and 'posture 151/180' in out[2]
    assert 'assignment 170/180' in out[3] and 'posture 150/180' in out[3]
    assert not set(CHECK_SEEDS) & {1, 2, 3, 4, 7, 8, 9, 10, 11}  # the table's, the rounds' checks, the tuning seeds

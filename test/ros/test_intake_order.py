"""Inputs are taken at once (issue 24, item 4): a set published, then ``~/solve`` 20 ms later, is the set answered.

A SCARA node process: 200 rounds; in every other round a first set is published and ``~/solve``
called at once (the node solves it) before the set of the round is published, so that set arrives
while a solve runs. ``~/solve`` is called 20 ms after the round's set: its answer must name that
set's stamp. The node used to take its inputs on a multi-threaded executor shared with its services
and missed such sets (issue 24: 1-7 of 20 with 0.1 s between; 2d4346b: 10 of 200 here on a loaded
machine); now intake threads of its own take them, and ``~/solve`` syncs with them before it reads
the latest set. The node's record of when it took each set (``taken`` in ``~/status``) is checked too.
"""

import pytest
from node_helpers import examples_and_queries, running_node
from std_srvs.srv import Trigger

from grasp_ik_ros import messages
from grasp_ik_ros.ros.client import answered_stamp

pytestmark = pytest.mark.ros

ROUNDS = 200
GAP = 0.02  # s between the publish and the call that must answer it


def test_a_set_published_20_ms_before_solve_is_the_one_answered_even_during_another_solve(tmp_path):
    bag, queries, _ = examples_and_queries(tmp_path, queries=8)
    sets = [contacts for _, contacts in queries]
    with running_node(tmp_path, {'examples': str(bag)}, name='scara_intake') as (proc, client):
        first = client.solve_contacts(sets[0], timeout=30.0, outputs=False)['response']
        assert first is not None and first.success, (first, proc.log()[-3000:])
        wrong, published = [], 1
        for i in range(ROUNDS):
            running = None
            if i % 2:
                client.publish(sets[(i + 3) % len(sets)], contour=False)
                running = client.cli_solve.call_async(Trigger.Request())  # the node solves that set now
                published += 1
            stamp = client.publish(sets[i % len(sets)], contour=False)  # ... and this one arrives meanwhile
            published += 1
            client.spin_for(GAP)
            answer = client.solve(timeout=30.0)
            assert answer is not None, proc.log()[-3000:]
            assert running is None or client.spin_until(running.done, 30.0)
            if answered_stamp(answer.message) != messages.stamp_key(stamp):
                wrong.append((messages.format_stamp(stamp), answer.message))
        assert not wrong, f'{len(wrong)} of {ROUNDS} answered another set than the one published: {wrong[:3]}'
        # the node's record of when it took the sets: after they were published and received, every one counted
        last = messages.format_stamp(stamp)
        assert client.spin_until(lambda: any(s.get('stamp') == last and 'intake' in s for s in client.statuses), 10.0)
        taken = [s['taken'] for s in client.statuses if s.get('event') == 'solve' and s.get('taken')]
        assert taken and all(t['after_publish_ms'] >= 0 for t in taken)
        assert all(t['after_arrival_ms'] is None or 0 <= t['after_arrival_ms'] <= t['after_publish_ms']
                   for t in taken)
        final = next(s for s in reversed(client.statuses) if s.get('stamp') == last)
        assert final['intake']['contacts']['taken'] == published

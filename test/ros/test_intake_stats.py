"""The node's record of when it took its inputs (issue 24, item 4): Arrival's latencies and IntakeStats' summary."""

import pytest

from grasp_ik_ros.ros.intake import Arrival, IntakeStats

pytestmark = pytest.mark.ros

MS = 1_000_000  # ns


def test_an_arrival_reports_taken_after_publish_and_after_arrival_in_ms():
    arrival = Arrival(published_ns=100 * MS, received_ns=103 * MS, taken_ns=104 * MS + 500_000)
    assert arrival.report() == {'after_publish_ms': 4.5, 'after_arrival_ms': 1.5}
    assert Arrival(0, 0, 5 * MS).report() == {'after_publish_ms': None, 'after_arrival_ms': None}  # not said by DDS


def test_the_summary_counts_every_take_and_gives_percentiles_of_the_recent_ones():
    stats = IntakeStats(window=4)
    for delay in (1, 2, 3, 4, 100):  # ms after arrival; the first falls out of the window of 4
        stats.add('contacts', Arrival(10 * MS, 10 * MS, (10 + delay) * MS))
    stats.add('contacts', None)  # handed over in-process: counted, no time
    stats.add('shape', Arrival(10 * MS, 0, 12 * MS))
    summary = stats.summary()
    contacts = summary['contacts']
    assert contacts['taken'] == 6
    assert contacts['after_arrival_ms']['count'] == 4 and contacts['after_arrival_ms']['max'] == 100.0
    assert contacts['after_arrival_ms']['p50'] == pytest.approx(3.5, rel=1e-9)
    assert 4.0 < contacts['after_arrival_ms']['p99'] < 100.0
    assert summary['shape'] == {'taken': 1, 'after_publish_ms': {'p50': 2.0, 'p99': 2.0, 'max': 2.0, 'count': 1}}

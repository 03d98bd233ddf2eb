"""The rule by which a (re)started stage picks the latched messages it works on."""
from vlpa_planning.inflight import RUN, SKIP, InFlightGate

STARTED = 1_000


def _actions(verdicts):
    return [(v.action, v.mission_id) for v in verdicts]


def test_a_message_published_after_the_start_is_always_worked_on():
    gate = InFlightGate(STARTED)
    assert _actions(gate.admit('m1', STARTED + 1, 'msg')) == [(RUN, 'm1')]
    gate.update([])
    assert _actions(gate.admit('m2', STARTED + 5, 'msg')) == [(RUN, 'm2')]


def test_history_waits_for_the_active_set_then_only_missions_in_flight_run():
    gate = InFlightGate(STARTED)
    for mission_id in ('old', 'running', 'older'):
        assert gate.admit(mission_id, STARTED - 10, mission_id) == []
    assert gate.held == 3
    verdicts = gate.update(['running', 'another'])
    assert _actions(verdicts) == [(SKIP, 'old'), (RUN, 'running'), (SKIP, 'older')]
    assert [v.item for v in verdicts] == ['old', 'running', 'older']
    assert gate.held == 0


def test_history_after_the_active_set_is_judged_at_once_and_an_unknown_stamp_is_history():
    gate = InFlightGate(STARTED)
    gate.update(['running'])
    assert _actions(gate.admit('done', 0, None)) == [(SKIP, 'done')]
    assert _actions(gate.admit('running', STARTED - 1, None)) == [(RUN, 'running')]
    gate.update([])  # the mission ended: its latched messages no longer run
    assert _actions(gate.admit('running', STARTED - 1, None)) == [(SKIP, 'running')]


def test_held_history_is_bounded_and_the_oldest_is_skipped_with_a_reason():
    gate = InFlightGate(STARTED, max_held=2)
    gate.admit('a', 1, None)
    gate.admit('b', 2, None)
    (dropped,) = gate.admit('c', 3, None)
    assert (dropped.action, dropped.mission_id) == (SKIP, 'a')
    assert 'mission/active' in dropped.reason
    assert gate.held == 2

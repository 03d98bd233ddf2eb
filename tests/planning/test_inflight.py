"""The rules by which a stage picks the messages it works on: missions in flight only."""
from vlpa_planning.inflight import (GRACE_NS, LATE_GRACE_NS, RUN, SETTLE_NS, SKIP, STALE_NS,
                                    InFlightGate)

STARTED = 1_000


def _actions(verdicts):
    return [(v.action, v.mission_id) for v in verdicts]


def test_live_messages_run_at_once_without_a_mission_node_or_while_their_mission_flies():
    gate = InFlightGate(STARTED)
    assert _actions(gate.admit('m1', STARTED + 1, 'msg')) == [(RUN, 'm1')]
    gate.update(['m2'], STARTED + 2)
    assert _actions(gate.admit('m2', STARTED + 5, 'msg')) == [(RUN, 'm2')]


def test_a_live_message_of_a_mission_ended_before_it_came_is_skipped():
    """A stalled stage wakes: the mission node ended the mission after the input was sent."""
    gate = InFlightGate(STARTED)
    gate.update(['stalled'], STARTED + 10)
    gate.update([], STARTED + 30)          # timed out at 30; the input was sent at 20
    (verdict,) = gate.admit('stalled', STARTED + 20, 'route')
    assert (verdict.action, verdict.mission_id) == (SKIP, 'stalled')
    assert 'ended' in verdict.reason


def test_a_stages_output_after_its_mission_was_abandoned_is_skipped_at_once():
    """A stage stalled, woke, took its input before the newer mission/active and published:
    its output is newer than every mission/active, and its mission is named abandoned."""
    gate = InFlightGate(STARTED)
    gate.update([], STARTED + 30, abandoned_ids=['stalled', 'failed'])
    assert not gate.in_flight('stalled', STARTED + 40)
    assert gate.in_flight('other', STARTED + 40), 'no mission/active has ended it yet'
    (verdict,) = gate.admit('stalled', STARTED + 40, 'path', now_ns=0)
    assert (verdict.action, verdict.mission_id) == (SKIP, 'stalled')
    assert 'unfinished' in verdict.reason
    assert gate.held == 0
    assert gate.admit('done', STARTED + 40, 'path', now_ns=0) == [], \
        'a mission that succeeded is not named: its replay waits out the grace, then runs'
    assert _actions(gate.expire(GRACE_NS)) == [(RUN, 'done')]


def test_a_message_taken_late_settles_so_the_ending_queued_behind_it_is_seen():
    """A stage woke from a stall holding the mission/active that listed the mission and, queued
    behind the input, the one that ended it; the executor takes the input first."""
    gate = InFlightGate(STARTED)
    gate.update(['stalled'], STARTED + 10)
    taken = STARTED + 20 + STALE_NS + 1
    assert gate.admit('stalled', STARTED + 20, 'route', now_ns=taken) == []
    assert gate.expire(taken + SETTLE_NS - 1) == []
    (verdict,) = gate.update([], STARTED + 30, ['stalled'], now_ns=taken + 5)
    assert (verdict.action, verdict.mission_id) == (SKIP, 'stalled')
    assert gate.held == 0


def test_a_message_taken_late_of_a_mission_still_in_flight_runs_once_settled():
    gate = InFlightGate(STARTED)
    gate.update(['slow'], STARTED + 10)
    on_time = STARTED + 20 + STALE_NS
    assert _actions(gate.admit('slow', STARTED + 20, 'route', now_ns=on_time)) == [(RUN, 'slow')]
    taken = on_time + 1
    assert gate.admit('slow', STARTED + 20, 'route', now_ns=taken) == []
    assert gate.update(['slow'], STARTED + 25, now_ns=taken + 1) == [], 'still settling'
    assert gate.expire(taken + SETTLE_NS - 1) == []
    (verdict,) = gate.expire(taken + SETTLE_NS)
    assert (verdict.action, verdict.mission_id) == (RUN, 'slow')
    assert 'late' in verdict.reason


def test_the_ending_may_come_after_the_message_it_ends():
    gate = InFlightGate(STARTED)
    gate.update([], STARTED + 5)           # from before the mission started
    assert gate.admit('stalled', STARTED + 20, 'route', now_ns=0) == []
    assert gate.held == 1
    assert _actions(gate.update([], STARTED + 30)) == [(SKIP, 'stalled')]
    assert gate.held == 0


def test_a_message_that_overtook_its_missions_start_waits_for_it():
    gate = InFlightGate(STARTED)
    gate.update([], STARTED + 5)
    assert gate.admit('new', STARTED + 20, 'scene', now_ns=0) == []
    assert _actions(gate.update(['new'], STARTED + 15)) == [(RUN, 'new')]


def test_a_live_message_no_mission_claims_runs_after_the_grace():
    """A replayed bag's scene: the mission node never lists it."""
    gate = InFlightGate(STARTED)
    gate.update([], STARTED + 5)
    assert gate.admit('replayed', STARTED + 20, 'scene', now_ns=100) == []
    assert gate.expire(100 + GRACE_NS - 1) == []
    (verdict,) = gate.expire(100 + GRACE_NS)
    assert (verdict.action, verdict.mission_id) == (RUN, 'replayed')
    assert 'replayed' in verdict.reason


def test_a_message_taken_late_that_no_mission_claims_waits_out_a_heartbeat():
    """A stage woke from a stall with the route of a mission that timed out meanwhile; the
    mission/active that named it abandoned was lost while the stage was stopped and comes back
    with the writer's next heartbeat (3 s), after the grace of a message taken on time."""
    gate = InFlightGate(STARTED)
    gate.update([], STARTED + 5)
    taken = STARTED + 20 + STALE_NS + 1
    assert gate.admit('stalled', STARTED + 20, 'route', now_ns=taken) == []
    assert gate.expire(taken + GRACE_NS) == []
    (verdict,) = gate.update([], STARTED + 30, ['stalled'], now_ns=taken + 3_000_000_000)
    assert (verdict.action, verdict.mission_id) == (SKIP, 'stalled')
    # a latched message delivered late (discovery) that no mission claims still runs
    taken = STARTED + 40 + STALE_NS + 1
    assert gate.admit('replayed', STARTED + 40, 'scene', now_ns=taken) == []
    assert gate.expire(taken + LATE_GRACE_NS - 1) == []
    (verdict,) = gate.expire(taken + LATE_GRACE_NS)
    assert (verdict.action, verdict.mission_id) == (RUN, 'replayed')
    assert gate.held == 0


def test_history_waits_for_the_active_set_then_only_missions_in_flight_run():
    gate = InFlightGate(STARTED)
    for mission_id in ('old', 'running', 'older'):
        assert gate.admit(mission_id, STARTED - 10, mission_id) == []
    assert gate.held == 3
    assert gate.expire(10 * GRACE_NS) == [], 'history never runs for want of an answer'
    verdicts = gate.update(['running', 'another'], STARTED + 1)
    assert _actions(verdicts) == [(SKIP, 'old'), (RUN, 'running'), (SKIP, 'older')]
    assert [v.item for v in verdicts] == ['old', 'running', 'older']
    assert gate.held == 0


def test_history_after_the_active_set_is_judged_at_once_and_an_unknown_stamp_is_history():
    gate = InFlightGate(STARTED)
    gate.update(['running'], STARTED + 1)
    assert _actions(gate.admit('done', 0, None)) == [(SKIP, 'done')]
    assert _actions(gate.admit('running', STARTED - 1, None)) == [(RUN, 'running')]
    gate.update([], STARTED + 2)  # the mission ended: its latched messages no longer run
    assert _actions(gate.admit('running', STARTED - 1, None)) == [(SKIP, 'running')]


def test_held_messages_are_bounded_and_the_oldest_is_skipped_with_a_reason():
    gate = InFlightGate(STARTED, max_held=2)
    gate.admit('a', 1, None)
    gate.admit('b', 2, None)
    (dropped,) = gate.admit('c', 3, None)
    assert (dropped.action, dropped.mission_id) == (SKIP, 'a')
    assert 'mission/active' in dropped.reason
    assert gate.held == 2

"""Which messages a stage works on: only those of missions still in flight.

Stage outputs are latched (transient_local, depth 10), so a node that starts, or is restarted by
the supervisor, receives up to ten past messages of every topic it reads. Working on all of them
would re-plan finished missions, rewrite their folders and, with the bridge's auto_upload, send an
old mission to the vehicle unasked. A stage that stalls (or a slow link) can likewise get a
mission's input after the mission node ended it (timed out, canceled). The mission node's latched
`mission/active` lists the missions in flight; the rules:

- History (published before this node started) runs only when its mission is in flight; it is
  held until the first `mission/active` comes.
- A live message runs at once when no `mission/active` is known (stages without a mission node)
  or its mission is in flight. It is skipped when its mission is among the latest missions
  ended unfinished that `mission/active` names (failed, timed out, canceled), or a
  `mission/active` published after it does not list its mission: the mission ended before the
  message came. Otherwise it waits for a newer `mission/active`, and runs after `grace_ns`
  without one: no mission of the mission node claims it (a replayed bag, a message published
  by hand). A message taken late (below) waits `late_grace_ns` instead: a stage that stalled
  gets its `mission/active` late too, and a reliable sample lost while it was stopped comes
  back only with the writer's next heartbeat, every 3 s in Fast DDS (seen in a clean-clone run:
  the bridge wrote a timed-out mission's files after a 2 s grace). A latched message that
  reaches a reader some seconds after it was sent (discovery) is late the same way, so it is
  not skipped.

A live message taken more than `stale_ns` after it was sent (its stage stalled, or the host was
starved) runs only after `settle_ns` more, even when its mission is listed: the `mission/active`
that ended the mission may be queued behind it, and the executor takes one message per topic at a
time. A mission/active that ends it meanwhile skips it.

The abandoned list is for a message a stage published after its mission ended, from input it
took while the mission flew (a stage that stalled, woke, and took its input before the newer
`mission/active`): the next stage sees a message newer than any `mission/active`, which the
time rule alone would run after the grace, as one no mission claims. Missions that succeeded
are not listed: a bag of one replayed into the same graph plans again.

Times are ns since the epoch: the publishers' source timestamps, and when a message was taken,
on this host's clock.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable

RUN = 'run'
SKIP = 'skip'
GRACE_NS = 2_000_000_000
LATE_GRACE_NS = 4_000_000_000
STALE_NS = 1_000_000_000
SETTLE_NS = 1_000_000_000


@dataclass(frozen=True)
class Verdict:
    action: str        # RUN or SKIP
    mission_id: str
    item: Any
    reason: str


@dataclass(frozen=True)
class _Held:
    mission_id: str
    source_ns: int
    item: Any
    since_ns: int     # when it was held, on the caller's clock
    live: bool
    settle_until_ns: int  # taken late: not run before this, on the caller's clock


class InFlightGate:
    """`admit` each message as it arrives, `update` with every `mission/active` and `expire`
    now and then; each returns the verdicts reached (held messages get theirs later)."""

    def __init__(self, started_ns: int, max_held: int = 64, grace_ns: int = GRACE_NS,
                 stale_ns: int = STALE_NS, settle_ns: int = SETTLE_NS,
                 late_grace_ns: int = LATE_GRACE_NS):
        self._started_ns = started_ns
        self._max_held = max_held
        self._grace_ns = grace_ns
        self._late_grace_ns = late_grace_ns
        self._stale_ns = stale_ns
        self._settle_ns = settle_ns
        self._active: frozenset[str] | None = None
        self._abandoned: frozenset[str] = frozenset()
        self._active_ns = 0
        self._held: list[_Held] = []

    @property
    def held(self) -> int:
        return len(self._held)

    def admit(self, mission_id: str, source_ns: int, item: Any, now_ns: int = 0) -> list[Verdict]:
        """`source_ns`: the publisher's timestamp (0 when unknown, which counts as history);
        `now_ns`: when it was taken, on the same clock."""
        live = source_ns >= self._started_ns
        late = live and now_ns - source_ns > self._stale_ns
        held = _Held(mission_id, source_ns, item, now_ns, live,
                     now_ns + self._settle_ns if late else 0)
        verdict = self._judge(held, now_ns)
        if verdict is not None:
            return [verdict]
        self._held.append(held)
        if len(self._held) <= self._max_held:
            return []
        old = self._held.pop(0)
        return [Verdict(SKIP, old.mission_id, old.item,
                        f'more than {self._max_held} messages waited for mission/active')]

    def in_flight(self, mission_id: str, source_ns: int) -> bool:
        """Whether a mission whose message was published at `source_ns` may still be in
        flight: no mission/active has said it ended since."""
        return self._active is None or mission_id in self._active or \
            (mission_id not in self._abandoned and self._active_ns < source_ns)

    def update(self, mission_ids: Iterable[str], published_ns: int,
               abandoned_ids: Iterable[str] = (), now_ns: int = 0) -> list[Verdict]:
        self._active = frozenset(mission_ids)
        self._abandoned = frozenset(abandoned_ids)
        self._active_ns = max(self._active_ns, published_ns)
        return self._release(lambda held: self._judge(held, now_ns))

    def expire(self, now_ns: int) -> list[Verdict]:
        """Judge the messages taken late whose settling time is over, and run the live
        messages that waited `grace_ns` (`late_grace_ns` if taken late) for a newer
        mission/active in vain."""
        def due(held: _Held):
            verdict = self._judge(held, now_ns)
            grace = self._late_grace_ns if held.settle_until_ns else self._grace_ns
            if verdict is None and held.live and now_ns - held.since_ns >= grace:
                return Verdict(RUN, held.mission_id, held.item,
                               'no mission in flight claims it (replayed or published by hand)')
            return verdict
        return self._release(due)

    def _release(self, judge) -> list[Verdict]:
        verdicts, kept = [], []
        for held in self._held:
            verdict = judge(held)
            if verdict is None:
                kept.append(held)
            else:
                verdicts.append(verdict)
        self._held = kept
        return verdicts

    def _judge(self, held: _Held, now_ns: int) -> Verdict | None:
        if self._active is None:
            return Verdict(RUN, held.mission_id, held.item, 'live') if held.live else None
        if held.mission_id in self._active:
            if now_ns < held.settle_until_ns:
                return None
            reason = 'latched, still in flight' if not held.live else \
                'live' if not held.settle_until_ns else 'taken late, still in flight'
            return Verdict(RUN, held.mission_id, held.item, reason)
        if not held.live:
            return Verdict(SKIP, held.mission_id, held.item,
                           'latched from before this node started, and no longer in flight')
        if held.mission_id in self._abandoned:
            return Verdict(SKIP, held.mission_id, held.item,
                           'the mission ended unfinished (failed, timed out or canceled)')
        if self._active_ns >= held.source_ns:
            return Verdict(SKIP, held.mission_id, held.item,
                           'the mission ended (timed out, canceled or failed) before this came')
        return None

"""Which latched messages a node works on after it (re)starts.

Stage outputs are latched (transient_local, depth 10), so a node that starts, or is restarted by
the supervisor, receives up to ten past messages of every topic it reads. Working on all of them
would re-plan finished missions, rewrite their folders and, with the bridge's auto_upload, send an
old mission to the vehicle unasked. The rule: a message published after this node started is live
and always worked on; one published before it (latched history) only when its mission is still
in flight, as the mission node's latched `mission/active` says. History that arrives before the
first `mission/active` is held until it does.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable

RUN = 'run'
SKIP = 'skip'


@dataclass(frozen=True)
class Verdict:
    action: str        # RUN or SKIP
    mission_id: str
    item: Any
    reason: str


class InFlightGate:
    """`admit` each message as it arrives, `update` with every `mission/active`; both return
    the verdicts reached (a held message gets its verdict when the active set is known)."""

    def __init__(self, started_ns: int, max_held: int = 64):
        self._started_ns = started_ns
        self._max_held = max_held
        self._active: frozenset[str] | None = None
        self._held: list[tuple[str, Any]] = []

    @property
    def held(self) -> int:
        return len(self._held)

    def admit(self, mission_id: str, source_ns: int, item: Any) -> list[Verdict]:
        """`source_ns`: the publisher's timestamp, ns since the epoch (0 when unknown, which
        counts as history)."""
        if source_ns >= self._started_ns:
            return [Verdict(RUN, mission_id, item, 'live')]
        if self._active is not None:
            return [self._judge(mission_id, item)]
        self._held.append((mission_id, item))
        if len(self._held) <= self._max_held:
            return []
        old_id, old_item = self._held.pop(0)
        return [Verdict(SKIP, old_id, old_item,
                        f'more than {self._max_held} latched messages waited for mission/active')]

    def update(self, mission_ids: Iterable[str]) -> list[Verdict]:
        self._active = frozenset(mission_ids)
        held, self._held = self._held, []
        return [self._judge(mission_id, item) for mission_id, item in held]

    def _judge(self, mission_id: str, item: Any) -> Verdict:
        if mission_id in self._active:
            return Verdict(RUN, mission_id, item, 'latched, still in flight')
        return Verdict(SKIP, mission_id, item,
                       'latched from before this node started, and no longer in flight')

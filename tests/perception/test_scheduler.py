"""The fair scheduler of the pointing node's windows (vlpa_perception.scheduler), with real
threads."""
import threading

import pytest

from vlpa_perception.scheduler import Dropped, FairScheduler, Job


class Outcome:
    def __init__(self):
        self.event = threading.Event()
        self.value = self.error = None

    def __call__(self, value, error):
        self.value, self.error = value, error
        self.event.set()

    def wait(self):
        assert self.event.wait(10.0), 'the job never ended'
        return self


def test_a_small_job_does_not_wait_behind_a_large_one():
    order, gate = [], threading.Event()
    scheduler = FairScheduler(workers=1)

    def step(name, k):
        def run():
            if name == 'large' and k == 0:
                gate.wait(5.0)  # the small job arrives while the large one's first step runs
            order.append((name, k))
            return k
        return run

    large, small = Outcome(), Outcome()
    scheduler.submit(Job(lambda: [step('large', k) for k in range(20)], sum, large))
    scheduler.submit(Job(lambda: [step('small', 0)], sum, small))
    gate.set()
    small.wait()
    large.wait()
    assert large.value == sum(range(20)) and small.error is None
    assert order.index(('small', 0)) <= 2, order
    scheduler.close()


def test_progress_results_in_order_and_several_workers():
    seen = []
    outcome = Outcome()
    scheduler = FairScheduler(workers=3)
    scheduler.submit(Job(lambda: [lambda k=k: k * k for k in range(12)], list, outcome,
                         progress=lambda done, total: seen.append((done, total))))
    assert outcome.wait().value == [k * k for k in range(12)]
    assert sorted(seen) == [(k, 12) for k in range(1, 13)]
    scheduler.close()


def test_failures_and_ended_missions_end_the_job_with_their_error():
    scheduler = FairScheduler()
    failed, dropped, empty, after = Outcome(), Outcome(), Outcome(), Outcome()

    def boom():
        raise ValueError('window 2 is broken')
    scheduler.submit(Job(lambda: [lambda: 1, boom, lambda: 3], list, failed))
    scheduler.submit(Job(lambda: [lambda: 1], list, dropped, alive=lambda: False))
    scheduler.submit(Job(lambda: [], lambda results: 'nothing to do', empty))
    assert isinstance(failed.wait().error, ValueError) and failed.value is None
    assert isinstance(dropped.wait().error, Dropped)
    assert empty.wait().value == 'nothing to do'
    scheduler.submit(Job(lambda: [lambda: 'still serving'], list, after))
    assert after.wait().value == ['still serving']
    assert scheduler.pending() == 0
    scheduler.close()


def test_a_scheduler_needs_a_worker():
    with pytest.raises(ValueError, match='at least one worker'):
        FairScheduler(workers=0)

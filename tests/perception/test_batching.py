"""The batcher that lets windows in flight share a local model's generate calls."""
import threading
import time

import pytest

from vlpa_perception.pointing.batching import Batcher


class HeldModel:
    """A stand-in for a model's batched generate (the real one is tested with a tiny Qwen-VL
    in test_transformers_backends): squares numbers, can be held inside a batch, fails on
    negative input."""

    def __init__(self):
        self.batches = []
        self.inside = threading.Event()
        self.release = threading.Event()
        self.release.set()

    def __call__(self, requests):
        self.batches.append(list(requests))
        self.inside.set()
        assert self.release.wait(30)
        if any(r < 0 for r in requests):
            raise ValueError('negative')
        return [r * r for r in requests]


def _submit_in_thread(batcher, requests, results, key):
    def run():
        try:
            results[key] = batcher.submit(requests)
        except Exception as exc:
            results[key] = exc
    thread = threading.Thread(target=run)
    thread.start()
    return thread


def _wait_queued(batcher, count):
    deadline = time.monotonic() + 30
    while batcher.queued < count and time.monotonic() < deadline:
        time.sleep(0.001)
    assert batcher.queued == count


def test_one_caller_alone_runs_at_once_in_one_batch():
    model = HeldModel()
    batcher = Batcher(model, max_size=4)
    assert batcher.submit([1, 2, 3]) == [1, 4, 9]
    assert model.batches == [[1, 2, 3]]


def test_callers_queued_during_a_batch_share_the_next_ones_up_to_max_size():
    model = HeldModel()
    model.release.clear()
    batcher = Batcher(model, max_size=3)
    results = {}
    first = _submit_in_thread(batcher, [1], results, 'a')
    assert model.inside.wait(30)
    others = [_submit_in_thread(batcher, [10 * k, 10 * k + 1], results, k) for k in (1, 2)]
    _wait_queued(batcher, 4)
    model.release.set()
    for thread in [first] + others:
        thread.join(30)
    assert results == {'a': [1], 1: [100, 121], 2: [400, 441]}
    assert model.batches[0] == [1]
    assert sorted(map(len, model.batches[1:])) == [1, 3]  # 4 queued, at most 3 a batch
    assert sorted(r for b in model.batches for r in b) == [1, 10, 11, 20, 21]
    assert len(model.batches) == 3 and max(map(len, model.batches)) == 3
    assert batcher.queued == 0


def test_a_failed_batch_fails_its_callers_and_the_next_batch_still_runs():
    model = HeldModel()
    model.release.clear()
    batcher = Batcher(model, max_size=8)
    results = {}
    first = _submit_in_thread(batcher, [-1], results, 'bad')
    assert model.inside.wait(30)
    second = _submit_in_thread(batcher, [5], results, 'good')
    _wait_queued(batcher, 1)
    model.release.set()
    first.join(30)
    second.join(30)
    assert isinstance(results['bad'], ValueError)
    assert results['good'] == [25]


def test_a_run_giving_the_wrong_number_of_results_is_an_error():
    batcher = Batcher(lambda requests: [0], max_size=4)
    with pytest.raises(RuntimeError, match='2 requests gave 1 results'):
        batcher.submit([1, 2])
    with pytest.raises(ValueError):
        Batcher(lambda requests: requests, max_size=0)

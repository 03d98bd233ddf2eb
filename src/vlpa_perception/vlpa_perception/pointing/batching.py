"""Batches of a local model's requests, gathered from the threads that point at once.

Windows pointed at concurrently (the pointing node's `window_workers`) each ask the model one
prompt per label. A `Batcher` runs them together: a caller whose requests find the model idle
runs a batch itself, of its own requests and whatever others are queued, at most `max_size`;
callers arriving while a batch runs queue theirs, and the next of them to find the model idle
runs the next batch. No thread of its own and no waiting for a batch to fill: one caller alone
runs at once, and concurrent callers share the model's batches as fast as it frees up.
"""
import threading
from typing import Callable, Generic, Sequence, TypeVar

Request = TypeVar('Request')
Result = TypeVar('Result')


class _Slot:
    __slots__ = ('request', 'result', 'error', 'done')

    def __init__(self, request):
        self.request = request
        self.result = None
        self.error = None
        self.done = False


class Batcher(Generic[Request, Result]):
    """Runs `run(requests) -> results` (one result per request, in order) over batches of at
    most `max_size` requests, gathered from concurrent `submit` calls."""

    def __init__(self, run: Callable[[list[Request]], Sequence[Result]], max_size: int):
        if max_size < 1:
            raise ValueError(f'a batch holds at least one request, not {max_size}')
        self._run = run
        self.max_size = int(max_size)
        self._queue: list[_Slot] = []
        self._running = False
        self._changed = threading.Condition()

    @property
    def queued(self) -> int:
        """Requests waiting for a batch."""
        with self._changed:
            return len(self._queue)

    def submit(self, requests: Sequence[Request]) -> list[Result]:
        """The results of `requests`, in order; re-raises the error of a batch they were in."""
        slots = [_Slot(r) for r in requests]
        with self._changed:
            self._queue.extend(slots)
        while True:
            with self._changed:
                while self._running and not all(s.done for s in slots):
                    self._changed.wait()
                if all(s.done for s in slots):
                    break
                batch, self._queue = self._queue[:self.max_size], self._queue[self.max_size:]
                self._running = True
            self._run_batch(batch)
        for slot in slots:
            if slot.error is not None:
                raise slot.error
        return [s.result for s in slots]

    def _run_batch(self, batch: list[_Slot]) -> None:
        interrupted = RuntimeError('the batch was interrupted')
        for slot in batch:
            slot.error = interrupted
        try:
            results = list(self._run([s.request for s in batch]))
            if len(results) != len(batch):
                raise RuntimeError(f'a batch of {len(batch)} requests gave {len(results)} '
                                   'results')
            for slot, result in zip(batch, results):
                slot.result, slot.error = result, None
        except Exception as exc:  # every request of the batch fails with it
            for slot in batch:
                slot.error = exc
        finally:  # and none waits for ever
            with self._changed:
                for slot in batch:
                    slot.done = True
                self._running = False
                self._changed.notify_all()

"""Jobs made of many small steps, run fairly: a large area does not hold up a small tile.

A job prepares (reads headers, cuts windows) and gets its tasks (one per window), which the
workers take from the jobs in turn, one task per job per turn; the last task's worker finishes
the job (merges) and hands the outcome to `done`. So with one worker, a tile's single window
waits behind at most one window of every job before it, not behind whole areas. A job whose
`alive()` turns false (its mission ended) stops before its next step.
"""
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence


class Dropped(Exception):
    """A job stopped because `alive()` said it is no longer wanted."""


def _always() -> bool:
    return True


def _ignore(done: int, total: int) -> None:
    pass


@dataclass(eq=False)
class Job:
    """`prepare()` -> the tasks (callables without arguments); `finish(results)` -> the
    outcome (the tasks' results in task order); `done(outcome, error)` gets it once, with
    error the exception that ended the job (a Dropped one when not alive) or None;
    `progress(done, total)` after each task."""

    prepare: Callable[[], Sequence[Callable[[], Any]]]
    finish: Callable[[list], Any]
    done: Callable[[Any, BaseException | None], None]
    progress: Callable[[int, int], None] = _ignore
    alive: Callable[[], bool] = _always
    _tasks: deque = field(default_factory=deque)
    _results: list = field(default_factory=list)
    _prepared: bool = False
    _running: int = 0
    _finished: int = 0
    _ended: bool = False


class FairScheduler:
    """Runs jobs on `workers` daemon threads, a step of each job in turn."""

    def __init__(self, workers: int = 1, name: str = 'job'):
        if workers < 1:
            raise ValueError(f'a scheduler needs at least one worker, got {workers}')
        self._jobs: deque[Job] = deque()
        self._cond = threading.Condition()
        self._closed = False
        self._threads = [threading.Thread(target=self._work, name=f'{name}-{k}', daemon=True)
                         for k in range(workers)]
        for thread in self._threads:
            thread.start()

    def submit(self, job: Job) -> None:
        with self._cond:
            self._jobs.append(job)
            self._cond.notify()

    def pending(self) -> int:
        """Jobs not yet done."""
        with self._cond:
            return len(self._jobs)

    def close(self) -> None:
        """Stop taking steps; a step running ends, jobs left are never done."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def _next_step(self):
        """(job, step) of the first job in turn with a step to take, that job moved to the
        back; None when none has one."""
        for _ in range(len(self._jobs)):
            job = self._jobs[0]
            self._jobs.rotate(-1)
            if job._ended:
                continue
            if not job._prepared and job._running == 0:
                job._running += 1
                return job, None
            if job._prepared and job._tasks:
                job._running += 1
                return job, job._tasks.popleft()
        return None

    def _work(self) -> None:
        while True:
            with self._cond:
                while not self._closed and (step := self._next_step()) is None:
                    self._cond.wait()
                if self._closed:
                    return
            job, (index, task) = step[0], step[1] or (None, None)
            try:
                if not job.alive():
                    raise Dropped('no longer wanted')
                if index is None:
                    tasks = list(job.prepare())
                    self._prepared(job, tasks)
                else:
                    result = task()
                    self._task_done(job, index, result)
            except BaseException as exc:  # every failure ends the job with its error
                self._end(job, None, exc)

    def _prepared(self, job: Job, tasks: list) -> None:
        with self._cond:
            job._results = [None] * len(tasks)
            job._tasks.extend(enumerate(tasks))
            job._prepared = True
            job._running -= 1
            self._cond.notify_all()
        if not tasks:
            self._end(job, job.finish([]), None)

    def _task_done(self, job: Job, index: int, result) -> None:
        with self._cond:
            job._results[index] = result
            job._running -= 1
            job._finished += 1
            last = job._finished == len(job._results)
        job.progress(job._finished, len(job._results))
        if last:
            self._end(job, job.finish(job._results), None)

    def _end(self, job: Job, outcome, error: BaseException | None) -> None:
        with self._cond:
            if job._ended or job not in self._jobs:
                return
            job._ended = True
            self._jobs.remove(job)
            self._cond.notify_all()
        job.done(outcome, error)

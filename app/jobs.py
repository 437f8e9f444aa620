"""The worker thread that runs the models: extraction jobs, PBR re-estimation and the garment mask, one at a
time from a queue. The UI thread submits jobs and, once per frame, collects finished ones; nothing here
touches GL or imgui, and a job that fails or is cancelled reports its message instead of raising."""

from __future__ import annotations

import os
import queue
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable, Optional

from inference.extraction import CancelToken, Cancelled, ExtractionError


@dataclass
class Job:
    """One unit of work. run(progress, cancel) returns the result handed to the UI thread."""
    kind: str                                   # 'extract', 'pbr', 'mask'
    label: str                                  # shown in the UI
    run: Callable[[Callable[[str, int, int], None], CancelToken], Any]
    key: dict = field(default_factory=dict)     # what the UI needs to file the result (capture id, run, ...)
    cancel: CancelToken = field(default_factory=CancelToken)
    id: int = 0


@dataclass
class JobOutcome:
    job: Job
    status: str                                 # 'done', 'failed', 'cancelled'
    result: Any = None
    message: str = ""
    seconds: float = 0.0


@dataclass
class JobProgress:
    job_id: int = 0
    label: str = ""
    stage: str = ""
    done: int = 0
    total: int = 0
    started: float = 0.0


class Worker:
    def __init__(self, name: str = "fabricdiffusion-worker"):
        self._queue: "queue.Queue[Optional[Job]]" = queue.Queue()
        self._finished: "queue.Queue[JobOutcome]" = queue.Queue()
        self._lock = threading.Lock()
        self._progress: Optional[JobProgress] = None
        self._current: Optional[Job] = None
        self._pending: list[Job] = []
        self._next_id = 1
        # At most this many threads for the numeric libraries in the jobs that start while it is set (None:
        # their defaults). The app sets threads_beside_the_ui(), and 1 while the user drags.
        self.thread_limit: Optional[int] = None
        self._default_threads: Optional[tuple[int, Optional[int]]] = None
        self._blas = None                      # threadpoolctl's view of the loaded BLAS, made when first needed
        self._blas_limits = None               # its limits in force for the current job, if any
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    # ---- UI thread -------------------------------------------------------------------------------------

    def submit(self, job: Job) -> Job:
        with self._lock:
            job.id = self._next_id
            self._next_id += 1
            self._pending.append(job)
        self._queue.put(job)
        return job

    def cancel(self, predicate: Callable[[Job], bool] = lambda j: True) -> int:
        """Cancel queued and running jobs that match; returns how many were told to stop."""
        n = 0
        with self._lock:
            for job in self._pending + ([self._current] if self._current else []):
                if predicate(job) and not job.cancel.cancelled:
                    job.cancel.cancel()
                    n += 1
        return n

    def collect(self) -> list[JobOutcome]:
        out = []
        while True:
            try:
                out.append(self._finished.get_nowait())
            except queue.Empty:
                return out

    def progress(self) -> Optional[JobProgress]:
        with self._lock:
            return None if self._progress is None else JobProgress(**self._progress.__dict__)

    def queued(self) -> list[Job]:
        with self._lock:
            return list(self._pending)

    @property
    def busy(self) -> bool:
        with self._lock:
            return bool(self._pending) or self._current is not None

    def wait_idle(self, timeout: float = 60.0) -> bool:
        end = time.monotonic() + timeout
        while self.busy:
            if time.monotonic() > end:
                return False
            time.sleep(0.01)
        return True

    def stop(self) -> None:
        self.cancel()
        self._queue.put(None)
        self._thread.join(timeout=5.0)

    # ---- worker thread ---------------------------------------------------------------------------------

    def _loop(self) -> None:
        _lower_priority()
        while True:
            job = self._queue.get()
            if job is None:
                if self._default_threads is not None:
                    self._use_threads(None)      # the process-wide thread counts as they were found
                return
            with self._lock:
                if job in self._pending:
                    self._pending.remove(job)
                self._current = job
                self._progress = JobProgress(job.id, job.label, "start", 0, 0, time.monotonic())
            outcome = self._run(job)
            self._finished.put(outcome)          # before the worker reads idle: wait_idle() then collect() sees it
            with self._lock:
                self._current = None
                self._progress = None

    def _use_threads(self, limit: Optional[int]) -> None:
        """OpenCV's, the BLAS's (numpy's matrix products: the PBR estimator's numpy pass) and, once imported,
        torch's thread counts for the next job, set on this thread between jobs: all are process-wide and
        only the worker runs them."""
        import cv2
        if self._blas_limits is not None:
            self._blas_limits.restore_original_limits()
            self._blas_limits = None
        if limit:
            if self._blas is None:           # finding the loaded BLAS scans every library: once, not per job
                from threadpoolctl import ThreadpoolController
                self._blas = ThreadpoolController()
            self._blas_limits = self._blas.limit(limits=limit, user_api="blas")
        torch = sys.modules.get("torch")
        if self._default_threads is None:
            self._default_threads = (cv2.getNumThreads(), torch.get_num_threads() if torch else None)
        cv_default, torch_default = self._default_threads
        if torch is not None and torch_default is None:
            torch_default = torch.get_num_threads()
            self._default_threads = (cv_default, torch_default)
        cv2.setNumThreads(min(cv_default, limit) if limit else cv_default)
        if torch is not None:
            wanted = min(torch_default, limit) if limit else torch_default
            if torch.get_num_threads() != wanted:
                torch.set_num_threads(wanted)

    def _run(self, job: Job) -> JobOutcome:
        t = time.perf_counter()
        self._use_threads(self.thread_limit)

        def progress(stage: str, done: int, total: int) -> None:
            with self._lock:
                if self._progress is not None and self._progress.job_id == job.id:
                    self._progress.stage, self._progress.done, self._progress.total = stage, int(done), int(total)
            job.cancel.raise_if_cancelled()

        try:
            job.cancel.raise_if_cancelled()
            result = job.run(progress, job.cancel)
            job.cancel.raise_if_cancelled()
            return JobOutcome(job, "done", result, seconds=time.perf_counter() - t)
        except Cancelled:
            return JobOutcome(job, "cancelled", message="cancelled", seconds=time.perf_counter() - t)
        except (ExtractionError, ValueError, FileNotFoundError, OSError) as exc:
            return JobOutcome(job, "failed", message=str(exc), seconds=time.perf_counter() - t)
        except Exception as exc:  # a bug in a backend must not take the app down; keep the trace for the log
            trace = traceback.format_exc(limit=6)
            return JobOutcome(job, "failed", message=f"{type(exc).__name__}: {exc}\n{trace}",
                              seconds=time.perf_counter() - t)


WORKER_NICE = 10       # the worker's niceness above the UI's: a frame's drawing takes the cores first


def threads_beside_the_ui() -> int:
    """The numeric libraries' thread count for the app's jobs: every core but one, which the UI thread keeps
    (on software GL its drawing is CPU work). On two cores that is one thread, and a job then also finishes
    sooner than with two that contend with the frames' drawing."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 2
    return max(1, cores - 1)


def _lower_priority() -> None:
    """Run this thread (and the threads it starts) at a lower priority than the UI thread. The models use
    every core; without this, the frames drawn while a job runs wait for them (on software GL the UI's
    drawing is CPU work too). Linux sets niceness per thread; elsewhere this does nothing."""
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), WORKER_NICE)
    except (AttributeError, OSError):
        pass

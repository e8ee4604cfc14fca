"""The server side of the jobs: a process pool fed from the persistent queue.

Runs inside the server process, on its event loop, and never computes anything itself:

- a **dispatcher** task claims queued jobs (at most ``workers`` at a time) and hands each to the process pool
  (:func:`throwlab.jobs.worker.run_analysis`); the finished analysis is stored through the single writer
  together with marking the job done (``queue.finish``), so results and job state cannot disagree;
- a **heartbeat** task renews the leases of the running jobs every lease/4 and requeues expired leases;
- a **progress thread** moves ``(job, stage, fraction)`` messages from the workers' queue into the table.

The pool has ``workers + 1`` processes: analyses use at most ``workers``, so an upload's check
(:func:`throwlab.jobs.worker.check_upload`) finds a free process instead of queueing behind a long analysis.
Processes are spawned (not forked: the server has threads) and warmed at start-up. A worker that dies breaks
the pool; the runner makes a new one and queues the interrupted job again.

Shutting down goes in order: the workers ignore SIGINT and SIGTERM (Ctrl+C, and systemd's stop, reach the
whole process group), so they keep running while the server stops claiming, cancels its running jobs and
gives them back to the queue without counting the attempt (``queue.release``); then it kills the workers
(SIGKILL: they ignore SIGTERM). A worker that the signal killed first would otherwise have turned a clean stop
into a failed attempt.

A job's failure is always recorded: if writing it fails too (the disk is full, so even the one page that
marks the job failed cannot be written), the runner gives back the :class:`~throwlab.store.db.DiskReserve`
and tries again, backing off, while the job keeps its lease; no task ever ends with an exception nobody
retrieves. A disk-full while storing results fails the job with a message that says so.

Database calls go through ``asyncio.to_thread`` so the event loop never waits on SQLite.
"""

from __future__ import annotations

import asyncio
import functools
import logging
import multiprocessing
import os
import queue as queue_mod
import socket
import threading
import traceback
import uuid
from collections import OrderedDict
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable

from throwlab.formats.errors import InputError
from throwlab.store.db import DiskReserve, is_disk_full
from throwlab.store.raw import RawDataError, RawStoreConfig

from . import worker
from .queue import Job, SQLiteJobQueue

log = logging.getLogger("throwlab.jobs")

#: The parsed bundles of fresh uploads kept for their first analysis (bounded: memory).
MAX_HINTS = 4
#: A job's error when its results could not be stored because the disk is full.
DISK_FULL_ERROR = ("the server's disk is full: the analysis finished but its results could not be stored. Free "
                   "some disk space on the server, then retry the job")

StoreResults = Callable[[Any, Job, worker.AnalysisOutput], None]
LoadInputs = Callable[[Job], worker.AnalysisInputs]


class JobRunner:
    """Owns the worker pool and the dispatcher; one per server process (see the module docstring)."""

    def __init__(self, queue: SQLiteJobQueue, raw_config: RawStoreConfig, *, workers: int, lease_s: float,
                 store_results: StoreResults, load_inputs: LoadInputs, stage_delay_s: float = 0.0,
                 reserve: DiskReserve | None = None) -> None:
        self.queue = queue
        self.raw_config = raw_config
        self.workers = workers
        self.lease_s = lease_s
        self.store_results = store_results
        self.load_inputs = load_inputs
        self.stage_delay_s = stage_delay_s
        self.reserve = reserve
        self.owner = f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"
        self._ctx = multiprocessing.get_context("spawn")
        self._progress_q = self._ctx.Queue()
        self._pool: ProcessPoolExecutor | None = None
        self._in_flight: dict[int, asyncio.Task] = {}
        self._hints: OrderedDict[int, worker.ParsedBundle] = OrderedDict()
        self._hints_lock = threading.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wake = asyncio.Event()
        self._tasks: list[asyncio.Task] = []
        self._progress_thread: threading.Thread | None = None
        self._stopping = False

    # ------------------------------------------------------------------------------------------ lifecycle

    def _make_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=self.workers + 1, mp_context=self._ctx,
                                   initializer=worker.init_worker,
                                   initargs=(self._progress_q, self.raw_config, self.stage_delay_s, os.getpid()))

    async def start(self) -> None:
        """Requeue jobs interrupted by a dead server (call while holding the server lock), start and warm the
        pool, then the dispatcher, heartbeat and progress thread."""
        self._loop = asyncio.get_running_loop()
        requeued = await asyncio.to_thread(self.queue.requeue_orphans, self.owner)
        if requeued:
            log.warning("picked up %d job(s) interrupted by an earlier server: %s", len(requeued), requeued)
        self._pool = self._make_pool()
        loop = asyncio.get_running_loop()
        await asyncio.gather(*(loop.run_in_executor(self._pool, worker.warm) for _ in range(self.workers + 1)))
        self._progress_thread = threading.Thread(target=self._progress_loop, daemon=True, name="throwlab-progress")
        self._progress_thread.start()
        self._tasks = [asyncio.create_task(self._dispatch_loop(), name="throwlab-dispatch"),
                       asyncio.create_task(self._heartbeat_loop(), name="throwlab-heartbeat")]

    async def stop(self) -> None:
        """Stop claiming, give running jobs back to the queue (they restart on the next start) and end the
        worker processes."""
        self._stopping = True
        for t in [*self._tasks, *self._in_flight.values()]:
            t.cancel()
        await asyncio.gather(*self._tasks, *self._in_flight.values(), return_exceptions=True)
        try:
            await asyncio.to_thread(self.queue.release, self.owner)
        except Exception:  # the database may already be closing; the lease expires anyway
            log.exception("could not release running jobs")
        self._progress_q.put(None)
        if self._progress_thread is not None:
            self._progress_thread.join(timeout=5)
        if self._pool is not None:
            self._terminate_pool(self._pool)
            self._pool = None

    @staticmethod
    def _terminate_pool(pool: ProcessPoolExecutor) -> None:
        """End the pool's processes: SIGKILL (they ignore SIGTERM: see the module docstring); whatever they were
        computing has been given back to the queue or is discarded."""
        processes = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in processes:
            if p.is_alive():
                p.kill()
        for p in processes:
            p.join(timeout=5)

    def worker_pids(self) -> list[int]:
        return [p.pid for p in getattr(self._pool, "_processes", {}).values()]

    # --------------------------------------------------------------------------------------------- uploads

    async def check_upload(self, zip_bytes: bytes | None, files: dict[str, bytes] | None,
                           source: str, limits: Any = None, staging: str | None = None) -> worker.UploadCheck:
        """Validate an upload in a worker process (raises InputError with the reader's message, OSError when
        its files cannot be written); ``limits``: the server's :class:`~throwlab.formats.bundle.BundleLimits`
        (default: the reader's); ``staging``: the upload id whose staging area receives the files."""
        loop = asyncio.get_running_loop()
        try:
            return await loop.run_in_executor(self._pool, functools.partial(
                worker.check_upload, limits=limits, staging=staging), zip_bytes, files, source)
        except BrokenProcessPool:
            self._replace_broken_pool()
            raise

    def remember(self, session_id: int, parsed: worker.ParsedBundle) -> None:
        """Keep a fresh upload's parsed bundle for its first analysis (callable from any thread)."""
        with self._hints_lock:
            self._hints[session_id] = parsed
            while len(self._hints) > MAX_HINTS:
                self._hints.popitem(last=False)

    def forget(self, session_id: int) -> None:
        """Drop a kept parsed bundle (its session's transaction did not commit; callable from any thread)."""
        self._take_hint(session_id)

    def _take_hint(self, session_id: int) -> worker.ParsedBundle | None:
        with self._hints_lock:
            return self._hints.pop(session_id, None)

    def wake(self) -> None:
        """Make the dispatcher look at the queue now (callable from any thread)."""
        loop = self._loop
        if loop is not None and not loop.is_closed():
            loop.call_soon_threadsafe(self._wake.set)

    # ------------------------------------------------------------------------------------------ the loops

    async def _dispatch_loop(self) -> None:
        while not self._stopping:
            try:
                while len(self._in_flight) < self.workers:
                    job = await asyncio.to_thread(self.queue.claim, self.owner, self.lease_s)
                    if job is None:
                        break
                    self._in_flight[job.id] = asyncio.create_task(self._run(job), name=f"throwlab-job-{job.id}")
            except asyncio.CancelledError:
                raise
            except Exception:
                log.exception("claiming a job failed")
            try:
                await asyncio.wait_for(self._wake.wait(), timeout=1.0)
            except asyncio.TimeoutError:
                pass
            self._wake.clear()

    async def _heartbeat_loop(self) -> None:
        while not self._stopping:
            await asyncio.sleep(self.lease_s / 4)
            try:
                if self.reserve is not None:
                    await asyncio.to_thread(self.reserve.ensure)  # made again once the disk has room
                await asyncio.to_thread(self.queue.heartbeat, self.owner, list(self._in_flight), self.lease_s)
                if await asyncio.to_thread(self.queue.requeue_expired):
                    self.wake()
            except asyncio.CancelledError:
                raise
            except Exception:
                log.exception("job heartbeat failed")

    def _progress_loop(self) -> None:
        while True:
            try:
                item = self._progress_q.get(timeout=1.0)
            except queue_mod.Empty:
                continue
            except (EOFError, OSError):
                return
            if item is None:
                return
            latest = {item[0]: item}
            try:  # coalesce a backlog: only the newest stage of each job matters
                while True:
                    nxt = self._progress_q.get_nowait()
                    if nxt is None:
                        return
                    latest[nxt[0]] = nxt
            except queue_mod.Empty:
                pass
            for job_id, stage, fraction in latest.values():
                try:
                    self.queue.progress(job_id, self.owner, stage, fraction)
                except Exception:
                    log.exception("recording progress of job %s failed", job_id)

    async def _run(self, job: Job) -> None:
        """Analyse ``job`` and store its results, or record why not; never raises but CancelledError."""
        try:
            failure = await self._analyse_and_store(job)
            if failure is not None:
                await self._record_failure(job, *failure)
        except asyncio.CancelledError:
            raise
        except Exception:  # a bug of the runner itself: logged here rather than lost in an unretrieved task
            log.exception("job %s: the runner failed", job.id)
        finally:
            self._in_flight.pop(job.id, None)
            self.wake()

    async def _analyse_and_store(self, job: Job) -> tuple[str, bool] | None:
        """Run the analysis and store it; returns None when done, else (error, retryable) to record."""
        from throwlab.motion.errors import AnalysisError

        loop = asyncio.get_running_loop()
        try:
            inputs = await asyncio.to_thread(self.load_inputs, job)
            parsed = self._take_hint(job.session_id) if job.attempts == 1 else None
            out = await loop.run_in_executor(self._pool, functools.partial(
                worker.run_analysis, prior_alignment=inputs.setup_alignment,
                setup_calibration=inputs.setup_calibration), job.id, inputs.files, inputs.athlete_json, parsed)
            done = await asyncio.to_thread(self.queue.finish, job.id, self.owner,
                                           lambda tx: self.store_results(tx, job, out))
            if not done:
                log.warning("job %s: lease lost before the results were stored; discarded", job.id)
            return None
        except asyncio.CancelledError:
            raise
        except (InputError, AnalysisError, RawDataError) as exc:
            return str(exc), False
        except BrokenProcessPool:
            log.error("job %s: a worker process died; restarting the pool", job.id)
            self._replace_broken_pool()
            return "the worker process died during the analysis", True
        except Exception as exc:
            if is_disk_full(exc):
                log.error("job %s: the disk is full; its results could not be stored (%s)", job.id, exc)
                self._disk_full()
                return DISK_FULL_ERROR, False
            log.error("job %s failed:\n%s", job.id, traceback.format_exc())
            return f"internal error: {type(exc).__name__}: {exc}", False

    async def _record_failure(self, job: Job, error: str, retryable: bool) -> None:
        """``queue.fail`` until it is written: a full disk (or a database briefly unwritable) only delays it. The
        job stays in flight meanwhile, so its lease is renewed whenever writing works again."""
        delay = 0.1
        while True:
            try:
                await asyncio.to_thread(self.queue.fail, job.id, self.owner, error, retryable)
                break
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                if is_disk_full(exc):
                    self._disk_full()
                log.error("job %s: could not record its failure (%s: %s); trying again in %.1f s", job.id,
                          type(exc).__name__, exc, delay)
            await asyncio.sleep(delay)
            delay = min(2 * delay, max(self.lease_s / 8, 0.1))
        if self.reserve is not None:
            await asyncio.to_thread(self.reserve.ensure)

    def _disk_full(self) -> None:
        """Give back the disk reserve (once), so that what failed can be written down."""
        if self.reserve is not None and self.reserve.release():
            log.warning("the disk is full: gave back the %d MB disk reserve %s so that failures can be recorded "
                        "(it is made again when there is room)", self.reserve.size // (1024 * 1024),
                        self.reserve.path)

    def _replace_broken_pool(self) -> None:
        old = self._pool
        if old is not None and getattr(old, "_broken", False):
            self._pool = self._make_pool()
            self._terminate_pool(old)

"""REST jobs in worker processes, so that they cannot delay streams.

A trajectory's parsing, resampling, windows and inference are Python and numpy that would hold
the streaming process's GIL for seconds. They run in `IONET_REST_WORKERS` spawned processes
instead (each with the models loaded once), at most `IONET_REST_CONCURRENCY` jobs at a time;
up to `IONET_REST_QUEUE` more wait for a turn, and beyond that a request is refused at once
with 503 `overloaded` and a Retry-After. The pool starts beside the models' loading and
/readyz waits for it; until then REST answers 503 `not_ready`.
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from ionet.api.errors import ApiError, Code
from ionet.api.jobs import process
from ionet.api.jobs.process import Answer
from ionet.api.logs import log_config
from ionet.api.settings import Settings

log = logging.getLogger(__name__)
# Long enough for a running job to end; then the worker is killed (the server is going away).
STOP_GRACE_S = 5.0
# Seconds a refused (`overloaded`) REST client is told to wait: about one job's time.
RETRY_AFTER_S = 2.0


class RestPool:
    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.ready = False
        self.failure: str | None = None  # why the workers could not start: unhealthy
        self._executor: ProcessPoolExecutor | None = None
        self._slots = asyncio.Semaphore(settings.rest_concurrency)
        self._waiting = 0
        self._restarting: asyncio.Future[None] | None = None

    def start(self) -> None:
        """Spawn the workers and wait until each has loaded the models; blocking."""
        s = self.settings
        executor = ProcessPoolExecutor(
            s.rest_workers,
            # spawn: a fork would copy the server's threads, sockets and onnxruntime sessions.
            mp_context=multiprocessing.get_context("spawn"),
            initializer=process.init,
            initargs=(s.models, s.precision, s.intra_threads, log_config(s)),
        )
        self._executor = executor
        try:
            # One ping per worker, all at once: each submit finding no idle worker spawns one.
            pings = [executor.submit(process.ping) for _ in range(s.rest_workers)]
            pids = {f.result() for f in pings}
        except Exception as err:
            log.exception("starting REST workers failed")
            self.failure = f"starting REST workers failed: {err}"
            # A broken pool shut down and joined now: left to the exit, its queues' semaphores
            # outlived the process (the resource tracker warned on stderr, outside the logs).
            self._executor = None
            executor.shutdown(wait=True, cancel_futures=True)
            return
        self.ready = True
        log.info("REST workers ready: pid %s", ", ".join(map(str, sorted(pids))))

    async def compute(
        self, body: bytes, content_type: str, query: dict[str, str], model: dict[str, Any]
    ) -> Answer:
        """A trajectory computed by a worker; raises `ApiError` for a refused request."""
        limit = self.settings.max_rest_samples
        answer: Answer = await self.run(process.compute, body, content_type, query, limit, model)
        return answer

    async def run(self, fn: Callable[..., Any], *args: Any) -> Any:
        """`fn(*args)` in a worker (a module-level function, its answer pickled back), at most
        IONET_REST_CONCURRENCY at a time; a `process.Refusal` answer is raised as ApiError."""
        if not self.ready:
            raise ApiError(Code.NOT_READY, self.failure or "REST workers starting")
        if self._slots.locked() and self._waiting >= self.settings.rest_queue:
            raise ApiError(
                Code.OVERLOADED,
                f"{self.settings.rest_concurrency} REST job(s) running and "
                f"{self._waiting} waiting; retry later",
                RETRY_AFTER_S,
            )
        self._waiting += 1
        try:
            await self._slots.acquire()
        finally:
            self._waiting -= 1
        executor = self._executor
        if executor is None:  # stopped or restarting while this request waited
            self._slots.release()
            raise ApiError(Code.NOT_READY, "REST workers starting")
        try:
            out = await asyncio.wrap_future(executor.submit(fn, *args))
        except BrokenProcessPool:
            # A worker died (killed for memory, say): no later job could run on this pool.
            if executor is self._executor:  # the first job to notice restarts it
                self.ready, self._executor = False, None
                log.error("a REST worker died; starting new ones")
                executor.shutdown(wait=False, cancel_futures=True)
                self._restarting = asyncio.get_running_loop().run_in_executor(None, self.start)
            raise ApiError(Code.INTERNAL, "the REST worker died; see the server log") from None
        finally:
            self._slots.release()
        if isinstance(out, process.Refusal):
            raise ApiError(out.code, out.message)
        return out

    def stop(self) -> None:
        """Shut the workers down: a job still running gets `STOP_GRACE_S`, then is killed."""
        self.ready = False
        executor, self._executor = self._executor, None
        if executor is None:
            return
        # The processes, before shutdown forgets them (no public accessor).
        processes = list((executor._processes or {}).values())
        executor.shutdown(wait=False, cancel_futures=True)
        deadline = time.monotonic() + STOP_GRACE_S
        for p in processes:
            p.join(max(deadline - time.monotonic(), 0.0))
            if p.is_alive():
                log.warning("REST worker %s still busy at shutdown: killed", p.pid)
                p.kill()
                p.join()

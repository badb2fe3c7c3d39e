"""Planners off the control tick: a worker process plans, the loop plays the result.

A plan (a minimum-effort goto, a path around obstacles, a clip sent through the API) takes from
milliseconds to a second of computation — a hundred ticks.  The loop never waits for one: the
command stage captures the start state *in the tick* (the exact reference the motion will start
from), hands a :class:`PlanJob` to the planner and answers ``planning`` with a motion id at once;
the planner computes it elsewhere and hands a :class:`PlanDone` back, which the command stage of
a later tick turns into a started motion (or a failed one, with the planner's reason).

:class:`ProcessPlanner` (the daemon's) runs the jobs one at a time in a worker **process**: the
planners are Python and numpy, and in a thread they would hold the interpreter lock the control
loop needs every few milliseconds.  The worker runs in the idle scheduling class
(``SCHED_IDLE``: only on CPU time nothing else wants), never at the loop's real-time priority;
a job that runs longer than its time limit has the worker killed and restarted, and fails
with a reason saying so.  The worker is started (and its imports done) a few seconds after the
planner is made (``prewarm``, ``prewarm_after``: once the daemon's servos are up), so the first
plan does not pay for it.

:class:`InlinePlanner` runs each job at dispatch, in the caller's thread, and hands the result
back for the next tick: deterministic, for the virtual-time tests.

Neither ever blocks the loop: :meth:`Planner.dispatch` only queues (a full queue refuses the
plan), and results go to the ``deliver`` callback given at construction (the service's plan
inbox), which only appends.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import multiprocessing.connection
import os
import queue
import signal
import threading
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from motiond.controllers.motion.base import Motion, MotionError

__all__ = [
    "PLAN_QUEUE",
    "PLAN_TIME_LIMIT",
    "Deliver",
    "InlinePlanner",
    "PlanDone",
    "PlanJob",
    "Planned",
    "Planner",
    "ProcessPlanner",
]

log = logging.getLogger(__name__)

PLAN_TIME_LIMIT = 10.0
"""Longest a plan may compute [s] before its worker is killed and the plan fails."""

PLAN_QUEUE = 4
"""Plans that may wait for the worker; one more is refused ("busy planning")."""

_ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""The worker's environment: one thread per BLAS (set while it is spawned)."""

WORKER_NICE = 19
"""The worker's ``nice`` where the idle scheduling class is not available."""


@dataclass(frozen=True)
class PlanJob:
    """One plan to compute: a module-level function and its (picklable) arguments.

    Attributes:
        fn: returns the planned :class:`~motiond.controllers.motion.base.Motion` (its joint
            names are the joints it drives), or a :class:`Planned` with its figures; raises
            ``MotionError`` (or ``ValueError``) with a reason a user can act on when no plan
            exists.
        args, kwargs: its arguments (sent to the worker process by pickle).
        what: a short description for errors ("min-effort goto of shoulder, elbow").
    """

    fn: Callable[..., Motion | Planned]
    args: tuple[Any, ...] = ()
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    what: str = "plan"


@dataclass(frozen=True)
class Planned:
    """What a job may return instead of a bare motion: the motion and the plan's figures.

    Attributes:
        motion: the planned motion.
        figures: what the plan is, for its motion record and the user (plain JSON data:
            its cost, RMS torque against min-jerk's, its path and clearance, …).
    """

    motion: Motion
    figures: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class PlanDone:
    """A plan's outcome, handed back to the loop.

    Attributes:
        plan_id: the motion id the loop gave the plan when it was asked for.
        motion: the planned motion; None when planning failed.
        reason: why it failed ("" on success).
        seconds: how long it computed [s] (the worker's own clock; 0 when unknown).
        figures: the plan's figures (:class:`Planned`), empty when there are none.
    """

    plan_id: int
    motion: Motion | None
    reason: str = ""
    seconds: float = 0.0
    figures: Mapping[str, Any] = field(default_factory=dict)


Deliver = Callable[[PlanDone], None]
"""Where plan outcomes go (any thread; it must only hand over and return)."""


class Planner(Protocol):
    """What the loop needs of a planner."""

    def dispatch(self, plan_id: int, job: PlanJob) -> str:
        """Queue ``job``; "" when queued, else why not (nothing queued)."""
        ...

    def close(self) -> None:
        """Stop planning: queued plans fail, the worker stops."""
        ...


def _run(job: PlanJob) -> tuple[Planned | None, str]:
    """Compute ``job``: (its plan, "") or (None, the reason)."""
    try:
        out = job.fn(*job.args, **dict(job.kwargs))
    except (MotionError, ValueError) as exc:
        return None, str(exc)
    except Exception as exc:  # a planner bug: say so, with where, and keep the daemon
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" at {tb[-1].filename}:{tb[-1].lineno}" if tb else ""
        return None, f"the planner failed: {exc!r}{where} (a motiond bug: please report it)"
    return (out if isinstance(out, Planned) else Planned(out)), ""


class InlinePlanner:
    """Runs each job at dispatch and delivers at once (the next tick plays it): for tests in
    virtual time, deterministic.

    Args:
        deliver: where outcomes go.
    """

    def __init__(self, deliver: Deliver) -> None:
        self._deliver = deliver
        self._closed = False

    def dispatch(self, plan_id: int, job: PlanJob) -> str:
        """Compute ``job`` now and deliver its outcome; "" (it never refuses unless closed)."""
        if self._closed:
            return "the planner is closed"
        plan, reason = _run(job)
        if plan is None:
            self._deliver(PlanDone(plan_id, None, f"{job.what}: {reason}"))
        else:
            self._deliver(PlanDone(plan_id, plan.motion, "", figures=plan.figures))
        return ""

    def close(self) -> None:
        """Refuse further jobs."""
        self._closed = True


def _lower_priority() -> None:
    """In the worker: the idle scheduling class (it runs only on CPU time nothing else wants —
    the loop, the API, a simulator answering for the servos always come first), else ``nice``
    +19; and deaf to Ctrl+C — the terminal sends SIGINT to the whole process group, and the
    daemon, which parks the rig first, ends the worker itself (a traceback from it would only
    confuse)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):  # not Linux, or not permitted: the lowest nice instead
        with contextlib.suppress(OSError):
            os.nice(WORKER_NICE)


def _worker(conn: multiprocessing.connection.Connection) -> None:  # pragma: no cover - child
    """The worker process: receive jobs, send ``(motion, reason, seconds)`` back."""
    import time

    _lower_priority()
    import motiond.controllers.local
    import motiond.controllers.motion  # noqa: F401

    conn.send(("ready", None, 0.0))
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        t0 = time.perf_counter()
        plan, reason = _run(job)
        seconds = time.perf_counter() - t0
        try:
            conn.send((plan, reason, seconds))
        except Exception as exc:  # the result would not pickle: a planner bug
            conn.send((None, f"the plan could not be sent back: {exc!r}", seconds))


class ProcessPlanner:
    """Runs jobs one at a time in a worker process (the daemon's planner).

    Args:
        deliver: where outcomes go (called from the planner's own thread).
        time_limit: longest a job may compute [s]; the worker is then killed and restarted.
        queue_size: jobs that may wait; more are refused.
        prewarm: start the worker before the first job (else at it).
        prewarm_after: wait this long [s] before starting it (the daemon: until its servos
            are up and its loop runs — the worker's imports take a second of CPU); a job that
            comes sooner starts it at once.
    """

    def __init__(
        self,
        deliver: Deliver,
        *,
        time_limit: float = PLAN_TIME_LIMIT,
        queue_size: int = PLAN_QUEUE,
        prewarm: bool = True,
        prewarm_after: float = 0.0,
    ) -> None:
        if not time_limit > 0:
            raise ValueError(f"time_limit must be > 0 s (got {time_limit!r})")
        self._deliver = deliver
        self._time_limit = time_limit
        self._jobs: queue.Queue[tuple[int, PlanJob] | None] = queue.Queue(maxsize=queue_size)
        self._ctx = multiprocessing.get_context("spawn")
        self._proc: Any = None
        self._conn: multiprocessing.connection.Connection | None = None
        self._closed = False
        self._prewarm = prewarm
        self._prewarm_after = prewarm_after
        self._thread = threading.Thread(target=self._serve, name="motiond-planner", daemon=True)
        self._thread.start()

    # --- the worker process -------------------------------------------------------------

    def _start_worker(self) -> None:
        """Spawn the worker process (the planner's thread)."""
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(target=_worker, args=(child,), name="motiond-planner", daemon=True)
        # One BLAS thread in the worker: the plans are many small products, and OpenBLAS's
        # threads spinning on a small machine made them ~13x slower (and took the loop's core).
        saved = {k: os.environ.get(k) for k in _ONE_THREAD}
        os.environ.update(_ONE_THREAD)
        try:
            proc.start()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        child.close()
        self._proc, self._conn = proc, parent

    def _stop_worker(self, kill: bool) -> None:
        proc, conn = self._proc, self._conn
        self._proc, self._conn = None, None
        if conn is not None:
            if not kill:
                with contextlib.suppress(OSError, ValueError):
                    conn.send(None)
            conn.close()
        if proc is not None:
            if kill:
                proc.kill()
            proc.join(timeout=2.0)
            if proc.is_alive():  # pragma: no cover - it ignored the request
                proc.kill()
                proc.join(timeout=2.0)

    def _wait_ready(self) -> str:
        """Wait for the worker's hello (its imports); "" or why it did not come."""
        conn = self._conn
        assert conn is not None
        if not conn.poll(60.0):
            return "the planner's worker process did not start within 60 s"
        try:
            conn.recv()
        except (EOFError, OSError) as exc:
            return f"the planner's worker process failed to start: {exc!r}"
        return ""

    # --- the planner's thread -----------------------------------------------------------

    def _serve(self) -> None:
        first: tuple[int, PlanJob] | None = None
        if self._prewarm:
            # the first job, if it comes before the prewarm time, starts the worker
            with contextlib.suppress(queue.Empty):
                first = self._jobs.get(timeout=self._prewarm_after)
            if first is not None or not self._closed:
                self._ensure_worker()
            if first is None and self._closed:
                return
        while True:
            item = first if first is not None else self._jobs.get()
            first = None
            if item is None:
                break
            plan_id, job = item
            why = self._ensure_worker()
            if why:
                self._deliver(PlanDone(plan_id, None, f"{job.what}: {why}"))
                continue
            self._deliver(self._compute(plan_id, job))
        self._stop_worker(kill=False)

    def _ensure_worker(self) -> str:
        """Start the worker process if it is not running; "" or why it could not."""
        if self._conn is not None:
            return ""
        self._start_worker()
        why = self._wait_ready()
        if why:
            log.error("%s", why)
            self._stop_worker(kill=True)
        return why

    def _compute(self, plan_id: int, job: PlanJob) -> PlanDone:
        conn = self._conn
        assert conn is not None
        try:
            conn.send(job)
            ready = conn.poll(self._time_limit)
            if not ready:
                self._stop_worker(kill=True)
                return PlanDone(
                    plan_id,
                    None,
                    f"{job.what}: no plan within {self._time_limit:g} s (the planner was "
                    "stopped); ask for a shorter or simpler motion",
                    self._time_limit,
                )
            plan, reason, seconds = conn.recv()
        except (EOFError, OSError) as exc:
            self._stop_worker(kill=True)
            if self._closed:
                return PlanDone(plan_id, None, f"{job.what}: the daemon stopped while planning")
            return PlanDone(plan_id, None, f"{job.what}: the planner's worker died ({exc!r})")
        except Exception as exc:  # the job would not pickle: a motiond bug
            return PlanDone(plan_id, None, f"{job.what}: could not be sent to the planner: {exc!r}")
        if plan is None:
            return PlanDone(plan_id, None, f"{job.what}: {reason}", seconds)
        return PlanDone(plan_id, plan.motion, "", seconds, plan.figures)

    # --- the loop's side ----------------------------------------------------------------

    def dispatch(self, plan_id: int, job: PlanJob) -> str:
        """Queue ``job`` (never blocks); "" when queued, else why not."""
        if self._closed:
            return "the planner is closed"
        try:
            self._jobs.put_nowait((plan_id, job))
        except queue.Full:
            return f"busy: {self._jobs.maxsize} plans already wait; retry when one has started"
        return ""

    def close(self) -> None:
        """Stop: queued plans fail, a plan being computed is dropped (its worker killed after
        a second), the worker process exits."""
        if self._closed:
            return
        self._closed = True
        while True:  # queued jobs fail (their motions are reported failed)
            try:
                item = self._jobs.get_nowait()
            except queue.Empty:
                break
            if item is not None:
                self._deliver(PlanDone(item[0], None, "the daemon stopped before it was planned"))
        self._jobs.put(None)
        self._thread.join(timeout=1.0)
        if self._thread.is_alive():  # a plan still computing: stop its worker
            proc = self._proc
            if proc is not None:
                proc.kill()
            self._thread.join(timeout=5.0)

"""Many trials at once: in parallel processes on this machine, or on a Dask cluster.

:func:`run_trials` checks the trials (:func:`check_trials`: no FIFO or device, no clip twice,
no output an input) and runs each with :func:`pipeline.trial.run_trial`, one core each, or on a
Dask distributed cluster (``scheduler=ADDRESS``; the workers must see the same files under the
same paths). A trial that fails is recorded with its error and the others go on; the trials
already complete with the same inputs are reused. While the batch runs, its heartbeat beats in
``--out`` (:class:`~pipeline.trial.Heartbeat`): a trial of a batch that has stopped is never
written.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing as mp
import os
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Sequence

import pandas as pd

from .errors import PipelineError
from .manifest import BATCH_FILES, ManifestError
from .trial import (Heartbeat, Outcome, Trial, TrialOptions, check_regular_files, fingerprint,
                    finished_outcome, run_trial, spec_key, video_hash)

__all__ = ["run_batch", "run_trials", "BatchRun", "check_trials", "BatchStopped",
           "HEARTBEAT_FILE"]

HEARTBEAT_FILE = ".analyse-batch"
"""A running batch's heartbeat in its ``--out`` (:class:`Heartbeat`)."""


def check_trials(trials: Sequence[Trial]) -> None:
    """Before any work: every trial's input is a file or a folder (never a FIFO or a
    device), and no two trials are the same clip analysed the same way (a trial counted
    twice makes a group's sd shrink and its joint fit narrower than it is), which is an
    error naming both."""
    seen: dict[tuple, list[Trial]] = {}
    for t in trials:
        check_regular_files(t)
        try:
            quick = fingerprint(t.video)
        except (OSError, PipelineError):
            continue                   # unreadable: the trial fails with its own error
        how = (spec_key(t.robot), t.camera and spec_key(t.camera), t.fps, t.tracks_format,
               t.names, t.units, t.height_px, t.points)
        for earlier in seen.get((quick, how), []):
            if video_hash(earlier.video) == video_hash(t.video):
                raise ManifestError(f"trials {earlier.name} ({earlier.video}) and {t.name} "
                                    f"({t.video}) are the same clip analysed the same way: "
                                    "counted twice, a group's sd would shrink; leave one of "
                                    "them out")
        seen.setdefault((quick, how), []).append(t)


# ------------------------------------------------------------------------------------------
# many trials
# ------------------------------------------------------------------------------------------
def _pool_context():
    fork = "fork" in mp.get_all_start_methods() and threading.active_count() == 1
    return mp.get_context("fork" if fork else "spawn")


HELD_AT_START = {signal.SIGINT, signal.SIGHUP, signal.SIGTERM}
"""Signals held while a pool's workers start (their handlers are not set yet)."""
WATCH_PARENT_S = 0.5
"""A worker process checks this often that the batch that started it still runs."""


@contextlib.contextmanager
def _beating(out_dir: Path) -> Iterator[Heartbeat]:
    """A heartbeat for the batch writing into ``out_dir`` while the block runs (its
    :meth:`Heartbeat.start` starts the beating); its file is removed at the end, unless
    another batch has taken it over."""
    beat = Heartbeat(out_dir / HEARTBEAT_FILE, os.urandom(8).hex())
    try:
        beat.path.write_text(beat.token)
        yield beat
    finally:
        beat._stop.set()
        for thread in beat._thread:
            thread.join()
        with contextlib.suppress(OSError):
            if beat.path.read_text() == beat.token:
                beat.path.unlink()


def _stop_worker(signum, frame) -> None:
    """A worker told to stop: its unfinished outputs removed, it exits at once (unwinding
    through whatever it was in would print tracebacks of the libraries it was in)."""
    from .output import abandon

    abandon()
    os._exit(128 + signum)


def _ignore(signum, frame) -> None:
    """Ctrl-C and a closed terminal reach the workers too; the batch's own process answers
    them (and stops the workers)."""


def _worker_init(parent: int) -> None:
    """A worker stops (:func:`_stop_worker`) when told to (SIGTERM from the batch) or when the
    batch that started it is gone (killed: the worker is then another process's child)."""
    from .output import deferred

    signal.signal(signal.SIGTERM, deferred(_stop_worker))
    for sig in (signal.SIGINT, signal.SIGHUP):
        signal.signal(sig, _ignore)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, HELD_AT_START)   # (see _run_local)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(WATCH_PARENT_S)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="watch-parent", daemon=True).start()


def _stop_pool(pool: cf.ProcessPoolExecutor) -> None:
    """Cancel the queued trials and end the running ones (their workers clean up)."""
    workers = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for w in workers:
        if w.is_alive():
            w.terminate()                    # SIGTERM: see _worker_init
    for w in workers:
        w.join(timeout=10)
        if w.is_alive():
            w.kill()


def _start_resource_tracker() -> None:
    """Start multiprocessing's resource tracker (the pool's helper process) deaf to a closed
    terminal, as it is to Ctrl-C: else SIGHUP kills it and it is started again, with
    tracebacks (an ignored signal stays ignored in the process it starts)."""
    from multiprocessing import resource_tracker

    try:
        previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    except ValueError:                   # not the main thread: as it is
        resource_tracker.ensure_running()
        return
    try:
        resource_tracker.ensure_running()
    finally:
        signal.signal(signal.SIGHUP, previous)


def _run_local(trials, options, out_dir, jobs, force, report, heartbeat):
    outcomes: dict[int, Outcome] = {}
    todo = list(range(len(trials)))
    if jobs == 1:
        heartbeat.start()
        for i in todo:
            outcomes[i] = run_trial(trials[i], options, out_dir, force=force,
                                    heartbeat=heartbeat)
            report(outcomes[i])
        return outcomes
    _start_resource_tracker()
    for attempt in range(2):   # a worker killed by the system breaks the pool: retry once
        broken = []
        pool = cf.ProcessPoolExecutor(max_workers=min(jobs, len(todo)),
                                      mp_context=_pool_context(), initializer=_worker_init,
                                      initargs=(os.getpid(),))
        try:
            # a worker is deaf to Ctrl-C from its first instant (it inherits the mask; its
            # handlers, once set, unblock them), and nothing is forked beside the heartbeat
            previous = signal.pthread_sigmask(signal.SIG_BLOCK, HELD_AT_START)
            try:
                futures = {pool.submit(run_trial, trials[i], options, out_dir, force=force,
                                       heartbeat=heartbeat): i for i in todo}
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, previous)
            heartbeat.start()
            for fut in cf.as_completed(futures):
                i = futures[fut]
                try:
                    outcomes[i] = fut.result()
                except cf.process.BrokenProcessPool:
                    broken.append(i)
                    continue
                report(outcomes[i])
        except BaseException:        # interrupted (SIGINT, SIGTERM): stop now, not after all
            _stop_pool(pool)
            raise
        pool.shutdown(wait=True)
        if not broken:
            break
        todo = sorted(broken)
        force = False     # what finished before the break is kept
    for i in todo:
        if i not in outcomes:
            outcomes[i] = Outcome(trials[i], "failed", error=f"{trials[i].video}: the worker "
                                  "process analysing it died (out of memory?)")
            report(outcomes[i])
    return outcomes


class BatchStopped(PipelineError):
    """A batch that could not go on (its Dask scheduler lost): the message says why, and
    ``outcomes`` are every trial's, those that did not finish marked ``"not run"``."""

    def __init__(self, message: str, outcomes: list[Outcome]) -> None:
        super().__init__(message)
        self.outcomes = outcomes


def _run_dask(trials, options, out_dir, scheduler, force, report, heartbeat):
    try:
        from distributed import Client, KilledWorker, as_completed
    except ImportError:
        raise PipelineError("--scheduler needs Dask's distributed scheduler: pip install "
                            "'takeoff-analysis[cluster]'") from None
    try:
        client = Client(scheduler, timeout="20s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise PipelineError(f"--scheduler {scheduler}: cannot reach the Dask scheduler "
                            f"({exc})") from None
    outcomes: dict[int, Outcome] = {}
    lost = None
    with client:
        heartbeat.start()
        futures = client.map(run_trial, trials, options=options, out_dir=str(out_dir),
                             force=force, heartbeat=heartbeat, pure=False,
                             key=[f"analyse-{t.name}-{os.urandom(4).hex()}" for t in trials])
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures):
                i = index[fut.key]
                try:
                    outcomes[i] = fut.result()
                except KilledWorker as exc:   # the workers running it died: that trial
                    outcomes[i] = Outcome(trials[i], "failed", error=f"{trials[i].video}: "
                                          f"the Dask task failed ({type(exc).__name__}: {exc})")
                except Exception as exc:  # run_trial never raises: the cluster itself failed
                    lost = exc
                    break
                report(outcomes[i])
        except BaseException as exc:  # interrupted, or the scheduler gone under the loop
            if not isinstance(exc, Exception) or client.status == "running":
                with contextlib.suppress(Exception):
                    client.cancel(futures, force=True)
                raise
            lost = exc
    if lost is not None:
        left = []
        for i in range(len(trials)):
            if i in outcomes:
                continue
            done = finished_outcome(trials[i], options, Path(out_dir))   # written, its word lost
            outcomes[i] = done or Outcome(trials[i], "not run", error=f"the Dask scheduler "
                                          f"at {scheduler} was lost before it ran")
            if done is None:
                left.append(i)
        raise BatchStopped(f"--scheduler {scheduler}: lost the Dask scheduler, "
                           f"{len(left)} of {len(trials)} trials not run",
                           [outcomes[i] for i in range(len(trials))])
    return outcomes


@dataclass(frozen=True, eq=False)
class BatchRun:
    """What a batch did: each trial's outcome (in the trials' order) and the tables it wrote
    (``batch_summary.csv``: a row per trial; ``batch_groups.csv``: a row per group)."""

    outcomes: list[Outcome]
    table: pd.DataFrame
    groups: pd.DataFrame


def run_batch(trials: Sequence[Trial], out_dir: str | Path, *,
              options: TrialOptions = TrialOptions(), jobs: int | None = None,
              scheduler: str | None = None, force: bool = False,
              report: Callable[[Outcome], None] | None = None,
              started: Callable[[], None] | None = None) -> BatchRun:
    """Analyse the trials into ``out_dir`` as ``analyse --manifest`` does: each trial's
    folder (:func:`run_trials`), then the batch's tables, the groups' joint fits and the
    report, with ``out_dir`` locked against another run meanwhile. A batch that stops
    (:class:`BatchStopped`) writes what finished first."""
    from .output import locked
    from .report.batch import write_batch

    with locked(out_dir, inputs=[t.video for t in trials]):
        try:
            outcomes = run_trials(trials, out_dir, options=options, jobs=jobs,
                                  scheduler=scheduler, force=force, report=report,
                                  started=started)
        except BatchStopped as stopped:    # what finished is kept, the rest marked not run
            write_batch(stopped.outcomes, out_dir)
            raise
        table, groups = write_batch(outcomes, out_dir)
    return BatchRun(outcomes, table, groups)


def run_trials(trials: Sequence[Trial], out_dir: str | Path, *,
               options: TrialOptions = TrialOptions(), jobs: int | None = None,
               scheduler: str | None = None, force: bool = False,
               report: Callable[[Outcome], None] | None = None,
               started: Callable[[], None] | None = None) -> list[Outcome]:
    """Run every trial (in parallel processes, or on a Dask cluster) and return their
    outcomes in the trials' order, after checking them (:func:`check_trials`, and that no
    output is an input); ``started`` is called once they pass, ``report`` as each trial
    finishes.

    ``jobs`` defaults to one per core; ``force`` redoes trials that are already complete.
    """
    from .output import check_paths

    out_dir = Path(out_dir).absolute()
    check_trials(trials)
    inputs = [p for t in trials for p in (t.video, t.robot, t.camera)]
    check_paths([out_dir / name for name in BATCH_FILES], inputs)
    for t in trials:
        check_paths([out_dir / t.name], inputs)
    out_dir.mkdir(parents=True, exist_ok=True)
    if started is not None:
        started()
    tell = report or (lambda outcome: None)

    def report(outcome: Outcome) -> None:
        if outcome.search_picture is not None:      # written here, by one process
            _write_search_picture(outcome, out_dir)
        tell(outcome)

    if not trials:
        return []
    with _beating(out_dir) as heartbeat:
        if scheduler:
            outcomes = _run_dask(trials, options, out_dir, scheduler, force, report,
                                 heartbeat)
        else:
            jobs = jobs or os.cpu_count() or 1
            if jobs < 1:
                raise ValueError("jobs must be >= 1")
            outcomes = _run_local(trials, options, out_dir, jobs, force, report, heartbeat)
    return [outcomes[i] for i in range(len(trials))]


def _write_search_picture(outcome: Outcome, out_dir: Path) -> None:
    """A trial whose robot search failed: its picture of the candidate blobs into
    ``out_dir``, named in its error (see :mod:`pipeline.report.first_frame`)."""
    from .report.first_frame import search_failure_message, write_search_picture

    try:
        picture = write_search_picture(outcome.search_picture, out_dir, outcome.trial.name)
        outcome.error = search_failure_message(outcome.error, picture)
    except (OSError, PipelineError) as err:
        outcome.error = search_failure_message(outcome.error, None, str(err))
    outcome.search_picture = None



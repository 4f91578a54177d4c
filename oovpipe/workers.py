"""Work spread over processes: N local processes (``--workers N``) or the actors of a Ray cluster
(``--ray``). A worker builds its state once (``factory()``: e.g. the networks it loads, read once
per worker, not once per job) and then runs jobs on it; each result comes back tagged with its
job's index, in the order the jobs finish.

A worker's ``run(job, report)`` returns what the job gave and may call ``report(message)`` on the
way (progress); an exception it lets out fails that job alone. Ctrl-C (or SIGTERM) in the parent
stops the workers by SIGTERM: a job under way finishes its files as a one-process run would, and
what came back before is kept.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import signal
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from oovpipe.errors import Terminated, UserError, signal_name

MAX_PER_CORE = 4


def cores() -> int:
    """The CPU cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def check_workers(n: int | None) -> None:
    """``--workers N``: 1 to 4 x the cores; anything else is a UserError before any work starts."""
    if n is not None and not 1 <= n <= MAX_PER_CORE * cores():
        raise UserError(f"--workers {n}: give 1 to {MAX_PER_CORE * cores()} (this machine's {cores()} cores x "
                        f"{MAX_PER_CORE})")


def threads_per_worker(n: int) -> int:
    """ONNX Runtime threads for each of ``n`` workers so that n x threads fits the cores."""
    return max(1, cores() // n)


@dataclass(frozen=True)
class Failed:
    """A job that raised instead of returning: ``message`` (its type and text)."""

    message: str


@dataclass(frozen=True)
class Stopped:
    """A job that a stop signal ended before it returned anything."""

    signal: str


def run_local(factory: Callable, jobs: Sequence, workers: int, on_result: Callable,
              on_report: Callable | None = None) -> str | None:
    """Run ``jobs`` in ``workers`` spawned processes, each with one ``factory()``; ``on_result(i,
    result)`` for each job as it finishes (a ``Failed`` or ``Stopped`` for one that did not return),
    ``on_report(i, message)`` for its reports. Returns the name of the signal that stopped the run
    (every job then has had its ``on_result``), or None."""
    ctx = mp.get_context("spawn")   # no fork of a parent that holds ONNX Runtime's threads
    tasks, results = ctx.Queue(), ctx.Queue()
    for item in enumerate(jobs):
        tasks.put(item)
    n = min(workers, len(jobs))
    for _ in range(n):
        tasks.put(None)
    procs = [ctx.Process(target=_serve, args=(factory, tasks, results), daemon=True) for _ in range(n)]
    for p in procs:
        p.start()
    pending, stopped = set(range(len(jobs))), None
    try:
        while pending:
            try:
                stopped = _collect(results, procs, pending, on_result, on_report) or stopped
            except KeyboardInterrupt as e:
                if stopped is not None:
                    raise              # a second Ctrl-C: stop waiting for the workers' files
                stopped = signal_name(e)
                for p in procs:
                    if p.is_alive():
                        os.kill(p.pid, signal.SIGTERM)
    finally:
        for p in procs:
            p.join(timeout=5)
            if p.is_alive():
                p.kill()
    return stopped


def _collect(results, procs, pending: set, on_result, on_report) -> str | None:
    """Take what the workers sent within half a second; jobs left when every worker is gone end
    as ``Failed`` (a worker that died) or ``Stopped``. Returns a stop signal a job reported."""
    try:
        kind, i, payload = results.get(timeout=0.5)
    except queue.Empty:
        if not any(p.is_alive() for p in procs):
            codes = sorted({p.exitcode for p in procs})
            for i in sorted(pending):
                on_result(i, Failed(f"its worker process ended (exit code {', '.join(map(str, codes))})"))
            pending.clear()
        return None
    if kind == "report":
        if on_report is not None:
            on_report(i, payload)
        return None
    pending.discard(i)
    on_result(i, payload)
    return payload.signal if isinstance(payload, Stopped) else None


def _serve(factory: Callable, tasks, results) -> None:
    """A worker process: one ``factory()``, then jobs until the queue's end or a SIGTERM (SIGINT
    is the parent's to decide on: a terminal's Ctrl-C reaches every process of its group)."""
    asked = []

    def stop(signum, frame):
        asked.append(signum)
        raise Terminated

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, stop)
    i = None
    try:
        worker = factory()
        while not asked and (item := tasks.get()) is not None:
            i, job = item
            try:
                out = worker.run(job, lambda msg, i=i: results.put(("report", i, msg)))
            except KeyboardInterrupt:
                raise
            except Exception as e:  # noqa: BLE001 - one job's failure is that job's row, not the worker's end
                out = Failed(f"{type(e).__name__}: {e}")
            results.put(("done", i, out))
            i = None
    except KeyboardInterrupt:
        if i is not None:
            results.put(("done", i, Stopped("SIGTERM")))


def connect_ray(address: str | None, num_cpus: int | None = None):
    """The ``ray`` module, connected: to ``address`` (``auto``: the cluster the environment names),
    or without one to a new local Ray of ``num_cpus`` CPUs. A missing package or an unreachable
    cluster is a UserError."""
    try:
        import ray
    except ImportError:
        raise UserError("--ray needs Ray: pip install 'oovpipe[ray]'") from None
    if ray.is_initialized():
        return ray
    if address and address != "auto":
        _reachable(address)
    try:
        if address:
            ray.init(address=address, log_to_driver=False, logging_level="ERROR")
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    except Exception as e:  # noqa: BLE001 - Ray raises ConnectionError, RuntimeError, ValueError by version
        first = (str(e).strip().splitlines() or [type(e).__name__])[0][:200]
        raise UserError(f"--ray{'-address ' + address if address else ''}: cannot reach a Ray cluster ({first}); start one with "
                        "'ray start --head', or give --ray without an address for a local one") from None
    return ray


def _reachable(address: str, timeout_s: float = 5.0) -> None:
    """A TCP connection to ``address`` (``HOST:PORT`` or ``ray://HOST:PORT``) within ``timeout_s``,
    else a UserError: Ray itself would retry for minutes before it gave up."""
    import socket

    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except ValueError:
        raise UserError(f"--ray-address {address}: give HOST:PORT (the address 'ray start --head' printed) or auto") from None
    except OSError as e:
        raise UserError(f"--ray-address {address}: nothing answers there ({e.strerror or type(e).__name__}); start the "
                        "cluster with 'ray start --head', or drop --ray-address for a local Ray") from None


class _RayWorker:
    """A Ray actor holding one ``factory()`` (its loaded networks) for all the jobs it is given."""

    def __init__(self, factory: Callable):
        self.worker = factory()

    def run(self, item):
        i, job = item
        try:
            return i, self.worker.run(job, lambda msg: None)
        except Exception as e:  # noqa: BLE001 - as in a local worker: that job's failure alone
            return i, Failed(f"{type(e).__name__}: {e}")


def ray_workers(ray, workers: int | None) -> int:
    """The actors a run on the connected ``ray`` starts: ``workers``, or one per CPU of the cluster."""
    return workers or max(1, int(ray.cluster_resources().get("CPU", 1)))


def run_ray(factory: Callable, jobs: Sequence, ray, n: int, on_result: Callable) -> str | None:
    """``run_local`` on a connected Ray (``connect_ray``): ``n`` actors, each with one
    ``factory()``, each given the next job as it finishes one. Returns the stop signal's name, or
    None; on a stop the jobs not back are ``Stopped``."""
    actor = ray.remote(num_cpus=1)(_RayWorker)
    actors = [actor.remote(factory) for _ in range(min(n, len(jobs)))]
    todo = list(enumerate(jobs))[::-1]
    flying: dict = {}       # object ref -> (job index, actor)

    def give(a) -> None:
        item = todo.pop()
        flying[a.run.remote(item)] = (item[0], a)

    for a in actors:
        if todo:
            give(a)
    try:
        while flying:
            ready, _ = ray.wait(list(flying), num_returns=1)
            i, a = flying.pop(ready[0])
            try:
                out = ray.get(ready[0])[1]
            except Exception as e:  # noqa: BLE001 - the actor died (RayActorError) or its task failed
                on_result(i, Failed(f"{type(e).__name__}: {str(e).strip().splitlines()[0][:200] if str(e).strip() else ''}"))
                continue        # that actor is not given another job
            on_result(i, out)
            if todo:
                give(a)
        for i, _ in todo:       # every actor died before these started
            on_result(i, Failed("no Ray worker was left to run it"))
    except KeyboardInterrupt as e:
        for i, _ in [*flying.values(), *todo]:
            on_result(i, Stopped(signal_name(e)))
        return signal_name(e)
    finally:
        for a in actors:
            ray.kill(a)
    return None

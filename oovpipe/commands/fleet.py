"""A fleet of recordings in one ``track``: each recording's outputs as a one-recording run writes
them (``.rrd``, its ``.json``, ``--out-mcap``), in one process, in N local processes or on Ray
actors (``oovpipe.workers``), then one table over all of them (per recording and pooled) and
``fleet.json`` beside the outputs. A recording that cannot be tracked is its own row with its
error; the others run."""

from __future__ import annotations

import glob
import io
import time
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

from oovpipe.errors import UserError
from oovpipe.io.files import write_json
from oovpipe.workers import Failed, Stopped, connect_ray, ray_workers, run_local, run_ray, threads_per_worker


def is_pattern(path: Path) -> bool:
    """A quoted glob (``"runs/*.mcap"``) rather than a file's name."""
    return any(c in str(path) for c in "*?[") and not path.exists()


def names_several(path: Path) -> bool:
    """Whether one argument may name several recordings: a folder or a glob."""
    return path.is_dir() or is_pattern(path)


def expand_inputs(args: list[Path]) -> list[Path]:
    """The recordings that ``args`` name: a file as it is (a missing one too: its row says so), a
    folder's ``*.mcap`` in name order, a quoted glob's matches."""
    out: list[Path] = []
    for a in args:
        if a.is_dir():
            found = sorted(a.glob("*.mcap"))
            if not found:
                raise UserError(f"{a}: a folder without .mcap recordings; give recordings or a folder that holds them")
            out += found
        elif is_pattern(a):
            found = sorted(Path(p) for p in glob.glob(str(a)))
            if not found:
                raise UserError(f"{a}: no recording matches this pattern")
            out += found
        else:
            out.append(a)
    return out


def unique_labels(recs: list[Path]) -> list[str]:
    """Each recording's name in output files: its stem, with ``-2``, ``-3`` ... where two share one."""
    seen: dict[str, int] = {}
    out = []
    for r in recs:
        seen[r.stem] = seen.get(r.stem, 0) + 1
        out.append(r.stem if seen[r.stem] == 1 else f"{r.stem}-{seen[r.stem]}")
    return out


@dataclass(frozen=True)
class Row:
    """One recording's outcome: ``status`` done | error | interrupted; its ``summary`` (the
    one-recording run's), ``error`` (one line), its outputs, its wall time; ``frames``: each
    frame's ``FrameResult`` for the pooled row (not written to fleet.json)."""

    input: str
    label: str
    status: str
    summary: dict | None = None
    error: str | None = None
    rrd: str | None = None
    out_mcap: str | None = None
    wall_s: float = 0.0
    frames: list = field(default_factory=list, repr=False)

    def as_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "frames"}


@dataclass(frozen=True)
class Job:
    """One recording to track: its ``options`` (``commands.track_run.TrackOptions``), and the object
    it must be of where the fleet names one."""

    options: object
    object_must_be: str | None = None


class TrackWorker:
    """Tracks the jobs it is given on the networks it has loaded (each file read once per worker);
    ``threads``: ONNX Runtime threads per network where a job's settings do not set them."""

    def __init__(self, threads: int | None = None):
        self.threads, self.networks = threads, {}

    def run(self, job: Job, report=lambda msg: None) -> Row:
        from rich.console import Console

        from oovpipe.commands.track_run import track_recording

        o = job.options
        if self.threads is not None and "threads" not in o.settings:
            o = replace(o, settings={**o.settings, "threads": self.threads})
        rec, label = str(o.source.rec), o.source.label or Path(o.source.rec).stem
        t0 = time.perf_counter()
        try:
            summary, frames = track_recording(o, _Reporter.factory(report), self.networks,
                                              Console(file=io.StringIO()), job.object_must_be)
        except UserError as e:
            return Row(rec, label, "error", error=str(e), wall_s=time.perf_counter() - t0)
        except KeyboardInterrupt as e:   # stopped before its first frame: nothing of it was written
            from oovpipe.errors import signal_name

            return Row(rec, label, "interrupted", error=f"stopped by {signal_name(e)} before its first frame",
                       wall_s=time.perf_counter() - t0)
        status = "interrupted" if summary.get("interrupted") else "done"
        return Row(rec, label, status, summary, rrd=summary.get("rrd"),
                   out_mcap=str(o.sinks.out_mcap) if o.sinks.out_mcap else None, wall_s=time.perf_counter() - t0,
                   frames=frames)


class _Reporter:
    """The progress bar ``track_recording`` drives, as reports: ("total", n) once, then ("frame", info)."""

    def __init__(self, report):
        self.report = report

    @classmethod
    def factory(cls, report):
        return lambda: cls(report)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def add_task(self, description, total=None, info=""):
        self.report(("total", total))
        return 0

    def update(self, task, advance=0, info=""):
        self.report(("frame", info))


@dataclass(frozen=True)
class FleetResult:
    rows: list[Row]
    pooled: dict | None
    wall_s: float
    backend: str
    workers: int
    interrupted: str | None = None

    @property
    def failed(self) -> list[Row]:
        return [r for r in self.rows if r.status == "error"]

    @property
    def frames(self) -> int:
        """The frames tracked over the fleet."""
        return sum(r.summary["all"]["frames"] for r in self.rows if r.summary)


def run_fleet(jobs: list[Job], workers: int | None = None, ray=None, bar=None) -> FleetResult:
    """Track every job: in this process (``workers`` None), in ``workers`` local processes, or on
    ``ray`` (a connected ``ray`` module, ``workers.connect_ray``; actors: ``workers`` or one per
    CPU). ``bar``: a rich Progress to show each recording's frames on (one process and local
    workers) or the recordings done (Ray)."""
    rows: list[Row | None] = [None] * len(jobs)
    tasks = [bar.add_task(f"track {j.options.source.label}", total=None, info="") if bar else None for j in jobs]

    def on_result(i, out):
        if isinstance(out, (Failed, Stopped)):
            o = jobs[i].options
            status = "error" if isinstance(out, Failed) else "interrupted"
            msg = out.message if isinstance(out, Failed) else f"stopped by {out.signal}"
            out = Row(str(o.source.rec), o.source.label, status, error=msg)
        rows[i] = out
        if bar is not None:
            t = bar.tasks[tasks[i]]
            bar.update(tasks[i], completed=t.total or t.completed, total=t.total or t.completed or 1,
                       info=out.status if out.status != "done" else "")

    def on_report(i, msg):
        if bar is None:
            return
        kind, value = msg
        if kind == "total":
            bar.update(tasks[i], total=value)
        else:
            bar.update(tasks[i], advance=1, info=value)

    t0 = time.perf_counter()
    stopped = None
    if ray is not None:
        backend, n = "ray", ray_workers(ray, workers)
        stopped = run_ray(partial(TrackWorker, 1), jobs, ray, n, on_result)   # an actor per CPU: 1 thread each
    elif workers:
        backend, n = "processes", workers
        stopped = run_local(partial(TrackWorker, threads_per_worker(workers)), jobs, workers, on_result, on_report)
    else:
        backend, n = "one process", 1
        worker = TrackWorker()
        for i, job in enumerate(jobs):
            row = worker.run(job, lambda msg, i=i: on_report(i, msg))
            on_result(i, row)
            if row.status == "interrupted":
                stopped = (row.summary or {}).get("interrupted") or "SIGINT"
                for k in range(i + 1, len(jobs)):
                    on_result(k, Stopped(stopped))
                break
    done = [r for r in rows if r is not None]
    frames = [f for r in done for f in r.frames]
    from oovpipe.evaluate.tracking import summarise

    return FleetResult(done, summarise(frames) if frames else None, time.perf_counter() - t0, backend, n, stopped)


def fleet_json(result: FleetResult, command: list[str]) -> dict:
    frames = result.frames
    return {"command": command, "backend": result.backend, "workers": result.workers, "wall_s": result.wall_s,
            "frames": frames, "fps": frames / result.wall_s if result.wall_s else None,
            "interrupted": result.interrupted, "recordings": [r.as_dict() for r in result.rows],
            "pooled": result.pooled}


def track_fleet(o, recs: list[Path], workers: int | None, use_ray: bool, ray_address: str | None,
                summary_json: Path | None) -> int:
    """``track`` over several recordings (``o``: the options each one shares; ``--rrd`` and
    ``--out-mcap`` name folders): prints the fleet table, writes ``fleet.json`` beside the
    outputs. Returns the exit code: 0, 1 where a recording failed, or the stop signal's."""
    import sys

    from rich.console import Console

    from oovpipe.commands.common import progress
    from oovpipe.errors import exit_code

    paths = expand_inputs(recs)
    for flag, value in (("--rrd", o.sinks.rrd), ("--out-mcap", o.sinks.out_mcap)):
        if value is not None and (value.suffix or value.is_file()):
            raise UserError(f"{flag} {value}: with several recordings it names a folder (each recording's file goes in it)")
    folder = o.sinks.rrd or Path("runs")
    jobs = []
    for rec, label in zip(paths, unique_labels(paths)):
        sinks = replace(o.sinks, rrd=None, folder=folder,
                        out_mcap=o.sinks.out_mcap / f"{label}-estimates.mcap" if o.sinks.out_mcap else None)
        jobs.append(Job(replace(o, source=replace(o.source, rec=rec, label=label), sinks=sinks), o.source.object))
    ray = connect_ray(ray_address, num_cpus=workers) if use_ray else None   # before any work: a bad address stops here
    con = Console()
    with progress() as bar:
        result = run_fleet(jobs, workers, ray, bar)
    print_fleet(con, result)
    data = fleet_json(result, ["oovpipe", *sys.argv[1:]])
    out = folder / "fleet.json"
    write_json(out, data)
    if summary_json is not None:
        write_json(summary_json, data)
    con.print(f"wrote {out}" + (f" and {summary_json}" if summary_json else ""))
    if result.interrupted:
        done = [r.label for r in result.rows if r.status == "done"]
        con.print(f"stopped by {result.interrupted}; finished: {', '.join(done) or 'none'} (each one's files whole; "
                  "an interrupted one's hold the frames tracked)")
        return exit_code(result.interrupted)
    return 1 if result.failed else 0


def print_fleet(con, result: FleetResult) -> None:
    from rich.table import Table

    t = Table(title=f"track: {len(result.rows)} recordings ({result.backend}"
                    + (f", {result.workers} workers" if result.backend != "one process" else "") + ")")
    for c in ("recording", "frames", "rot med/p95 deg", "trans med/p95 %", "reproj med/p95 px", "tracked", "fps"):
        t.add_column(c, justify="right")

    def cells(name, s):
        a = s["all"]
        if "rot_median_deg" not in a:
            return [name, str(a["frames"]), "-", "-", "-", "-", _fps(s)]
        return [name, str(a["frames"]), f"{a['rot_median_deg']:.2f} / {a['rot_p95_deg']:.2f}",
                f"{a['trans_median_pct']:.2f} / {a['trans_p95_pct']:.2f}",
                f"{a['reproj_median_px']:.1f} / {a['reproj_p95_px']:.1f}",
                f"{100 * a['tracked']:.1f}%" if "tracked" in a else "-", _fps(s)]

    for r in result.rows:
        if r.summary is not None:
            t.add_row(*cells(r.label + (" (interrupted)" if r.status == "interrupted" else ""), r.summary))
        else:
            t.add_row(r.label, "-", "-", "-", "-", r.status, "-")
    if result.pooled is not None:
        t.add_row(*cells("pooled", result.pooled), end_section=False)
    con.print(t)
    frames = result.frames
    con.print(f"{frames} frames in {result.wall_s:.1f} s: {frames / max(result.wall_s, 1e-9):.1f} frames per second "
              "over the fleet")
    for r in result.rows:
        if r.error:
            con.print(f"[red]{r.label}: {r.error}[/red]")


def _fps(s: dict) -> str:
    v = s["fps"].get("total")
    return f"{v:.1f}" if v else "-"

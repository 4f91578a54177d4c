"""``oovpipe evaluate-heatmaps`` and ``oovpipe compare``: the networks and the pose stages measured."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from oovpipe.commands.common import ModelDirs, Tracker, parse_frames, progress
from oovpipe.errors import UserError


def evaluate_heatmaps(
    model: Annotated[str, typer.Argument(help="Model name (s0.5, hourglass_s0.5) or .onnx path.")],
    object: Annotated[str | None, typer.Option(help="Object (built-in or TOML file) [default: the recording's, else chair].")] = None,
    views: Annotated[int, typer.Option(min=7, help="Test views (test background pool), stratified by visibility.")] = 500,
    seed: Annotated[int, typer.Option(help="Seed of the test views.")] = 0,
    threads: Annotated[int, typer.Option(help="ONNX Runtime threads.")] = 2,
    json_out: Annotated[Path | None, typer.Option("--json", help="Also write the table as JSON.")] = None,
    recording: Annotated[Path | None, typer.Option(
        help="Evaluate on the frames of this MCAP recording (with ground truth) instead of test views.")] = None,
    photos: Annotated[Path | None, typer.Option(help="Evaluate on views cut from labelled photos (a target's folder or "
                                                     "a COCO JSON), as 'compare --photos' makes them.")] = None,
    calib: Annotated[Path | None, typer.Option(help="With --photos: the calibration of their camera.")] = None,
    models: ModelDirs = None,
    turns: Annotated[int, typer.Option(help="The model's maps averaged over this many quarter turns of each view "
                                            "(1, 2 or 4; for a network trained with --turn 90).")] = 1,
) -> None:
    """Keypoint accuracy of a model: PCK@0.05 / @0.1 of N per visibility bin, for points inside
    ("in") and outside ("out", on the canvas) the input image, and the mean peak value of correct
    vs wrong detections. With
    --recording, on the frames a tracker sees, plus the mean peak of maps whose point is off the
    canvas (their label is an empty map), and "opt@gt": the share of frames where minimising the
    heatmap cost from the true pose stays within 5 deg / 5% (low: the network loses those frames;
    high but badly tracked: the tracker does).

    Example: [bold]oovpipe evaluate-heatmaps s0.5 --views 500[/bold];
    [bold]oovpipe evaluate-heatmaps s0.5 --object chessboard --photos DIR --calib CAL.yaml --views 350[/bold]
    """
    import json

    from rich.console import Console
    from rich.table import Table

    from oovpipe.evaluate.heatmap_accuracy import evaluate_heatmaps as run_eval
    from oovpipe.evaluate.heatmap_accuracy import evaluate_recording
    from oovpipe.heatmaps.onnx import check_turns
    from oovpipe.heatmaps.switching import single
    from oovpipe.models import search_path
    from oovpipe.objects import load_object

    check_turns(turns)
    cols = ["in_pck05", "in_pck10", "out_pck05", "out_pck10", "peak_correct", "peak_wrong"]
    heads = ["vis", "views", "in@.05", "in@.1", "out@.05", "out@.1", "peak ok", "peak bad"]
    if recording is not None:
        from oovpipe.io.mcap_source import McapSource

        src = McapSource(recording)
        obj = load_object(object or src.object_name or "chair")
        m = single(model, obj, threads, models_dirs=search_path(models or ()), check=False, turns=turns)
        if src.object_name and src.object_name != m.object_name:
            raise UserError(f"{m.path}: a model of {m.object_name!r}, but {recording} shows {src.object_name!r}; "
                            f"pick a {src.object_name} model")
        m.check_object(obj, f"--object {object or obj.name}")
        with progress() as prog:
            task = prog.add_task(f"heatmaps {recording.name}", total=len(src), info="")
            res = evaluate_recording(m, src, progress=lambda i: prog.update(task, completed=i), obj=obj)
        title = f"{m.path.name} on {recording.name}: s = {m.s}, {res['views']} frames, {res['ms_per_view']:.1f} ms/frame"
        cols, heads = cols + ["off_peak", "gt_optimum_tracked"], heads + ["off peak", "opt@gt"]
        heads[1] = "frames"
    else:
        obj = load_object(object or "chair")
        m = single(model, obj, threads, f"--object {object or obj.name}", search_path(models or ()), turns=turns)
        tv, what = None, "test views"
        if photos is not None:
            from oovpipe.evaluate.compare import CompareConfig, photo_views

            cfg = CompareConfig(models=(), object=obj.name, views=views, seed=seed, photos=photos, calib=calib,
                                out=Path("runs") / f"compare-{obj.name}-optimise-photos")
            cfg.out.mkdir(parents=True, exist_ok=True)
            tv, what = photo_views(cfg, obj, m.N)[0], f"views of the photos in {photos}"
        res = run_eval(m, views, seed, obj=obj, tv=tv)
        title = f"{m.path.name}: s = {m.s}, {res['views']} {what}, {res['ms_per_view']:.1f} ms/view"
    t = Table(title=title + (f", maps averaged over {turns} quarter turns" if turns > 1 else ""))
    for c in heads:
        t.add_column(c, justify="right")
    for r in res["rows"]:
        t.add_row(r["bin"], str(r["views"]), *(f"{r[k]:.2f}" for k in cols))
    # piped to a file or a log, rich would squeeze the table into 80 columns and cut the labels
    Console(width=None if sys.stdout.isatty() else 120).print(t)
    if json_out:
        json_out.write_text(json.dumps(res, indent=1))

def compare(
    model_names: Annotated[list[str], typer.Argument(metavar="models", show_default=False,
                                                     help="Model names (s1 s0.5 hourglass_s0.5 ...) or .onnx paths.")],
    object: Annotated[str | None, typer.Option(help="Object [default: the --photos recording's, else chair].")] = None,
    views: Annotated[int, typer.Option(min=7, help="Test views, stratified over visibility 0.3-1.0.")] = 2500,
    seed: Annotated[int, typer.Option(help="Seed of the views (every model sees the same).")] = 0,
    tracker: Annotated[Tracker, typer.Option(help="Pose stage per view.")] = Tracker.optimise,
    out: Annotated[Path | None, typer.Option(help="Output folder [default: runs/compare-<object>-<tracker>].")] = None,
    references: Annotated[bool, typer.Option(help="Add reference rows: oracle_s<s> (perfect maps per s), epnp-gt.")] = True,
    threads: Annotated[int, typer.Option(help="ONNX Runtime threads.")] = 2,
    photos: Annotated[Path | None, typer.Option(help="Views cut from real photos instead of renders: a folder of "
                                                     "photos of a self-labelling target, a COCO keypoints JSON, or "
                                                     "a recording whose frames carry poses.")] = None,
    calib: Annotated[Path | None, typer.Option(help="With --photos: the calibration of their camera.")] = None,
    polish: Annotated[bool, typer.Option(help="Also a row per model with each pose polished in the view: on a "
                                              "chessboard target's corners (MODEL+corners), or on the image's edges "
                                              "for an object with \\[tracking] edges (MODEL+edges), and on its "
                                              "pictures with \\[tracking] pictures (MODEL+edges+pictures).")] = False,
    closer: Annotated[str | None, typer.Option(metavar="MODEL", help="Also a row NAME+closer per model NAME: its "
                                                                    "poses solved again on this in-view model's (e.g. "
                                                                    "s1) close-ups of each keypoint they put in view, "
                                                                    "from the networks' peaks alone.")] = None,
    frames: Annotated[str | None, typer.Option(help="With a --photos recording: only these frames, e.g. 80-109 "
                                                    "[default: every frame with a pose].")] = None,
    models: ModelDirs = None,
    workers: Annotated[int | None, typer.Option(help="Shard the views over this many local processes (each with its "
                                                     "own networks, cores / N threads); the same table as one "
                                                     "process [default: one process].")] = None,
    turns: Annotated[int, typer.Option(help="Each model's maps averaged over this many quarter turns of each view "
                                            "(1, 2 or 4; for a network trained with --turn 90). Its rows' poses are "
                                            "kept apart from those without.")] = 1,
) -> None:
    """The paper's pose-recovery experiment: per visibility bin, median reprojection, translation
    and rotation errors, ADD@10%, 2D@5px, success (5 deg and 5%) and failures, per model;
    results.json and plot.png. With --photos the views are cut from labelled real photos the same way.

    Example: [bold]oovpipe compare s1 s0.5 s0.33 s0.25 hourglass_s0.5 --views 2500[/bold];
    [bold]oovpipe compare s0.5 s1 --object chessboard --photos DIR --calib CAL.yaml --views 350[/bold];
    [bold]oovpipe compare s1 s0.5 --views 2500 --workers 2[/bold] (the views in two processes)
    """
    import time

    from rich.console import Console
    from rich.table import Table

    from oovpipe.evaluate.compare import CompareConfig
    from oovpipe.evaluate.compare import compare as run_compare
    from oovpipe.heatmaps.onnx import check_turns
    from oovpipe.workers import check_workers

    check_workers(workers)
    check_turns(turns)
    if object is None and photos is not None and photos.suffix.lower() == ".mcap":
        from oovpipe.io.mcap_source import McapSource

        object = McapSource(photos).object_name
    object = object or "chair"
    out = out or Path("runs") / f"compare-{object}-{tracker.value}{'-photos' if photos else ''}"
    cfg = CompareConfig(models=tuple(model_names), object=object, views=views, seed=seed, tracker=tracker.value, out=out,
                        references=references, threads=threads, photos=photos, calib=calib, polish=polish,
                        closer=closer, model_dirs=tuple(models or ()), frames=_frames(frames, photos), workers=workers,
                        turns=turns)
    t0 = time.time()
    try:
        with progress() as bar:
            tasks = {}

            def show(name, done):
                if name not in tasks:
                    tasks[name] = bar.add_task(f"{name}", total=views, info="")
                bar.update(tasks[name], completed=done)

            res = run_compare(cfg, progress=show)
    except KeyboardInterrupt:
        kept = sorted(p.name for p in out.glob("*.npz")) if out.is_dir() else []
        typer.echo(f"stopped; kept in {out}: {', '.join(kept) or 'nothing'} (each one finished; the same command "
                   "goes on from them)")
        raise
    con = Console()

    def shown(name: str) -> str:   # a row of maps averaged over turns says so
        k = res["models"][name].get("turns", 1)
        return f"{name} (turns {k})" if k > 1 else name

    for key, title, fmt in (("reproj_px", "median reprojection error (px)", "{:.1f}"),
                            ("trans_pct", "median translation error (% of distance)", "{:.1f}"),
                            ("rot_deg", "median rotation error (deg)", "{:.1f}"),
                            ("add10", "ADD accuracy at 10% of the diameter", "{:.2f}"),
                            ("proj5", "2D-projection accuracy at 5 px", "{:.2f}"),
                            ("success", "success rate (rotation < 5 deg and translation < 5%)", "{:.2f}"),
                            ("fail", "failure rate (no pose or rotation error > 30 deg)", "{:.2f}")):
        t = Table(title=title)
        t.add_column("model", no_wrap=True, min_width=max(map(len, map(shown, res["models"]))))
        t.add_column("steps", justify="right")   # the training budget behind the row (all runs)
        for b in res["bins"]:
            t.add_column(b, justify="right")
        for name, m in res["models"].items():
            t.add_row(shown(name), m.get("steps", "-"), *(fmt.format(r[key]) for r in m["rows"]))
        con.print(t)
    t = Table(title="ms per view")
    for c in ("model", "network", "pose stage"):
        t.add_column(c, justify="right")
    for name, m in res["models"].items():
        t.add_row(shown(name), f"{m['ms_per_view_network']:.1f}", f"{m['ms_per_view_stage']:.1f}")
    con.print(t)
    con.print(f"{len(res['models'])} rows x {res['views']} views in {time.time() - t0:.0f} s; wrote {out / 'results.json'} and "
              f"{out / 'plot.png'}")


def _frames(spec: str | None, photos: Path | None) -> tuple[int, ...] | None:
    """``--frames`` as sorted indices; refused without a recording to take them from."""
    if spec is not None and (photos is None or photos.suffix.lower() != ".mcap"):
        raise UserError("--frames picks frames of a recording: give --photos REC.mcap with it")
    try:
        picked = parse_frames(spec)
    except typer.BadParameter as e:
        raise UserError(str(e)) from None
    return None if picked is None else tuple(sorted(picked))

"""Where a network puts the points of a recording's frames, on and beyond its canvas edge.

For every K-th frame in [FIRST, LAST]: the network on the square the tracker takes under the true
pose; per keypoint the peak's distance from the truth in heatmap px (or, for a point beyond the
canvas, its true and peak positions) and the peak value; and the scale of the on-canvas peaks
about their centroid against the truth's (below 1: the object drawn too small).

    python scripts/canvas_edge.py recordings/keyboard.mcap models/keyboard_s0.5.onnx --first 96 --last 143
"""

from __future__ import annotations

import argparse

import numpy as np

from oovpipe.geometry import in_image, project
from oovpipe.heatmaps.base import object_crop
from oovpipe.heatmaps.onnx import OnnxHeatmapper
from oovpipe.io.mcap_source import McapSource
from oovpipe.objects import load_object


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("recording")
    ap.add_argument("model")
    ap.add_argument("--object", help="object name or TOML (default: the recording's)")
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--last", type=int, default=10**9)
    ap.add_argument("--every", type=int, default=4)
    args = ap.parse_args()
    src = McapSource(args.recording)
    obj = load_object(args.object or src.object_name)
    net = OnnxHeatmapper(args.model, threads=1)
    net.check_object(obj)
    names = [n.split("_")[-1] for n in obj.keypoint_names]
    for f in src:
        if not args.first <= f.index <= args.last or f.index % args.every:
            continue
        truth = project(f.camera, f.gt, obj.keypoints)
        h = net(f, object_crop(truth, f.camera.width, f.camera.height, net.N))
        g = h.to_heatmap(truth)
        peaks, value = h.peaks()
        p = h.to_heatmap(peaks)
        on = in_image(g, h.M, h.M)   # on the canvas, as the labels count it
        sure = on & (value > 0.3)
        c = g[sure].mean(0)
        scale = ((p[sure] - c) * (g[sure] - c)).sum() / ((g[sure] - c) ** 2).sum()
        err = np.linalg.norm(p - g, axis=1)
        cells = [f"{n} {e:4.1f}/{v:.2f}" if o else f"{n} ({gx:.0f},{gy:.0f})->({px:.0f},{py:.0f})/{v:.2f}"
                 for n, e, o, v, (gx, gy), (px, py) in zip(names, err, on, value, g, p)]
        print(f"{f.index:4d} scale {scale:.3f}  " + "  ".join(cells))


if __name__ == "__main__":
    main()

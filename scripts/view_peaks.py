"""Where a network's poses on `compare`'s views fail: the pixel error of its peaks (points in the
view's square, and those out of it), the compare row's own success, and PnP on the in-view peaks
alone (IPPE for a planar object), over the views at or above a visible share. Prints JSON.

    python scripts/view_peaks.py COMPARE_DIR MODEL.onnx [--min-visible 0.7]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from oovpipe.geometry import Camera, Pose, apply_affine, pose_error, project
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.heatmaps.onnx import OnnxHeatmapper, images_to_input
from oovpipe.objects import load_object
from oovpipe.pose.solvers import is_planar, solve_pnp


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("compare_dir", type=Path)
    ap.add_argument("model", type=Path)
    ap.add_argument("--min-visible", type=float, default=0.7)
    a = ap.parse_args()
    views = np.load(next(a.compare_dir.glob("views-*.npz")))
    name = str(a.model).replace("/", "_")
    poses = np.load(a.compare_dir / f"poses-{name}-optimise.npz")
    obj = load_object(str(views["object"]))
    net = OnnxHeatmapper(a.model, threads=1)
    W, H = (int(v) for v in views["size"])
    K = views["K"]
    cam = Camera(K, W, H)
    V = len(views["images"])
    maps = np.concatenate([net.run(images_to_input(views["images"][i:i + 32])) for i in range(0, V, 32)])
    flags = cv2.SOLVEPNP_IPPE if is_planar(obj.keypoints) else cv2.SOLVEPNP_EPNP
    e_in, e_out, ok_row, ok_pnp, rot_row, rot_pnp = [], [], [], [], [], []
    for i in np.flatnonzero(views["visible"] >= a.min_visible):
        gt, A = Pose(views["R"][i], views["t"][i]), views["A"][i]
        peaks, _ = Heatmaps(maps[i], net.s, net.N, A).peaks()
        truth = project(cam, gt, obj.keypoints)
        q = apply_affine(A, truth)
        inside = (q >= 0).all(1) & (q <= net.N - 1).all(1)
        err = np.linalg.norm(apply_affine(A, peaks) - q, axis=1)         # input px
        e_in += list(err[inside])
        e_out += list(err[~inside])
        row = pose_error(Pose(poses["R"][i], poses["t"][i]), gt, cam, obj.keypoints)
        ok_row.append(bool(poses["ok"][i]) and row.rot_deg < 5 and row.trans_pct < 5)
        rot_row.append(row.rot_deg)
        pnp = solve_pnp(obj.keypoints[inside], peaks[inside], K, flags=flags) if inside.sum() >= 4 else None
        e = pose_error(pnp, gt, cam, obj.keypoints) if pnp is not None else None
        ok_pnp.append(e is not None and e.rot_deg < 5 and e.trans_pct < 5)
        rot_pnp.append(e.rot_deg if e is not None else np.nan)
    print(json.dumps({"views": len(ok_row), "min_visible": a.min_visible,
                      "peak_error_input_px": {"in_view_median": float(np.median(e_in)),
                                              "out_of_view_median": float(np.median(e_out)) if e_out else None},
                      "row": {"success": float(np.mean(ok_row)), "median_rot_deg": float(np.median(rot_row))},
                      "pnp_in_view_peaks": {"success": float(np.mean(ok_pnp)), "median_rot_deg": float(np.nanmedian(rot_pnp))}},
                     indent=1))


if __name__ == "__main__":
    main()

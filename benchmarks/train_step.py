"""Seconds per training step (forward, loss, backward, Adam; batch 16, lite config, chair's 10
points) in fp32 and in bf16 autocast, contiguous and channels-last, on 1 and 2 torch threads; the
speed-ups are ratios within this one run. Random inputs (speed only; the data pipeline is
~0.05 s per batch on top). Prints JSON.

    python benchmarks/train_step.py [--arch renet|hourglass] [--steps 8]
"""

import argparse
import json
import time

import torch

from oovpipe.nn.train import build_model, resolve_precision, train_step


def seconds_per_step(arch: str, threads: int, bf16: bool, channels_last: bool, steps: int) -> float:
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    model = build_model(arch, "lite", 10).to(memory_format=fmt).train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    x = torch.rand(16, 3, 128, 128).to(memory_format=fmt)
    y = torch.rand(16, 10, 128, 128)

    for _ in range(2):
        train_step(model, opt, x, y, bf16, 20.0)
    t = time.perf_counter()
    for _ in range(steps):
        train_step(model, opt, x, y, bf16, 20.0)
    return (time.perf_counter() - t) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arch", default="renet", choices=("renet", "hourglass"))
    ap.add_argument("--steps", type=int, default=8)
    args = ap.parse_args()
    rows = []
    for threads in (1, 2):
        for bf16, cl in ((False, False), (False, True), (True, True)):
            s = seconds_per_step(args.arch, threads, bf16, cl, args.steps)
            rows.append({"threads": threads, "precision": "bf16" if bf16 else "fp32", "channels_last": cl,
                         "s_per_step": round(s, 4)})
    base = {r["threads"]: r["s_per_step"] for r in rows if r["precision"] == "fp32" and not r["channels_last"]}
    for r in rows:
        r["speedup_vs_fp32_contiguous"] = round(base[r["threads"]] / r["s_per_step"], 2)
    print(json.dumps({"arch": args.arch, "config": "lite", "batch": 16,
                      "auto_picks": resolve_precision("auto", torch.device("cpu")), "results": rows}, indent=1))


if __name__ == "__main__":
    main()

"""ms per frame and frames/s of the heatmap networks: lite and paper configs, ReNet, hourglass and
EfficientNet-Lite0 (also with heatmaps of 2N, ``train --maps 2``, and with the canvas decoder,
``--decoder canvas``), ONNX Runtime vs torch eager, 2 threads, batch 1. Untrained weights (speed only). Prints JSON."""

import json
import sys
import tempfile
import time
from pathlib import Path

import torch

from oovpipe.heatmaps.onnx import session_options
from oovpipe.nn.configs import CONFIGS
from oovpipe.nn.train import build_model

THREADS = 2
torch.set_num_threads(THREADS)


def timeit(fn, n):
    for _ in range(3):
        fn()
    t = time.perf_counter()
    for _ in range(n):
        fn()
    return 1000 * (time.perf_counter() - t) / n


def main(configs=("lite", "paper")):
    import onnxruntime as ort

    res = {"threads": THREADS, "batch": 1, "results": []}
    for config in configs:
        N = CONFIGS[config].N
        n = 30 if config == "lite" else 5
        for arch, maps, decoder in (("renet", 1, "unet"), ("hourglass", 1, "unet"), ("effnet-lite0", 1, "unet"),
                                    ("effnet-lite0", 2, "unet"), ("effnet-lite0", 1, "canvas")):
            m = build_model(arch, config, 10, maps=maps, decoder=decoder).eval()
            x = torch.rand(1, 3, N, N)
            with torch.no_grad():
                t_torch = timeit(lambda: m(x), n)
            with tempfile.TemporaryDirectory() as d:
                p = Path(d) / "m.onnx"
                import warnings

                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    torch.onnx.export(m, (x,), str(p), input_names=["image"], output_names=["heatmaps"],
                                      opset_version=17, dynamo=False)
                s = ort.InferenceSession(str(p), session_options(THREADS), providers=["CPUExecutionProvider"])
                xn = x.numpy()
                t_ort = timeit(lambda: s.run(None, {"image": xn}), n)
            params = sum(p.numel() for p in m.parameters())
            res["results"].append({"config": config, "arch": arch, "decoder": decoder, "N": N, "M": N * maps, "params": params,
                                   "onnxruntime_ms": t_ort, "onnxruntime_fps": 1000 / t_ort,
                                   "torch_ms": t_torch, "torch_fps": 1000 / t_torch,
                                   "ort_over_torch_speedup": t_torch / t_ort})
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main(tuple(sys.argv[1:]) or ("lite", "paper"))

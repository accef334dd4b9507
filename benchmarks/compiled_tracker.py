"""Benchmark: one whole streamed frame (backbone, decoder, heads), ``model.stream(rig)`` against
``model.stream(rig, compile=True)``, in one process.

Both trackers get the same synthetic frames of the model's own rig (``export.inputs.synthetic_clip``): 20 frames
each (the first compiles), then the same frame with a full cache, timed round-robin (median of ``--repeats``). Prints
the CPU's features, both medians and their ratio, the first compiled step's time and the largest joint difference
over the 19 frames after it.

Run: ``.venv/bin/python benchmarks/compiled_tracker.py [--model epfv2-small-synth --threads 1 --repeats 200]``.
"""

from __future__ import annotations

import argparse
import time

import torch

from epfv2_zoo import load
from epfv2_zoo.bench.cpu import features
from epfv2_zoo.bench.timing import interleaved_median_ms
from epfv2_zoo.export.inputs import synthetic_clip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="benchmarks/compiled_tracker.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", default="epfv2-small-synth", help="a name load() takes (default: bundled weights)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--repeats", type=int, default=200, help="timed frames per tracker")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    model = load(args.model).eval()
    rig = model.default_rig
    h, w = model.cfg.image_size
    clip = synthetic_clip(rig, 1, 21, h, w)
    eager, compiled = model.stream(rig), model.stream(rig, compile=True)
    t0 = time.perf_counter()
    compiled.step(*clip.frame(0))
    compile_s = time.perf_counter() - t0
    eager.step(*clip.frame(0))
    diff = 0.0
    for t in range(1, 20):
        a, b = eager.step(*clip.frame(t)), compiled.step(*clip.frame(t))
        diff = max(diff, (a.joints_headset - b.joints_headset).abs().max().item())
    images, pose = clip.frame(20)
    ms = interleaved_median_ms({"eager": lambda: eager.step(images, pose),
                                "compiled": lambda: compiled.step(images, pose)}, 10, args.repeats)
    print(f"CPU: {features()}; torch threads {args.threads}")
    print(f"{args.model}, one whole frame ({model.cfg.num_views} views of {h}x{w}), median of {args.repeats}: "
          f"eager {ms['eager']:.2f} ms, compiled {ms['compiled']:.2f} ms ({ms['eager'] / ms['compiled']:.2f}x "
          f"faster); first compiled step {compile_s:.0f} s; joints differ by at most {diff:.1e} m over 19 frames")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""One whole streamed frame (backbone, decoder, heads): ``model.stream(rig)`` against
``model.stream(rig, compile=True)``, in one process, on ``--device``.

Both trackers get the same synthetic frames of the model's own rig (``export.inputs.synthetic_clip``): 20 frames
each (the first compiles), then the same frame with a full cache, timed round-robin (median of ``--repeats``; on a
GPU each step waits for its kernels). Prints the machine (the CPU's features, or the GPU's name), both medians and
their ratio, the first compiled step's time and the largest joint difference over the 19 frames after it.

Entry points: ``epfv2 bench compiled-tracker [--model NAME] [--device DEVICE]`` and :func:`compare`.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass

from epfv2_zoo.bench.progress import progress_log
from epfv2_zoo.bench.timing import interleaved_median_ms

HELP = ("A whole streamed frame of a model's weights, the eager tracker against the compiled one "
        "(model.stream(rig, compile=True)).")

#: The weights timed by default (the bundled ones).
DEFAULT_MODEL = "epfv2-small.synth"

#: The flags shared with every command (added by ``epfv2 bench``).
GRAMMAR = {"model": f"the weights (a name load() takes; default {DEFAULT_MODEL})",
           "device": "where both trackers run: auto (default: the first CUDA GPU when there is one, else the CPU), "
                     "cpu, cuda or cuda:N",
           "quiet": "no progress lines on stderr (the result is printed all the same)"}


@dataclass
class CompiledFrame:
    model: str
    machine: str  # the CPU's features, or the GPU's name
    views: int
    height: int
    width: int
    repeats: int
    eager_ms: float
    compiled_ms: float
    compile_s: float  # the first compiled step: tracing and code generation
    max_diff_m: float  # joints, over the 19 frames after it

    def line(self) -> str:
        return (f"{self.model}, one whole frame ({self.views} views of {self.height}x{self.width}) on {self.machine}, "
                f"median of {self.repeats}: eager {self.eager_ms:.2f} ms, compiled {self.compiled_ms:.2f} ms "
                f"({self.eager_ms / self.compiled_ms:.2f}x faster); first compiled step {self.compile_s:.0f} s; "
                f"joints differ by at most {self.max_diff_m:.1e} m over 19 frames")


def compare(name: str, device, threads: int = 1, repeats: int = 200,
            log: Callable[[str], None] = print) -> CompiledFrame:
    """Time both trackers of weights ``name`` on ``device`` (a ``torch.device``) with ``threads`` torch threads (module
    docstring)."""
    import torch

    from epfv2_zoo import load
    from epfv2_zoo.bench.cpu import features
    from epfv2_zoo.export.inputs import synthetic_clip

    torch.set_num_threads(threads)
    model = load(name).eval().to(device)
    rig = model.default_rig
    h, w = model.cfg.image_size
    clip = synthetic_clip(rig, 1, 21, h, w)
    eager, compiled = model.stream(rig), model.stream(rig, compile=True)
    log(f"compiling {name}'s tracker (about a minute on a CPU)")
    t0 = time.perf_counter()
    compiled.step(*clip.frame(0))
    compile_s = time.perf_counter() - t0
    eager.step(*clip.frame(0))
    diff = 0.0
    for t in range(1, 20):
        a, b = eager.step(*clip.frame(t)), compiled.step(*clip.frame(t))
        diff = max(diff, (a.joints_headset - b.joints_headset).abs().max().item())
    images, pose = clip.frame(20)
    # a GPU step returns before its kernels end: wait for them inside the timed call
    wait = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)

    def timed(tracker):
        return lambda: (tracker.step(images, pose), wait())

    log(f"timing {repeats} frames per tracker")
    ms = interleaved_median_ms({"eager": timed(eager), "compiled": timed(compiled)}, 10, repeats)
    machine = torch.cuda.get_device_name(device) if device.type == "cuda" else f"CPU: {features()}, {threads} thread(s)"
    return CompiledFrame(name, machine, model.cfg.num_views, h, w, repeats, ms["eager"], ms["compiled"], compile_s,
                         diff)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument("--repeats", type=int, default=200, help="timed frames per tracker (default 200)")


def run(args: argparse.Namespace) -> int:
    """``epfv2 bench compiled-tracker`` (``args.device`` resolved by the command)."""
    print(compare(args.model or DEFAULT_MODEL, args.device, args.threads, args.repeats,
                  log=progress_log(args.quiet)).line())
    return 0

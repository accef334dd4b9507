"""Several streams stepped as one batch: what the decoder + heads KV step costs per stream at batch B.

The single-stream step is dispatch-bound (:mod:`epfv2_zoo.bench.decoder_step`: tens of times its FLOP cost), so a
server or a multi-user headset that steps B streams in one call (``model.stream(rig, batch_size=B)``,
``OnnxTracker(path, batch_size=B)``) shares that fixed cost among them. Here the steady-state step (full KV caches,
the backbone's features given, 4 views of 256x320, random weights) is timed at every batch size, eager and as the
decoder-mode export in onnxruntime, all timed round-robin in one process; the figure is the time per stream,
and its ratio to batch 1 of the same path. With the default batches (1 to 16) the run takes about 8 minutes on 2 AVX2
cores, most of it filling the caches through the backbone.

Entry points: ``epfv2 bench batched-streams`` and :func:`run`.
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from epfv2_zoo.bench.cpu import describe
from epfv2_zoo.bench.decoder_onnx import onnx_decoder_step
from epfv2_zoo.bench.decoder_step import round_robin, steady_state_step
from epfv2_zoo.bench.progress import progress_log

HELP = ("The decoder + heads KV step per stream when B streams are stepped as one batch (eager and onnxruntime), on "
        "the CPU (no --device: the dispatch cost it measures is the CPU's).")

#: The flags shared with every command (added by ``epfv2 bench``).
GRAMMAR = {"quiet": "no progress lines on stderr (the report is printed all the same)"}

DEFAULT_BATCHES = (1, 2, 4, 8, 16)


@dataclass
class BatchRow:
    batch: int
    eager_ms: float  # median wall time of one batched step (all B streams)
    onnx_ms: float | None = None  # the same step, decoder-mode export, bare onnxruntime session

    def per_stream(self, ms: float | None) -> float | None:
        return None if ms is None else ms / self.batch


@dataclass
class BatchedStreamsReport:
    model: str
    cpu: str
    threads: int
    repeats: int
    rows: list[BatchRow] = field(default_factory=list)

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2)


def run(model_name: str = "epfv2-r18", batches: tuple[int, ...] = DEFAULT_BATCHES, threads: int = 1,
        repeats: int = 100, warmup: int = 10, onnx: bool = True,
        log: Callable[[str], None] = print) -> BatchedStreamsReport:
    """Time the step at every batch size (module docstring) on ``threads`` torch / onnxruntime threads."""
    import torch

    if not batches or min(batches) < 1:
        raise ValueError(f"batch sizes must be positive, got {batches}")
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        timed: dict[str, Callable[[], object]] = {}
        for b in batches:
            log(f"building the batch-{b} step")
            model, timed[f"eager/{b}"] = steady_state_step(model_name, batch=b)
            if onnx:
                timed[f"onnx/{b}"], _, diff = onnx_decoder_step(model, threads=threads, batch=b)
                if diff > 1e-4:  # a graph that disagrees with the eager step is not timed
                    raise RuntimeError(f"batch {b}: the decoder export differs from the eager step by {diff:.1e}")
        times = round_robin(timed, warmup, repeats)
    finally:
        torch.set_num_threads(before)
    report = BatchedStreamsReport(model=model_name, cpu=describe(), threads=threads, repeats=repeats)
    for b in batches:
        onnx_ms = statistics.median(times[f"onnx/{b}"]) if onnx else None
        report.rows.append(BatchRow(batch=b, eager_ms=statistics.median(times[f"eager/{b}"]), onnx_ms=onnx_ms))
    return report


def format_report(report: BatchedStreamsReport) -> str:
    first = report.rows[0]
    lines = [report.cpu, f"{report.model}: decoder + heads KV step, full caches, features given, {report.threads} "
             f"thread(s), median of {report.repeats} round-robin calls; per stream = batch time / B "
             f"(x: batch {first.batch}'s per-stream time over this one)", "",
             f"{'B':>3}  {'eager batch':>12}  {'per stream':>10}  {'x':>6}  {'onnxruntime batch':>17}  "
             f"{'per stream':>10}  {'x':>6}"]
    for r in report.rows:
        eager = f"{r.eager_ms:9.2f} ms  {r.per_stream(r.eager_ms):7.3f} ms  " \
                f"{first.per_stream(first.eager_ms) / r.per_stream(r.eager_ms):5.2f}x"
        onnx = "" if r.onnx_ms is None else (
            f"  {r.onnx_ms:14.2f} ms  {r.per_stream(r.onnx_ms):7.3f} ms  "
            f"{first.per_stream(first.onnx_ms) / r.per_stream(r.onnx_ms):5.2f}x")
        lines.append(f"{r.batch:>3}  {eager}{onnx}")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", default="epfv2-r18", help="registered name (random weights; default epfv2-r18)")
    parser.add_argument("--batches", nargs="+", type=int, default=list(DEFAULT_BATCHES), help="batch sizes B")
    parser.add_argument("--threads", type=int, default=1, help="torch and onnxruntime threads (default 1)")
    parser.add_argument("--repeats", type=int, default=100, help="timed calls per batch size and path (median)")
    parser.add_argument("--no-onnx", action="store_true", help="skip the onnxruntime rows")
    parser.add_argument("--out", default=None, help="also write the report as JSON")


def run_cli(args: argparse.Namespace) -> int:
    """``epfv2 bench batched-streams``."""
    report = run(args.model, tuple(args.batches), args.threads, args.repeats, onnx=not args.no_onnx,
                 log=progress_log(args.quiet))
    print(format_report(report))
    if args.out:
        from pathlib import Path

        Path(args.out).write_text(report.to_json() + "\n")
    return 0

"""Per-frame latency of EPFv2 in streaming mode on the CPU, beside the paper's latency table (supplementary).

Setting (the paper's): ``V = 4`` views of ``256 x 320``, batch 1, one frame per call with the temporal KV cache
(``EPFv2.forward_step``), random weights (latency does not depend on their values). Rows, all timed in one process
on this machine, median over ``repeats`` calls after ``warmup`` calls:

* eager fp32 (``torch.inference_mode``) and eager bf16 (``torch.autocast("cpu", dtype=torch.bfloat16)``), the
  tracker's path (the rig's ``ViewProjector`` built once);
* onnxruntime (CPU) on the stream-mode export, fp32 and int8 (static QDQ, :mod:`epfv2_zoo.export.quantize`,
  calibrated on synthetic frames of the model's default rig); ``intra_op_num_threads`` = the torch thread count
  and ``session.intra_op.allow_spinning = 0`` because torch shares the process;
* the torch-free runtime: ``epfv2_zoo.runtime.OnnxTracker.step`` on the fp32 file against the bare
  ``InferenceSession.run`` of its own session on prepared feeds (the difference is the runtime's per-frame
  overhead: input checks, state feed-back);
* the decoder and heads alone per frame (the backbone's features precomputed), with the KV cache (one step) and
  recomputing the whole ``window``-frame clip for its last frame (what a cache-less model must do); the KV step's
  FLOPs, its FLOP cost at the GEMM peak, and its ``torch.profiler`` breakdown per module
  (:mod:`epfv2_zoo.bench.decoder_step`); the same KV step through ``model.stream(rig, compile=True)`` and exported
  as the decoder half of a split export (``--mode decoder``), run by onnxruntime (:mod:`epfv2_zoo.bench.decoder_onnx`);
* this machine's float32 GEMM peak (``torch.mm`` of square matrices) and the model's achieved GFLOP/s
  (FLOPs per frame from :func:`~epfv2_zoo.models.efficiency.flops_per_call`, multiply-add = 2) as a fraction of it.

Every row is printed with the CPU features that decide its kernels (:func:`epfv2_zoo.bench.cpu.features`: AMX,
AVX512-BF16, VNNI, AVX-512, AVX2): bf16 is fast only with AMX / AVX512-BF16 and int8 only with VNNI / AMX, so
figures from machines of one kind can differ several-fold; compare ratios within one run.

The paper measured on an Intel Xeon Platinum 8339HC CPU and an NVIDIA A100 GPU (plain PyTorch and TensorRT on the
GPU, ONNX on the CPU); this machine differs, so compare ratios, not absolute times. It measures the CPU by definition
(no ``--device``). Entry points: ``epfv2 bench latency [--quick] [--image-size H W] [--out results.json]`` and
``python benchmarks/latency.py``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import platform
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from epfv2_zoo.bench.decoder_onnx import onnx_decoder_step
from epfv2_zoo.bench.decoder_step import module_breakdown, step_flops, tracker_steady_state_step
from epfv2_zoo.bench.progress import progress_log
from epfv2_zoo.bench.timing import (build_model, frame_inputs, full_cache_state, gemm_peak_gflops,
                                    interleaved_median_ms, precomputed_features)
from epfv2_zoo.paper import LATENCY_MACHINE, LATENCY_MS

HELP = ("Per-frame streaming latency on the CPU (eager fp32 / bf16, onnxruntime fp32 / int8, the torch-free runtime, "
        "the decoder step and its breakdown) vs the paper's CPU rows; no --device: CPU latency by definition.")

#: The flags shared with every command (added by ``epfv2 bench``; ``--height`` / ``--width`` are their old spelling).
GRAMMAR = {"image_size": "image size in pixels (default 256 320; --quick: the model's own)",
           "quiet": "no progress lines on stderr (the report is printed all the same)"}

PAPER_MODELS = ("epfv2-r18", "epfv2-mnv4s")
QUICK_MODEL = "epfv2-tiny"


@dataclass
class LatencySettings:
    """What to measure. ``views / height / width`` None = the model config's (the paper's for r18 / mnv4s)."""

    models: tuple[str, ...] = PAPER_MODELS
    views: int | None = 4
    height: int | None = 256
    width: int | None = 320
    warmup: int = 3
    repeats: int = 10
    threads: int | None = None  # None: torch's current setting
    onnx: bool = True
    int8: bool = True  # the int8 onnxruntime row (needs onnx)
    breakdown: bool = True  # torch.profiler breakdown of the decoder KV step
    compile: bool = True  # the compiled tracker's decoder step (model.stream(rig, compile=True); ~1 min per model)
    gemm_size: int = 2048


@dataclass
class ModelLatency:
    """Measured per-frame figures of one model (ms unless stated)."""

    model: str
    views: int
    height: int
    width: int
    window: int
    eager_fp32_ms: float
    eager_bf16_ms: float
    onnx_cpu_ms: float | None
    decoder_step_ms: float  # decoder + heads, one frame with the KV cache
    decoder_window_ms: float  # decoder + heads, recomputing the whole window for the last frame
    flops_per_frame: int
    achieved_gflops: float  # FLOPs per frame / eager fp32 latency
    fraction_of_peak: float
    onnx_int8_ms: float | None = None
    runtime_step_ms: float | None = None  # OnnxTracker.step, fp32 file
    session_run_ms: float | None = None  # the same session's bare run on prepared feeds
    decoder_step_flops: int = 0  # FLOPs of one decoder + heads KV step
    decoder_breakdown: list = field(default_factory=list)  # [{"name", "ms", "share"}] from torch.profiler
    decoder_step_compiled_ms: float | None = None  # the same step through model.stream(rig, compile=True)
    compile_s: float | None = None  # that tracker's first call
    decoder_step_onnx_ms: float | None = None  # the same step, decoder-mode export, onnxruntime fp32
    decoder_step_onnx_diff: float | None = None  # its outputs' max difference to the eager step (m)


@dataclass
class LatencyReport:
    machine: dict
    gemm_peak_gflops: float
    settings: dict
    models: list[ModelLatency] = field(default_factory=list)
    cpu: str = ""  # epfv2_zoo.bench.cpu.describe(): features present and absent, the kernels used
    cpu_features: str = ""  # the short form printed beside every row

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2)



def machine_info(threads: int) -> dict:
    import onnxruntime
    import torch

    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return {"cpu": cpu, "torch_threads": threads, "torch": torch.__version__, "onnxruntime": onnxruntime.__version__,
            "python": platform.python_version()}



def measure_model(name: str, s: LatencySettings, peak_gflops: float, threads: int) -> ModelLatency:
    """All per-frame figures of one registered model (see the module docstring)."""
    import torch

    from epfv2_zoo.export.check import ort_session
    from epfv2_zoo.export.onnx_export import export_onnx
    from epfv2_zoo.export.quantize import calibration_feeds, quantize_export, synthetic_calibration
    from epfv2_zoo.export.split import make_wrapper
    from epfv2_zoo.geometry.rig_batch import ViewProjector
    from epfv2_zoo.models.efficiency import flops_per_call
    from epfv2_zoo.runtime import OnnxTracker

    model, views, (h, w) = build_model(name, s.views, s.height, s.width)
    window = model.cfg.decoder.window
    needs_pose = model.query.needs_headset_pose
    rig, clip, images, pose = frame_inputs(model, views, h, w)
    rig_batch = clip.rig
    wrapper = make_wrapper(model, rig, "stream")
    sessions, tracker = {}, None
    with tempfile.TemporaryDirectory() as tmp:
        if s.onnx:  # traced outside inference mode; the sessions keep their graphs in memory
            exported = export_onnx(model, Path(tmp) / f"{name}-stream.onnx", "stream", rig=rig)
            sessions["onnx"] = ort_session(exported.path, threads=threads, spinning=False)
            tracker = OnnxTracker(exported.path, threads=threads)
            if s.int8:
                feeds = calibration_feeds(exported.path, synthetic_calibration(model))
                int8 = quantize_export(exported.path, Path(tmp) / f"{name}-stream-int8.onnx", feeds)
                sessions["onnx_int8"] = ort_session(int8.path, threads=threads, spinning=False)
    onnx_step = onnx_diff = None
    if s.onnx:
        onnx_step, _, onnx_diff = onnx_decoder_step(model, views, h, w, threads)
    compiled_step = compile_s = None
    if s.compile:  # outside inference mode: the tracker compiles under its no_grad
        compiled_step, compile_s = tracker_steady_state_step(model, views, h, w, compile=True)
    with torch.inference_mode():
        projector = ViewProjector(rig_batch)  # built once per rig, as model.stream()'s tracker does
        state = full_cache_state(model, clip, projector=projector)

        def step() -> None:
            model.forward_step(images, rig_batch, pose, state, projector=projector)

        def step_bf16() -> None:
            with torch.autocast("cpu", dtype=torch.bfloat16):
                step()

        frame_features = model.encode(images[:, None])
        clip_features = model.encode(clip.images)
        clip_pose = clip.world_from_headset if needs_pose else None

        def decoder_step() -> None:
            with precomputed_features(model, frame_features):
                step()

        def decoder_window() -> None:
            with precomputed_features(model, clip_features):
                model(clip.images, rig_batch, clip_pose)

        rows: dict[str, Callable[[], object]] = {"fp32": step, "bf16": step_bf16, "decoder_step": decoder_step,
                                                 "decoder_window": decoder_window}
        if compiled_step is not None:
            def decoder_step_compiled() -> None:
                with torch.inference_mode(False):  # the grad mode it compiled in (one of its graph's guards)
                    compiled_step()

            rows["decoder_step_compiled"] = decoder_step_compiled
        if onnx_step is not None:
            rows["decoder_step_onnx"] = onnx_step
        flat = wrapper.flat_inputs(images, pose, rig_batch, None, wrapper.state_to_tensors(state))
        feeds = {n: x.numpy() for n, x in zip(wrapper.input_names, flat)}
        for key, session in sessions.items():
            rows[key] = lambda session=session: session.run(None, feeds)
        if tracker is not None:
            frame, frame_pose = images[0].numpy(), None if pose is None else pose[0].numpy()
            tracker_feed = {"images": images.numpy(), **tracker.rig, **tracker.state}
            if tracker.needs_pose:
                tracker_feed["world_from_headset"] = pose.numpy()
            rows["runtime_step"] = lambda: tracker.step(frame, frame_pose)
            rows["session_run"] = lambda: tracker.session.run(tracker.output_names, tracker_feed)
        ms = interleaved_median_ms(rows, s.warmup, s.repeats)
        breakdown = []
        if s.breakdown:
            modules, _, _, profiled_ms = module_breakdown(model, decoder_step, profiled=max(10, s.repeats))
            breakdown = [{"name": m.name, "ms": m.ms, "share": m.ms / profiled_ms} for m in modules]
    flops = flops_per_call(wrapper, *flat)
    decoder_flops = step_flops(model, decoder_step)
    eager_fp32 = ms["fp32"]
    achieved = flops / (eager_fp32 * 1e-3) / 1e9
    return ModelLatency(model=name, views=views, height=h, width=w, window=window, eager_fp32_ms=eager_fp32,
                        eager_bf16_ms=ms["bf16"], onnx_cpu_ms=ms.get("onnx"), decoder_step_ms=ms["decoder_step"],
                        decoder_window_ms=ms["decoder_window"], flops_per_frame=flops, achieved_gflops=achieved,
                        fraction_of_peak=achieved / peak_gflops, onnx_int8_ms=ms.get("onnx_int8"),
                        runtime_step_ms=ms.get("runtime_step"), session_run_ms=ms.get("session_run"),
                        decoder_step_flops=decoder_flops, decoder_breakdown=breakdown,
                        decoder_step_compiled_ms=ms.get("decoder_step_compiled"), compile_s=compile_s,
                        decoder_step_onnx_ms=ms.get("decoder_step_onnx"), decoder_step_onnx_diff=onnx_diff)


def run_latency(s: LatencySettings, log: Callable[[str], None] = print) -> LatencyReport:
    """Measure every model of ``s`` (and the GEMM peak) in this process (``s.threads`` applies only meanwhile)."""
    import torch

    from epfv2_zoo.models.registry import get_config

    for name in s.models:  # an unknown name is one line before any measuring (not after the GEMM peak's)
        get_config(name)
    before = torch.get_num_threads()
    if s.threads is not None:
        torch.set_num_threads(s.threads)
    try:
        threads = torch.get_num_threads()
        peak = gemm_peak_gflops(s.gemm_size)
        log(f"float32 GEMM peak ({s.gemm_size}^2 torch.mm, {threads} threads): {peak:.1f} GFLOP/s")
        from epfv2_zoo.bench.cpu import describe, features  # /proc/cpuinfo only

        report = LatencyReport(machine=machine_info(threads), gemm_peak_gflops=peak, settings=asdict(s),
                               cpu=describe(), cpu_features=features())
        for name in s.models:
            t0 = time.perf_counter()
            report.models.append(measure_model(name, s, peak, threads))
            log(f"measured {name} in {time.perf_counter() - t0:.0f} s")
    finally:
        torch.set_num_threads(before)
    return report


def _ms(x: float | None) -> str:
    return "--" if x is None else f"{x:.1f} ms"


def _faster_step(r: ModelLatency, ms: float | None, peak: float) -> str:
    """A faster KV step's cell: its time, its speed-up over the eager step and its ratio to the FLOP cost."""
    if ms is None:
        return "--"
    return (f"{ms:.2f} ms ({r.decoder_step_ms / ms:.1f}x faster; "
            f"{ms / (r.decoder_step_flops / (peak * 1e9) * 1e3):.0f}x FLOP cost)")


def format_report(report: LatencyReport) -> str:
    """The paper-shaped table (measured / paper), the int8 and runtime rows, and the decoder step: KV cache, FLOP cost
    and its per-module breakdown; the CPU's features beside every row."""
    from epfv2_zoo.models.efficiency import format_count, format_table

    m = report.machine
    cpu = report.cpu_features or "?"
    rows = []
    for r in report.models:
        paper = LATENCY_MS.get(r.model, {})
        label = paper.get("label", r.model)
        for kind in ("fp32", "half", "int8"):
            k = "_fp16" if kind == "half" else ""
            eager = {"fp32": r.eager_fp32_ms, "half": r.eager_bf16_ms}.get(kind)
            rows.append({
                "Backbone": label if kind == "fp32" else "",
                "precision": {"fp32": "fp32", "half": "bf16 (ours) / fp16 (paper)", "int8": "int8 (ours, QDQ)"}[kind],
                "Plain PyTorch (ours / paper)": "--" if kind == "int8" else f"{_ms(eager)} / {_ms(paper.get('pytorch' + k))}",
                "ONNX CPU (ours / paper)": {"fp32": f"{_ms(r.onnx_cpu_ms)} / {_ms(paper.get('onnx_cpu'))}",
                                            "half": "-- / --", "int8": f"{_ms(r.onnx_int8_ms)} / --"}[kind],
                "TensorRT lvl.0 (paper)": "--" if kind == "int8" else _ms(paper.get("trt0" + k)),
                "TensorRT lvl.5 (paper)": "--" if kind == "int8" else _ms(paper.get("trt5" + k)),
                "CPU features": cpu,
            })
    first = report.models[0] if report.models else None
    setting = f"{first.views} views of {first.height}x{first.width}, batch 1, streaming" if first else ""
    lines = [report.cpu or m["cpu"], "",
             f"Per-frame latency ({setting}); median of {report.settings['repeats']} after "
             f"{report.settings['warmup']} warm-up calls, rows timed round-robin in one process.",
             f"Ours: {m['cpu']}, {m['torch_threads']} threads, torch {m['torch']} (CPU eager; bf16 = CPU autocast), "
             f"onnxruntime {m['onnxruntime']} (CPU, {m['torch_threads']} intra-op threads, no spinning; int8 = static "
             "QDQ, per-channel weights, the decoder's MatMuls float).",
             f"Paper: {LATENCY_MACHINE} (plain PyTorch and TensorRT on the GPU, ONNX on the CPU); the machines differ.",
             "", format_table(rows), ""]
    peak = report.gemm_peak_gflops
    rows2 = [{
        "model": r.model,
        "decoder+heads, KV step": _ms(r.decoder_step_ms),
        "its FLOPs": format_count(r.decoder_step_flops) if r.decoder_step_flops else "--",
        "/ FLOP cost at peak": (f"{r.decoder_step_ms / (r.decoder_step_flops / (peak * 1e9) * 1e3):.0f}x"
                                if r.decoder_step_flops else "--"),
        "KV step, compiled": _faster_step(r, r.decoder_step_compiled_ms, peak),
        "KV step, onnxruntime": _faster_step(r, r.decoder_step_onnx_ms, peak),
        f"{r.window}-frame recompute": _ms(r.decoder_window_ms),
        "recompute / step": f"{r.decoder_window_ms / r.decoder_step_ms:.1f}x",
        "FLOPs/frame": format_count(r.flops_per_frame),
        "eager fp32": f"{r.achieved_gflops:.1f} GFLOP/s ({100 * r.fraction_of_peak:.0f}%)",
        "onnxruntime fp32": "--" if r.onnx_cpu_ms is None else
        f"{r.flops_per_frame / (r.onnx_cpu_ms * 1e-3) / 1e9:.1f} GFLOP/s "
        f"({100 * r.flops_per_frame / (r.onnx_cpu_ms * 1e-3) / 1e9 / peak:.0f}%)",
        "int8 / fp32 ORT": "--" if r.onnx_int8_ms is None or r.onnx_cpu_ms is None else
        f"{r.onnx_cpu_ms / r.onnx_int8_ms:.2f}x faster",
        "CPU features": cpu,
    } for r in report.models]
    compiled = ", ".join(f"{r.model} {r.compile_s:.1f} s" for r in report.models if r.compile_s is not None)
    onnx = ", ".join(f"{r.model} {r.decoder_step_onnx_diff:.1e}" for r in report.models
                     if r.decoder_step_onnx_diff is not None)
    lines += ["Decoder and heads alone per frame, eager, through model.stream(rig, compile=True) (inductor"
              + (f"; its first call compiled for {compiled}" if compiled else "") + ") and as the decoder "
              "half of a split export (epfv2 export --mode decoder, onnxruntime fp32, features as inputs" + (f"; outputs within {onnx} m of eager" if onnx else "")
              + "); achieved GFLOP/s = FLOPs per "
              f"frame (multiply-add = 2) / latency (% of this machine's float32 GEMM peak, {peak:.1f} GFLOP/s, "
              "measured in this run).",
              "", format_table(rows2)]
    runtime = [{"model": r.model, "OnnxTracker.step": _ms(r.runtime_step_ms),
                "InferenceSession.run": _ms(r.session_run_ms),
                "runtime overhead / frame": f"{r.runtime_step_ms - r.session_run_ms:.2f} ms",
                "CPU features": cpu}
               for r in report.models if r.runtime_step_ms is not None]
    if runtime:
        lines += ["", "Torch-free runtime (epfv2_zoo.runtime, fp32 file) against the bare onnxruntime call of its own "
                      "session on prepared feeds:", "", format_table(runtime)]
    names = list(dict.fromkeys(b["name"] for r in report.models for b in r.decoder_breakdown))
    if names:
        table = []
        for name in names:
            row = {"decoder KV step, per module (profiler)": name}
            for r in report.models:
                hit = next((b for b in r.decoder_breakdown if b["name"] == name), None)
                row[r.model] = "--" if hit is None else f"{100 * hit['share']:.0f}%"
            table.append(row)
        lines += ["", "Where the KV step goes (torch.profiler, inclusive scopes, % of the profiled step; sub-scopes "
                      "after a slash; `epfv2 bench decoder-step` prints ms and the top ops):", "",
                  format_table(table)]
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--models", nargs="+", default=None,
                        help=f"registered names (default {' '.join(PAPER_MODELS)}; --quick: {QUICK_MODEL})")
    parser.add_argument("--views", type=int, default=None, help="views V (default 4; --quick: the model's)")
    parser.add_argument("--repeats", type=int, default=None, help="timed calls per row (default 10; --quick: 3)")
    parser.add_argument("--warmup", type=int, default=None, help="warm-up calls per row (default 3; --quick: 1)")
    parser.add_argument("--threads", type=int, default=None, help="torch and onnxruntime threads (default: torch's)")
    parser.add_argument("--no-onnx", action="store_true", help="skip the onnxruntime rows (fp32, int8, runtime)")
    parser.add_argument("--no-int8", action="store_true", help="skip the int8 onnxruntime row (calibration)")
    parser.add_argument("--no-breakdown", action="store_true", help="skip the decoder step's profiler breakdown")
    parser.add_argument("--no-compile", action="store_true",
                        help="skip the compiled decoder step (its first call compiles for about a minute per model)")
    parser.add_argument("--quick", action="store_true", help="smoke test: tiny model at its own size, few repeats")
    parser.add_argument("--out", default=None, help="also write the results as JSON to this file")


def settings_from_args(args: argparse.Namespace) -> LatencySettings:
    """The settings of ``epfv2 bench latency``'s flags; a side left out of ``--image-size`` (the old ``--height`` or
    ``--width`` alone) keeps its default."""
    quick = args.quick
    pick = (lambda value, normal, fast: value if value is not None else (fast if quick else normal))
    height, width = args.image_size or (None, None)
    if any(x is not None and x < 1 for x in (height, width)):
        raise ValueError(f"--image-size must be two positive numbers of pixels (H W), got {height} {width}")
    return LatencySettings(
        models=tuple(args.models) if args.models else ((QUICK_MODEL,) if quick else PAPER_MODELS),
        views=pick(args.views, 4, None), height=pick(height, 256, None), width=pick(width, 320, None),
        warmup=pick(args.warmup, 3, 1), repeats=pick(args.repeats, 10, 3), threads=args.threads,
        onnx=not args.no_onnx, int8=not getattr(args, "no_int8", False),
        breakdown=not getattr(args, "no_breakdown", False), gemm_size=1024 if quick else 2048,
        compile=not (quick or getattr(args, "no_compile", False)))


def run(args: argparse.Namespace) -> int:
    report = run_latency(settings_from_args(args), log=progress_log(args.quiet))
    print(format_report(report))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(report.to_json() + "\n")
        print(f"\nwrote {args.out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python benchmarks/latency.py``: this benchmark's own flags only (the shared ones, ``--image-size`` and
    ``--quiet``, are ``epfv2 bench latency``'s, since the bench layer imports no command)."""
    parser = argparse.ArgumentParser(prog="benchmarks/latency.py", description=HELP)
    add_arguments(parser)
    parser.set_defaults(image_size=None, quiet=False)
    return run(parser.parse_args(argv))

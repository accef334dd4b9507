"""Where one streaming decoder step goes: ``torch.profiler`` per module and per op, beside its FLOP cost.

The step is :meth:`EPFv2.forward_step` with a full KV cache (the steady state of a running tracker) and the
backbone's features precomputed, i.e. what the issue calls "decoder + heads, KV step": input validation, the pose
query, the decoder layers (cross-attention, temporal attention with its cache, FFN), the proposal head, the projection
of the proposal into every view and its 2D condition, the refinement (FK) and uncertainty heads. Settings are the
latency table's (:mod:`epfv2_zoo.bench.latency`): 4 views of 256x320, batch 1, random weights, eager fp32 under
``torch.inference_mode``.

Figures, all from one process:

* the step's median wall time over ``repeats`` calls (no profiler attached);
* its FLOPs (:func:`~epfv2_zoo.models.efficiency.flops_per_call`, multiply-add = 2) and this machine's float32 GEMM
  peak (:func:`~epfv2_zoo.bench.timing.gemm_peak_gflops`) measured in the same run: the step's time over its FLOP
  cost at that peak says how far it is from compute-bound;
* per module (inclusive ``record_function`` scopes around the parts' calls) and per op (self CPU time) from
  ``torch.profiler`` over ``profiled`` further calls; profiler times carry its own per-op overhead, so read them as
  shares, and the wall time as the figure;
* the same step through ``model.stream(rig)``'s eager tracker (what a user's call costs: the frame's checks, the
  tracker's inference mode and the copies of its outputs included), compiled (``model.stream(rig, compile=True)``)
  and as the decoder half of a split export
  (``epfv2 export --mode decoder``) run by onnxruntime, bare and through ``OnnxTracker.step(features=...)``
  (:mod:`epfv2_zoo.bench.decoder_onnx`), timed round-robin with the eager one.

Entry points: ``epfv2 bench decoder-step`` and :func:`run_profile`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field

from epfv2_zoo.bench.decoder_onnx import onnx_decoder_step
from epfv2_zoo.bench.progress import progress_log
from epfv2_zoo.bench.timing import build_model, frame_inputs, full_cache_state, interleaved_times, precomputed_features

HELP = ("torch.profiler breakdown (per module, per op) of the streaming decoder + heads KV step, on the CPU (no "
        "--device: the profile and the GEMM peak are the CPU's).")

#: The flags shared with every command (added by ``epfv2 bench``).
GRAMMAR = {"quiet": "no progress lines on stderr (the report is printed all the same)"}

#: Models profiled by default: the paper's latency-table backbones (the decoder is the same C = 128 config).
DEFAULT_MODELS = ("epfv2-r18", "epfv2-mnv4s")


@dataclass
class ModuleTime:
    name: str
    ms: float  # inclusive profiler time per step
    calls: float  # calls per step


@dataclass
class OpTime:
    name: str
    self_ms: float  # self CPU time per step
    calls: float  # calls per step


@dataclass
class StepProfile:
    """One model's decoder + heads KV step (ms per step unless stated)."""

    model: str
    step_ms: float  # median wall time, no profiler
    step_ms_min: float
    flops: int  # per step, multiply-add = 2
    peak_gflops: float  # float32 GEMM peak of this run
    ops_per_step: float  # aten ops dispatched per step
    profiled_ms: float  # profiler wall time per step (its overhead included)
    modules: list[ModuleTime] = field(default_factory=list)
    ops: list[OpTime] = field(default_factory=list)
    tracker_ms: float = 0.0  # median wall time of model.stream()'s eager step, same features (the user's call)
    compiled_ms: float | None = None  # median wall time of model.stream(compile=True)'s step, same features
    compiled_ms_min: float | None = None
    compile_s: float | None = None  # its first call: tracing and code generation
    compiled_max_diff: float | None = None  # max difference to the eager step: joints, proposal (m), Cholesky
    onnx_ms: float | None = None  # median wall time of the decoder-mode export, bare onnxruntime fp32
    onnx_ms_min: float | None = None
    runtime_ms: float | None = None  # the same graph through OnnxTracker.step(features=...)
    onnx_max_diff: float | None = None  # the same comparison with the eager step

    @property
    def flop_cost_ms(self) -> float:
        """The step's FLOPs at the GEMM peak (ms)."""
        return self.flops / (self.peak_gflops * 1e9) * 1e3

    @property
    def ratio_to_flop_cost(self) -> float:
        return self.step_ms / self.flop_cost_ms


def _scopes(model) -> list[tuple[str, object, str]]:
    """``(label, object, attribute)`` of every callable timed as a module scope: the attribute is replaced on the
    instance by a wrapper that opens a ``record_function(label)``."""
    scopes: list[tuple[str, object, str]] = [
        ("validation", model, "validate_inputs"),
        ("query", model.query, "forward"),
        ("proposal_head", model.proposal_head, "forward"),
        ("projection + 2D condition", model, "_refine_condition"),
        ("heads (refine + uncertainty + world)", model, "_heads"),
        ("heads/refine", model.refine_head, "forward"),
    ]
    if model.uncertainty_head is not None:
        scopes.append(("heads/uncertainty", model.uncertainty_head, "forward"))
    for stage in ("proposal_layers", "refine_layers"):
        for i, layer in enumerate(getattr(model, stage)):
            label = f"{stage}.{i}"
            scopes += [(label, layer, "step"), (f"{label}/cross_attn", layer.cross_attn, "forward"),
                       (f"{label}/ffn", layer.ffn, "forward")]
            if layer.temporal:
                scopes.append((f"{label}/temporal_attn", layer.temporal_attn, "step"))
    return scopes


@contextlib.contextmanager
def module_scopes(model) -> Iterator[list[str]]:
    """Time the parts of :func:`_scopes` as ``record_function`` scopes while inside; yields their labels."""
    from torch.profiler import record_function

    scopes = _scopes(model)
    for label, obj, attr in scopes:
        fn = getattr(obj, attr)

        def wrapped(*args, _fn=fn, _label=label, **kwargs):
            with record_function(_label):
                return _fn(*args, **kwargs)

        setattr(obj, attr, wrapped)
    try:
        yield [label for label, _, _ in scopes]
    finally:
        for _, obj, attr in scopes:
            delattr(obj, attr)



def steady_state_step(name: str, views: int = 4, height: int = 256, width: int = 320, batch: int = 1):
    """``(model, step)``: ``step()`` runs one decoder + heads KV step of ``name`` for ``batch`` streams with a full
    cache (backbone features precomputed) and the rig's projector built once, as ``model.stream()``'s tracker does.
    Call it under ``torch.inference_mode``."""
    import torch

    from epfv2_zoo.geometry.rig_batch import ViewProjector

    torch.manual_seed(0)  # the same random weights in every run
    model, views, (h, w) = build_model(name, views, height, width)
    _, clip, images, pose = frame_inputs(model, views, h, w, batch)
    with torch.inference_mode():
        projector = ViewProjector(clip.rig)
        state = full_cache_state(model, clip, projector=projector)
        features = model.encode(images[:, None])

    def step():
        with precomputed_features(model, features):
            return model.forward_step(images, clip.rig, pose, state, projector=projector)

    return model, step


def tracker_steady_state_step(model, views: int = 4, height: int = 256, width: int = 320, compile: bool = False):
    """``(step, first_s)``: ``step()`` is one ``model.stream(rig, compile=compile)`` step on the frame of
    :func:`steady_state_step` with its backbone features given (so only the decoder and heads run, the frame's
    checks and the tracker's own work included: what a user's call costs), the cache filled with the same
    ``window - 1`` frames first. ``first_s``: the first call's time (with ``compile``, tracing and code generation)."""
    import torch

    _, clip, images, pose = frame_inputs(model, views, height, width)
    needs_pose = model.query.needs_headset_pose
    tracker = model.stream(clip.rig, compile=compile)
    with torch.no_grad():
        encoded = [model.encode(clip.frame(t)[0][:, None]) for t in range(model.cfg.decoder.window)]
    first_s = 0.0
    for t in range(model.cfg.decoder.window - 1):
        t0 = time.perf_counter()
        tracker.step(clip.frame(t)[0], clip.frame(t)[1] if needs_pose else None, features=encoded[t])
        first_s = first_s or time.perf_counter() - t0
    state = tracker.state

    def step():
        tracker.state = state  # the same full cache on every call, as the eager step of steady_state_step
        return tracker.step(images, pose, features=encoded[-1])

    return step, first_s


def module_breakdown(model, step: Callable[[], object], profiled: int = 50,
                     top_ops: int = 25) -> tuple[list[ModuleTime], list[OpTime], float, float]:
    """``(modules, ops, aten ops per step, profiler wall ms per step)`` of ``profiled`` calls of ``step`` (a KV step
    of ``model``) under ``torch.profiler`` with the :func:`module_scopes`; call under ``torch.inference_mode``."""
    from torch.profiler import ProfilerActivity, profile

    with module_scopes(model) as labels, profile(activities=[ProfilerActivity.CPU]) as prof:
        t0 = time.perf_counter()
        for _ in range(profiled):
            step()
        profiled_ms = (time.perf_counter() - t0) * 1e3 / profiled
    events = prof.key_averages()
    by_key = {e.key: e for e in events}
    modules = [ModuleTime(label, by_key[label].cpu_time_total / 1e3 / profiled, by_key[label].count / profiled)
               for label in labels if label in by_key]
    aten = sorted((e for e in events if e.key.startswith("aten::")), key=lambda e: -e.self_cpu_time_total)
    ops = [OpTime(e.key, e.self_cpu_time_total / 1e3 / profiled, e.count / profiled) for e in aten[:top_ops]]
    return modules, ops, sum(e.count for e in aten) / profiled, profiled_ms


def step_flops(model, step: Callable[[], object]) -> int:
    """FLOPs of one ``step()`` call (multiply-add = 2)."""
    import torch

    from epfv2_zoo.models.efficiency import flops_per_call

    class StepModule(torch.nn.Module):  # flops_per_call takes a module; this one runs the step
        def __init__(self) -> None:
            super().__init__()
            self.model = model

        def forward(self):
            return step()

    return flops_per_call(StepModule())


def profile_step(name: str, peak_gflops: float, warmup: int = 20, repeats: int = 200, profiled: int = 50,
                 top_ops: int = 25, compiled: bool = True, onnx: bool = True) -> StepProfile:
    """Wall time, FLOPs and the profiler's per-module and per-op tables of ``name``'s KV step, and the same step
    through the eager tracker; with ``compiled`` the wall time of the compiled tracker's step
    (:func:`tracker_steady_state_step`); with ``onnx`` that of the decoder-mode export in onnxruntime
    (:func:`~epfv2_zoo.bench.decoder_onnx.onnx_decoder_step`). All steps are timed round-robin."""
    import torch

    model, eager_step = steady_state_step(name)
    timed = {"eager": eager_step, "eager tracker": tracker_steady_state_step(model)[0]}
    compile_s = diff = None
    if compiled:
        timed["compiled"], compile_s = tracker_steady_state_step(model, compile=True)
        with torch.no_grad():
            want, got = eager_step()[0].frame(0), timed["compiled"]()
            # the proposal and the Cholesky factor too: a random-weight FK head can output its rest pose
            diff = max((getattr(got, k) - getattr(want, k)).abs().max().item()
                       for k in ("joints_headset", "proposal", "cholesky"))
    onnx_diff = None
    if onnx:
        timed["onnx"], timed["runtime"], onnx_diff = onnx_decoder_step(model, threads=torch.get_num_threads())
    times = round_robin(timed, warmup, repeats)
    with torch.inference_mode():
        modules, ops, ops_per_step, profiled_ms = module_breakdown(model, eager_step, profiled, top_ops)
    profile = StepProfile(model=name, step_ms=statistics.median(times["eager"]), step_ms_min=min(times["eager"]),
                          flops=step_flops(model, eager_step), peak_gflops=peak_gflops, ops_per_step=ops_per_step,
                          profiled_ms=profiled_ms, modules=modules, ops=ops,
                          tracker_ms=statistics.median(times["eager tracker"]))
    if compiled:
        profile.compiled_ms, profile.compiled_ms_min = statistics.median(times["compiled"]), min(times["compiled"])
        profile.compile_s, profile.compiled_max_diff = compile_s, diff
    if onnx:
        profile.onnx_ms, profile.onnx_ms_min = statistics.median(times["onnx"]), min(times["onnx"])
        profile.onnx_max_diff = onnx_diff
        profile.runtime_ms = statistics.median(times["runtime"])
    return profile


def _grad_mode(key: str):
    import torch

    if key.endswith(" tracker"):  # a tracker's step sets its own mode, as in a user's loop
        return contextlib.nullcontext()
    return torch.no_grad() if key == "compiled" else torch.inference_mode()


def round_robin(timed: dict[str, Callable[[], object]], warmup: int, repeats: int) -> dict[str, list[float]]:
    """:func:`~epfv2_zoo.bench.timing.interleaved_times` of the steps, each in its grad mode: the bare eager steps
    under inference_mode, the compiled tracker (key ``"compiled"``) under the no_grad it compiled in (the grad mode
    is one of its graph's guards), an eager tracker (a key ending in ``" tracker"``) in no context: its ``step``
    sets its own."""
    return interleaved_times(timed, warmup, repeats, context=_grad_mode)


@dataclass
class DecoderStepReport:
    cpu: str
    threads: int
    gemm_peak_gflops: float
    profiles: list[StepProfile] = field(default_factory=list)

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2)


def run_profile(models: tuple[str, ...] = DEFAULT_MODELS, threads: int = 1, repeats: int = 200, profiled: int = 50,
                log: Callable[[str], None] = print,
                compiled: bool = True, onnx: bool = True) -> DecoderStepReport:
    """Profile every model's KV step on ``threads`` torch threads (restored afterwards); see :func:`profile_step`."""
    import torch

    from epfv2_zoo.bench.cpu import describe

    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        peak = gemm_peak_gflops(2048)
        log(f"float32 GEMM peak (2048^2 torch.mm, {threads} thread(s)): {peak:.1f} GFLOP/s")
        report = DecoderStepReport(cpu=describe(), threads=threads, gemm_peak_gflops=peak)
        for name in models:
            log(f"profiling {name}'s decoder step" + (" (its compiled tracker compiles for about a minute)"
                                                     if compiled else ""))
            report.profiles.append(profile_step(name, peak, repeats=repeats, profiled=profiled, compiled=compiled,
                                                onnx=onnx))
    finally:
        torch.set_num_threads(before)
    return report


def format_report(report: DecoderStepReport) -> str:
    lines = [report.cpu, f"torch threads: {report.threads}; float32 GEMM peak {report.gemm_peak_gflops:.1f} GFLOP/s",
             ""]
    for p in report.profiles:
        lines += [f"{p.model}: decoder + heads KV step {p.step_ms:.2f} ms median (min {p.step_ms_min:.2f}), "
                  f"{p.flops / 1e6:.1f} MFLOPs = {p.flop_cost_ms:.3f} ms at the GEMM peak: "
                  f"{p.ratio_to_flop_cost:.1f}x its FLOP cost; {p.ops_per_step:.0f} aten ops per step",
                  f"  through the eager tracker (model.stream(rig).step(..., features=...): its casts, feature "
                  f"checks, inference mode and output copies included): {p.tracker_ms:.2f} ms median",
                  *([] if p.compiled_ms is None else [
                      f"  compiled (model.stream(rig, compile=True)): {p.compiled_ms:.2f} ms median (min "
                      f"{p.compiled_ms_min:.2f}), {p.step_ms / p.compiled_ms:.2f}x faster than eager in this run, "
                      f"{p.compiled_ms / p.flop_cost_ms:.1f}x its FLOP cost; first call {p.compile_s:.1f} s; "
                      f"joints, proposal and Cholesky factor differ from eager by at most {p.compiled_max_diff:.1e}"]),
                  *([] if p.onnx_ms is None else [
                      f"  onnxruntime (epfv2 export --mode decoder, fp32): {p.onnx_ms:.2f} ms median (min "
                      f"{p.onnx_ms_min:.2f}), {p.step_ms / p.onnx_ms:.2f}x faster than eager in this run, "
                      f"{p.onnx_ms / p.flop_cost_ms:.1f}x its FLOP cost; outputs differ from eager by at most "
                      f"{p.onnx_max_diff:.1e}; through OnnxTracker.step(features=...) {p.runtime_ms:.2f} ms "
                      f"({p.runtime_ms - p.onnx_ms:+.2f} ms of input checks and state handling)"]),
                  f"  per module (profiler, inclusive; {p.profiled_ms:.2f} ms per profiled step):"]
        width = max(len(m.name) for m in p.modules)
        lines += [f"    {m.name:<{width}}  {m.ms:6.3f} ms  {100 * m.ms / p.profiled_ms:5.1f}%" for m in p.modules]
        lines.append("  top ops by self CPU time (per step):")
        width = max(len(o.name) for o in p.ops)
        lines += [f"    {o.name:<{width}}  {o.self_ms:6.3f} ms  {o.calls:6.1f} calls" for o in p.ops]
        lines.append("")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--models", nargs="+", default=list(DEFAULT_MODELS), help="registered names")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--repeats", type=int, default=200, help="timed steps (median) per model")
    parser.add_argument("--profiled", type=int, default=50, help="steps under the profiler per model")
    parser.add_argument("--no-compile", action="store_true",
                        help="skip the compiled tracker's row (its first call compiles for about a minute per model)")
    parser.add_argument("--no-onnx", action="store_true", help="skip the onnxruntime row (the decoder-mode export)")
    parser.add_argument("--out", default=None, help="also write the report as JSON")


def run(args: argparse.Namespace) -> int:
    """``epfv2 bench decoder-step``."""
    report = run_profile(tuple(args.models), args.threads, args.repeats, args.profiled, log=progress_log(args.quiet),
                         compiled=not args.no_compile, onnx=not args.no_onnx)
    print(format_report(report))
    if args.out:
        from pathlib import Path

        Path(args.out).write_text(report.to_json() + "\n")
    return 0

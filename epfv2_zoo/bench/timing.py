"""What every benchmark of ``epfv2 bench`` times with: round-robin wall times, this machine's GEMM peak, a model with
random weights at the benchmark's size and its synthetic inputs, the steady state of a running tracker (full cache).

Below the benchmarks (latency, decoder_step, decoder_onnx, batched_streams import it; it imports none of them).
"""

from __future__ import annotations

import contextlib
import random
import statistics
import time
from collections.abc import Callable, Iterator


def interleaved_times(rows: dict[str, Callable[[], object]], warmup: int, repeats: int,
                      context: Callable[[str], contextlib.AbstractContextManager] | None = None,
                      ) -> dict[str, list[float]]:
    """Wall times (ms) of each row over ``repeats`` calls after ``warmup`` calls, timed round-robin (one call of
    every row per repeat), so that load from other processes on a shared machine hits every row alike. Each round
    calls the rows in a new (seeded) random order: a call right after another kind of work (an onnxruntime session,
    a compiled graph) finds colder caches, and in a fixed order the same row would always pay for it. ``context``:
    a context manager per row name, entered around each of its calls (e.g. a grad mode)."""
    enter = context or (lambda _: contextlib.nullcontext())
    for _ in range(warmup):
        for name, fn in rows.items():
            with enter(name):
                fn()
    times: dict[str, list[float]] = {name: [] for name in rows}
    names, order = list(rows), random.Random(0)
    for _ in range(repeats):
        order.shuffle(names)
        for name in names:
            with enter(name):
                t0 = time.perf_counter()
                rows[name]()
                times[name].append((time.perf_counter() - t0) * 1e3)
    return times


def interleaved_median_ms(rows: dict[str, Callable[[], object]], warmup: int, repeats: int) -> dict[str, float]:
    """Median wall time (ms) of each row: :func:`interleaved_times`."""
    return {name: statistics.median(ts) for name, ts in interleaved_times(rows, warmup, repeats).items()}


def gemm_peak_gflops(n: int = 2048, warmup: int = 2, repeats: int = 10) -> float:
    """Best float32 ``torch.mm`` throughput of ``n x n`` matrices over ``repeats`` calls (GFLOP/s, 2 n^3 FLOPs
    per product; the best call, since a peak is what the hardware can reach when nothing else runs)."""
    import torch

    a, b = torch.randn(n, n), torch.randn(n, n)
    for _ in range(warmup):
        torch.mm(a, b)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        torch.mm(a, b)
        best = min(best, time.perf_counter() - t0)
    return 2 * n**3 / best / 1e9


def build_model(name: str, views: int | None = None, height: int | None = None, width: int | None = None):
    """``(model, views, (h, w))``: registered ``name`` with random weights in eval mode, at ``views`` views of
    ``height x width`` (None: the config's)."""
    from epfv2_zoo.models.registry import create_model, get_config

    cfg = get_config(name)
    views = views or cfg.num_views
    size = (height or cfg.image_size[0], width or cfg.image_size[1])
    overrides = {}
    if views != cfg.num_views:
        overrides["num_views"] = views
    if size != tuple(cfg.image_size):
        overrides.update(image_size=size)
    return create_model(name, **overrides).eval(), views, size


@contextlib.contextmanager
def precomputed_features(model, features) -> Iterator[None]:
    """Make ``model.encode`` return fixed ``(features, pos)``: times the decoder and heads without the backbone."""
    model.encode = lambda images: features
    try:
        yield
    finally:
        del model.encode


def frame_inputs(model, views: int, h: int, w: int, batch: int = 1):
    """``(rig, clip, images, pose)``: the export rig, a ``window``-frame synthetic clip of ``batch`` streams, its last
    frame's images ``(B, V, C, H, W)`` and headset pose ``(B, 4, 4)`` (None for models without a headset query)."""
    from epfv2_zoo.export.inputs import default_export_rig, synthetic_clip

    window = model.cfg.decoder.window
    rig = default_export_rig(views, h, w, model.cfg.backbone.in_chans)
    clip = synthetic_clip(rig, batch, window, h, w)
    images, pose = clip.frame(window - 1)
    return rig, clip, images, pose if model.query.needs_headset_pose else None


def full_cache_state(model, clip, **step_kwargs):
    """The stream state after the first ``window - 1`` frames of ``clip`` (the export rig's synthetic clip of
    :func:`frame_inputs`): a full KV cache, the steady state of a running tracker.
    ``step_kwargs`` go to every ``forward_step`` (a tracker's ``projector``). Call under no_grad or inference mode."""
    needs_pose = model.query.needs_headset_pose
    state = model.init_stream_state(clip.images.shape[0])
    for t in range(model.cfg.decoder.window - 1):
        images, pose = clip.frame(t)
        _, state = model.forward_step(images, clip.rig, pose if needs_pose else None, state, **step_kwargs)
    return state

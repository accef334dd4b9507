"""The prepared GPU check (issue "scale out"): shards -> bf16 training -> streaming latency, one short script.

    python benchmarks/gpu_check.py [--steps 200] [--sequences 8] [--workers 8] [--work DIR] [--out report.md]

On a CUDA machine (about 3-5 minutes on one H100): writes the synthetic ResNet-18 recipe's training split as litdata
shards, trains ``synthetic_r18`` + ``overlays/gpu_fast`` (bf16, channels-last, compiled backbone, fused AdamW) from
them for ``--steps`` steps and prints steps/s, samples/s, views/s and peak GPU memory, then the streaming-step
latency of epfv2-r18 (4 x 256x320) on the GPU: eager fp32, bf16 autocast, compiled backbone. Without CUDA it says
so, skips the GPU parts and runs the same pipeline as a CPU smoke (tests/test_gpu_check.py). The report goes to
stdout, and with ``--out`` to a markdown file (plus ``.json`` beside it).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import Callback

from epfv2_zoo.bench import cpu
from epfv2_zoo.train.callbacks import batch_counts


class StepTimer(Callback):
    """Wall time of each training step after ``warmup`` steps (compilation, cuDNN autotuning, first chunks), with the
    device synchronised; writes ``{"steps", "seconds", "steps_per_s", "samples_per_s", "views_per_s",
    "max_memory_gib"}`` to ``out`` (JSON) when training ends."""

    def __init__(self, out: str, warmup: int = 20) -> None:
        self.out, self.warmup = out, warmup
        self._times: list[float] = []
        self._samples = self._views = 0
        self._last: float | None = None

    @staticmethod
    def _now(module: L.LightningModule) -> float:
        if module.device.type == "cuda":
            torch.cuda.synchronize(module.device)
        return time.perf_counter()

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any,
                           batch_idx: int) -> None:
        now = self._now(pl_module)
        if self._last is not None and trainer.global_step > self.warmup:
            self._times.append(now - self._last)
            samples, views = batch_counts(batch)
            self._samples += samples
            self._views += views
        self._last = now

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        seconds = sum(self._times)
        cuda = pl_module.device.type == "cuda"
        report = {"steps": len(self._times), "seconds": seconds,
                  "steps_per_s": len(self._times) / seconds if seconds else 0.0,
                  "samples_per_s": self._samples / seconds if seconds else 0.0,
                  "views_per_s": self._views / seconds if seconds else 0.0,
                  "max_memory_gib": torch.cuda.max_memory_allocated(pl_module.device) / 2**30 if cuda else None}
        Path(self.out).write_text(json.dumps(report, indent=2))


def stream_latency(name: str, device: str, variants: tuple[str, ...], views: int = 4, height: int = 256,
                   width: int = 320, warmup: int = 10, repeats: int = 50) -> dict[str, float]:
    """Median ms of one streaming step (full KV cache) of ``name`` on ``device`` per variant: ``"eager fp32"``,
    ``"eager bf16"`` (autocast), ``"compiled fp32"`` (backbone ``torch.compile``d)."""
    from epfv2_zoo.export.inputs import default_export_rig, synthetic_clip
    from epfv2_zoo.models.registry import create_model, get_config

    cfg = get_config(name)
    overrides = {} if (views, (height, width)) == (cfg.num_views, tuple(cfg.image_size)) else \
        {"num_views": views, "image_size": (height, width)}
    model = create_model(name, **overrides).eval().to(device)
    rig = default_export_rig(views, height, width, model.cfg.backbone.in_chans)
    window = model.cfg.decoder.window
    clip = synthetic_clip(rig, 1, window, height, width)
    rig_batch = clip.rig.to(device)
    needs_pose = model.query.needs_headset_pose
    out: dict[str, float] = {}
    for variant in variants:
        if variant == "compiled fp32":
            model.backbone.compile()
        autocast = torch.autocast(device.split(":")[0], dtype=torch.bfloat16, enabled=variant == "eager bf16")
        with torch.inference_mode(), autocast:
            state = model.init_stream_state(1, device=device)
            for t in range(window - 1):
                images, pose = clip.frame(t)
                _, state = model.forward_step(images.to(device), rig_batch,
                                              pose.to(device) if needs_pose else None, state)
            images, pose = clip.frame(window - 1)
            images, pose = images.to(device), (pose.to(device) if needs_pose else None)
            times = []
            for i in range(warmup + repeats):
                if device.startswith("cuda"):
                    torch.cuda.synchronize()
                start = time.perf_counter()
                model.forward_step(images, rig_batch, pose, state)
                if device.startswith("cuda"):
                    torch.cuda.synchronize()
                if i >= warmup:
                    times.append((time.perf_counter() - start) * 1e3)
        out[variant] = statistics.median(times)
    return out


@dataclass
class GpuCheckReport:
    """What :func:`run_gpu_check` measured (``gpu`` False: the CPU smoke, not a measurement)."""

    gpu: bool
    device: str
    torch_version: str
    recipe: str
    shard_clips: int
    prepare_seconds: float
    training: dict[str, Any]
    latency_model: str
    latency_ms: dict[str, float]
    skipped: list[str] = field(default_factory=list)

    def to_markdown(self) -> str:
        kind = "GPU check" if self.gpu else "CPU smoke of the GPU check (not a measurement)"
        t = self.training
        mem = f"{t['max_memory_gib']:.2f} GiB" if t.get("max_memory_gib") is not None else "-"
        lines = [f"## {kind}", "", f"Device: {self.device}; torch {self.torch_version}", "",
                 f"Shards: {self.shard_clips} clips written in {self.prepare_seconds:.1f} s", "",
                 f"Training `{self.recipe}` from the shards: {t['steps']} timed steps, {t['steps_per_s']:.2f} steps/s, "
                 f"{t['samples_per_s']:.1f} samples/s, {t['views_per_s']:.0f} views/s, peak memory {mem}", "",
                 f"Streaming step of `{self.latency_model}` (median ms, full KV cache):", "",
                 "| variant | ms per frame |", "|---|---:|"]
        lines += [f"| {k} | {v:.2f} |" for k, v in self.latency_ms.items()]
        lines += [""] + [f"Skipped: {s}" for s in self.skipped]
        return "\n".join(lines) + "\n"

    def save(self, path: Path) -> None:
        path.write_text(json.dumps(asdict(self), indent=2))


def run_gpu_check(work: Path, steps: int = 200, sequences: int = 8, workers: int = 8,
                  log=print) -> GpuCheckReport:
    """The check (module docstring) in folder ``work``; on a CPU the smoke variant."""
    import dataclasses

    from epfv2_zoo.evaluation.synthetic import synthetic_config_of_recipe
    from epfv2_zoo.cli import main
    from epfv2_zoo.data.shards import ShardSource, prepare_shards

    gpu = torch.cuda.is_available()
    skipped = [] if gpu else ["no CUDA device: bf16 training, the compiled backbone and the GPU latency rows are "
                              "skipped; the pipeline ran as a CPU smoke (tiny recipe, fp32)"]
    if not gpu:
        log(skipped[0])
    recipe = "synthetic_r18" if gpu else "synthetic_tiny"
    config, _ = synthetic_config_of_recipe(recipe)
    config = dataclasses.replace(config, train_sequences=sequences)
    start = time.perf_counter()
    manifest = prepare_shards(ShardSource("synthetic", config, split="train"), work / "shards", num_workers=workers,
                              progress=False, command=["benchmarks/gpu_check.py"])
    prepare_seconds = time.perf_counter() - start
    log(f"shards: {manifest.num_clips} clips in {prepare_seconds:.1f} s")
    data = work / "data.yaml"
    data.write_text(json.dumps({"class_path": "epfv2_zoo.train.data.ShardDataModule",
                                "init_args": {"train": str(work / "shards"), "batch_size": 16 if gpu else 2,
                                              "num_workers": min(workers, 8) if gpu else 0}}))
    timer = work / "training.json"
    overlays = ["--config", "overlays/gpu_fast"] if gpu else []
    argv = ["fit", "--config", recipe, *overlays, "--data", str(data), "--trainer.max_steps", str(steps),
            "--trainer.max_time", "null", "--trainer.limit_val_batches", "0", "--trainer.logger", "false",
            "--trainer.enable_progress_bar", "false", "--trainer.enable_checkpointing", "false",
            "--trainer.callbacks", "null", "--trainer.default_root_dir", str(work / "run"),
            f"--trainer.callbacks+={StepTimer.__module__}.StepTimer", "--trainer.callbacks.out", str(timer),
            "--trainer.callbacks.warmup", str(min(20, steps // 2))]
    if gpu:  # the CPU recipes ask for deterministic kernels, which some CUDA backward passes do not have
        argv += ["--trainer.accelerator", "gpu", "--trainer.deterministic", "false"]
    if main(argv) != 0:
        raise RuntimeError("training failed (see above)")
    training = json.loads(timer.read_text())
    log(f"training: {training['steps_per_s']:.2f} steps/s, {training['samples_per_s']:.1f} samples/s")
    model = "epfv2-r18" if gpu else "epfv2-tiny"
    variants = ("eager fp32", "eager bf16", "compiled fp32") if gpu else ("eager fp32",)
    size = {} if gpu else {"views": 4, "height": 64, "width": 96}
    latency = stream_latency(model, "cuda" if gpu else "cpu", variants, **size, repeats=50 if gpu else 5)
    return GpuCheckReport(gpu=gpu, device=torch.cuda.get_device_name(0) if gpu else "cpu",
                          torch_version=torch.__version__, recipe=recipe, shard_clips=manifest.num_clips,
                          prepare_seconds=prepare_seconds, training=training, latency_model=model,
                          latency_ms=latency, skipped=skipped)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=200, help="training steps (the first 20 are warm-up)")
    p.add_argument("--sequences", type=int, default=8, help="synthetic training sequences to write as shards")
    p.add_argument("--workers", type=int, default=8, help="processes for writing and loading the shards")
    p.add_argument("--work", type=Path, default=None, help="working folder (default: a temporary one)")
    p.add_argument("--out", type=Path, default=None, help="write the report here (markdown) and as .json beside it")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        report = run_gpu_check(work, steps=args.steps, sequences=args.sequences, workers=args.workers,
                               log=lambda m: print(m, file=sys.stderr))
    text = report.to_markdown() + f"\n{cpu.describe()}\n\nCommand: `python benchmarks/gpu_check.py " + \
        " ".join(argv if argv is not None else sys.argv[1:]) + "`\n"
    print(text)
    if args.out is not None:
        args.out.write_text(text)
        report.save(args.out.with_suffix(".json"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

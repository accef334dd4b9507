"""The ablation study's runner: the resumable executor and the Lightning run of one spec.

:func:`execute` runs every run spec of a study (:func:`~epfv2_zoo.bench.study.definition.run_specs`) that has no
result yet, with a runner (default :func:`train_and_evaluate`: train on the synthetic rig, evaluate on its test split;
the ``mean_pose`` row trains nothing). Runs in one process share their rendered synthetic datasets.

Files under ``--out`` (default ``runs/ablations``): ``<variant>/seed<k>.json`` per run (written atomically; a rerun
skips every run whose JSON exists with the same run spec and fails loudly on a stale one), ``teacher/seed<k>/`` (the
published teacher); the report adds ``results.md``, ``results.json`` and ``als_curve.png``
(:mod:`epfv2_zoo.bench.study.report`).

Lightning and the training code are imported only by :func:`train_and_evaluate`, so ``epfv2 bench --help`` stays
light.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from epfv2_zoo.atomic import atomic_write_text
from epfv2_zoo.bench.study.definition import (IMAGE_PROBES, MEAN_POSE, METRICS, RunSpec, Study, result_path,
                                              run_specs)


# ------------------------------------------------------------------------------------------------ executor
Runner = Callable[[RunSpec], dict[str, float]]


def _is_done(spec: RunSpec, path: Path) -> bool:
    if not path.exists():
        return False
    stored = json.loads(path.read_text())
    stored_spec = stored.get("spec") or {}
    # a spec field added after a result was written matches it while the field holds its default (None)
    current = {k: v for k, v in spec.to_dict().items() if k in stored_spec or v is not None}
    if stored_spec != current:
        raise ValueError(f"{path} holds a result of another run spec (the budget or the study changed); delete it "
                         f"or use another --out")
    return spec.publish_dir is None or (Path(spec.publish_dir) / "config.json").exists()


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``data`` as JSON to ``path`` through a temporary file and ``os.replace`` (never half-written)."""

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def execute(study: Study, out: str | Path, runner: Runner | None = None,
            log: Callable[[str], None] = print) -> dict[str, list[dict[str, Any]]]:
    """Run every missing run of ``study`` with ``runner`` (default :func:`train_and_evaluate`); return all results.

    Returns ``{variant: [result dict per seed]}``; each result is ``{"variant", "seed", "metrics": {name: cm},
    "seconds", "spec"}`` as stored in ``<out>/<variant>/seed<k>.json``; ``metrics`` holds :data:`METRICS` and, for a
    run with ``image_probe``, the probes' ``"<probe>/<metric>"``.
    """
    runner = runner or train_and_evaluate
    results: dict[str, list[dict[str, Any]]] = {}
    specs = run_specs(study, out)
    encoder = study.budget.encoder_from
    if encoder is not None and not Path(encoder).is_file():
        raise FileNotFoundError(f"the study's encoder {encoder!r} does not exist: train it first with "
                                f"`epfv2 fit --config synthetic_heatmap` (about 5 minutes on 2 cores)")
    done = [_is_done(s, result_path(out, s.variant, s.seed)) for s in specs]  # stale results fail before any run
    for i, (spec, finished) in enumerate(zip(specs, done), 1):
        path = result_path(out, spec.variant, spec.seed)
        if finished:
            log(f"[{i}/{len(specs)}] {spec.variant} seed {spec.seed}: done, skipped ({path})")
        else:
            log(f"[{i}/{len(specs)}] {spec.variant} seed {spec.seed}: {spec.steps} steps ...")
            start = time.perf_counter()
            metrics = runner(spec)
            probed = {f"{p}/{m}" for p in IMAGE_PROBES for m in METRICS} if spec.image_probe else set()
            wanted = set(METRICS) | probed
            missing = sorted(wanted - set(metrics))
            if missing:
                raise ValueError(f"runner returned no {missing} for {spec.variant} seed {spec.seed}")
            record = {"variant": spec.variant, "seed": spec.seed,
                      "metrics": {k: float(metrics[k]) for k in sorted(wanted)},
                      "seconds": round(time.perf_counter() - start, 1), "spec": spec.to_dict()}
            write_json_atomic(path, record)
            log(f"    overall {record['metrics']['overall']:.2f} cm in {record['seconds']:.0f} s -> {path}")
        results.setdefault(spec.variant, []).append(json.loads(path.read_text()))
    return results


# ------------------------------------------------------------------------------------------------ the runner
def lightning_device(device: Any) -> tuple[str, int | list[int]]:
    """Lightning's ``(accelerator, devices)`` for a ``torch.device`` (or its name): ``("cpu", 1)`` or ``("gpu",
    [index])``."""
    import torch

    device = torch.device(device)
    if device.type == "cpu":
        return "cpu", 1
    if device.type == "cuda":
        return "gpu", [device.index or 0]
    raise ValueError(f"the ablation runs train on the CPU or a CUDA GPU, not on {device}")


def train_and_evaluate(spec: RunSpec, device: Any = "cpu", progress: bool = True) -> dict[str, float]:
    """Train ``spec`` with a Lightning ``Trainer`` on the synthetic rig and evaluate on its test split (cm).

    Publishes the trained model to ``spec.publish_dir`` when set (written to a temporary folder, then renamed).
    ``device`` (a ``torch.device`` or its name, ``cpu``, ``cuda`` or ``cuda:N``) is where it trains and tests; it is not
    part of the run spec. ``progress``: Lightning's step progress bar.
    """
    import lightning as L

    from epfv2_zoo.data.synthetic import SyntheticConfig
    from epfv2_zoo.train.als import EPFv2ALS
    from epfv2_zoo.train.config import LossScheduleConfig, OptimConfig
    from epfv2_zoo.train.supervised import EPFv2Supervised

    shared, shared_als = _shared_datamodules()
    L.seed_everything(spec.seed, verbose=False)
    data = SyntheticConfig(image_size=tuple(spec.image_size), clip_len=spec.clip_len,
                           stride=min(spec.stride, spec.clip_len), sequence_length=spec.sequence_length,
                           train_sequences=spec.train_sequences, val_sequences=1, test_sequences=spec.test_sequences,
                           unlabeled_sequences=spec.als.unlabeled_sequences if spec.als else 0, seed=spec.data_seed)
    if spec.variant == MEAN_POSE:
        return _mean_pose_metrics(shared(config=data, batch_size=spec.batch_size), spec.eval_clip_len)
    kwargs = dict(arch=spec.arch, overrides=dict(spec.overrides), metric_units="cm", recipe=f"ablation:{spec.variant}",
                  encoder_from=spec.encoder_from, freeze_backbone=bool(spec.freeze_backbone),
                  frozen_bn_stats="updated",  # a frozen encoder's BatchNorm statistics follow the data, as the
                  # study's published runs trained (docs/results/ablations.md)
                  optim=OptimConfig(lr=spec.lr, warmup_steps=spec.warmup_steps),
                  schedule=LossScheduleConfig(**spec.schedule) if spec.schedule else None)
    if spec.als is not None:
        if spec.teacher_dir is None:
            raise ValueError(f"ALS run {spec.variant} has no teacher_dir")
        module = EPFv2ALS(teacher=spec.teacher_dir, lambda_1=spec.als.lambda_1, lambda_2=spec.als.lambda_2,
                          augment_seed=spec.seed, **kwargs)
        dm = shared_als(unlabeled_sequences=spec.als.unlabeled_sequences, config=data, batch_size=spec.batch_size)
    else:
        module = EPFv2Supervised(**kwargs)
        dm = shared(config=data, batch_size=spec.batch_size)
    # each run shows Lightning's step progress bar (runs take minutes); the study logs one line per run around it
    accelerator, devices = lightning_device(device)
    trainer_kwargs = dict(accelerator=accelerator, devices=devices, logger=False, enable_checkpointing=False,
                          enable_progress_bar=progress, enable_model_summary=False, num_sanity_val_steps=0)
    trainer = L.Trainer(max_steps=spec.steps, max_epochs=-1, limit_val_batches=0, gradient_clip_val=1.0,
                        deterministic=True if accelerator == "cpu" else "warn", **trainer_kwargs)
    trainer.fit(module, datamodule=dm)
    test_data = dataclasses.replace(data, clip_len=spec.eval_clip_len, stride=spec.eval_clip_len,
                                    unlabeled_sequences=0)
    test_dm = shared(config=test_data, batch_size=spec.eval_batch_size)
    L.Trainer(**trainer_kwargs).test(module, datamodule=test_dm, verbose=False)
    metrics = {k: float(module.last_metrics[v]) for k, v in METRICS.items()}
    if spec.image_probe:
        from epfv2_zoo.evaluation.baselines import image_probe_metrics

        probes = image_probe_metrics(module.model, test_dm.dataset("test"), batch_size=spec.eval_batch_size,
                                     units="cm", modes=IMAGE_PROBES)
        metrics |= {f"{p}/{k}": float(probes[p][v.removeprefix("test/")]) for p in IMAGE_PROBES
                    for k, v in METRICS.items()}
    if spec.publish_dir is not None:
        _publish(module.model, dm.default_rig, Path(spec.publish_dir), spec, metrics)
    return metrics


def _mean_pose_metrics(dm, eval_clip_len: int) -> dict[str, float]:
    """The mean-training-pose baseline (:mod:`epfv2_zoo.evaluation.baselines`) on the study's test clips, in cm."""
    from epfv2_zoo.body import EGOBODY3M_SKELETON
    from epfv2_zoo.evaluation.baselines import mean_pose_metrics

    test_cfg = dataclasses.replace(dm.config, clip_len=eval_clip_len, stride=eval_clip_len, unlabeled_sequences=0)
    test = type(dm)(config=test_cfg, batch_size=1).dataset("test")
    values = mean_pose_metrics(dm.dataset("train"), test, EGOBODY3M_SKELETON, units="cm")
    return {k: values[v.removeprefix("test/")] for k, v in METRICS.items()}


#: Synthetic datasets shared by every run of the process: ``(config of that split only, split) -> dataset``.
_DATASETS: dict[tuple[Any, str], Any] = {}


@functools.cache
def _shared_datamodules() -> tuple[type, type]:
    """``SyntheticDataModule`` / ``SyntheticALSDataModule`` whose datasets (and their rendered-sequence caches) are
    shared across runs: a split's sequences depend only on the seed, the split and its own count, so the 13 runs of a
    study render each sequence once instead of once per run (rendering costs about as much as training here)."""
    from epfv2_zoo.data.synthetic import SyntheticEgoDataset
    from epfv2_zoo.data.synthetic.dataset import SPLITS
    from epfv2_zoo.train.data import SyntheticALSDataModule, SyntheticDataModule

    class _Shared:
        def dataset(self, stage: str) -> SyntheticEgoDataset:
            split = self.splits[stage]
            cfg = dataclasses.replace(self.config, **{f"{s}_sequences": 0 for s in SPLITS if s != split})
            if (cfg, split) not in _DATASETS:
                _DATASETS[(cfg, split)] = SyntheticEgoDataset(cfg, split)
            return _DATASETS[(cfg, split)]

    return (type("SharedSyntheticDataModule", (_Shared, SyntheticDataModule), {}),
            type("SharedSyntheticALSDataModule", (_Shared, SyntheticALSDataModule), {}))


def _publish(model, rig, folder: Path, spec: RunSpec, metrics: dict[str, float]) -> None:
    from epfv2_zoo.hub import publish_model
    from epfv2_zoo.hub.repo_config import MetricsInfo
    from epfv2_zoo.metrics.report import report_ids

    tmp = folder.with_name(folder.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    values = report_ids({METRICS[k].removeprefix("test/"): v for k, v in metrics.items()})
    publish_model(model.eval(), rig, tmp, f"ablation-{spec.variant}-seed{spec.seed}",
                  MetricsInfo(values=values, dataset="synthetic rig, test split", command="epfv2 bench ablations",
                              split="test"),
                  training_data=f"synthetic rig, {spec.train_sequences} labeled train sequences (seed "
                                f"{spec.data_seed})", recipe=f"ablation:{spec.variant}")
    shutil.rmtree(folder, ignore_errors=True)
    os.replace(tmp, folder)

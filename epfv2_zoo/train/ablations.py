"""The paper's ablation study (Table 2, the sequence-length and backbone tables, the ALS data-scaling curve) on the
built-in synthetic rig: study definition, resumable executor, Lightning runner, report.

Study definition. Every variant is a set of recipe overrides of ONE model (the budget's ``arch``, ``a__b`` keys of
:func:`epfv2_zoo.models.registry.get_config`), plus, where the paper changes the data or the objective, a training
clip length or an ALS setting; nothing forks code. Rows and what they switch:

* ``mean_pose``: no model, no training: the mean training pose predicted for every frame (the floor every trained
  row must be read against; :mod:`epfv2_zoo.train.baseline`);
* ``full``: param head, causal temporal attention, projection condition, headset query, uncertainty head (EPFv2 w/o
  ALS, row 6 of Table 2; also the long-sequence row and the base-backbone row);
* ``kpt_head`` (``heads__refine=kpt``), ``no_temporal`` (``decoder__temporal=False``), ``no_projection_condition``
  (``decoder__projection_condition=False``), ``learned_query`` (``query__kind=learned``, "w/o auxiliary
  information"), ``no_uncertainty`` (``heads__uncertainty=False``);
* ``als_no_lunc`` / ``als_lunc``: :class:`~epfv2_zoo.train.als.EPFv2ALS` with ``lambda_2 = 0`` / ``0.1`` and
  ``Budget.unlabeled_sequences`` unlabeled sequences; the teacher (``Budget.teacher_backbone``, ``teacher_steps``) is
  trained first on the labeled split, published to ``<out>/teacher/seed<k>/`` and reused by every ALS run of seed k;
* ``seq_len_2``: ``decoder__window=2`` trained on 2-frame clips, with the batch scaled so every run sees the same
  number of frames per step (``Budget.clip_len * batch_size``);
* ``backbone_<name>``: ``backbone__name=Budget.other_backbone``;
* ``als_pool_<n>``: the ALS curve (MPJPE against the unlabeled pool size); pool 0 is ``full`` and pool
  ``Budget.unlabeled_sequences`` is ``als_lunc`` (the same runs are never trained twice).

Budget. Each run has the same fixed budget (optimiser steps, image size, clips, sequences) from :class:`Budget`;
:data:`QUICK_BUDGET` (one seed, a smoke check) and :data:`DEFAULT_BUDGET` (3 seeds, 80 minutes here). No
validation or checkpoint selection: the weights after the last step are evaluated once on the synthetic ``test`` split
(the same clips for every run: ``Budget.clip_len`` frames, non-overlapping), in the headset frame, in centimetres:
overall MPJPE, wrists and legs MPJPE (``epfv2_zoo.metrics.EGOBODY3M_PART_GROUPS``) and MPJVE (cm per frame). Model
seeds vary weights, data order and augmentation; the synthetic data (``Budget.data_seed``) is the same for every seed.

Direction rule (:func:`direction`). For a row with reference row r (``full`` unless stated), on overall MPJPE:
``d = mean(row) - mean(r)``; the noise threshold is ``max(k * SE, floor * mean(r))`` with
``SE = sqrt(s_row^2 / n_row + s_r^2 / n_r)`` (sample std over seeds, ddof = 1; a row with one seed contributes 0),
``k = 2`` (about a 95% two-sample band) and ``floor = 1%``. ``|d| <= threshold``: "within noise"; else "better"
(lower error) or "worse". With fewer than 2 seeds on either side the noise is not estimated (only the floor applies)
and the verdict is starred. "Holds" compares it with the paper's direction for that row.

Files under ``--out`` (default ``runs/ablations``): ``<variant>/seed<k>.json`` per run (written atomically; a rerun
skips every run whose JSON exists with the same run spec and fails loudly on a stale one), ``teacher/seed<k>/`` (the
published teacher), ``results.md``, ``results.json`` and ``als_curve.png``.

Entry points: ``epfv2 bench ablations [--quick] [--out DIR]`` and ``python benchmarks/ablations.py``. Lightning and the
training code are imported only by :func:`train_and_evaluate`, so ``epfv2 bench --help`` stays light.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from epfv2_zoo.atomic import atomic_write_text

HELP = "Ablation study on the synthetic rig (Table 2, sequence length, backbones, ALS curve) beside the paper."

Direction = Literal["better", "worse", "within noise"]
Group = Literal["table2", "seq_len", "backbone", "als_curve", "diagnostic"]

#: Metric keys of a run result (cm; MPJVE cm per frame) and the test-metric names they come from.
METRICS: dict[str, str] = {"overall": "test/mpjpe", "wrists": "test/mpjpe/wrists", "legs": "test/mpjpe/legs",
                           "mpjve": "test/mpjve"}
TEACHER = "teacher"
#: The no-image reference row: the mean training pose (headset frame) predicted for every frame; no training.
MEAN_POSE = "mean_pose"


# ------------------------------------------------------------------------------------------------ the paper
@dataclass(frozen=True)
class PaperNumbers:
    """A row of the paper (EgoBody3M, ResNet-18 unless stated), cm; None where the paper gives no number."""

    overall: float
    wrists: float | None = None
    legs: float | None = None
    mpjve: float | None = None


#: Table 2 (rows 1-8; MPJVE of the EPFv2 rows from Table 1), the sequence-length and the backbone tables.
PAPER: dict[str, PaperNumbers] = {
    "kpt_head": PaperNumbers(4.35, 6.02, 7.17),
    "no_temporal": PaperNumbers(4.35, 6.04, 7.21),
    "no_projection_condition": PaperNumbers(4.30, 5.96, 7.15),
    "learned_query": PaperNumbers(4.39, 5.98, 7.34),
    "no_uncertainty": PaperNumbers(4.25, 5.83, 7.00),
    "full": PaperNumbers(4.17, 5.74, 6.91, 0.42),
    "als_no_lunc": PaperNumbers(4.08, 5.07, 6.74),
    "als_lunc": PaperNumbers(4.02, 4.99, 6.66, 0.42),
    "seq_len_2": PaperNumbers(4.30),
    "backbone_resnet50": PaperNumbers(4.03),
    "backbone_vit_base_patch16_dinov3": PaperNumbers(3.96),
}


# ------------------------------------------------------------------------------------------------ budget
@dataclass(frozen=True)
class Budget:
    """The fixed budget of every run of a study (and the study's shared settings).

    Attributes:
        arch: the ONE registered model every variant overrides.
        steps: optimiser steps per run (ALS steps see a labeled and an unlabeled batch each).
        teacher_steps, teacher_backbone: the ALS teacher (``backbone__name`` override of ``arch``).
        other_backbone: the backbone of the backbone row (``backbone__name``).
        image_size: ``(H, W)`` of every view (multiples of 32 for the CNN backbones).
        clip_len: training and evaluation clip length, and the full model's ``decoder__window``.
        short_clip_len: the short sequence-length row.
        stride: frames between training clip starts.
        sequence_length, train_sequences, test_sequences: synthetic sequences (frames, count per split).
        unlabeled_sequences: ALS pool of the Table 2 ALS rows; ``als_pool_sizes``: the ALS curve's x axis.
        batch_size, eval_batch_size: clips per step (labeled; ALS adds as many unlabeled) and per test batch.
        lr, warmup_steps: AdamW learning rate and linear warm-up (then cosine).
        seeds: model seeds; data_seed: the synthetic data's seed (shared by every run).
        extra_overrides: overrides applied to every variant (e.g. ``num_views`` for ``epfv2-tiny``).
    """

    arch: str = "epfv2-r18"
    steps: int = 200
    teacher_steps: int = 400
    teacher_backbone: str = "resnet50"
    other_backbone: str = "resnet50"
    image_size: tuple[int, int] = (64, 96)
    clip_len: int = 16
    short_clip_len: int = 2
    stride: int = 8
    sequence_length: int = 64
    train_sequences: int = 12
    test_sequences: int = 4
    unlabeled_sequences: int = 12
    als_pool_sizes: tuple[int, ...] = (0, 3, 6, 12)
    batch_size: int = 2
    eval_batch_size: int = 4
    lr: float = 1e-3
    warmup_steps: int = 20
    seeds: tuple[int, ...] = (0, 1, 2)
    data_seed: int = 0
    extra_overrides: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        for name in ("steps", "teacher_steps", "clip_len", "short_clip_len", "stride", "sequence_length",
                     "train_sequences", "test_sequences", "batch_size", "eval_batch_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"Budget.{name} must be >= 1, got {getattr(self, name)!r}")
        if not self.seeds:
            raise ValueError("Budget.seeds is empty")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"Budget.seeds has duplicates: {self.seeds}")
        if self.short_clip_len >= self.clip_len:
            raise ValueError(f"short_clip_len ({self.short_clip_len}) must be < clip_len ({self.clip_len})")
        if self.clip_len > self.sequence_length:
            raise ValueError(f"clip_len ({self.clip_len}) exceeds sequence_length ({self.sequence_length})")
        if any(n < 0 for n in self.als_pool_sizes) or self.unlabeled_sequences < 1:
            raise ValueError("ALS pool sizes must be >= 0 and unlabeled_sequences >= 1")

    def base_overrides(self) -> dict[str, Any]:
        """Overrides every variant starts from: input size and the full model's window."""
        h, w = self.image_size
        return {"image_size": [h, w], "backbone__image_size": [h, w], "decoder__window": self.clip_len,
                **dict(self.extra_overrides)}


#: The CPU study (3 seeds). ``epfv2-tiny``'s decoder and heads (C = 32, 1 + 1 layers) with timm's ``test_resnet``
#: (stride 16) on the rig's 4 views at 64x96, 8-frame clips, 400 steps at batch 2, 32 labeled / 64 unlabeled / 6 test
#: sequences of 32 frames. Why not ResNet-18: from random init (no ImageNet weights offline) a ResNet-18 EPFv2 stayed
#: at the mean-pose baseline (~20 cm) for 300 steps at 64x96, with 4 or 48 training sequences, while this model
#: reaches ~13 cm in 750 steps (benchmarks/learning_curve.py; figures in the README); a study of models that have
#: not left the mean pose measures nothing. The teacher is the same model trained twice as long on the labeled split;
#: the larger backbone of the backbone row is ResNet-18 (its first three stages, stride 16).
DEFAULT_BUDGET = Budget(arch="epfv2-tiny", steps=400, teacher_steps=800, teacher_backbone="test_resnet",
                        other_backbone="resnet18", image_size=(64, 96), clip_len=8, short_clip_len=2, stride=8,
                        sequence_length=32, train_sequences=32, test_sequences=6, unlabeled_sequences=64,
                        als_pool_sizes=(0, 16, 64), batch_size=2, eval_batch_size=8, lr=2e-3, warmup_steps=20,
                        seeds=(0, 1, 2), extra_overrides=(("num_views", 4),))
#: The smoke study: the same model as the default, one seed, 300 steps (teacher 600), 16 labeled / 16 unlabeled / 4
#: test sequences, pools 0 / 8 / 16. With one seed it estimates no noise; it checks the whole pipeline end to end.
#: (At 120 steps every row was still at the mean pose: 5 min 55 s on 2 idle cores.)
QUICK_BUDGET = dataclasses.replace(DEFAULT_BUDGET, steps=300, teacher_steps=600, train_sequences=16,
                                   test_sequences=4, unlabeled_sequences=16, als_pool_sizes=(0, 8, 16), seeds=(0,))


# ------------------------------------------------------------------------------------------------ variants
@dataclass(frozen=True)
class ALSSetting:
    """An ALS run: uncertainty-distillation weight and unlabeled pool size (sequences); lambda_1 is the paper's."""

    lambda_2: float
    unlabeled_sequences: int
    lambda_1: float = 0.5


@dataclass(frozen=True)
class Variant:
    """One row: overrides of the budget's model, optional clip length and ALS setting, and how the paper reads it.

    ``reference`` is the row it is compared with; ``paper_direction`` is the paper's verdict against that row.
    """

    name: str
    label: str
    group: Group
    overrides: tuple[tuple[str, Any], ...] = ()
    clip_len: int | None = None
    als: ALSSetting | None = None
    reference: str | None = "full"
    #: Eq. 12 schedule overrides (``LossScheduleConfig`` fields), for the diagnostic rows.
    schedule: tuple[tuple[str, float], ...] = ()
    paper_direction: Literal["better", "worse"] | None = None

    def model_overrides(self, budget: Budget) -> dict[str, Any]:
        return {**budget.base_overrides(), **dict(self.overrides)}


@dataclass(frozen=True)
class Study:
    """The variants of a study under one budget; ``als_curve`` maps pool size -> the variant measuring it."""

    budget: Budget
    variants: tuple[Variant, ...]
    als_curve: tuple[tuple[int, str], ...] = ()

    def variant(self, name: str) -> Variant:
        for v in self.variants:
            if v.name == name:
                return v
        raise ValueError(f"unknown variant {name!r}; known: {[v.name for v in self.variants]}")

    def select(self, names: Sequence[str]) -> "Study":
        """The study restricted to ``names`` (unknown names raise); the ALS curve keeps the selected points."""
        chosen = [self.variant(n) for n in names]
        keep = {v.name for v in chosen}
        return Study(self.budget, tuple(chosen), tuple((n, v) for n, v in self.als_curve if v in keep))


def paper_study(budget: Budget = DEFAULT_BUDGET) -> Study:
    """The study of the module docstring under ``budget``."""
    b = budget
    rows = [
        Variant(MEAN_POSE, "mean training pose (no image, no training)", "table2", reference=None),
        Variant("full", "EPFv2 w/o ALS (full model)", "table2", reference=None),
        Variant("kpt_head", "use kpt head", "table2", (("heads__refine", "kpt"),), paper_direction="worse"),
        Variant("no_temporal", "w/o temporal attention", "table2", (("decoder__temporal", False),),
                paper_direction="worse"),
        Variant("no_projection_condition", "w/o projection condition", "table2",
                (("decoder__projection_condition", False),), paper_direction="worse"),
        Variant("learned_query", "w/o auxiliary information (learned query)", "table2", (("query__kind", "learned"),),
                paper_direction="worse"),
        Variant("no_uncertainty", "w/o uncertainty", "table2", (("heads__uncertainty", False),),
                paper_direction="worse"),
        Variant("als_no_lunc", "+ ALS (w/o L_uncertainty)", "table2",
                als=ALSSetting(0.0, b.unlabeled_sequences), paper_direction="better"),
        Variant("als_lunc", "+ ALS + L_uncertainty", "table2", als=ALSSetting(0.1, b.unlabeled_sequences),
                paper_direction="better"),
        Variant(f"seq_len_{b.short_clip_len}", f"sequence length {b.short_clip_len}", "seq_len",
                (("decoder__window", b.short_clip_len),), clip_len=b.short_clip_len, paper_direction="worse"),
        Variant(f"backbone_{b.other_backbone}", f"backbone {b.other_backbone}", "backbone",
                (("backbone__name", b.other_backbone),), paper_direction=_backbone_direction(b)),
        # Not a paper row: is "w/o uncertainty" better only because Eq. 12 hands the refined pose from the MSE to the
        # NLL within the run? The full model with w_d held at 1 keeps the MSE all the way (the NLL weight is 1 - w_d).
        Variant("full_mse_only", "full model, w_d held at 1 (no NLL term)", "diagnostic",
                schedule=(("w_d_start", 1.0), ("w_d_end", 1.0))),
    ]
    curve: list[tuple[int, str]] = []
    for n in b.als_pool_sizes:
        if n == 0:
            name = "full"
        elif n == b.unlabeled_sequences:
            name = "als_lunc"
        else:
            name = f"als_pool_{n}"
            rows.append(Variant(name, f"+ ALS + L_uncertainty, {n} unlabeled sequences", "als_curve",
                                als=ALSSetting(0.1, n), paper_direction="better"))
        curve.append((n, name))
    return Study(b, tuple(rows), tuple(curve))


#: Backbones ordered by the paper's finding "stronger backbones yield better pose" (ImageNet capacity).
_BACKBONE_CAPACITY = ("test_resnet", "mobilenetv4_conv_small", "resnet18", "resnet50", "vit_small_patch16_dinov3",
                      "vit_base_patch16_dinov3", "vit_large_patch16_dinov3")


def _backbone_direction(b: Budget) -> Literal["better", "worse"] | None:
    from epfv2_zoo.models.registry import get_config

    base = get_config(b.arch, **b.base_overrides()).backbone.name
    if base not in _BACKBONE_CAPACITY or b.other_backbone not in _BACKBONE_CAPACITY:
        return None
    return "better" if _BACKBONE_CAPACITY.index(b.other_backbone) > _BACKBONE_CAPACITY.index(base) else "worse"


# ------------------------------------------------------------------------------------------------ run specs
@dataclass(frozen=True)
class RunSpec:
    """Everything one training + evaluation run needs (JSON-serialisable; stored in its result file).

    ``publish_dir``: publish the trained model there (the teacher); ``teacher_dir``: ALS teacher folder.
    """

    variant: str
    seed: int
    arch: str
    overrides: dict[str, Any]
    steps: int
    clip_len: int
    batch_size: int
    eval_clip_len: int
    eval_batch_size: int
    image_size: tuple[int, int]
    stride: int
    sequence_length: int
    train_sequences: int
    test_sequences: int
    data_seed: int
    lr: float
    warmup_steps: int
    als: ALSSetting | None = None
    teacher_dir: str | None = None
    publish_dir: str | None = None
    schedule: dict[str, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(dataclasses.asdict(self)))


def run_specs(study: Study, out: str | Path) -> list[RunSpec]:
    """Runs in execution order: per seed, the teacher (if any ALS row is selected) first, then the variants."""
    b, out = study.budget, Path(out)
    needs_teacher = any(v.als is not None for v in study.variants)
    specs: list[RunSpec] = []
    for seed in b.seeds:
        teacher_dir = str(out / TEACHER / f"seed{seed}")
        common = dict(seed=seed, arch=b.arch, eval_clip_len=b.clip_len, eval_batch_size=b.eval_batch_size,
                      image_size=tuple(b.image_size), stride=b.stride, sequence_length=b.sequence_length,
                      train_sequences=b.train_sequences, test_sequences=b.test_sequences, data_seed=b.data_seed,
                      lr=b.lr, warmup_steps=b.warmup_steps)
        if needs_teacher:
            overrides = {**b.base_overrides(), "backbone__name": b.teacher_backbone}
            specs.append(RunSpec(variant=TEACHER, overrides=overrides, steps=b.teacher_steps, clip_len=b.clip_len,
                                 batch_size=b.batch_size, publish_dir=teacher_dir, **common))
        for v in study.variants:
            clip = v.clip_len or b.clip_len
            batch = max(1, b.batch_size * b.clip_len // clip)  # equal frames per step
            steps = 0 if v.name == MEAN_POSE else b.steps
            specs.append(RunSpec(variant=v.name, overrides=v.model_overrides(b), steps=steps, clip_len=clip,
                                 batch_size=batch, als=v.als, teacher_dir=teacher_dir if v.als else None,
                                 schedule=dict(v.schedule) or None, **common))
    return specs


def result_path(out: str | Path, variant: str, seed: int) -> Path:
    return Path(out) / variant / f"seed{seed}.json"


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
    "seconds", "spec"}`` as stored in ``<out>/<variant>/seed<k>.json``.
    """
    runner = runner or train_and_evaluate
    results: dict[str, list[dict[str, Any]]] = {}
    specs = run_specs(study, out)
    done = [_is_done(s, result_path(out, s.variant, s.seed)) for s in specs]  # stale results fail before any run
    for i, (spec, finished) in enumerate(zip(specs, done), 1):
        path = result_path(out, spec.variant, spec.seed)
        if finished:
            log(f"[{i}/{len(specs)}] {spec.variant} seed {spec.seed}: done, skipped ({path})")
        else:
            log(f"[{i}/{len(specs)}] {spec.variant} seed {spec.seed}: {spec.steps} steps ...")
            start = time.perf_counter()
            metrics = runner(spec)
            missing = sorted(set(METRICS) - set(metrics))
            if missing:
                raise ValueError(f"runner returned no {missing} for {spec.variant} seed {spec.seed}")
            record = {"variant": spec.variant, "seed": spec.seed, "metrics": {k: float(metrics[k]) for k in METRICS},
                      "seconds": round(time.perf_counter() - start, 1), "spec": spec.to_dict()}
            write_json_atomic(path, record)
            log(f"    overall {record['metrics']['overall']:.2f} cm in {record['seconds']:.0f} s -> {path}")
        results.setdefault(spec.variant, []).append(json.loads(path.read_text()))
    return results


# ------------------------------------------------------------------------------------------------ the runner
def train_and_evaluate(spec: RunSpec, accelerator: str = "cpu") -> dict[str, float]:
    """Train ``spec`` with a Lightning ``Trainer`` on the synthetic rig and evaluate on its test split (cm).

    Publishes the trained model to ``spec.publish_dir`` when set (written to a temporary folder, then renamed).
    ``accelerator`` is Lightning's (``cpu``, ``gpu``, ``auto``); it is not part of the run spec.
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
    trainer_kwargs = dict(accelerator=accelerator, devices=1, logger=False, enable_checkpointing=False,
                          enable_progress_bar=True, enable_model_summary=False, num_sanity_val_steps=0)
    trainer = L.Trainer(max_steps=spec.steps, max_epochs=-1, limit_val_batches=0, gradient_clip_val=1.0,
                        deterministic=True if accelerator == "cpu" else "warn", **trainer_kwargs)
    trainer.fit(module, datamodule=dm)
    test_data = dataclasses.replace(data, clip_len=spec.eval_clip_len, stride=spec.eval_clip_len,
                                    unlabeled_sequences=0)
    test_dm = shared(config=test_data, batch_size=spec.eval_batch_size)
    L.Trainer(**trainer_kwargs).test(module, datamodule=test_dm, verbose=False)
    metrics = {k: float(module.last_metrics[v]) for k, v in METRICS.items()}
    if spec.publish_dir is not None:
        _publish(module.model, dm.default_rig, Path(spec.publish_dir), spec, metrics)
    return metrics


def _mean_pose_metrics(dm, eval_clip_len: int) -> dict[str, float]:
    """The mean-training-pose baseline (:mod:`epfv2_zoo.train.baseline`) on the study's test clips, in cm."""
    from epfv2_zoo.body import EGOBODY3M_SKELETON
    from epfv2_zoo.train.baseline import mean_pose_metrics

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


# ------------------------------------------------------------------------------------------------ statistics
@dataclass(frozen=True)
class Stats:
    """Mean and sample standard deviation (ddof = 1; None for one value) over seeds."""

    mean: float
    std: float | None
    n: int

    @classmethod
    def of(cls, values: Sequence[float]) -> "Stats":
        if not values:
            raise ValueError("Stats.of needs at least one value")
        n = len(values)
        mean = sum(values) / n
        std = math.sqrt(sum((x - mean) ** 2 for x in values) / (n - 1)) if n > 1 else None
        return cls(mean, std, n)

    def text(self) -> str:
        """``"mean ± std"`` to 2 decimals, or just the mean for one value."""
        return f"{self.mean:.2f}" if self.std is None else f"{self.mean:.2f} ± {self.std:.2f}"


@dataclass(frozen=True)
class Verdict:
    direction: Direction
    difference: float
    threshold: float
    noise_estimated: bool


def direction(row: Stats, reference: Stats, k: float = 2.0, floor: float = 0.01) -> Verdict:
    """The rule of the module docstring: is ``row`` (an error, lower is better) better than ``reference``?"""
    var = sum((s.std or 0.0) ** 2 / s.n for s in (row, reference))
    threshold = max(k * math.sqrt(var), floor * abs(reference.mean))
    d = row.mean - reference.mean
    verdict: Direction = "within noise" if abs(d) <= threshold else ("better" if d < 0 else "worse")
    return Verdict(verdict, d, threshold, row.n > 1 and reference.n > 1)


def holds(paper: str | None, verdict: Verdict | None) -> str:
    """"yes" / "no" where the synthetic verdict agrees / disagrees with the paper; "inconclusive" within noise."""
    if paper is None or verdict is None:
        return "-"
    if verdict.direction == "within noise":
        return "inconclusive"
    return "yes" if verdict.direction == paper else "no"


# ------------------------------------------------------------------------------------------------ report
def summarise(study: Study, results: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """results.json: per variant the metric stats, paper numbers and verdict; the ALS curve; budget; rule."""
    stats = {name: {m: Stats.of([r["metrics"][m] for r in runs]) for m in METRICS}
             for name, runs in results.items() if runs and name != TEACHER}
    rows = {}
    for v in study.variants:
        s = stats.get(v.name)
        ref = stats.get(v.reference) if v.reference else None
        verdict = direction(s["overall"], ref["overall"]) if s and ref else None
        paper = PAPER.get(v.name)
        by_seed = {r["seed"]: r["metrics"]["overall"] for r in results.get(v.name, [])}
        ref_by_seed = {r["seed"]: r["metrics"]["overall"] for r in results.get(v.reference or "", [])}
        paired = sorted(set(by_seed) & set(ref_by_seed))
        rows[v.name] = {
            "label": v.label, "group": v.group, "reference": v.reference,
            # paired by seed (same data order and augmentation): in how many seeds the row beat its reference
            "seeds_better": [sum(by_seed[k] < ref_by_seed[k] for k in paired), len(paired)] if paired else None,
            "seeds": sorted(r["seed"] for r in results.get(v.name, [])),
            "metrics": {m: dataclasses.asdict(x) for m, x in s.items()} if s else None,
            "paper": dataclasses.asdict(paper) if paper else None, "paper_direction": v.paper_direction,
            "verdict": dataclasses.asdict(verdict) if verdict else None, "holds": holds(v.paper_direction, verdict)}
    curve = [{"unlabeled_sequences": n, "variant": name,
              **({"overall": dataclasses.asdict(stats[name]["overall"])} if name in stats else {})}
             for n, name in study.als_curve]
    teacher = results.get(TEACHER)
    return {"budget": dataclasses.asdict(study.budget), "variants": rows, "als_curve": curve,
            "teacher": {m: dataclasses.asdict(Stats.of([r["metrics"][m] for r in teacher])) for m in METRICS}
            if teacher else None,
            "rule": "overall MPJPE vs the reference row: within noise if |d| <= max(2 SE, 1% of the reference), "
                    "SE = sqrt(s_row^2/n_row + s_ref^2/n_ref), sample std over seeds"}


def _cell(m: dict[str, Any] | None) -> str:
    if m is None:
        return "not run"
    return Stats(**m).text()


def _paper_cell(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def render_markdown(summary: dict[str, Any]) -> str:
    """results.md: the paper's tables with the synthetic numbers, the paper's, and the direction verdicts."""
    b = summary["budget"]
    seeds = len(b["seeds"])
    lines = ["# EPFv2 ablations on the synthetic rig", "",
             f"Model `{b['arch']}`, {b['steps']} steps per run, batch {b['batch_size']} x {b['clip_len']} frames, "
             f"{b['image_size'][0]}x{b['image_size'][1]} px, {b['train_sequences']} train / {b['test_sequences']} "
             f"test sequences, {seeds} seed(s). Metrics: synthetic test split, headset frame, cm (MPJVE cm/frame), "
             "mean ± std over seeds. Paper: EgoBody3M (Table 2, sequence-length and backbone tables; MPJVE from "
             "Table 1).", ""]
    header = ["Variant", "Overall", "Wrists", "Legs", "MPJVE", "Paper (O / W / L / V)", "vs", "Paper",
              "Synthetic", "Holds", "Seeds better"]
    groups = (("table2", "Table 2: components and ALS"), ("seq_len", "Sequence length"),
              ("backbone", "Backbone"), ("als_curve", "ALS curve points"),
              ("diagnostic", "Diagnostics (not in the paper)"))
    any_star = False
    for group, title in groups:
        rows = [(n, r) for n, r in summary["variants"].items() if r["group"] == group]
        full = summary["variants"].get("full")  # absent when --only left it out
        if group == "seq_len" and full:
            rows = [("full", {**full, "label": f"sequence length {b['clip_len']} (full)"})] + rows
        if group == "backbone" and full:
            rows = [("full", {**full, "label": "backbone of the full model"})] + rows
        if not rows or all(n == "full" for n, _ in rows):
            continue
        lines += [f"## {title}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for name, r in rows:
            m = r["metrics"] or {}
            p = r["paper"]
            paper = " / ".join(_paper_cell(p[k]) for k in ("overall", "wrists", "legs", "mpjve")) if p else "-"
            v = r["verdict"]
            synth = "-" if v is None else v["direction"] + ("" if v["noise_estimated"] else "*")
            any_star |= v is not None and not v["noise_estimated"]
            ref = r["reference"] or "-"
            cells = [r["label"], _cell(m.get("overall")), _cell(m.get("wrists")), _cell(m.get("legs")),
                     _cell(m.get("mpjve")), paper, ref, r["paper_direction"] or "-", synth,
                     r["holds"] if name != "full" else "-",
                     "-" if name == "full" or not r.get("seeds_better") else "{}/{}".format(*r["seeds_better"])]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    if summary["als_curve"]:
        lines += ["## ALS curve (overall MPJPE against the unlabeled pool)", "", "| Unlabeled sequences | Variant | "
                  "Overall |", "|---|---|---|"]
        for point in summary["als_curve"]:
            lines.append(f"| {point['unlabeled_sequences']} | {point['variant']} | {_cell(point.get('overall'))} |")
        lines += ["", "![ALS curve](als_curve.png)", ""]
    if summary.get("teacher"):
        t = summary["teacher"]
        lines += [f"ALS teacher (backbone `{b['teacher_backbone']}`, {b['teacher_steps']} steps): overall "
                  f"{_cell(t['overall'])} cm.", ""]
    lines += [f"Direction rule: {summary['rule']}; \"vs\" names the reference row, \"Paper\" the paper's direction "
              "against it, \"Holds\" whether the synthetic rig agrees (inconclusive within noise); \"Seeds better\" "
              "in how many seeds the row had a lower overall MPJPE than its reference run of the same seed (same data "
              "order)."]
    if any_star:
        lines.append("\\* fewer than 2 seeds: the seed noise is not estimated, only the 1% floor applies.")
    return "\n".join(lines) + "\n"


def plot_als_curve(summary: dict[str, Any], path: str | Path) -> bool:
    """Plot overall MPJPE (mean ± std) against the unlabeled pool size to ``path`` (PNG); False if no point ran."""
    from epfv2_zoo.viz.style import new_figure

    pts = [p for p in summary["als_curve"] if "overall" in p]
    if not pts:
        return False
    fig = new_figure(5.0, 3.5)
    ax = fig.add_subplot(1, 1, 1)
    x = [p["unlabeled_sequences"] for p in pts]
    y = [p["overall"]["mean"] for p in pts]
    err = [p["overall"]["std"] or 0.0 for p in pts]
    ax.errorbar(x, y, yerr=err, marker="o", capsize=3)
    ax.set_xlabel("unlabeled sequences (ALS pool)")
    ax.set_ylabel("overall MPJPE (cm)")
    ax.set_title("ALS on the synthetic rig")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(str(path), format="png")
    return True


def write_report(study: Study, results: dict[str, list[dict[str, Any]]], out: str | Path) -> dict[str, Any]:
    """Write results.json, results.md and als_curve.png to ``out``; return the summary."""

    out = Path(out)
    summary = summarise(study, results)
    write_json_atomic(out / "results.json", summary)
    atomic_write_text(out / "results.md", render_markdown(summary))
    plot_als_curve(summary, out / "als_curve.png")
    return summary


# ------------------------------------------------------------------------------------------------ command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="the ~20-minute budget (one seed, 30 steps)")
    parser.add_argument("--out", default="runs/ablations", help="results folder (default runs/ablations)")
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="model seeds (default: the budget's)")
    parser.add_argument("--steps", type=int, default=None, help="optimiser steps per run (default: the budget's)")
    parser.add_argument("--only", nargs="+", default=None, metavar="VARIANT", help="run only these variants")
    parser.add_argument("--report-only", action="store_true", help="only rebuild the report from finished runs")
    parser.add_argument("--accelerator", default="cpu", help="Lightning accelerator of every run (cpu, gpu, auto)")
    parser.add_argument("--threads", type=int, default=None,
                        help="torch CPU threads of this process (two 1-thread processes on different --seeds train "
                             "~1.4x faster in total than one 2-thread process on 2 cores)")
    parser.add_argument("--list", action="store_true",
                        help="list the variants, their overrides and the parameters per part of each, then exit")


def study_from_args(args: argparse.Namespace) -> Study:
    budget = QUICK_BUDGET if args.quick else DEFAULT_BUDGET
    if args.seeds:
        budget = dataclasses.replace(budget, seeds=tuple(args.seeds))
    if args.steps:
        budget = dataclasses.replace(budget, steps=args.steps)
    study = paper_study(budget)
    return study.select(args.only) if args.only else study


def run(args: argparse.Namespace) -> int:
    study = study_from_args(args)
    if getattr(args, "threads", None):
        import torch

        torch.set_num_threads(int(args.threads))
    if args.list:
        from epfv2_zoo.models.registry import create_model

        for v in study.variants:
            if v.name == MEAN_POSE:
                print(f"{v.name:26s} no model: the mean training pose for every frame")
                continue
            extra = f", clip_len={v.clip_len}" if v.clip_len else ""
            extra += f", ALS lambda_2={v.als.lambda_2} pool={v.als.unlabeled_sequences}" if v.als else ""
            extra += f", schedule {dict(v.schedule)}" if v.schedule else ""
            model = create_model(study.budget.arch, **v.model_overrides(study.budget))  # the switch, as built
            parts = " ".join(f"{k} {sum(p.numel() for p in m.parameters()):,}" for k, m in model.parts.items())
            print(f"{v.name:26s} {dict(v.overrides)}{extra}\n{'':26s} parameters: {parts}")
        return 0
    if args.report_only:
        results = {}
        for spec in run_specs(study, args.out):
            path = result_path(args.out, spec.variant, spec.seed)
            if path.exists():
                results.setdefault(spec.variant, []).append(json.loads(path.read_text()))
    else:
        results = execute(study, args.out, functools.partial(train_and_evaluate, accelerator=args.accelerator))
    write_report(study, results, args.out)
    print((Path(args.out) / "results.md").read_text())
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="benchmarks/ablations.py", description=HELP)
    add_arguments(parser)
    return run(parser.parse_args(argv))

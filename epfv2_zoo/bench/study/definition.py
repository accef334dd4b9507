"""The study's definition: what is trained and evaluated, under which budget; nothing here runs anything.

Every EPFv2 variant is a set of recipe overrides of ONE model (the budget's ``arch``, ``a__b`` keys of
:func:`epfv2_zoo.models.registry.get_config`), plus, where the paper changes the data or the objective, a training
clip length or an ALS setting; nothing forks code. The Table 1 baselines are other registered architectures of the
same size (``Variant.arch``), on the same encoder, data, objective and steps. Rows and what they switch:

* ``mean_pose``: no model, no training: the mean training pose predicted for every frame (the floor every trained
  row must be read against; :mod:`epfv2_zoo.evaluation.baselines`);
* ``full``: param head, causal temporal attention, projection condition, headset query, uncertainty head (EPFv2 w/o
  ALS, row 6 of Table 2; also the long-sequence row and the base-backbone row). It is also scored with blank and
  other clips' images (the image probe, :data:`IMAGE_PROBES`): the study's budget is only meaningful where the
  images count;
* ``egobody3m_lstm`` / ``epfv1`` (Table 1): ``egobody3m-lstm-<size>`` / ``epfv1-<size>`` where the budget's model
  is ``epfv2-<size>``;
* ``kpt_head`` (``heads__refine=kpt``), ``no_temporal`` (``decoder__temporal=False``), ``no_projection_condition``
  (``decoder__projection_condition=False``), ``learned_query`` (``query__kind=learned``, "w/o auxiliary
  information"), ``no_uncertainty`` (``heads__uncertainty=False``);
* ``als_no_lunc`` / ``als_lunc``: :class:`~epfv2_zoo.train.als.EPFv2ALS` with ``lambda_2 = 0`` / ``0.1`` and
  ``Budget.unlabeled_sequences`` unlabeled sequences; the teacher (``Budget.teacher_backbone``, ``teacher_steps``) is
  trained first on the labeled split, published to ``<out>/teacher/seed<k>/`` and reused by every ALS run of seed k;
* ``seq_len_2``: ``decoder__window=2`` trained on 2-frame clips, at the same number of clips per step as every row
  (so it sees fewer frames per step; at equal frames it saw 4x the clips, and that diversity, not the clip length,
  decided the comparison);
* ``backbone_<name>``: ``backbone__name=Budget.other_backbone`` (no row when it is None);
* ``als_pool_<n>``: the ALS curve (MPJPE against the unlabeled pool size); pool 0 is ``full`` and pool
  ``Budget.unlabeled_sequences`` is ``als_lunc`` (the same runs are never trained twice);
* ``full_mse_only`` (a diagnostic, not a paper row): the full model with Eq. 12's ``w_d`` held at 1.

Budget. Each run has the same fixed budget (optimiser steps, image size, clips, sequences, encoder) from
:class:`Budget`; :data:`QUICK_BUDGET` (one seed, a smoke check) and :data:`DEFAULT_BUDGET`. No validation or
checkpoint selection: the weights after the last step are evaluated once on the synthetic ``test`` split (the same
clips for every run: ``Budget.clip_len`` frames, non-overlapping), in the headset frame, in centimetres: overall
MPJPE, wrists, shoulders, legs and feet MPJPE (``epfv2_zoo.metrics.EGOBODY3M_PART_GROUPS``) and MPJVE (cm per frame)
(:data:`METRICS`). Model seeds vary weights, data order and augmentation; the synthetic data (``Budget.data_seed``)
and the encoder are the same for every seed.

A study is a list of :class:`RunSpec` (:func:`run_specs`), each JSON-serialisable and stored with its result under
:func:`result_path`, so the runner can tell a finished run from a stale one.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

Group = Literal["table1", "table2", "seq_len", "backbone", "als_curve", "diagnostic"]

#: Metric keys of a run result (cm; MPJVE cm per frame) and the test-metric names they come from (Table 1's columns).
METRICS: dict[str, str] = {"overall": "test/mpjpe", "wrists": "test/mpjpe/wrists",
                           "shoulders": "test/mpjpe/shoulders", "legs": "test/mpjpe/legs", "feet": "test/mpjpe/feet",
                           "mpjve": "test/mpjve"}
#: The image probe of the rows that ask for it (``Variant.image_probe``): the same trained weights scored with blank
#: images and with another clip's images (:func:`epfv2_zoo.evaluation.baselines.image_probe_metrics`); a run result stores
#: them as ``"<probe>/<metric>"`` beside its own metrics.
IMAGE_PROBES: tuple[str, ...] = ("blank", "other_clip")
TEACHER = "teacher"
#: The no-image reference row: the mean training pose (headset frame) predicted for every frame; no training.
MEAN_POSE = "mean_pose"


# ------------------------------------------------------------------------------------------------ budget
@dataclass(frozen=True)
class Budget:
    """The fixed budget of every run of a study (and the study's shared settings).

    Attributes:
        arch: the ONE registered model every variant overrides.
        steps: optimiser steps per run (ALS steps see a labeled and an unlabeled batch each).
        teacher_steps, teacher_backbone: the ALS teacher (``backbone__name`` override of ``arch``).
        other_backbone: the backbone of the backbone row (``backbone__name``); None: no backbone row.
        encoder_from: a heatmap pre-training checkpoint every run's backbone starts from (the two-stage model;
            ``EPFv2Supervised(encoder_from=...)``); None: the backbone starts from its random init.
        freeze_backbone: keep that backbone frozen (the second stage of the two-stage recipe).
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
    other_backbone: str | None = "resnet50"
    encoder_from: str | None = None
    freeze_backbone: bool = False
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
        if self.freeze_backbone and self.encoder_from is None:
            raise ValueError("freeze_backbone without encoder_from would freeze a random backbone")
        if self.encoder_from is not None:
            base = self.backbone_name()
            if self.teacher_backbone != base:
                raise ValueError(f"teacher_backbone {self.teacher_backbone!r} cannot load encoder_from (a {base!r} "
                                 "encoder)")
            if self.other_backbone not in (None, base):
                raise ValueError(f"other_backbone {self.other_backbone!r} cannot load encoder_from (a {base!r} "
                                 "encoder): set other_backbone=None")

    def backbone_name(self) -> str:
        """The backbone of the budget's model (``arch`` with :meth:`base_overrides`)."""
        from epfv2_zoo.models.registry import get_config

        return get_config(self.arch, **self.base_overrides()).backbone.name

    def base_overrides(self) -> dict[str, Any]:
        """Overrides every variant starts from: input size and the full model's window."""
        h, w = self.image_size
        return {"image_size": [h, w], "decoder__window": self.clip_len,
                **dict(self.extra_overrides)}


#: Where ``epfv2 fit --config synthetic_heatmap`` writes the heatmap-pre-trained ``test_resnet`` encoder (the first
#: stage of the two-stage model; the ``synthetic_small`` recipe loads the same file).
HEATMAP_ENCODER = "runs/synthetic_heatmap/checkpoints/last.ckpt"

#: The CPU study (2 seeds; a run costs about 6 minutes on one core, and two one-thread processes share the 2 cores):
#: the two-stage ``synthetic_small`` model, the one model on these machines whose images
#: count (docs/results/cpu_training.md): ``epfv2-small`` (epfv2-tiny's decoder and heads, C = 32, 1 + 1 layers, on
#: timm's ``test_resnet``, 4 views at 64x96, 8-frame window), its backbone loaded from the heatmap pre-training
#: (:data:`HEATMAP_ENCODER`) and frozen; 1000 steps at batch 2 (the recipe runs 1500), lr 2e-3 with 40 warm-up
#: steps, 96 labeled / 96 unlabeled / 8 test sequences of 32 frames (the recipe's data). The teacher is the same model
#: trained twice as long on the labeled split. No backbone row: only ``test_resnet`` has a heatmap encoder that trains
#: in a CPU budget (a ResNet-18 does not leave the mean pose here).
DEFAULT_BUDGET = Budget(arch="epfv2-small", steps=1000, teacher_steps=2000, teacher_backbone="test_resnet",
                        other_backbone=None, encoder_from=HEATMAP_ENCODER, freeze_backbone=True,
                        image_size=(64, 96), clip_len=8, short_clip_len=2, stride=8, sequence_length=32,
                        train_sequences=96, test_sequences=8, unlabeled_sequences=96, als_pool_sizes=(0, 96),
                        batch_size=2, eval_batch_size=8, lr=2e-3, warmup_steps=40, seeds=(0, 1))
#: The smoke study: the same model as the default, one seed, 300 steps (teacher 600), 16 labeled / 16 unlabeled / 4
#: test sequences, pools 0 / 8 / 16. With one seed it estimates no noise; it checks the whole pipeline end to end.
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

    ``reference`` is the row it is compared with; ``paper_direction`` is the paper's verdict against that row for a row
    the paper has no number for (where it has, :func:`epfv2_zoo.bench.study.report.paper_direction` reads the
    verdict from :data:`epfv2_zoo.paper.ABLATIONS`).
    ``arch``: another registered architecture of the budget's size (the Table 1 baselines), built as registered plus
    ``overrides``, with the budget's encoder; None: the budget's model. ``image_probe``: also score the trained
    weights with blank and other clips' images (:data:`IMAGE_PROBES`).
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
    arch: str | None = None
    image_probe: bool = False

    def model_overrides(self, budget: Budget) -> dict[str, Any]:
        if self.arch is not None:
            return dict(self.overrides)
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
        Variant("full", "EPFv2 w/o ALS (full model)", "table2", reference=None, image_probe=True),
        # Table 1: the baselines at the budget's size, on the same encoder, data, objective and steps
        Variant("egobody3m_lstm", "EgoBody3M LSTM model", "table1", arch=_sized_like(b, "egobody3m-lstm")),
        Variant("epfv1", "EgoPoseFormer v1", "table1", arch=_sized_like(b, "epfv1")),
        Variant("kpt_head", "use kpt head", "table2", (("heads__refine", "kpt"),)),
        Variant("no_temporal", "w/o temporal attention", "table2", (("decoder__temporal", False),)),
        Variant("no_projection_condition", "w/o projection condition", "table2",
                (("decoder__projection_condition", False),)),
        Variant("learned_query", "w/o auxiliary information (learned query)", "table2", (("query__kind", "learned"),)),
        Variant("no_uncertainty", "w/o uncertainty", "table2", (("heads__uncertainty", False),)),
        Variant("als_no_lunc", "+ ALS (w/o L_uncertainty)", "table2",
                als=ALSSetting(0.0, b.unlabeled_sequences)),
        Variant("als_lunc", "+ ALS + L_uncertainty", "table2", als=ALSSetting(0.1, b.unlabeled_sequences)),
        Variant(f"seq_len_{b.short_clip_len}", f"sequence length {b.short_clip_len}", "seq_len",
                (("decoder__window", b.short_clip_len),), clip_len=b.short_clip_len),
        # Not a paper row: is "w/o uncertainty" better only because Eq. 12 hands the refined pose from the MSE to the
        # NLL within the run? The full model with w_d held at 1 keeps the MSE all the way (the NLL weight is 1 - w_d).
        Variant("full_mse_only", "full model, w_d held at 1 (no NLL term)", "diagnostic",
                schedule=(("w_d_start", 1.0), ("w_d_end", 1.0))),
    ]
    if b.other_backbone is not None:
        rows.insert(-1, Variant(f"backbone_{b.other_backbone}", f"backbone {b.other_backbone}", "backbone",
                                (("backbone__name", b.other_backbone),), paper_direction=_backbone_direction(b)))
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


def _sized_like(b: Budget, family: str) -> str:
    """The registered ``family`` preset of the budget model's size: ``<family>-small`` / ``-r18``."""
    from epfv2_zoo.models.registry import list_models

    size = b.arch.removeprefix("epfv2-")
    name = f"{family}-{size}"
    if name not in list_models():
        raise ValueError(f"no {family} preset sized like {b.arch!r} (expected {name!r} in the registry)")
    return name


#: Backbones ordered by the paper's finding "stronger backbones yield better pose" (ImageNet capacity).
_BACKBONE_CAPACITY = ("test_resnet", "mobilenetv4_conv_small", "resnet18", "resnet50", "vit_small_patch16_dinov3",
                      "vit_base_patch16_dinov3", "vit_large_patch16_dinov3")


def _backbone_direction(b: Budget) -> Literal["better", "worse"] | None:
    base = b.backbone_name()
    if base not in _BACKBONE_CAPACITY or b.other_backbone not in _BACKBONE_CAPACITY:
        return None
    return "better" if _BACKBONE_CAPACITY.index(b.other_backbone) > _BACKBONE_CAPACITY.index(base) else "worse"


# ------------------------------------------------------------------------------------------------ run specs
@dataclass(frozen=True)
class RunSpec:
    """Everything one training + evaluation run needs (JSON-serialisable; stored in its result file).

    ``publish_dir``: publish the trained model there (the teacher); ``teacher_dir``: ALS teacher folder;
    ``encoder_from`` / ``freeze_backbone``: the budget's encoder; ``image_probe``: the variant's.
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
    encoder_from: str | None = None
    freeze_backbone: bool | None = None
    image_probe: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(dataclasses.asdict(self)))


def run_specs(study: Study, out: str | Path) -> list[RunSpec]:
    """Runs in execution order: per seed, the teacher (if any ALS row is selected) first, then the variants."""
    b, out = study.budget, Path(out)
    needs_teacher = any(v.als is not None for v in study.variants)
    specs: list[RunSpec] = []
    for seed in b.seeds:
        teacher_dir = str(out / TEACHER / f"seed{seed}")
        common = dict(seed=seed, eval_clip_len=b.clip_len, eval_batch_size=b.eval_batch_size,
                      image_size=tuple(b.image_size), stride=b.stride, sequence_length=b.sequence_length,
                      train_sequences=b.train_sequences, test_sequences=b.test_sequences, data_seed=b.data_seed,
                      lr=b.lr, warmup_steps=b.warmup_steps, encoder_from=b.encoder_from,
                      freeze_backbone=b.freeze_backbone or None)
        if needs_teacher:
            overrides = {**b.base_overrides(), "backbone__name": b.teacher_backbone}
            specs.append(RunSpec(variant=TEACHER, arch=b.arch, overrides=overrides, steps=b.teacher_steps,
                                 clip_len=b.clip_len, batch_size=b.batch_size, publish_dir=teacher_dir, **common))
        for v in study.variants:
            # the same number of clips per step for every row: the short-sequence row sees fewer frames, not more
            # clips (with equal frames per step it saw 4x the clips, and that diversity, not the clip length, won)
            steps = 0 if v.name == MEAN_POSE else b.steps
            specs.append(RunSpec(variant=v.name, arch=v.arch or b.arch, overrides=v.model_overrides(b), steps=steps,
                                 clip_len=v.clip_len or b.clip_len, batch_size=b.batch_size, als=v.als,
                                 teacher_dir=teacher_dir if v.als else None, schedule=dict(v.schedule) or None,
                                 image_probe=v.image_probe or None, **common))
    return specs


def result_path(out: str | Path, variant: str, seed: int) -> Path:
    """Where the result of ``variant``'s run of ``seed`` is stored under ``out``."""
    return Path(out) / variant / f"seed{seed}.json"

"""Score weights on the synthetic benchmark: the model's test metrics beside the floors it must be read against.

For a model and the synthetic data config of its recipe (:func:`synthetic_config_of_recipe`), :func:`evaluate_synthetic`
measures on the test split, or on the ``held_out`` split of motion kinds the training split never contains
(cm, headset frame), every sequence streamed frame by frame through ``model.stream()`` as a headset runs it:

* the model with its own images (MPJPE, MPJVE, PA-MPJPE, per part, uncertainty calibration);
* the image probes (:mod:`epfv2_zoo.evaluation.streamed`): every pixel set to the sequence's mean intensity
  ("blank images") and another sequence's images; a model whose blank row equals its real row predicts from the
  headset trajectory alone;
* the mean training pose (no input at all), from the training split's labels (nothing is rendered).

``epfv2 evaluate`` prints these rows and writes them as the ``--metrics-file`` that ``epfv2 publish`` puts on the card.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from epfv2_zoo.evaluation.baselines import mean_pose_metrics
from epfv2_zoo.evaluation.streamed import stream_probe_metrics
from epfv2_zoo.metrics.report import BASELINE_ROWS, report_ids

SYNTHETIC_DATAMODULE = "epfv2_zoo.train.data.SyntheticDataModule"
SYNTHETIC_ALS_DATAMODULE = "epfv2_zoo.train.data.SyntheticALSDataModule"
#: Row names of :attr:`Evaluation.baselines` (described in :data:`epfv2_zoo.metrics.report.BASELINE_ROWS`).
BLANK, OTHER, MEAN_POSE = BASELINE_ROWS
#: The ids a baseline row reports (the rest needs the model's own output).
BASELINE_IDS = ("mpjpe", "mpjve", "mpjpe_wrists", "mpjpe_shoulders", "mpjpe_legs", "mpjpe_feet")


@dataclass
class Evaluation:
    """One evaluation: the model's row and the baseline rows, in report ids (:mod:`epfv2_zoo.metrics.report`).

    Attributes:
        dataset: what was measured (split, sequence count, clip length, seed, recipe).
        values: the model with its own images.
        baselines: ``{row name: values}``: blank images, another clip's images, the mean training pose.
        units: length unit of the values.
        command: the command that measured it (set by the caller).
        split: the split measured.
    """

    dataset: str
    values: dict[str, float]
    baselines: dict[str, dict[str, float]] = field(default_factory=dict)
    units: str = "cm"
    command: str | None = None
    split: str = "test"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def synthetic_config_of_recipe(recipe: str | Path,
                               data_classes: tuple[str, ...] = (SYNTHETIC_DATAMODULE,)) -> tuple[Any, int]:
    """``(SyntheticConfig, eval batch size)`` of a recipe (name or file) that trains on the synthetic rig (its data
    one of ``data_classes``), at the input size of the recipe's model (what ``epfv2 fit`` renders the data at)."""
    from epfv2_zoo.data.input_size import with_image_size
    from epfv2_zoo.data.synthetic import SyntheticConfig
    from epfv2_zoo.recipes import load_recipe, recipe_image_size

    merged = load_recipe(str(recipe))
    data = merged.get("data") or {}
    if data.get("class_path") not in data_classes:
        raise ValueError(f"recipe {recipe} does not train on the synthetic rig (its data is "
                         f"{data.get('class_path')!r}); evaluate it with `epfv2 test --config {recipe}`")
    init = data.get("init_args") or {}
    config = with_image_size(SyntheticConfig(**(init.get("config") or {})), recipe_image_size(merged),
                             f"recipe {recipe}'s model")
    return config, int(init.get("eval_batch_size", 8))


def with_motion(data_cfg: Any, motion_kinds: str | None = None, held_out_kinds: tuple[str, ...] | None = None,
                limb_layers: bool | None = None) -> Any:
    """``data_cfg`` with another motion repertoire, held-out kinds or limb layers (``None`` keeps the config's)."""
    changes: dict[str, Any] = {}
    if limb_layers is not None:
        changes["limb_layers"] = bool(limb_layers)
    if motion_kinds is not None:
        changes["motion_kinds"] = motion_kinds
    if held_out_kinds is not None:
        changes["held_out_kinds"] = tuple(held_out_kinds)
    return dataclasses.replace(data_cfg, **changes)


def evaluate_synthetic(model: Any, data_cfg: Any, *, recipe: str | None = None, test_sequences: int | None = None,
                       batch_size: int = 8, units: str = "cm", progress: bool = True,
                       split: str = "test") -> Evaluation:
    """Measure ``model`` (an ``EPFv2`` or a Table 1 baseline) on the synthetic ``split`` of ``data_cfg``, every
    sequence streamed frame by frame (:mod:`epfv2_zoo.evaluation.streamed`; module docstring).

    Args:
        model: the network (put in eval mode for the measurement, restored after).
        data_cfg: the :class:`~epfv2_zoo.data.synthetic.SyntheticConfig` the model was trained with
            (:func:`with_motion` to change its motion repertoire).
        recipe: the recipe's name, for the dataset description.
        test_sequences: evaluate on the first N sequences of the split only (default: the config's).
        batch_size: sequences stepped together.
        units: "cm" (EgoBody3M convention) or "mm".
        progress: show a progress bar over the probes and batches.
        split: ``"test"`` or ``"held_out"`` (needs ``data_cfg.held_out_kinds``).
    """
    from epfv2_zoo.data.synthetic import SyntheticEgoDataset

    if split not in ("test", "held_out"):
        raise ValueError(f"split must be 'test' or 'held_out', got {split!r}")
    if split == "held_out" and not data_cfg.held_out_kinds:
        raise ValueError("the held_out split needs held-out motion kinds (--held-out-kinds crawl,jump)")
    if split == "held_out" and not data_cfg.held_out_sequences:
        data_cfg = dataclasses.replace(data_cfg, held_out_sequences=data_cfg.test_sequences)
    if test_sequences is not None:
        if not 2 <= test_sequences:
            raise ValueError(f"test_sequences must be >= 2 (the other-sequence image probe pairs them), got "
                             f"{test_sequences}")
        data_cfg = dataclasses.replace(data_cfg, **{f"{split}_sequences": test_sequences})
    test, train = SyntheticEgoDataset(data_cfg, split), SyntheticEgoDataset(data_cfg, "train")
    sequences = [test.sequence(i) for i in range(test.num_sequences)]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        def bar(it):
            return tqdm(it, desc="evaluate (streamed)", unit="batch", leave=False)
    rows = stream_probe_metrics(model, sequences, units=units, pa_mpjpe=True, batch_size=batch_size,
                                uncertainty=getattr(model, "uncertainty_head", None) is not None, progress=bar)
    mean_pose = mean_pose_metrics(train, sequences, model.skeleton, units=units)
    base = {BLANK: rows["blank"], OTHER: rows["other"], MEAN_POSE: mean_pose}
    n = data_cfg.num_sequences(split)
    kinds = data_cfg.kinds_of(split)
    if split == "held_out":
        motion = f"motion kinds {', '.join(kinds)} only, "
    elif kinds is None:  # the classic default: described as before the motion repertoire could change
        motion = ""
    else:
        motion = f"{data_cfg.motion_kinds} motion" + (
            f" without {', '.join(data_cfg.held_out_kinds)}" if data_cfg.held_out_kinds else "") + ", "
    if data_cfg.limb_layers:
        motion += "limb layers, "
    dataset = (f"the synthetic rig's {split} split ({n} held-out subjects and motions, {motion}streamed frame by "
               f"frame, {n} sequences of {data_cfg.sequence_length} frames at {data_cfg.image_size[0]}x"
               f"{data_cfg.image_size[1]}, data seed {data_cfg.seed}" + (f", recipe {recipe}" if recipe else "")
               + "), headset frame")
    return Evaluation(dataset=dataset, values=report_ids(rows["real"]),
                      baselines={k: {i: v for i, v in report_ids(r).items() if i in BASELINE_IDS}
                                 for k, r in base.items()}, units=units, split=split)


def table(evaluation: Evaluation) -> str:
    """A markdown table: the model's row and the baseline rows over :data:`BASELINE_IDS` (+ PA-MPJPE)."""
    ids = ("mpjpe", "mpjve", "pa_mpjpe") + BASELINE_IDS[2:]
    head = ["MPJPE", "MPJVE", "PA-MPJPE"] + [i.split("_", 1)[1] for i in BASELINE_IDS[2:]]
    rows = {"this model (its own images)": evaluation.values, **evaluation.baselines}
    lines = [f"| {evaluation.units} | " + " | ".join(head) + " |", "|---" * (len(ids) + 1) + "|"]
    for name, values in rows.items():
        lines.append(f"| {name} | " + " | ".join(f"{values[i]:.2f}" if i in values else "-" for i in ids) + " |")
    return "\n".join(lines)

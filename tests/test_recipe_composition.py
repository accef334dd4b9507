"""Recipes compose (``base:`` files, name-derived values): every composed recipe's effective config equals the one
it had before the recipes were factored into base files, except for the intended changes listed here; the
checkpoint folder and the TensorBoard logs follow ``default_root_dir``.

``fixtures/recipes_effective_before_composition.json`` is ``epfv2 fit --config NAME --print_config`` of every recipe
at the commit before the factoring (``predict`` for the pseudo-labeling recipe).
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest
import yaml

from epfv2_zoo.cli import main
from epfv2_zoo.geometry.named_rigs import RIG_ALIASES
from epfv2_zoo.recipes import RECIPES_DIR, list_recipes, load_recipe, recipe_image_size, recipe_layers

BEFORE = json.loads((Path(__file__).parent / "fixtures" / "recipes_effective_before_composition.json").read_text())
#: Lightning's defaults, now stated by the base files: the same run.
MADE_EXPLICIT = {"trainer.logger": (None, True), "trainer.log_every_n_steps": (None, 50),
                 "trainer.precision": (None, "32-true"),
                 # the default mount is named by its rig's one name now (the short name stays an alias)
                 "data.init_args.config.headset_b_mount": ("headset-b", RIG_ALIASES["headset-b"]),
                 "data.init_args.config.rig": ("default", RIG_ALIASES["default"])}
CALLBACKS = ["epfv2_zoo.train.callbacks.LearningRate", "epfv2_zoo.train.callbacks.Throughput",
             "epfv2_zoo.train.callbacks.ValidationFigure", "epfv2_zoo.train.callbacks.BestCheckpoint",
             "epfv2_zoo.train.callbacks.RunCheckpoint"]
#: Recipes with a callback list of their own: heatmap pre-training at the paper's scale, epoch-based, whose checkpoint
#: monitors its own metric (val/error_2d_px).
OWN_CALLBACKS = {"heatmap_pretrain_r18": [CALLBACKS[0], CALLBACKS[1], CALLBACKS[-1]]}
PREDICT_ONLY = "synthetic_pseudo_label"
#: Synthetic data-config fields added after the snapshot, at their defaults (the same data as before).
NEW_DATA_FIELDS = {"motion_kinds": "classic", "held_out_kinds": [], "held_out_sequences": 0, "motion_dir": None,
                   "motion_ratio": 0.5, "motion_splits": ["train", "val", "unlabeled"], "amc_fps": 120.0,
                   "limb_layers": False}
#: Classes moved after the snapshot (the pseudo-label format became litdata shards, train/pseudo_labels.py split).
MOVED = {"epfv2_zoo.train.pseudo_labels.EPFv2OfflineALS": "epfv2_zoo.train.als_offline.EPFv2OfflineALS",
         "epfv2_zoo.train.pseudo_labels.OfflineALSDataModule": "epfv2_zoo.train.als_offline.OfflineALSDataModule",
         "epfv2_zoo.train.pseudo_labels.PseudoLabeler": "epfv2_zoo.train.pseudo_label_writer.PseudoLabeler"}
#: Arguments removed with the move: the pseudo-label shards hold their clips, so none can be missing.
REMOVED = {"data.init_args.on_missing"}
#: The input size is stated once (``image_size``); the older duplicate override, always equal to it, is gone.
DUPLICATE_SIZE = "model.init_args.overrides.backbone__image_size"
#: The input size is stated once, on the model (issue 29): every data size of the snapshot was its model's input size
#: (checked) and is unset now (null: the DataModule's, which ``epfv2 fit`` links to the model's).
DATA_SIZE = ".image_size"
#: Recipes rewritten after the snapshot, on purpose: {recipe: what it is now} (tests/test_recipes.py runs them).
REWRITTEN = {"synthetic_mnv4s": "stage 2 of EPFv2 MobileNetV4-S (128x160, limb layers, frozen heatmap encoder)"}
#: Recipes added after the snapshot with no recipe to be based on.
NEW = {"synthetic_heatmap_mnv4s": "stage 1 of EPFv2 MobileNetV4-S"}
#: Recipes added after the snapshot: {recipe: (the recipe it is based on, the keys it changes)}.
ADDED = {name: (name.removesuffix("_wide"), {"data.init_args.config.motion_kinds": "wide",
                                              "data.init_args.config.held_out_kinds": ["crawl", "jump"],
                                              "data.init_args.config.held_out_sequences": 8})
         for name in ("synthetic_heatmap_wide", "synthetic_small_wide", "synthetic_mnv4s_wide")}
ADDED["synthetic_small_wide"][1]["model.init_args.encoder_from"] = "runs/synthetic_heatmap_wide/checkpoints/last.ckpt"
ADDED["synthetic_mnv4s_wide"][1]["trainer.max_steps"] = 9000
#: The Table 1 baselines: an EPFv2 recipe with another architecture, nothing else.
ADDED.update({name: (base, {"model.init_args.arch": arch}) for name, base, arch in (
    ("egobody3m_epfv1_r18", "egobody3m_r18", "epfv1-r18"),
    ("egobody3m_lstm_r18", "egobody3m_r18", "egobody3m-lstm-r18"),
    ("synthetic_epfv1_small", "synthetic_small", "epfv1-small"),
    ("synthetic_lstm_small", "synthetic_small", "egobody3m-lstm-small"),
    ("synthetic_epfv1_mnv4s_wide", "synthetic_mnv4s_wide", "epfv1-mnv4s"),
    ("synthetic_lstm_mnv4s_wide", "synthetic_mnv4s_wide", "egobody3m-lstm-mnv4s"))})
#: EPFv2 ResNet-18 trained as the default's two stages: the MobileNetV4-S recipes with the ResNet-18 backbone.
ADDED["synthetic_heatmap_r18"] = ("synthetic_heatmap_mnv4s", {"model.init_args.arch": "epfv2-r18"})
ADDED["synthetic_r18_wide"] = ("synthetic_mnv4s_wide", {
    "model.init_args.arch": "epfv2-r18",
    "model.init_args.encoder_from": "runs/synthetic_heatmap_r18/checkpoints/last.ckpt"})


def _flat(d, prefix=""):
    if not isinstance(d, dict):
        return {prefix[:-1]: d}
    out = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}{k}."))
    return out


def _print_config(name: str, *extra: str) -> dict:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), pytest.raises(SystemExit):
        main(["predict" if name == PREDICT_ONLY else "fit", "--config", name, *extra, "--print_config"])
    return yaml.safe_load(buf.getvalue())


def test_the_snapshot_covers_every_recipe():
    assert sorted([*BEFORE, *ADDED, *NEW]) == list_recipes()


def _data_sizes(flat: dict) -> dict:
    """The sizes a flat config states on its data (``data.init_args.config.image_size``, ``...train.image_size``)."""
    return {k: v for k, v in flat.items() if k.startswith("data.init_args.") and k.endswith(DATA_SIZE) and v is not None}


def _without_data_sizes(name: str, flat: dict) -> dict:
    """The snapshot's flat config with its data sizes unset, after checking each was the model's input size."""
    model_size = list(recipe_image_size(name))
    for key, size in _data_sizes(flat).items():
        assert size == model_size, (name, key, size, model_size)  # the run's data was at the model's size
    return {k: None if k in _data_sizes(flat) else v for k, v in flat.items()}


def _with_new_data_fields(flat: dict) -> dict:
    """The snapshot's flat config as it reads after the later additions, moves and removals listed above."""
    if "data.init_args.config.image_size" in flat and "data.init_args.config.motion_kinds" not in flat:
        flat = {**flat, **{f"data.init_args.config.{k}": v for k, v in NEW_DATA_FIELDS.items()}}
    if DUPLICATE_SIZE in flat:
        assert flat[DUPLICATE_SIZE] == flat["model.init_args.overrides.image_size"]
    flat = {k: MOVED.get(v, v) if k.endswith("class_path") else v for k, v in flat.items()
            if k not in REMOVED and k != DUPLICATE_SIZE}
    # training-module arguments added after the snapshot, at their defaults: the same run as before
    if "model.init_args.optim.lr" in flat:
        flat.setdefault("model.init_args.optim.fused", False)
        flat.setdefault("model.init_args.optim.backbone_lr_scale", 1.0)
    if "model.init_args.freeze_backbone" in flat:  # EPFv2Supervised and its subclasses
        flat.setdefault("model.init_args.performance", None)
        # the snapshot's runs updated a frozen backbone's BatchNorm statistics (Lightning fits a module in the mode
        # it was built in, and nothing switched those layers to eval); the recipes that freeze one now say so
        flat.setdefault("model.init_args.frozen_bn_stats",
                        "updated" if flat["model.init_args.freeze_backbone"] else "fixed")
    if "model.init_args.head_channels" in flat:  # HeatmapPretrain
        flat.setdefault("model.init_args.head", "deconv")
    return flat


@pytest.mark.parametrize("name", sorted(ADDED))
def test_added_recipe_is_its_base_with_the_stated_changes(name):
    base, changes = ADDED[name]
    before, after = _flat(_print_config(base)), _flat(_print_config(name))
    derived = {"trainer.default_root_dir": f"runs/{name}", "model.init_args.recipe": name}
    for key, value in {**changes, **derived}.items():
        assert after.pop(key) == value, key
        before.pop(key)
    assert after == before


@pytest.mark.parametrize("name", sorted(set(BEFORE) - set(REWRITTEN)))
def test_composed_recipe_equals_its_former_effective_config(name):
    now = _print_config(name)
    before = _without_data_sizes(name, _with_new_data_fields(_flat({k: v for k, v in BEFORE[name].items()})))
    after = _flat(now)
    before = {k: v for k, v in before.items() if not k.startswith("trainer.callbacks")}
    after = {k: v for k, v in after.items() if not k.startswith("trainer.callbacks")}
    for key, (old, new) in MADE_EXPLICIT.items():
        if before.get(key) == old and after.get(key) == new:
            before[key] = new
    assert after == before
    callbacks = now["trainer"]["callbacks"]
    if name == PREDICT_ONLY:
        assert [c["class_path"] for c in callbacks] == ["epfv2_zoo.train.pseudo_label_writer.PseudoLabelWriter"]
        return
    # every training recipe: checkpoints under default_root_dir (no fixed dirpath), the LR and throughput logged,
    # TensorBoard (Lightning's default logger; tensorboard is a dependency)
    assert [c["class_path"] for c in callbacks] == OWN_CALLBACKS.get(name, CALLBACKS)
    assert now["trainer"]["logger"] is True
    checkpoint = callbacks[-1]["init_args"]
    assert checkpoint["dirpath"] is None and checkpoint["save_last"] is True
    old = [c for c in BEFORE[name]["trainer"]["callbacks"] or [] if c["class_path"].endswith("ModelCheckpoint")]
    for key in ("monitor", "mode", "every_n_train_steps"):
        if old and old[0]["init_args"].get(key) is not None:
            assert checkpoint[key] == old[0]["init_args"][key], key


def test_recipes_state_only_what_differs():
    # the near copies are gone: the supervised synthetic recipes are a few lines over their bases
    for name in ("synthetic_r18", "synthetic_teacher_r50", "egobody3m_r18", "egobody3m_r50"):
        lines = [ln for ln in (RECIPES_DIR / f"{name}.yaml").read_text().splitlines()
                 if ln.strip() and not ln.lstrip().startswith("#")]
        assert len(lines) <= 20, (name, len(lines))
        assert "default_root_dir" not in (RECIPES_DIR / f"{name}.yaml").read_text()
    for path in RECIPES_DIR.rglob("*.yaml"):  # the input size once: the model's image_size
        assert "backbone__image_size" not in path.read_text(), path
    merged = load_recipe("synthetic_small")
    assert "image_size" not in merged["data"]["init_args"]["config"]  # the size is the model's (epfv2-small)
    assert recipe_image_size(merged) == (64, 96)
    assert merged["data"]["init_args"]["config"]["stride"] == 8             # the recipe over its base
    assert merged["data"]["init_args"]["config"]["clip_len"] == 8           # from base/synthetic_data
    assert merged["trainer"]["default_root_dir"] == "runs/synthetic_small"
    assert len(recipe_layers("synthetic_small")) == 5  # 3 bases, the recipe, the name-derived values


@pytest.mark.parametrize("name", list_recipes())
def test_a_recipe_states_its_input_size_once_on_the_model(name):
    """No data section states a size; ``--print_config`` shows the data's size unset (the model's, linked by
    ``epfv2 fit``) and the model's as the recipe states it."""
    stated = _data_sizes(_flat(load_recipe(name)))
    assert not stated, stated
    printed = _flat(_print_config(name))
    assert not _data_sizes(printed)
    if "model.init_args.overrides.image_size" in printed:
        assert tuple(printed["model.init_args.overrides.image_size"]) == recipe_image_size(name)


def test_a_second_config_overlays_without_renaming_the_run(tmp_path):
    overlay = tmp_path / "more_steps.yaml"
    overlay.write_text("trainer:\n  max_steps: 7\n")
    cfg = _print_config("synthetic_small", "--config", str(overlay))
    assert cfg["trainer"]["max_steps"] == 7 and cfg["trainer"]["default_root_dir"] == "runs/synthetic_small"
    assert cfg["model"]["init_args"]["recipe"] == "synthetic_small"


def test_checkpoints_and_logs_follow_default_root_dir(tmp_path):
    root = tmp_path / "elsewhere"
    assert main(["fit", "--config", "synthetic_tiny", "--trainer.default_root_dir", str(root),
                 "--trainer.max_steps", "2", "--trainer.val_check_interval", "2", "--trainer.limit_val_batches", "1",
                 "--trainer.log_every_n_steps", "1",
                 "--trainer.enable_progress_bar", "false", "--data.init_args.config.train_sequences", "1",
                 "--data.init_args.config.sequence_length", "8"]) == 0
    assert (root / "checkpoints" / "last.ckpt").is_file()
    assert (root / "checkpoints" / "best.ckpt").is_file()  # the lowest val/mpjpe
    events = list((root / "lightning_logs").rglob("events.out.tfevents.*"))
    assert events, "no TensorBoard event file"
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(events[0].parent))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    # the rates (train/device/samples_per_sec, ...) follow once the throughput window is full; its counters at once
    for tag in ("train/loss", "train/w_d", "train/detach", "lr-AdamW/pg1", "train/samples", "train/lengths",
                "val/mpjpe", "val/mpjpe/wrists", "val/proposal_2d_error_px"):
        assert tag in tags, (tag, sorted(tags))
    (image,) = acc.Images("val/figure")  # the one validation's figure of its validation clip
    assert image.step == 2 and image.width > 200 and image.height > 100

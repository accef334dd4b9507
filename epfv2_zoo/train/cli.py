"""``epfv2 fit | validate | test | predict`` through LightningCLI.

Recipes (the top-level ``recipes/``, package data in a wheel) are LightningCLI configs (``class_path`` /
``init_args``); ``--config`` takes a file or a packaged recipe's name (:func:`epfv2_zoo.recipes.resolve_recipe`),
several ``--config`` compose, ``--print_config`` works and any key can be overridden on the command line, e.g.
``epfv2 fit --config synthetic_r18 --model.init_args.overrides '{"decoder__temporal": false}'`` (merged onto the
recipe's own overrides: :func:`merge_override_args`). The input size is the model's only:
``data.init_args.image_size`` is linked to the built model's ``image_size`` (a recipe's data states no size;
``--print_config`` shows the model's).
Checkpoints are written atomically (temporary file + rename), so a run killed mid-write never leaves a truncated
``last.ckpt``; resume with ``--ckpt_path last``.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Sequence
from typing import Any

import yaml

import lightning as L
from lightning.pytorch.cli import LightningCLI
from lightning.pytorch.plugins.io import TorchCheckpointIO

from epfv2_zoo.atomic import atomic_write


class AtomicCheckpointIO(TorchCheckpointIO):
    """Write each checkpoint to a temporary file in the same folder, then ``os.replace`` it into place."""

    def save_checkpoint(self, checkpoint: dict[str, Any], path, storage_options=None) -> None:
        atomic_write(path, lambda tmp: super(AtomicCheckpointIO, self).save_checkpoint(checkpoint, tmp,
                                                                                        storage_options))


class EPFv2CLI(LightningCLI):
    """LightningCLI with the zoo's defaults: seeded, atomic checkpoints, deterministic on the CPU."""

    def add_arguments_to_parser(self, parser) -> None:
        parser.set_defaults({"trainer.plugins": [{"class_path": "epfv2_zoo.train.cli.AtomicCheckpointIO"}]})
        # One input size, stated on the model: the DataModule gets the built model's image_size (the network's input
        # size, EPFv2Supervised / HeatmapPretrain .image_size). jsonargparse skips the link for a model without the
        # attribute or a DataModule without an ``image_size`` parameter. (Without the link, e.g. a plain LightningCLI
        # on a printed config, the zoo's DataModules take the trained model's size: train.data.model_image_size.)
        parser.link_arguments("model.image_size", "data.init_args.image_size", compute_fn=input_size,
                              apply_on="instantiate")

    def instantiate_classes(self) -> None:
        config = self.config[self.subcommand] if self.subcommand else self.config
        stated = config.get("data.init_args.image_size")
        if stated is not None:  # the link would replace it without a word
            raise ValueError(f"data.init_args.image_size is set ({list(stated)}): the input size is the model's only; "
                             "set model.init_args.overrides.image_size instead (epfv2 fit gives it to the data)")
        super().instantiate_classes()
        # The effective config of the run travels in every checkpoint (``checkpoint["epfv2"]["run_config"]``), so
        # ``epfv2 publish`` can upload it beside the weights as the model card's provenance.
        config = self.config[self.subcommand] if self.subcommand else self.config
        parser = self._parser(self.subcommand) if self.subcommand else self.parser
        self.model.run_config = parser.dump(config, skip_none=False)


def input_size(image_size) -> tuple[int, int]:
    """The model's ``image_size`` as the DataModule's ``(H, W)``."""
    return int(image_size[0]), int(image_size[1])


def resolve_config_args(argv: Sequence[str]) -> list[str]:
    """``argv`` with every ``--config X`` / ``--config=X`` / ``-c X`` expanded into the recipe's layers (recipe names
    allowed; bases and name-derived values: :mod:`epfv2_zoo.recipes`). Only the first config derives values from its
    name: a later one overlays it."""
    from epfv2_zoo.recipes import recipe_layers

    out, args, first = [], list(argv), True
    i = 0
    while i < len(args):
        a = args[i]
        value = None
        if a in ("--config", "-c") and i + 1 < len(args):
            value, i = args[i + 1], i + 2
        elif a.startswith("--config="):
            value, i = a[len("--config="):], i + 1
        if value is None:
            out.append(a)
            i += 1
            continue
        for layer in recipe_layers(value, derive=first):
            out += ["--config", layer]
        first = False
    return merge_override_args(out)


#: The command-line spellings of the model's config switches (``EPFv2Supervised(overrides=...)``).
OVERRIDES_FLAGS = ("--model.init_args.overrides", "--model.overrides")


def merge_override_args(args: list[str]) -> list[str]:
    """``args`` with each ``--model.init_args.overrides MAPPING`` merged onto the overrides its ``--config`` layers
    state, so that ``'{"decoder__temporal": false}'`` changes that switch and keeps the recipe's others (its input
    size, its view count). jsonargparse would replace the whole mapping: a recipe's ``image_size`` would silently
    fall back to the architecture's. A value that is not a mapping passes unchanged."""
    from epfv2_zoo.recipes import read_layer

    stated: dict[str, Any] = {}
    for flag, value in zip(args, args[1:]):
        if flag == "--config":
            layer = read_layer(value)
            model = layer.get("model") if isinstance(layer, dict) else None
            overrides = ((model or {}).get("init_args") or {}).get("overrides") if isinstance(model, dict) else None
            if isinstance(overrides, dict):
                stated.update(overrides)
    if not stated:
        return args
    out, i = [], 0
    while i < len(args):
        flag, value = args[i], None
        if flag in OVERRIDES_FLAGS and i + 1 < len(args):
            value, i = args[i + 1], i + 2
        elif flag.split("=", 1)[0] in OVERRIDES_FLAGS and "=" in flag:
            flag, value = flag.split("=", 1)
            i += 1
        if value is None:
            out.append(flag)
            i += 1
            continue
        given = yaml.safe_load(value)
        out += [flag, json.dumps({**stated, **given}) if isinstance(given, dict) else value]
    return out


def lightning_cli(argv: Sequence[str], run: bool = True) -> EPFv2CLI:
    """Run ``fit | validate | test | predict`` from ``argv`` and return the CLI (its ``trainer``, ``model``, ...).

    ``run=False`` takes the arguments without a subcommand (``--config recipe.yaml ...``) and only builds the model,
    the DataModule and the trainer, for tools that evaluate a recipe's parts themselves (``benchmarks/``).
    """
    with warnings.catch_warnings():
        # Lightning's notices about choices the zoo makes on purpose, on every run: epfv2 passes its own argv
        # (recipe names resolved to files); the zoo's modules move their batches (EgoBatch) themselves with a
        # DataModule attached; the Throughput callback reports clips and views a second, not FLOPs.
        warnings.filterwarnings("ignore", message="LightningCLI's args parameter is intended")
        warnings.filterwarnings("ignore", message="You have overridden `transfer_batch_to_device`")
        warnings.filterwarnings("ignore", message="When using the `ThroughputMonitor`, you need to define a "
                                "`flops_per_batch`")
        return _build_cli(argv, run)


def _build_cli(argv: Sequence[str], run: bool) -> EPFv2CLI:
    return EPFv2CLI(
        model_class=L.LightningModule,
        datamodule_class=L.LightningDataModule,
        subclass_mode_model=True,
        subclass_mode_data=True,
        args=resolve_config_args(argv),
        run=run,
        seed_everything_default=0,
        save_config_kwargs={"overwrite": True},
        parser_kwargs={"exit_on_error": False},  # epfv2's main() reports a bad argument as one line
        auto_configure_optimizers=False,
    )


def run_lightning_cli(argv: Sequence[str]) -> int:
    lightning_cli(argv)
    return 0

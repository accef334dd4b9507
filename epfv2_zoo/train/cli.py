"""``epfv2 fit | validate | test | predict`` through LightningCLI.

Recipes in ``recipes/`` are LightningCLI configs (``class_path`` / ``init_args``); several ``--config`` files compose,
``--print_config`` works and any key can be overridden on the command line, e.g.
``epfv2 fit --config recipes/synthetic_r18.yaml --model.init_args.overrides '{"decoder__temporal": false}'``.
Checkpoints are written atomically (temporary file + rename), so a run killed mid-write never leaves a truncated
``last.ckpt``; resume with ``--ckpt_path last``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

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


def lightning_cli(argv: Sequence[str], run: bool = True) -> EPFv2CLI:
    """Run ``fit | validate | test | predict`` from ``argv`` and return the CLI (its ``trainer``, ``model``, ...).

    ``run=False`` takes the arguments without a subcommand (``--config recipe.yaml ...``) and only builds the model,
    the DataModule and the trainer, for tools that evaluate a recipe's parts themselves (``benchmarks/``).
    """
    return EPFv2CLI(
        model_class=L.LightningModule,
        datamodule_class=L.LightningDataModule,
        subclass_mode_model=True,
        subclass_mode_data=True,
        args=list(argv),
        run=run,
        seed_everything_default=0,
        save_config_kwargs={"overwrite": True},
        auto_configure_optimizers=False,
    )


def run_lightning_cli(argv: Sequence[str]) -> int:
    lightning_cli(argv)
    return 0

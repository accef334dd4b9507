"""The recipes at the repository's top level (``recipes/``), as the design lays it out: a clone reads them there, by
path or by name, pyproject carries the same folder into a wheel, and a composed recipe (``--print_config``) runs under
a plain ``LightningCLI`` script (Lightning ships no ``lightning fit`` command of its own)."""

from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path

import pytest
import yaml

from epfv2_zoo.cli import main
from epfv2_zoo.recipes import RECIPES_DIR, list_recipes

REPO = Path(__file__).resolve().parents[1]


def _print_config(*args: str) -> dict:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), pytest.raises(SystemExit):
        main(["fit", *args, "--print_config"])
    return yaml.safe_load(buf.getvalue())


def test_a_clone_reads_the_top_level_recipes_folder():
    assert RECIPES_DIR == REPO / "recipes"
    assert "synthetic_small" in list_recipes() and not (REPO / "epfv2_zoo" / "recipes" / "synthetic_small.yaml").exists()


def test_the_wheel_carries_the_folder_the_lookup_reads():
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    setuptools = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    (package,) = [p for p, folder in setuptools["package-dir"].items() if folder == "recipes"]
    assert package in setuptools["packages"] and package == "epfv2_zoo.recipes.files"  # RECIPES_DIR in a wheel
    assert {"**/*.yaml", "*.md"} <= set(setuptools["package-data"][package])


def test_a_recipe_by_path_and_by_name_is_the_same_run(monkeypatch):
    monkeypatch.chdir(REPO)
    assert _print_config("--config", "recipes/synthetic_small.yaml") == _print_config("--config", "synthetic_small")


def test_the_composed_recipe_runs_under_a_plain_lightning_cli(tmp_path, monkeypatch):
    """README: ``epfv2 fit --config NAME --print_config > run.yaml``, then any LightningCLI script takes run.yaml."""
    from lightning.pytorch.cli import LightningCLI

    monkeypatch.chdir(tmp_path)
    composed = _print_config("--config", "synthetic_tiny", "--trainer.max_steps", "1", "--trainer.logger", "false",
                             "--trainer.limit_val_batches", "0", "--trainer.enable_progress_bar", "false",
                             "--trainer.default_root_dir", "plain", "--data.init_args.config.train_sequences", "1",
                             "--data.init_args.config.sequence_length", "8")
    Path("run.yaml").write_text(yaml.safe_dump(composed, sort_keys=False))
    cli = LightningCLI(args=["fit", "--config", "run.yaml"], save_config_kwargs={"overwrite": True})
    assert cli.trainer.global_step == 1 and os.path.isfile("plain/checkpoints/last.ckpt")

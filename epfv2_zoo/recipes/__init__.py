"""The packaged LightningCLI recipes: ``epfv2 fit --config synthetic_small`` takes a recipe by name.

Each ``<name>.yaml`` here is a complete LightningCLI config (README.md beside them lists what each one does and what
it produced). :func:`resolve_recipe` turns a ``--config`` value into a file: an existing path is used as it is,
otherwise a packaged recipe name (with or without ``.yaml``) is looked up here.
"""

from __future__ import annotations

import difflib
import os
from pathlib import Path

from epfv2_zoo.resources import package_path

RECIPES_DIR = package_path("recipes")


def list_recipes() -> list[str]:
    """Names of the packaged recipes."""
    return sorted(p.stem for p in RECIPES_DIR.glob("*.yaml"))


def recipe_path(name: str) -> Path:
    """The file of the packaged recipe ``name``; ``FileNotFoundError`` naming the closest recipes otherwise."""
    stem = name[:-5] if name.endswith(".yaml") else name
    path = RECIPES_DIR / f"{stem}.yaml"
    if os.sep in stem or "/" in stem or not path.is_file():
        known = list_recipes()
        close = difflib.get_close_matches(Path(stem).name, known, n=3, cutoff=0.5)
        hint = f" Did you mean {', '.join(close)}?" if close else ""
        raise FileNotFoundError(f"no recipe file {name!r} and no packaged recipe of that name.{hint} "
                                f"Packaged recipes: {', '.join(known)}")
    return path


def resolve_recipe(value: str) -> str:
    """A ``--config`` value as a file path: ``value`` itself when it exists (or is inline YAML), else the packaged
    recipe of that name."""
    if Path(value).exists() or "\n" in value or value.lstrip().startswith("{"):
        return value
    return str(recipe_path(value))

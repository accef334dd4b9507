"""The LightningCLI recipes: ``epfv2 fit --config synthetic_small`` takes a recipe by name.

The recipe files live in the repository's top-level ``recipes/`` (:data:`RECIPES_DIR`); pyproject's ``package-dir``
carries that folder into a wheel as the package data ``epfv2_zoo/recipes/files/``, so a name resolves the same from a
clone, an editable install and a wheel. Each ``<name>.yaml`` is a LightningCLI config (``recipes/README.md`` lists
what each one does and what it produced).

Recipes compose: a recipe may list base files under a top-level ``base:`` key (``base/trainer_cpu``,
``base/synthetic_data``, ...: paths relative to the recipe, without ``.yaml``), merged in order before the recipe
itself, so a recipe states only what makes it different. Merging is jsonargparse's, as for several ``--config``
options: mappings merge key by key, a list replaces the base's list, and ``key+:`` appends to it.

Two values follow from the recipe's name unless it sets them: ``trainer.default_root_dir`` (``runs/<name>``) and
``model.init_args.recipe`` (``<name>``, stored in checkpoints and cards). ``--print_config`` shows the result.

:func:`resolve_recipe` turns a ``--config`` value into a file (an existing path, or a packaged name);
:func:`recipe_layers` into the ``--config`` values LightningCLI is given; :func:`load_recipe` into the merged mapping
(for tools that read a recipe's data section without building it); :func:`recipe_image_size` into its model's input
size, which is the data's (a recipe states the size once, on the model).

Overlays (``overlays/<name>``, :func:`list_overlays`) are partial configs for a later ``--config``: ``gpu_fast`` (bf16,
channels-last, compiled backbone, fused AdamW), ``multinode`` (DDP over nodes, with the torchrun and SLURM launch
lines), ``shards_*`` (train from ``epfv2 prepare`` shards instead of the folders).
"""

from __future__ import annotations

import difflib
import os
from pathlib import Path
from typing import Any

import yaml

from epfv2_zoo.resources import package_path

#: Where a wheel installs the top-level ``recipes/`` (package data); absent in a clone, where the source folder is read.
_PACKAGED = package_path("recipes", "files")
RECIPES_DIR = _PACKAGED if _PACKAGED.is_dir() else package_path().parent / "recipes"
BASE_KEY = "base"
OVERLAYS = "overlays"
RUNS_DIR = "runs"


def list_recipes() -> list[str]:
    """Names of the packaged recipes (the base files under ``base/`` are not recipes)."""
    return sorted(p.stem for p in RECIPES_DIR.glob("*.yaml"))


def list_overlays() -> list[str]:
    """Names of the packaged overlays (``overlays/<name>``): partial configs given as a later ``--config`` on top of a
    recipe (GPU speed switches, multi-node DDP, shards instead of folders)."""
    return sorted(f"{OVERLAYS}/{p.stem}" for p in (RECIPES_DIR / OVERLAYS).glob("*.yaml"))


def recipe_path(name: str) -> Path:
    """The file of the packaged recipe or overlay ``name``; ``FileNotFoundError`` naming the closest ones otherwise."""
    stem = name[:-5] if name.endswith(".yaml") else name
    path = RECIPES_DIR / f"{stem}.yaml"
    nested = os.sep in stem or "/" in stem
    if nested and stem in list_overlays():
        return path
    if nested or not path.is_file():
        known = list_recipes() + list_overlays()
        close = difflib.get_close_matches(stem, known, n=3, cutoff=0.5)
        hint = f" Did you mean {', '.join(close)}?" if close else ""
        raise FileNotFoundError(f"no recipe file {name!r} and no packaged recipe of that name.{hint} "
                                f"Packaged recipes: {', '.join(known)}")
    return path


def _is_inline(value: str) -> bool:
    return ":" in value or "\n" in value or value.lstrip().startswith("{")


def resolve_recipe(value: str) -> str:
    """A ``--config`` value as a file path: ``value`` itself when it exists (or is inline YAML), else the packaged
    recipe of that name."""
    if Path(value).exists() or _is_inline(value):
        return value
    return str(recipe_path(value))


def _read(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise ValueError(f"recipe {path}: not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"recipe {path}: expected a mapping at the top level")
    return data


def _bases(path: Path, data: dict[str, Any], seen: tuple[Path, ...]) -> list[Path]:
    entries = data.get(BASE_KEY) or []
    if isinstance(entries, str):
        entries = [entries]
    if not isinstance(entries, list) or not all(isinstance(e, str) for e in entries):
        raise ValueError(f"recipe {path}: '{BASE_KEY}' must be a list of base files")
    out = []
    for entry in entries:
        base = (path.parent / (entry if entry.endswith(".yaml") else f"{entry}.yaml")).resolve()
        if not base.is_file():
            raise FileNotFoundError(f"recipe {path}: base {entry!r} not found ({base})")
        if base in seen:
            raise ValueError(f"recipe {path}: base {entry!r} includes itself")
        out.append(base)
    return out


def _layers(path: Path, seen: tuple[Path, ...]) -> list[tuple[Path, dict[str, Any], bool]]:
    """``[(file, its mapping without 'base', whether it had one)]`` in merge order: bases first (recursively), then
    ``path``."""
    data = _read(path)
    layers = []
    for base in _bases(path, data, seen + (path.resolve(),)):
        layers += _layers(base, seen + (path.resolve(),))
    return layers + [(path, {k: v for k, v in data.items() if k != BASE_KEY}, BASE_KEY in data)]


def _derived(name: str, merged: dict[str, Any]) -> dict[str, Any]:
    """The values that follow from the recipe's name (module docstring), where the recipe leaves them unset."""
    extra: dict[str, Any] = {}
    if "default_root_dir" not in (merged.get("trainer") or {}):
        extra["trainer"] = {"default_root_dir": f"{RUNS_DIR}/{name}"}
    model = merged.get("model") or {}
    if isinstance(model, dict) and "class_path" in model and "recipe" not in (model.get("init_args") or {}):
        extra["model"] = {"init_args": {"recipe": name}}
    return extra


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` merged onto ``base`` as jsonargparse merges config files (module docstring)."""
    out = dict(base)
    for key, value in over.items():
        if key.endswith("+") and isinstance(value, list):
            out[key[:-1]] = list(out.get(key[:-1]) or []) + value
        elif isinstance(value, dict) and isinstance(out.get(key), dict) and "class_path" not in value:
            out[key] = merge(out[key], value)
        elif isinstance(value, dict) and isinstance(out.get(key), dict) and \
                value.get("class_path") == out[key].get("class_path"):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def recipe_layers(value: str, derive: bool = True) -> list[str]:
    """The ``--config`` values for one recipe: its base files, the recipe (inline YAML when it has bases), and the
    values derived from its name (``derive``: only for the first ``--config`` of a command line)."""
    resolved = resolve_recipe(value)
    if _is_inline(resolved):
        return [resolved]
    path = Path(resolved)
    layers = _layers(path, ())
    # a file without a base key goes as it is (LightningCLI reads it, relative paths and all); one with a base key
    # goes as its mapping without that key
    out = [yaml.safe_dump(data, sort_keys=False) if had_base else str(p) for p, data, had_base in layers]
    if derive:
        merged: dict[str, Any] = {}
        for _, data, _ in layers:
            merged = merge(merged, data)
        extra = _derived(path.stem, merged)
        if extra:
            out.append(yaml.safe_dump(extra, sort_keys=False))
    return out


def recipe_image_size(recipe: str | dict[str, Any]) -> tuple[int, int]:
    """The input size ``(H, W)`` of a recipe's model (a recipe name or file, or its merged mapping): the model's
    ``overrides.image_size``, else its architecture's. It is the data's too (``epfv2 fit`` gives the DataModule the
    model's size), for tools that read a recipe's data section without building it."""
    from epfv2_zoo.models.registry import get_config

    merged = load_recipe(recipe) if isinstance(recipe, str) else recipe
    init = (merged.get("model") or {}).get("init_args") or {}
    # "epfv2-tiny": the default arch of the zoo's LightningModules (EPFv2Supervised, HeatmapPretrain)
    size = get_config(init.get("arch", "epfv2-tiny"), **(init.get("overrides") or {})).image_size
    return int(size[0]), int(size[1])


def read_layer(layer: str) -> Any:
    """One ``--config`` value of :func:`recipe_layers` (a file, or inline YAML) as its parsed YAML ({} when empty)."""
    return yaml.safe_load(layer if _is_inline(layer) else Path(layer).read_text()) or {}


def load_recipe(value: str) -> dict[str, Any]:
    """The merged mapping of a recipe (bases, the recipe, the derived values)."""
    merged: dict[str, Any] = {}
    for layer in recipe_layers(value):
        merged = merge(merged, {k: v for k, v in read_layer(layer).items() if k != BASE_KEY})
    return merged

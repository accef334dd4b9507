"""Package data: what the zoo reads at run time lives inside the package, found through ``importlib.resources``.

So a non-editable ``pip install`` (a wheel) works like a clone. Folders:

* ``epfv2_zoo/recipes/``: the LightningCLI recipes (:mod:`epfv2_zoo.recipes`);
* ``model_cards/`` at the repository root, installed as the package ``epfv2_zoo.model_cards`` (pyproject's
  ``package-dir`` mapping): one facts file per weight (the records) and the model-card template (:func:`data_folder`);
* ``epfv2_zoo/weights/<name>/``: bundled weights, each a complete Hub-layout repo folder (:mod:`epfv2_zoo.hub.bundled`).

Wheels install as plain files (never zipped), so these are real paths that Lightning, jsonargparse and
huggingface_hub can open; :func:`package_path` says so loudly if that ever stops being true.
"""

from __future__ import annotations

from importlib import resources, util
from pathlib import Path


def package_path(*parts: str) -> Path:
    """The path of ``epfv2_zoo/<parts...>`` in the installed package (it need not exist)."""
    node = resources.files("epfv2_zoo").joinpath(*parts)
    path = Path(str(node))
    if not Path(str(resources.files("epfv2_zoo"))).is_dir():  # e.g. a zip import: no plain files to hand out
        raise RuntimeError(f"epfv2_zoo is not installed as plain files ({node}); reinstall it with pip")
    return path


def data_folder(name: str) -> Path:
    """The folder of the data package ``epfv2_zoo.<name>``: a root-level folder of the repository (``model_cards``)
    that pyproject's ``package-dir`` maps into the package, so a wheel and an editable install carry it.

    The import system says where it lies (what ``importlib.resources`` reads); a clone put on ``sys.path`` without
    installing (or an editable install made before the mapping existed) has no such package, and then the clone's own
    root-level folder is the one meant.
    """
    spec = util.find_spec(f"epfv2_zoo.{name}")
    if spec is not None and spec.submodule_search_locations:
        return Path(next(iter(spec.submodule_search_locations)))
    return package_path().parent / name

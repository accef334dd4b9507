"""Package data: what the zoo reads at run time lives inside the package, found through ``importlib.resources``.

So a non-editable ``pip install`` (a wheel) works like a clone. Folders (all inside ``epfv2_zoo/``):

* ``recipes/``: the LightningCLI recipes (:mod:`epfv2_zoo.recipes`);
* ``hub/model_cards/``: one facts file per weight name (the records) and the model-card template;
* ``weights/<name>/``: bundled weights, each a complete Hub-layout repo folder (:mod:`epfv2_zoo.hub.bundled`).

Wheels install as plain files (never zipped), so these are real paths that Lightning, jsonargparse and
huggingface_hub can open; :func:`package_path` says so loudly if that ever stops being true.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def package_path(*parts: str) -> Path:
    """The path of ``epfv2_zoo/<parts...>`` in the installed package (it need not exist)."""
    node = resources.files("epfv2_zoo").joinpath(*parts)
    path = Path(str(node))
    if not Path(str(resources.files("epfv2_zoo"))).is_dir():  # e.g. a zip import: no plain files to hand out
        raise RuntimeError(f"epfv2_zoo is not installed as plain files ({node}); reinstall it with pip")
    return path

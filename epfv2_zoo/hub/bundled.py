"""Weights bundled inside the package: ``epfv2_zoo/weights/<name>/``, each a complete Hub-layout repo folder.

A ``bundled`` record (:mod:`epfv2_zoo.hub.records`) pins the sha256 of every repo file and, as ``revision``, the
content id of the whole folder (:func:`~epfv2_zoo.hub.local_repo.folder_commit`; a test keeps the two in step).
:func:`epfv2_zoo.load` reads the files straight from the package with each sha256 checked and strict safetensors,
so a fresh machine with no network loads them without training, and nothing is written into the user's Hugging Face
cache (a repo that does not exist on the Hub has no place there).

To bundle new weights: ``epfv2 publish CKPT --name ARCH.TAG --out epfv2_zoo/weights/ARCH.TAG --bundle`` prints the
record lines (status, revision, sha256) to paste into ``model_cards/ARCH.TAG.yaml``.
"""

from __future__ import annotations

from pathlib import Path

from epfv2_zoo.hub.errors import RepoFormatError
from epfv2_zoo.hub.records import REPO_FILES
from epfv2_zoo.resources import package_path

WEIGHTS_DIR = package_path("weights")


def bundled_folder(name: str) -> Path:
    """``epfv2_zoo/weights/<name>``; :class:`RepoFormatError` when the package lacks one of its repo files."""
    folder = WEIGHTS_DIR / name
    missing = [f for f in REPO_FILES if not (folder / f).is_file()]
    if missing:
        raise RepoFormatError(f"the bundled weights {name!r} are missing {missing} in {folder}: this epfv2_zoo install "
                              "is broken; reinstall it (`pip install --force-reinstall epfv2_zoo`)")
    return folder

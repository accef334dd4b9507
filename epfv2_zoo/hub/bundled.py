"""Weights bundled inside the package: ``epfv2_zoo/weights/<name>/``, each a complete Hub-layout repo folder.

A ``bundled`` record (:mod:`epfv2_zoo.hub.records`) pins the commit that
:func:`~epfv2_zoo.hub.local_repo.install_to_cache` gives its folder and the sha256 of every file.
:func:`epfv2_zoo.load` installs the folder into the Hugging Face cache under that commit (once; no branch is moved)
and then reads it exactly as a downloaded repo: ``hf_hub_download`` from the cache, each sha256 checked against the
record, strict safetensors. A fresh machine with an empty cache and no network therefore loads it without training.

To bundle new weights: ``epfv2 publish CKPT --name NAME --out epfv2_zoo/weights/NAME --bundle`` prints the record
lines (status, revision, sha256) to paste into ``model_cards/NAME.yaml``.
"""

from __future__ import annotations

from pathlib import Path

from epfv2_zoo.hub.errors import RepoFormatError
from epfv2_zoo.hub.local_repo import cached_revisions, folder_commit, install_to_cache, repo_cache_folder
from epfv2_zoo.hub.records import REPO_FILES, WeightRecord
from epfv2_zoo.resources import package_path

WEIGHTS_DIR = package_path("weights")


def bundled_folder(name: str) -> Path:
    """``epfv2_zoo/weights/<name>``; :class:`RepoFormatError` when the package lacks it."""
    folder = WEIGHTS_DIR / name
    missing = [f for f in REPO_FILES if not (folder / f).is_file()]
    if missing:
        raise RepoFormatError(f"the bundled weights {name!r} are missing {missing} in {folder}: this epfv2_zoo install "
                              "is broken; reinstall it (`pip install --force-reinstall epfv2_zoo`)")
    return folder


def install_bundled(record: WeightRecord, cache_dir: str | Path | None = None) -> str:
    """Make the bundled folder of ``record`` available in the HF cache at ``record.revision``; the commit.

    Does nothing when that snapshot is already complete. Raises :class:`RepoFormatError` when the packaged files do
    not give the pinned commit (the package data was changed after the record was written).
    """
    if record.status != "bundled" or record.revision is None:
        raise ValueError(f"{record.name} is not a bundled record (status {record.status!r})")
    _, snapshots = cached_revisions(record.repo_id, cache_dir)
    snapshot = repo_cache_folder(record.repo_id, cache_dir) / "snapshots" / record.revision
    if record.revision in snapshots and all((snapshot / f).is_file() for f in REPO_FILES):
        return record.revision
    folder = bundled_folder(record.name)
    expected = folder_commit(folder)
    if expected != record.revision:
        raise RepoFormatError(f"the bundled folder {folder} gives commit {expected}, but the record {record.source} "
                              f"pins {record.revision}: the package data and its record disagree")
    return install_to_cache(folder, record.repo_id, revision_name=None, cache_dir=cache_dir)

"""A local Hub: install a repo folder into the Hugging Face cache so ``hf_hub_download`` finds it offline.

The layout is huggingface_hub's own (``models--<org>--<name>/blobs/<id>``, ``snapshots/<commit>/<file>`` linking
to the blob, ``refs/<branch>`` holding the commit), so ``hf_hub_download(..., local_files_only=True)`` or
``HF_HUB_OFFLINE=1``, ``try_to_load_from_cache`` and ``scan_cache_dir`` all see it exactly as a downloaded repo.
Blob ids follow the Hub's ETags: the sha256 of the content for LFS files (``*.safetensors``), the git blob sha1
for the small text files. The commit id is a sha1 over the file names and blob ids: deterministic, but a *local*
commit that the Hub does not know (push with :func:`epfv2_zoo.hub.publish.push_folder` to get a real one).

We write the layout ourselves because huggingface_hub has no public "add a local folder to the cache" call; the
tests check the result with huggingface_hub's own readers.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

from epfv2_zoo.hub.errors import RepoFormatError

#: Suffixes the Hub stores through LFS (ETag = sha256); others are plain git blobs (ETag = git sha1).
LFS_SUFFIXES = (".safetensors", ".bin", ".pt", ".onnx")


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def git_blob_sha1(data: bytes) -> str:
    """The git object id of a blob with these bytes (what the Hub returns as ETag for non-LFS files)."""
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


def default_cache_dir() -> Path:
    """The hub cache huggingface_hub uses (``HF_HUB_CACHE``, else ``HF_HOME/hub``, else ``~/.cache/...``)."""
    from huggingface_hub import constants

    return Path(constants.HF_HUB_CACHE)


def repo_cache_folder(repo_id: str, cache_dir: str | Path | None = None) -> Path:
    """``<cache>/models--<org>--<name>`` for a model repo."""
    from huggingface_hub.file_download import repo_folder_name

    return Path(cache_dir or default_cache_dir()) / repo_folder_name(repo_id=repo_id, repo_type="model")


def install_to_cache(folder: str | Path, repo_id: str, revision_name: str | None = "main",
                     cache_dir: str | Path | None = None) -> str:
    """Install every file of ``folder`` as one commit of model repo ``repo_id`` in the HF cache.

    Args:
        folder: a repo folder (flat or nested; every regular file is included).
        repo_id: ``org/name``.
        revision_name: the branch (or tag) name that will point to the commit (``refs/<revision_name>``); None
            writes no ref (the snapshot is then found by its commit only).
        cache_dir: the hub cache (default: huggingface_hub's, honouring ``HF_HUB_CACHE`` / ``HF_HOME``).

    Returns:
        The 40-hex local commit id (a valid ``revision=`` for ``hf_hub_download`` and :func:`epfv2_zoo.load`).
    """
    folder = Path(folder)
    if repo_id.count("/") != 1 or not all(repo_id.split("/")):
        raise ValueError(f"repo_id must be 'org/name', got {repo_id!r}")
    if revision_name is not None and (not revision_name or revision_name.startswith("/")
                                      or ".." in revision_name.split("/")):
        raise ValueError(f"bad revision name {revision_name!r}")
    files, blob_ids = _folder_blobs(folder)
    commit = _commit_of(blob_ids)

    storage = repo_cache_folder(repo_id, cache_dir)
    (storage / "blobs").mkdir(parents=True, exist_ok=True)
    (storage / "refs").mkdir(parents=True, exist_ok=True)
    snapshot = storage / "snapshots" / commit
    for p in files:
        rel = p.relative_to(folder).as_posix()
        blob = storage / "blobs" / blob_ids[rel]
        if not blob.exists():
            tmp = blob.with_suffix(".incomplete")
            shutil.copyfile(p, tmp)
            os.replace(tmp, blob)
        pointer = snapshot / rel
        pointer.parent.mkdir(parents=True, exist_ok=True)
        if pointer.exists() or pointer.is_symlink():
            pointer.unlink()
        try:  # relative symlink, as huggingface_hub makes them
            pointer.symlink_to(os.path.relpath(blob, pointer.parent))
        except OSError:  # file systems without symlinks: huggingface_hub then copies too
            shutil.copyfile(blob, pointer)
    if revision_name is not None:
        ref = storage / "refs" / revision_name
        ref.parent.mkdir(parents=True, exist_ok=True)
        ref.write_text(commit)  # no trailing newline: huggingface_hub reads the file verbatim
    return commit


def _folder_blobs(folder: Path) -> tuple[list[Path], dict[str, str]]:
    """The files of ``folder`` (hidden ones skipped) and ``{relative name: Hub blob id}``."""
    if not folder.is_dir():
        raise RepoFormatError(f"{folder} is not a folder")
    files = sorted(p for p in folder.rglob("*") if p.is_file() and not p.name.startswith("."))
    if not files:
        raise RepoFormatError(f"{folder} holds no files to install")
    blob_ids = {}
    for p in files:
        rel = p.relative_to(folder).as_posix()
        blob_ids[rel] = file_sha256(p) if p.suffix in LFS_SUFFIXES else git_blob_sha1(p.read_bytes())
    return files, blob_ids


def _commit_of(blob_ids: dict[str, str]) -> str:
    return hashlib.sha1("".join(f"{name}\0{bid}\n" for name, bid in sorted(blob_ids.items())).encode()).hexdigest()


def folder_commit(folder: str | Path) -> str:
    """The local commit id :func:`install_to_cache` gives ``folder`` (without installing anything)."""
    return _commit_of(_folder_blobs(Path(folder))[1])


def cached_revisions(repo_id: str, cache_dir: str | Path | None = None) -> tuple[dict[str, str], list[str]]:
    """``({ref name: commit}, [snapshot commits])`` of a repo in the cache (empty when the repo is not cached)."""
    storage = repo_cache_folder(repo_id, cache_dir)
    refs = {p.relative_to(storage / "refs").as_posix(): p.read_text().strip()
            for p in (storage / "refs").rglob("*") if p.is_file()} if (storage / "refs").is_dir() else {}
    snaps = sorted(p.name for p in (storage / "snapshots").iterdir()) if (storage / "snapshots").is_dir() else []
    return refs, snaps

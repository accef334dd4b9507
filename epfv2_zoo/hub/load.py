"""``epfv2_zoo.load``: an EPFv2 with its weights, default rig and provenance, from the Hub or a local folder.

``load(name_or_path, revision=None)`` accepts

* a weight name ``arch.tag`` (``epfv2_zoo.list_models(pretrained=True)``, e.g. ``"epfv2-small.synth"``), or a bare
  architecture name meaning its default tag (``"epfv2-small"``; :func:`epfv2_zoo.hub.records.get_record`). A
  ``bundled`` record's folder ships inside the package and is read from there (offline, no training; nothing is
  written to the Hugging Face cache). A ``published`` record: its Hub repo at its pinned revision, through the cache.
  Either way each file's sha256 is checked against the record. A planned weight or a local-only record has no pinned
  revision: ``load`` then reads the repo's ``main`` from the local Hugging Face cache only (where ``epfv2 publish
  --install`` puts locally trained weights) and says so when it is not there;
* ``"hf-hub:org/repo"`` or ``"hf-hub:org/repo@revision"`` (a branch, tag or commit; default ``main``);
* a local folder in the repo layout (``config.json``, ``model.safetensors``, ``rig.json``; see
  :mod:`epfv2_zoo.hub.repo_config`).

It returns the network in eval mode with two attributes: ``model.default_rig`` (the
:class:`~epfv2_zoo.geometry.rig.Rig` of ``rig.json``) and ``model.hub_info`` (a :class:`HubInfo`: where the files
came from, the resolved commit, their sha256, whether they were verified against a pinned record, the parsed
``config.json`` with metrics and license). Weights load strictly from safetensors (never pickle).

Offline use and mirrors (all downloads go through one ``huggingface_hub.snapshot_download`` and its cache):

* ``HF_HUB_OFFLINE=1``: no network at all; files come from the cache (``HF_HUB_CACHE``, else ``HF_HOME/hub``,
  else ``~/.cache/huggingface/hub``, or ``cache_dir=``). Fill the cache on a connected machine with
  ``hf download epfv2-zoo/epfv2-r18 --revision <sha>`` and copy it over, or install a folder with
  :func:`epfv2_zoo.hub.install_to_cache`.
* ``HF_ENDPOINT=https://hf-mirror.example.org``: a self-hosted Hub mirror (any server speaking the Hub's file API,
  e.g. ``olah``); pinned revisions and sha256 checks work the same.
* A local folder needs neither.

Errors are :class:`~epfv2_zoo.hub.errors.HubError` subclasses whose messages say what to do: unknown name (with
the closest names), Hub unreachable with nothing cached, revision not found, hash mismatch, weights that do not
fit the config, a record that is not yet trained.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from epfv2_zoo.hub.errors import (
    OFFLINE_HELP,
    HashMismatchError,
    HubUnreachableError,
    NotYetTrainedError,
    RepoFormatError,
    RevisionNotFoundError,
    UnknownModelError,
)
from epfv2_zoo.hub.local_repo import cached_revisions, file_sha256
from epfv2_zoo.hub.records import REPO_FILES, WeightRecord, get_record, is_weight_name, list_weights
from epfv2_zoo.hub.repo_config import RepoConfig, inference_config
from epfv2_zoo.hub.weights import load_state_checked, read_weights

HF_HUB_PREFIX = "hf-hub:"


@dataclass
class HubInfo:
    """Provenance of a loaded model.

    Attributes:
        source: ``"folder"``, ``"bundled"`` (shipped in the package, read from there), ``"hub"`` (pinned
            record or ``hf-hub:`` id, possibly served from the cache) or ``"cache"`` (an unpublished record's local
            install, read with ``local_files_only``).
        name: the weight name (``config.json``'s ``name``).
        repo_id: the Hub repo (None for a folder).
        revision: the revision asked for (None for a folder).
        commit: the resolved commit of the files (None for a folder).
        folder: where the files lie on disk.
        sha256: each file's sha256.
        verified: True when every sha256 matched a pinned record.
        config: the parsed ``config.json`` (metrics, training data, license).
        record: the weight record, when loaded by name.
    """

    source: str
    name: str
    repo_id: str | None
    revision: str | None
    commit: str | None
    folder: Path
    sha256: dict[str, str]
    verified: bool
    config: RepoConfig
    record: WeightRecord | None = None
    notes: list[str] = field(default_factory=list)


def load(name_or_path: str | os.PathLike, revision: str | None = None, *, cache_dir: str | os.PathLike | None = None,
         map_location: str | torch.device = "cpu", strict: bool = True):
    """Build an EPFv2 with its published weights (see the module docstring for the accepted names).

    Args:
        name_or_path: a weight name, ``hf-hub:org/repo[@revision]`` or a local repo folder.
        revision: a branch, tag or commit overriding the record's pinned one (not for folders).
        cache_dir: the Hugging Face hub cache (default: huggingface_hub's).
        map_location: device the weights are read to (the model is moved there too).
        strict: refuse missing / unexpected weight keys (shape mismatches are always refused).

    Returns:
        The ``EPFv2`` network in eval mode with ``default_rig`` and ``hub_info`` attributes.
    """
    target = os.fspath(name_or_path)
    path_like = isinstance(name_or_path, os.PathLike) or "/" in target or os.sep in target or target.startswith(".")
    if Path(target).is_dir() and not path_like and is_weight_name(target):
        # a registered name always means the registered weights; a folder of the same name is reached as a path
        warnings.warn(f"{target!r} is a weight name and a folder here: loading the registered weights (write "
                      f"'./{target}' for the folder)", stacklevel=2)
    elif Path(target).is_dir():
        if revision is not None:
            raise ValueError(f"{target} is a local folder: it has no revisions (got revision={revision!r})")
        files = {f: Path(target) / f for f in REPO_FILES}
        for f, p in files.items():
            if not p.is_file():
                raise RepoFormatError(f"{target} is not an epfv2_zoo repo folder: {f} is missing "
                                      f"(a repo folder holds {', '.join(REPO_FILES)})")
        info = dict(source="folder", repo_id=None, revision=None, commit=None, record=None)
        return _build(files, info, map_location, strict)
    if target.startswith(HF_HUB_PREFIX):
        repo_id, _, rev = target[len(HF_HUB_PREFIX):].partition("@")
        if rev and revision and rev != revision:
            raise ValueError(f"{target!r} names revision {rev!r} but revision={revision!r} was passed")
        _check_repo_id(repo_id, target)
        rev = revision or rev or "main"
        files, commit = _fetch(repo_id, rev, cache_dir, local_only=False)
        info = dict(source="hub", repo_id=repo_id, revision=rev, commit=commit, record=None)
        return _build(files, info, map_location, strict)
    if not is_weight_name(target) and ("/" in target or os.sep in target):
        raise UnknownModelError(f"{target!r} is neither an existing folder nor a weight name; for a Hub repo write "
                                f"'hf-hub:{target}' (optionally '@<revision>')")
    record = get_record(target)
    if record.status == "bundled" and revision in (None, record.revision):
        from epfv2_zoo.hub.bundled import bundled_folder

        folder = bundled_folder(record.name)
        files = {f: folder / f for f in REPO_FILES}
        _verify(files, record)
        info = dict(source="bundled", repo_id=record.repo_id, revision=record.revision, commit=record.revision,
                    record=record, verified=True)
        return _build(files, info, map_location, strict)
    if record.status in ("bundled", "published"):
        rev = revision or record.revision
        files, commit = _fetch(record.repo_id, rev, cache_dir, local_only=False)
        info = dict(source="hub", repo_id=record.repo_id, revision=rev, commit=commit, record=record)
        if rev == record.revision:
            _verify(files, record)
            info["verified"] = True
        return _build(files, info, map_location, strict)
    rev = revision or "main"
    try:
        files, commit = _fetch(record.repo_id, rev, cache_dir, local_only=True)
    except HubUnreachableError:
        raise NotYetTrainedError(_not_available_message(record, rev, cache_dir)) from None
    info = dict(source="cache", repo_id=record.repo_id, revision=rev, commit=commit, record=record,
                notes=[f"record status is {record.status!r}: loaded the unpinned local install at {rev!r}"])
    return _build(files, info, map_location, strict)


def _not_available_message(record: WeightRecord, rev: str, cache_dir: Any) -> str:
    from epfv2_zoo.hub.local_repo import repo_cache_folder

    where = repo_cache_folder(record.repo_id, cache_dir)
    if record.status == "not yet trained":
        head = (f"{record.name!r} is not yet trained: no weights for it exist anywhere (it is a planned weight; "
                f"nothing is published on the Hub at {record.repo_id!r})")
    else:
        head = f"{record.name!r} is a local-only model (never pushed to the Hub)"
    return (f"{head}, and no local install of {record.repo_id}@{rev} is in the cache ({where}). Train it with its "
            "recipe (`epfv2 fit --config ...`) and publish it locally with `epfv2 publish CHECKPOINT --name "
            f"{record.name} --repo-id {record.repo_id} --install`. Available now: the "
            f"weights {list_weights(loadable=True)} (`epfv2_zoo.load(NAME)`), and "
            f"`epfv2_zoo.create_model({record.architecture!r})` (random weights).")


def _check_repo_id(repo_id: str, target: str) -> None:
    if repo_id.count("/") != 1 or not all(repo_id.split("/")):
        raise UnknownModelError(f"{target!r}: a Hub id is 'hf-hub:org/name[@revision]'")


def _fetch(repo_id: str, revision: str, cache_dir: Any, local_only: bool) -> tuple[dict[str, Path], str]:
    """Download (or find in the cache) the repo files at one commit in ONE ``snapshot_download`` (``allow_patterns``:
    the repo files and nothing else); ``({file: path}, commit)``. Revision resolution, ETags and the cache are
    huggingface_hub's."""
    from huggingface_hub import constants, snapshot_download
    from huggingface_hub import errors as hf_errors

    offline = local_only or (constants.is_offline_mode() if hasattr(constants, "is_offline_mode")
                             else constants.HF_HUB_OFFLINE)
    try:
        folder = Path(snapshot_download(repo_id, revision=revision, cache_dir=cache_dir, local_files_only=local_only,
                                        allow_patterns=list(REPO_FILES)))
    except hf_errors.LocalEntryNotFoundError as e:
        refs, snaps = cached_revisions(repo_id, cache_dir)
        if (refs or snaps) and revision not in refs and revision not in snaps:
            raise RevisionNotFoundError(
                f"revision {revision!r} of {repo_id} is not in the local cache (cached branches/tags: "
                f"{sorted(refs) or 'none'}; cached commits: {snaps}). "
                + ("Offline mode is on, so the Hub was not asked." if offline else "")) from None
        if offline:
            raise HubUnreachableError(
                f"{repo_id}@{revision}: offline mode (HF_HUB_OFFLINE=1 or a local-only record) and the files are not "
                f"in the cache {cache_dir or constants.HF_HUB_CACHE}. {OFFLINE_HELP}") from None
        raise HubUnreachableError(
            f"could not reach the Hub at {constants.ENDPOINT} for {repo_id}@{revision} and the files are not in the "
            f"cache {cache_dir or constants.HF_HUB_CACHE} ({e.__cause__ or e}). {OFFLINE_HELP}") from None
    except hf_errors.RevisionNotFoundError:
        raise RevisionNotFoundError(f"revision {revision!r} does not exist in {repo_id} on {constants.ENDPOINT}; "
                                    "pass an existing branch, tag or commit sha") from None
    except hf_errors.RepositoryNotFoundError:
        if revision != "main" and _serves_main(repo_id):
            # some mirrors (olah) answer "repo not found" for a revision they do not have
            raise RevisionNotFoundError(f"revision {revision!r} does not exist in {repo_id} on {constants.ENDPOINT} "
                                        "(its main branch does); pass an existing branch, tag or commit sha") from None
        raise UnknownModelError(f"the Hub at {constants.ENDPOINT} has no repo {repo_id!r} (or it is private: log in "
                                "with `hf auth login` / HF_TOKEN)") from None
    missing = [f for f in REPO_FILES if not (folder / f).is_file()]
    if missing:
        raise RepoFormatError(f"{repo_id}@{revision} has no {', '.join(missing)}: not an epfv2_zoo repo "
                              f"(expected {', '.join(REPO_FILES)})")
    return {f: folder / f for f in REPO_FILES}, folder.name


def _serves_main(repo_id: str) -> bool:
    """Whether the endpoint serves ``config.json`` of ``repo_id`` at ``main`` (metadata only, nothing downloaded)."""
    from huggingface_hub import get_hf_file_metadata, hf_hub_url
    from huggingface_hub import errors as hf_errors

    try:
        get_hf_file_metadata(hf_hub_url(repo_id, REPO_FILES[0], revision="main"))
        return True
    except (hf_errors.HfHubHTTPError, OSError, ValueError):
        return False


def _verify(files: dict[str, Path], record: WeightRecord) -> None:
    for fname, path in files.items():
        expected = record.files[fname]
        got = file_sha256(path)
        if got != expected:
            raise HashMismatchError(
                f"{record.name}: {fname} has sha256 {got}, but the record pins {expected} (revision "
                f"{record.revision}). The cached file {path} is corrupt or was replaced: delete it (or run "
                f"`hf cache rm model/{record.repo_id}`) and load again; if the mismatch persists, the record is stale.")


def _build(files: dict[str, Path], info: dict[str, Any], map_location: Any, strict: bool):
    from epfv2_zoo.geometry.rig import Rig
    from epfv2_zoo.models.build import build_epfv2
    from epfv2_zoo.models.provenance import Provenance

    repo = RepoConfig.load(files["config.json"])
    record = info.get("record")
    if record is not None and repo.architecture != record.architecture:
        raise RepoFormatError(f"{record.name}: config.json says architecture {repo.architecture!r} but the record "
                              f"says {record.architecture!r}")
    rig = Rig.load(files["rig.json"])
    if record is not None and rig.name != record.rig:
        raise RepoFormatError(f"{record.name}: rig.json is rig {rig.name!r} but the record says {record.rig!r}")
    if rig.num_views != repo.model.num_views or rig.channels != repo.model.backbone.in_chans:
        raise RepoFormatError(f"{files['rig.json']}: {rig.num_views} views / {rig.channels} channels, but the model "
                              f"takes {repo.model.num_views} / {repo.model.backbone.in_chans}")
    model = build_epfv2(inference_config(repo.model))
    # a float16 file is cast to the float32 parameters by load_state_dict's copy
    load_state_checked(model, read_weights(files["model.safetensors"], map_location, dtype=repo.weights_dtype),
                       str(files["model.safetensors"]), strict=strict)
    model.to(map_location).eval()
    model.default_rig = rig
    hub_info = HubInfo(
        source=info["source"], name=repo.name, repo_id=info["repo_id"], revision=info["revision"],
        commit=info["commit"], folder=files["config.json"].parent,
        sha256={f: file_sha256(p) for f, p in files.items()}, verified=info.get("verified", False), config=repo,
        record=record, notes=info.get("notes", []))
    model.hub_info = hub_info
    where = f"{info['repo_id']}@{info['commit']}" if info["repo_id"] else str(files["config.json"].parent)
    model.provenance = Provenance(source=info["source"], name=repo.name, weights=f"trained weights from {where}",
                                  hub=hub_info, notes=list(hub_info.notes))
    return model

"""Publish trained weights as a Hub repo folder, optionally push it in one commit or install it locally.

* :func:`read_checkpoint` reads a Lightning checkpoint written by ``epfv2_zoo.train`` (``torch.load`` with
  ``weights_only=True``: a dict with ``"state_dict"`` = ``{"model.<param>": tensor}`` and ``"epfv2"`` =
  ``{"model_config", "rig", "metrics", "recipe"}``); the ``model.`` prefix is stripped explicitly, any
  ``teacher.`` keys are dropped (an ALS teacher never ships with its student), any other prefix is an error.
* :func:`publish_model` writes ``config.json``, ``model.safetensors``, ``rig.json`` and ``README.md`` (the card,
  checked after rendering) for an in-memory model; :func:`publish_checkpoint` does the same from a checkpoint file
  (``epfv2 demo --train`` uses it).
* :func:`push_folder` creates the Hub repo (``exist_ok``) and uploads the folder in ONE commit
  (``HfApi.create_commit``), returning the commit sha to pin in the weight record (:func:`record_update`).
* :func:`epfv2_zoo.hub.local_repo.install_to_cache` makes the folder loadable offline by its repo id.
"""

from __future__ import annotations

import dataclasses
import json
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

from epfv2_zoo.hub.card import check_card, render_card
from epfv2_zoo.hub.errors import RepoFormatError
from epfv2_zoo.hub.local_repo import file_sha256
from epfv2_zoo.hub.records import (
    DINOV3_LICENSE_LINK,
    DINOV3_LICENSE_NAME,
    REPO_FILES,
    get_record,
    is_weight_name,
    load_facts,
)
from epfv2_zoo.hub.repo_config import (WEIGHTS_DTYPES, LicenseInfo, MetricsInfo, RepoConfig, TrainingInfo,
                                       architecture_of)
from epfv2_zoo.hub.weights import load_state_checked, read_weights, save_weights

CARD_FILE = "README.md"
#: The LightningCLI config of the training run, uploaded beside the weights as the card's provenance (optional).
RUN_CONFIG_FILE = "config.yaml"
MODEL_PREFIX = "model."
TEACHER_PREFIX = "teacher."


@dataclass
class Checkpoint:
    """What :func:`read_checkpoint` extracts: the student's state dict (prefix stripped) and its metadata."""

    state_dict: dict[str, torch.Tensor]
    model_config: Any  # EPFv2Config
    rig: Any  # Rig | None
    metrics: dict[str, float] = field(default_factory=dict)
    recipe: str | None = None
    dropped_teacher_keys: int = 0
    run_config: str | None = None  # the LightningCLI config (YAML) of the training run
    weights_dtype: str = WEIGHTS_DTYPES[0]  # how its floating-point weights are stored (a republish keeps it)


@dataclass
class PublishedFolder:
    """A written repo folder: its path, each file's sha256 and the parsed ``config.json``."""

    path: Path
    sha256: dict[str, str]
    config: RepoConfig


def read_checkpoint(path: str | Path) -> Checkpoint:
    """Read a training checkpoint (format: module docstring); :class:`RepoFormatError` on anything else."""
    from epfv2_zoo.geometry.rig import Rig
    from epfv2_zoo.models.config import EPFv2Config

    try:
        ckpt = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as e:  # pickle errors for objects weights_only refuses, truncated files, ...
        raise RepoFormatError(f"{path}: not a checkpoint readable with torch.load(weights_only=True): {e}") from None
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt or "epfv2" not in ckpt:
        keys = sorted(ckpt) if isinstance(ckpt, dict) else type(ckpt).__name__
        raise RepoFormatError(f"{path}: expected an epfv2_zoo training checkpoint with 'state_dict' and 'epfv2' "
                              f"entries, got {keys}")
    meta = ckpt["epfv2"]
    need = {"model_config", "rig", "metrics", "recipe"}
    if not isinstance(meta, dict) or not need <= set(meta):
        raise RepoFormatError(f"{path}: 'epfv2' must hold {sorted(need)}, got {sorted(meta) if isinstance(meta, dict) else meta!r}")
    state, teacher, other = {}, 0, []
    for key, value in ckpt["state_dict"].items():
        if key.startswith(MODEL_PREFIX):
            state[key[len(MODEL_PREFIX):]] = value
        elif key.startswith(TEACHER_PREFIX):
            teacher += 1
        else:
            other.append(key)
    if other:
        raise RepoFormatError(f"{path}: state_dict keys outside 'model.' / 'teacher.': {other[:8]}"
                              f"{' ...' if len(other) > 8 else ''}; only the student network ('model.') is published")
    if not state:
        raise RepoFormatError(f"{path}: the state_dict has no 'model.' keys (no student network to publish)")
    if teacher:
        warnings.warn(f"{path}: dropped {teacher} 'teacher.' keys: only the student is published", stacklevel=2)
    try:
        cfg = EPFv2Config.from_dict(meta["model_config"])
        rig = Rig.from_dict(meta["rig"], source=f"{path}: epfv2.rig") if meta["rig"] is not None else None
    except ValueError as e:
        raise RepoFormatError(f"{path}: {e}") from None
    metrics = meta["metrics"] or {}
    if not isinstance(metrics, dict) or not all(
            isinstance(k, str) and isinstance(v, (int, float)) and not isinstance(v, bool) for k, v in metrics.items()):
        raise RepoFormatError(f"{path}: epfv2.metrics must map names to numbers, got {metrics!r}")
    run_config = meta.get("run_config")
    if run_config is not None and not isinstance(run_config, str):
        raise RepoFormatError(f"{path}: epfv2.run_config must be YAML text, got {type(run_config).__name__}")
    return Checkpoint(state_dict=state, model_config=cfg, rig=rig, metrics={k: float(v) for k, v in metrics.items()},
                      recipe=meta["recipe"], dropped_teacher_keys=teacher, run_config=run_config)


def read_repo_folder(path: str | Path) -> Checkpoint:
    """A published repo folder (``config.json``, ``model.safetensors``, ``rig.json``, optional ``config.yaml``) read
    as a :class:`Checkpoint`, so that :func:`publish_checkpoint` republishes it (e.g. with re-measured metrics).
    :class:`RepoFormatError` when a file is missing or unreadable."""
    from epfv2_zoo.geometry.rig import Rig

    folder = Path(path)
    missing = [f for f in REPO_FILES if not (folder / f).is_file()]
    if missing:
        raise RepoFormatError(f"{folder} is not a published repo folder: {', '.join(missing)} missing")
    repo = RepoConfig.load(folder / "config.json")
    run_config = folder / RUN_CONFIG_FILE
    return Checkpoint(state_dict=read_weights(folder / "model.safetensors", dtype=repo.weights_dtype),
                      model_config=repo.model, rig=Rig.load(folder / "rig.json"), recipe=repo.training.recipe,
                      run_config=run_config.read_text() if run_config.is_file() else None,
                      weights_dtype=repo.weights_dtype)


def as_metrics_info(metrics: MetricsInfo | dict[str, float] | None, dataset: str | None = None,
                    command: str | None = None) -> MetricsInfo:
    """``metrics`` as a :class:`MetricsInfo` (a plain ``{name: value}`` takes ``dataset`` and ``command``)."""
    if isinstance(metrics, MetricsInfo):
        if dataset or command:
            return MetricsInfo(**{**dataclasses.asdict(metrics), "dataset": dataset or metrics.dataset,
                                  "command": command or metrics.command})
        return metrics
    return MetricsInfo(values=dict(metrics or {}), dataset=dataset, command=command)


def _license_for(cfg: Any, teacher: str | None) -> LicenseInfo:
    """Apache-2.0, unless the backbone or the teacher (any name :func:`get_record` resolves, planned weights
    included) derives from DINOv3 (then DINOv3's terms)."""
    from epfv2_zoo.models.backbones import get_backbone_spec

    dino = get_backbone_spec(cfg.backbone.name).license == DINOV3_LICENSE_NAME
    if teacher is not None and is_weight_name(teacher):
        dino = dino or get_record(teacher).license_name == DINOV3_LICENSE_NAME
    if dino:
        return LicenseInfo(id="other", name=DINOV3_LICENSE_NAME, link=DINOV3_LICENSE_LINK)
    return LicenseInfo()


def publish_model(model: nn.Module, rig: Any, out_dir: str | Path, name: str,
                  metrics: MetricsInfo | dict[str, float] | None = None, *, metrics_dataset: str | None = None,
                  metrics_command: str | None = None, training_data: str | None = None, recipe: str | None = None,
                  teacher: str | None = None, repo_id: str | None = None, bundle: bool = False,
                  run_config: str | None = None, weights_dtype: str = WEIGHTS_DTYPES[0]) -> PublishedFolder:
    """Write the repo folder of an in-memory EPFv2 (the student only) to ``out_dir``.

    Args:
        model: the trained ``EPFv2`` (its ``cfg`` becomes ``config.json``'s ``model``).
        rig: the default :class:`~epfv2_zoo.geometry.rig.Rig` it was trained with (``rig.json``).
        out_dir: the folder to write (created; existing repo files are overwritten).
        name: the weight name ``arch.tag``; when a record or planned weight of that name exists, its facts fill the
            card and the defaults below, and its architecture must match the model's.
        metrics: measured metrics: a :class:`MetricsInfo` (values, baselines, units, split, dataset, command; what
            ``epfv2 evaluate --out`` writes), or ``{name: value}`` with ``metrics_dataset`` and ``metrics_command``.
        training_data, teacher: provenance (defaults: the record's; without a record ``training_data`` is required).
        recipe: the training recipe (path or name).
        repo_id: the Hub repo shown in the card (default: the record's).
        bundle: the folder is to ship inside the package (the card says so).
        run_config: the LightningCLI config (YAML) of the training run, written as ``config.yaml`` and linked from
            the card.
        weights_dtype: how ``model.safetensors`` stores the floating-point weights (``float16`` halves the file;
            :func:`epfv2_zoo.load` casts them back to float32). Measure the card's metrics on the published folder,
            then republish it with them (``epfv2 publish FOLDER --metrics-file ...``), so that they are the numbers
            of the stored weights.
    """
    cfg = model.cfg
    record = load_facts().get(name)
    architecture = architecture_of(cfg, record.overrides if record else None)
    if record is not None and record.architecture != architecture:
        with_overrides = f" with the overrides {record.overrides}" if record.overrides else ""
        raise RepoFormatError(f"the record {name!r} is architecture {record.architecture!r}{with_overrides}, but the "
                              f"model's config is {architecture!r}; publish it under another name")
    teacher = teacher if teacher is not None else (record.teacher if record else None)
    data = training_data or (record.training_data if record else None)
    if not data:
        raise ValueError(f"no record named {name!r}: pass training_data= (what the weights were trained on)")
    if rig.num_views != cfg.num_views or rig.channels != cfg.backbone.in_chans:
        raise ValueError(f"rig {rig.name!r} has {rig.num_views} views / {rig.channels} channels, the model takes "
                         f"{cfg.num_views} / {cfg.backbone.in_chans}")
    repo = RepoConfig(
        name=name, architecture=architecture, model=cfg,
        training=TrainingInfo(data=data, rig=rig.name, recipe=recipe, teacher=teacher),
        metrics=as_metrics_info(metrics, metrics_dataset, metrics_command),
        license=_license_for(cfg, teacher), weights_dtype=weights_dtype)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    repo.save(out / "config.json")
    save_weights(model, out / "model.safetensors", weights_dtype)
    rig.save(out / "rig.json")
    if run_config is not None:
        (out / RUN_CONFIG_FILE).write_text(repeatable_run_config(run_config))
    elif (out / RUN_CONFIG_FILE).exists():
        (out / RUN_CONFIG_FILE).unlink()  # a stale run config from an earlier publish into this folder
    card = render_card(repo, record, repo_id=repo_id, num_parameters=sum(p.numel() for p in model.parameters()),
                       status="bundled" if bundle else None, run_config=RUN_CONFIG_FILE if run_config else None)
    check_card(card, repo, record)
    (out / CARD_FILE).write_text(card)
    files = (*REPO_FILES, CARD_FILE) + ((RUN_CONFIG_FILE,) if run_config is not None else ())
    return PublishedFolder(path=out, sha256={f: file_sha256(out / f) for f in files}, config=repo)


_RESUMED_FROM = re.compile(r"^ckpt_path: (?!null\b)(.+)$", flags=re.M)  # not null (nor a cleared one)


def repeatable_run_config(run_config: str) -> str:
    """The run's LightningCLI config with a resume point (top-level ``ckpt_path``) cleared, in a comment on the same
    line, so that ``epfv2 fit --config config.yaml`` repeats the run from its start instead of looking for a
    checkpoint of the machine that trained it."""
    return _RESUMED_FROM.sub(lambda m: f"ckpt_path: null  # the run was resumed from {m.group(1).strip()}",
                             run_config)


def publish_checkpoint(checkpoint: str | Path, out_dir: str | Path, name: str, *, rig: Any = None,
                       metrics: MetricsInfo | dict[str, float] | None = None, metrics_dataset: str | None = None,
                       metrics_command: str | None = None, training_data: str | None = None,
                       teacher: str | None = None, repo_id: str | None = None, bundle: bool = False,
                       run_config: str | None = None, weights_dtype: str | None = None) -> PublishedFolder:
    """Write the repo folder of a training checkpoint (the student only; see :func:`read_checkpoint`), or of a
    published repo folder (:func:`read_repo_folder`: republished, e.g. with re-measured ``metrics``).

    ``metrics`` (e.g. ``epfv2 evaluate --out``'s file) go on the card; the checkpoint's own metrics (the run's last
    validation) never do. ``rig`` replaces its rig (required when the checkpoint has none). ``weights_dtype``
    defaults to the input's (float32 for a training checkpoint, a folder's own). Other arguments:
    :func:`publish_model`.
    """
    from epfv2_zoo.hub.repo_config import inference_config
    from epfv2_zoo.models.build import build_epfv2

    ckpt = read_repo_folder(checkpoint) if Path(checkpoint).is_dir() else read_checkpoint(checkpoint)
    rig = rig if rig is not None else ckpt.rig
    if rig is None:
        raise ValueError(f"{checkpoint} records no rig: pass the rig it was trained with (--rig FILE)")
    model = build_epfv2(inference_config(ckpt.model_config))
    load_state_checked(model, ckpt.state_dict, str(checkpoint))
    model.cfg = ckpt.model_config  # keep the training-time config (e.g. pretrained=True) as provenance
    # The checkpoint's own metrics are the run's last validation: not what a card reports (the test split, measured
    # by a command that can be run again: `epfv2 evaluate`, passed here as ``metrics``).
    return publish_model(model, rig, out_dir, name, metrics, metrics_dataset=metrics_dataset,
                         metrics_command=metrics_command, training_data=training_data, recipe=ckpt.recipe,
                         teacher=teacher, repo_id=repo_id, bundle=bundle,
                         run_config=run_config if run_config is not None else ckpt.run_config,
                         weights_dtype=weights_dtype or ckpt.weights_dtype)


def push_folder(folder: str | Path, repo_id: str, *, private: bool | None = None, token: str | None = None,
                commit_message: str | None = None, api: Any = None) -> str:
    """Create ``repo_id`` if needed and upload every repo file of ``folder`` in one commit; the commit sha."""
    from huggingface_hub import CommitOperationAdd, HfApi

    folder = Path(folder)
    names = [*REPO_FILES, CARD_FILE]
    missing = [n for n in names if not (folder / n).is_file()]
    names += [RUN_CONFIG_FILE] if (folder / RUN_CONFIG_FILE).is_file() else []
    if missing:
        raise RepoFormatError(f"{folder}: missing {missing}; write it with `epfv2 publish` first")
    api = api or HfApi(token=token)
    api.create_repo(repo_id, repo_type="model", private=private, exist_ok=True)
    ops = [CommitOperationAdd(path_in_repo=n, path_or_fileobj=str(folder / n)) for n in names]
    info = api.create_commit(repo_id, ops, repo_type="model",
                             commit_message=commit_message or f"Publish {folder.name} with epfv2_zoo")
    return info.oid


def record_update(folder: PublishedFolder, commit: str, status: str = "published") -> str:
    """The YAML lines to paste into ``model_cards/<name>.yaml`` after a push (``published``) or to
    bundle the folder (``bundled``): status, revision, sha256, metrics."""
    lines = [f"status: {status}", f"revision: {commit}", "files:"]
    lines += [f"  {f}: {folder.sha256[f]}" for f in REPO_FILES]
    m = folder.config.metrics
    lines.append(f"metrics: {json.dumps(m.values)}")
    lines.append(f"metrics_dataset: {json.dumps(m.dataset)}")
    lines.append(f"metrics_command: {json.dumps(m.command)}")
    return "\n".join(lines)

"""Weight records: one typed :class:`WeightRecord` per weight, named as timm names them: ``arch.tag``.

A weight name is a registered architecture and a tag saying what it was trained on (``epfv2-small.synth``:
``epfv2-small`` trained on the synthetic rig); a bare architecture name means its default tag
(:func:`epfv2_zoo.models.registry.default_weights`). :func:`get_record` resolves every form, and the names of the
first release (:data:`DEPRECATED_NAMES`) with a one-line warning.

The records are data: every ``model_cards/<arch>.<tag>.yaml`` facts file (package data) *is* a record of weights that
exist, and the same file gives the model card its text (:mod:`epfv2_zoo.hub.card`), so the registry and the cards
cannot disagree. Weights that are planned but not trained have their facts file in ``model_cards/planned/`` (status
``not yet trained``): listed apart (:func:`list_planned`, the zoo table's planned section), never as a record; to
ship one, move its file up to ``model_cards/`` and fill in its status, revision and sha256 (``epfv2 publish`` prints
the lines). A facts file is read strictly (unknown or missing keys raise
:class:`~epfv2_zoo.hub.errors.RepoFormatError`). Schema::

    name: epfv2-r50.synth           # arch.tag: the weight name users pass to epfv2_zoo.load / create_model
    architecture: epfv2-r50         # registered architecture (epfv2_zoo.list_models()); the name's part before the dot
    status: not yet trained         # bundled | published | local-only (model_cards/) | not yet trained (planned/)
    repo_id: epfv2-zoo/epfv2-r50.synth  # Hugging Face Hub repo
    revision: null                  # pinned commit sha (40 hex); null = never pushed
    files:                          # sha256 of each repo file at `revision`; null = unknown (never pushed)
      config.json: null
      model.safetensors: null
      rig.json: null
    rig: ...                        # name of the default rig (rig.json) the weights were trained with
    training_data: ...              # plain words; "not real data" where the data is synthetic
    datasets: []                    # Hugging Face dataset ids (card metadata); empty when none is on the Hub
    teacher: null                   # ALS students: the teacher's weight name
    license: apache-2.0             # Hub license id; "other" + license_name / license_link for DINOv3 terms
    license_name: null
    license_link: null
    summary: ...                    # card text: what the model is
    intended_use: ...
    limitations: ...
    metrics: {}                     # measured metrics {name: value}; empty until trained (never invented)
    metrics_dataset: null           # what the metrics were measured on
    metrics_command: null           # the command that measured them
    reproduce: []                   # optional: the commands that train, publish and measure these weights
    overrides: {}                   # optional: "section__field" switches on the architecture's registered config
                                    # that the trained weights have (a CPU input size, a token level, a head);
                                    # epfv2 publish checks the model's config is exactly the architecture with them

Statuses: ``bundled`` (the repo folder ships inside the package, ``epfv2_zoo/weights/<name>/``, and
:func:`epfv2_zoo.load` reads it from there with the sha256 of every file checked; ``revision`` identifies the folder's
content, the commit :func:`epfv2_zoo.hub.local_repo.folder_commit` gives it, and is written nowhere), ``published``
(on the Hub at a pinned revision with sha256 of every file), ``local-only`` (a model installed into this machine's
Hugging Face cache by ``epfv2 publish --install``; no pinned revision), ``not yet trained`` (a planned weight: none
exist anywhere; :func:`epfv2_zoo.load` still finds a local install of the repo id in the cache, where ``epfv2
publish --install`` puts one).

The input contract (views, channels, image size, normalisation) is *derived* from the architecture's registered
config with the record's ``overrides`` and from the backbone record, not copied into the facts file; a card's
``base_model`` comes from the trained weights' ``config.json`` (only when the backbone really started from timm's
pretrained weights).

Extra records: ``EPFV2_ZOO_RECORDS`` holds facts files or folders of them (``os.pathsep``-separated); their
records are added to, and override by name, the built-in ones (used by tests and by private deployments).
"""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

import yaml

from epfv2_zoo.hub.errors import NotYetTrainedError, RepoFormatError, UnknownModelError
from epfv2_zoo.resources import data_folder

Status = Literal["bundled", "published", "local-only", "not yet trained"]
STATUSES: tuple[str, ...] = ("bundled", "published", "local-only", "not yet trained")
#: Statuses whose weights load without training: pinned revision + sha256 of every file.
PINNED_STATUSES: tuple[str, ...] = ("bundled", "published")
#: Files every repo folder holds (README.md, the card, is not hashed: it is documentation, not the model).
REPO_FILES: tuple[str, ...] = ("config.json", "model.safetensors", "rig.json")
#: The folder of facts files and the card template (package data).
MODEL_CARDS_DIR = data_folder("model_cards")
#: Facts files of planned weights (status ``not yet trained``).
PLANNED_DIR = MODEL_CARDS_DIR / "planned"
PLANNED_STATUS = "not yet trained"
#: The weight names of the first release (before ``arch.tag``): accepted with a warning until 0.2, then removed.
DEPRECATED_NAMES: dict[str, str] = {"epfv2-small-synth": "epfv2-small.synth", "epfv2-r18-als": "epfv2-r18.als",
                                    "epfv2-mnv4s-als": "epfv2-mnv4s.als"}
RECORDS_ENV = "EPFV2_ZOO_RECORDS"
#: The Hub organisation the zoo publishes under.
HUB_ORG = "epfv2-zoo"
DINOV3_LICENSE_NAME = "dinov3-license"
DINOV3_LICENSE_LINK = "https://ai.meta.com/resources/models-and-libraries/dinov3-license/"

_SHA1 = re.compile(r"^[0-9a-f]{40}$")
_TAG = re.compile(r"^[a-z0-9_]+$")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")


@dataclass(frozen=True)
class InputContract:
    """What a weight expects as input (derived from its architecture config and backbone record).

    Attributes:
        views: number of camera views V, in the order of the default rig's cameras.
        channels: image channels C (1 = monochrome).
        image_size: ``(H, W)`` pixels; inputs must match exactly (resize and update the rig).
        value_range: pixel values the model takes (``[0, 1]``); normalisation happens inside the model.
        mean, std: per-channel normalisation the backbone applies, ``(x - mean) / std``.
        rig: name of the default rig (``rig.json``).
    """

    views: int
    channels: int
    image_size: tuple[int, int]
    value_range: tuple[float, float]
    mean: tuple[float, ...]
    std: tuple[float, ...]
    rig: str


@dataclass(frozen=True)
class WeightRecord:
    """One published weight name (see the module docstring for each field's meaning)."""

    name: str
    architecture: str
    status: Status
    repo_id: str
    revision: str | None
    files: dict[str, str | None]
    rig: str
    training_data: str
    datasets: tuple[str, ...]
    teacher: str | None
    license: str
    license_name: str | None
    license_link: str | None
    summary: str
    intended_use: str
    limitations: str
    metrics: dict[str, float] = field(default_factory=dict)
    metrics_dataset: str | None = None
    metrics_command: str | None = None
    reproduce: tuple[str, ...] = ()
    overrides: dict[str, Any] = field(default_factory=dict)
    source: str = ""  # the facts file it was read from (not a facts key)

    def __post_init__(self) -> None:
        where = self.source or self.name
        arch, dot, tag = self.name.rpartition(".")
        if not dot or arch != self.architecture or not _TAG.match(tag):
            raise RepoFormatError(f"{where}: a weight is named '<architecture>.<tag>' (tag: lower-case letters, digits, "
                                  f"_), e.g. {self.architecture + '.synth'!r}; got {self.name!r}")
        if self.status not in STATUSES:
            raise RepoFormatError(f"{where}: status {self.status!r} is not one of {list(STATUSES)}")
        if self.revision is not None and not _SHA1.match(self.revision):
            raise RepoFormatError(f"{where}: revision must be a 40-hex commit sha or null, got {self.revision!r}")
        if set(self.files) != set(REPO_FILES):
            raise RepoFormatError(f"{where}: files must list exactly {list(REPO_FILES)}, got {sorted(self.files)}")
        for fname, digest in self.files.items():
            if digest is not None and not _SHA256.match(digest):
                raise RepoFormatError(f"{where}: files[{fname!r}] must be a 64-hex sha256 or null, got {digest!r}")
        if self.status in PINNED_STATUSES and (self.revision is None or None in self.files.values()):
            raise RepoFormatError(f"{where}: a {self.status!r} record needs a pinned revision and the sha256 of every "
                                  "file")
        if self.status not in PINNED_STATUSES and self.revision is not None:
            raise RepoFormatError(f"{where}: only bundled or published records pin a revision (status is "
                                  f"{self.status!r})")
        if self.status == "not yet trained" and self.metrics:
            raise RepoFormatError(f"{where}: a 'not yet trained' record cannot carry metrics")
        if self.metrics and not self.metrics_command:
            raise RepoFormatError(f"{where}: metrics need the metrics_command that measured them")
        if self.license == "other" and not (self.license_name and self.license_link):
            raise RepoFormatError(f"{where}: license 'other' needs license_name and license_link")

    @property
    def hub_id(self) -> str:
        """``hf-hub:<repo_id>@<revision>`` (``@main`` while unpinned)."""
        return f"hf-hub:{self.repo_id}@{self.revision or 'main'}"

    @property
    def config(self) -> Any:
        """The :class:`~epfv2_zoo.models.config.EPFv2Config` of these weights: the architecture's registered config
        with the record's ``overrides``."""
        from epfv2_zoo.models.registry import get_config

        return get_config(self.architecture, **self.overrides)

    @property
    def input(self) -> InputContract:
        """The input contract, derived from :attr:`config` and the backbone record."""
        return input_contract_of(self.config, self.rig)


def input_contract_of(cfg: Any, rig: str) -> InputContract:
    """The :class:`InputContract` of an :class:`~epfv2_zoo.models.config.EPFv2Config` (e.g. from ``config.json``)."""
    from epfv2_zoo.models.backbones import get_backbone_spec
    from epfv2_zoo.models.backbones.base import normalisation_stats

    mean, std = normalisation_stats(get_backbone_spec(cfg.backbone.name), cfg.backbone.in_chans)
    return InputContract(views=cfg.num_views, channels=cfg.backbone.in_chans, image_size=tuple(cfg.image_size),
                         value_range=(0.0, 1.0), mean=tuple(mean), std=tuple(std), rig=rig)


_FACT_KEYS = tuple(f.name for f in fields(WeightRecord) if f.name != "source")
_OPTIONAL = ("metrics", "metrics_dataset", "metrics_command", "reproduce", "overrides")


def record_from_dict(data: Any, source: str) -> WeightRecord:
    """Strictly parse one facts mapping (schema: module docstring)."""
    if not isinstance(data, dict):
        raise RepoFormatError(f"{source}: a facts file must be a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - set(_FACT_KEYS))
    missing = [k for k in _FACT_KEYS if k not in data and k not in _OPTIONAL]
    if unknown or missing:
        raise RepoFormatError(f"{source}: unknown keys {unknown}, missing keys {missing}; schema in "
                              "epfv2_zoo/hub/records.py")
    d = dict(data)
    for key in ("files", "metrics", "overrides"):
        if not isinstance(d.get(key, {}), dict):
            raise RepoFormatError(f"{source}: {key!r} must be a mapping")
    if not isinstance(d["datasets"], list):
        raise RepoFormatError(f"{source}: 'datasets' must be a list of Hub dataset ids")
    d["datasets"] = tuple(d["datasets"])
    reproduce = d.get("reproduce") or []
    if not isinstance(reproduce, list) or not all(isinstance(c, str) and c.strip() for c in reproduce):
        raise RepoFormatError(f"{source}: 'reproduce' must be a list of commands")
    d["reproduce"] = tuple(reproduce)
    d["overrides"] = dict(d.get("overrides") or {})
    d["metrics"] = {str(k): _number(v, f"{source}: metrics[{k!r}]") for k, v in (d.get("metrics") or {}).items()}
    for key in ("name", "architecture", "repo_id", "rig", "training_data", "license", "summary", "intended_use",
                "limitations"):
        if not isinstance(d[key], str) or not d[key].strip():
            raise RepoFormatError(f"{source}: {key!r} must be a non-empty string")
    record = WeightRecord(**d, source=source)
    if record.overrides:
        try:
            record.config
        except (TypeError, ValueError) as e:
            raise RepoFormatError(f"{source}: overrides {record.overrides} do not apply to {record.architecture!r}: "
                                  f"{e}") from None
    return record


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RepoFormatError(f"{where}: expected a number, got {value!r}")
    return float(value)


def read_facts_file(path: str | Path) -> WeightRecord:
    """Read one ``<name>.yaml`` facts file; its ``name`` must match the file name."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise RepoFormatError(f"{path}: not valid YAML: {e}") from None
    record = record_from_dict(data, str(path))
    if record.name != path.stem:
        raise RepoFormatError(f"{path}: 'name' is {record.name!r} but the file is named {path.stem!r}")
    return record


def _facts_files(location: Path) -> list[Path]:
    if location.is_dir():
        return sorted(p for p in location.glob("*.yaml"))
    if location.is_file():
        return [location]
    raise RepoFormatError(f"{RECORDS_ENV}: {location} is neither a facts file nor a folder")


def _all_facts() -> tuple[dict[str, WeightRecord], dict[str, WeightRecord]]:
    """``(records, planned)``: the built-in facts files, then those named by ``EPFV2_ZOO_RECORDS`` (overriding by
    name), split by status (planned = ``not yet trained``)."""
    if not MODEL_CARDS_DIR.is_dir():
        raise RepoFormatError(f"the package data folder {MODEL_CARDS_DIR} is missing: this epfv2_zoo install is broken; "
                              "reinstall it with `pip install --force-reinstall epfv2_zoo`")
    found: dict[str, WeightRecord] = {}
    for folder, planned in ((MODEL_CARDS_DIR, False), (PLANNED_DIR, True)):
        for path in _facts_files(folder):
            rec = read_facts_file(path)
            if (rec.status == PLANNED_STATUS) != planned:
                raise RepoFormatError(f"{path}: status {rec.status!r} belongs in "
                                      f"{PLANNED_DIR if rec.status == PLANNED_STATUS else MODEL_CARDS_DIR}")
            if rec.name in found:  # e.g. a wheel built over a stale build/ folder still holding the planned file
                raise RepoFormatError(f"{path}: {rec.name!r} is both a record and planned ({found[rec.name].source}); "
                                      "a weight is one or the other: delete the stale file (or reinstall epfv2_zoo)")
            found[rec.name] = rec
    for loc in (Path(p) for p in os.environ.get(RECORDS_ENV, "").split(os.pathsep) if p):
        for path in _facts_files(loc):
            rec = read_facts_file(path)
            found[rec.name] = rec
    records = {n: r for n, r in found.items() if r.status != PLANNED_STATUS}
    return records, {n: r for n, r in found.items() if r.status == PLANNED_STATUS}


def load_records() -> dict[str, WeightRecord]:
    """The records: weights that exist (bundled, published or installed locally), by name."""
    return _all_facts()[0]


def load_facts() -> dict[str, WeightRecord]:
    """Every facts file by name: the records and the planned weights (what ``epfv2 publish`` fills a card from)."""
    records, planned = _all_facts()
    return {**records, **planned}


def list_weights(loadable: bool = False) -> list[str]:
    """Names of the weight records: all of them, or with ``loadable`` only those whose weights exist (bundled with
    the package or published on the Hub at a pinned revision)."""
    return sorted(n for n, r in load_records().items() if not loadable or r.status in PINNED_STATUSES)


def list_planned() -> list[str]:
    """Names of the planned weights (``model_cards/planned/``): recipes and card texts exist, weights do not."""
    return sorted(_all_facts()[1])


def is_weight_name(name: str) -> bool:
    """Whether :func:`get_record` resolves ``name`` (a record, a planned weight, an architecture, a deprecated name)."""
    from epfv2_zoo.models.registry import list_models

    records, planned = _all_facts()
    return name in records or name in planned or name in list_models() or name in DEPRECATED_NAMES


def get_record(name: str) -> WeightRecord:
    """The weight ``name`` means (module docstring): a record, or a planned weight (status ``not yet trained``).

    Raises:
        UnknownModelError: no such weight or architecture (with the closest names).
        NotYetTrainedError: a registered architecture with neither weights nor a plan for its default tag.
    """
    from epfv2_zoo.models.registry import default_weights, list_models, unknown_name_error

    if name in DEPRECATED_NAMES:
        warnings.warn(f"the weight name {name!r} is deprecated, use {DEPRECATED_NAMES[name]!r} (removed in 0.2)",
                      FutureWarning, stacklevel=3)
        name = DEPRECATED_NAMES[name]
    records, planned = _all_facts()
    if name in list_models():
        arch, name = name, default_weights(name)
        if name not in records and name not in planned:
            others = sorted(n for n in records if records[n].architecture == arch)
            raise NotYetTrainedError(
                f"architecture {arch!r} has no weights: {name!r} (its default) is neither trained nor planned"
                + (f"; its other weights: {others}" if others else "") + f". For random weights: "
                f"epfv2_zoo.create_model({arch!r}); weights that exist: {list_weights(loadable=True)}")
    if name in records:
        return records[name]
    if name in planned:
        return planned[name]
    known = sorted({*records, *planned, *list_models()})
    raise UnknownModelError(str(unknown_name_error(name, known, what="model or weight name")))


def architecture_of_name(name: str) -> str:
    """The registered architecture a model or weight name builds (``epfv2-small.synth`` -> ``epfv2-small``)."""
    from epfv2_zoo.models.registry import list_models

    return name if name in list_models() else get_record(name).architecture

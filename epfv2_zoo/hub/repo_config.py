"""``config.json`` of a Hub repo folder: the architecture, its typed config, measured metrics and provenance.

A repo folder (what :mod:`epfv2_zoo.hub.publish` writes, what :func:`epfv2_zoo.load` reads, locally or on the
Hub) holds exactly::

    config.json        this file (below)
    model.safetensors  the EPFv2 state_dict (safetensors only: never a pickle)
    rig.json           the default camera rig the weights were trained with (epfv2_zoo.geometry.rig.Rig.save)
    README.md          the model card (epfv2_zoo.hub.card; rebuildable from config.json alone)

``config.json`` (read strictly: unknown or missing keys, a wrong ``format`` or wrong types raise
:class:`~epfv2_zoo.hub.errors.RepoFormatError`)::

    {
      "format": "epfv2_zoo/1",
      "name": "epfv2-r18",                    # the weight name (a record name, or a user's own)
      "architecture": "epfv2-r18",            # the registered architecture the config equals (with the weight
                                              # record's overrides, epfv2_zoo.hub.records), or "custom"
      "model": {...},                         # EPFv2Config.to_dict()
      "metrics": {"values": {"mpjpe": 4.1},   # measured metrics (ids: epfv2_zoo.metrics.report); {} = none yet
                  "units": "cm",              # length unit of the values
                  "dataset": "...",           # what they were measured on (null when no values)
                  "command": "epfv2 evaluate ...",  # the command that measured them (null when no values)
                  "baselines": {"mean training pose": {"mpjpe": 18.3}}},  # optional rows measured beside them
      "training": {"data": "...", "recipe": "recipes/x.yaml" | null, "teacher": "epfv2-dinov3-b" | null,
                   "rig": "synthetic_egobody3m"},
      "license": {"id": "apache-2.0", "name": null, "link": null},  # Hub license id; "other" + name + link
      "weights_dtype": "float16"              # optional: how model.safetensors stores its floating-point tensors
                                              # (float32 when absent; written only when it is not float32, so a
                                              # float32 repo reads the same as before); load() returns float32
    }
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from epfv2_zoo.hub.errors import RepoFormatError
from epfv2_zoo.models.config import EPFv2Config

FORMAT = "epfv2_zoo/1"
CUSTOM = "custom"
#: How ``model.safetensors`` may store its floating-point tensors (``torch`` dtype names); the first is the default.
WEIGHTS_DTYPES = ("float32", "float16")


def check_weights_dtype(dtype: str) -> str:
    """``dtype`` when it is one of :data:`WEIGHTS_DTYPES`; :class:`RepoFormatError` (a ``ValueError``) naming them
    otherwise."""
    if dtype not in WEIGHTS_DTYPES:
        raise RepoFormatError(f"weights_dtype {dtype!r} is not one of {', '.join(WEIGHTS_DTYPES)}")
    return dtype


#: Config fields that only matter while training; a config equal to a registered one up to these is that one.
TRAINING_ONLY_FIELDS = (("backbone", "pretrained"), ("backbone", "freeze"), ("backbone", "drop_path_rate"),
                        ("decoder", "dropout"))
#: The input size is part of a weight's input contract (config.json states it), not of the architecture: the same
#: network trained at 96x128 on the synthetic rig is still ``epfv2-r18``.
INPUT_SIZE_FIELDS = ((None, "image_size"), ("backbone", "image_size"))


def _number_map(values: Any, where: str) -> dict[str, float]:
    if not isinstance(values, dict):
        raise RepoFormatError(f"{where} must be an object of name -> number")
    for k, v in values.items():
        if not isinstance(k, str) or isinstance(v, bool) or not isinstance(v, (int, float)):
            raise RepoFormatError(f"{where}: {k!r}: {v!r} is not a name -> number pair")
    return {k: float(v) for k, v in values.items()}


@dataclass
class MetricsInfo:
    """Measured metrics (report ids of :mod:`epfv2_zoo.metrics.report`) and the baselines measured beside them.

    ``baselines`` maps a row name ("blank images", "mean training pose", ...) to the same ids, measured on the same
    data by the same command; they read the model's numbers, they are not results of the model (so they never
    reach the card's model-index).
    """

    values: dict[str, float] = field(default_factory=dict)
    dataset: str | None = None
    command: str | None = None
    baselines: dict[str, dict[str, float]] = field(default_factory=dict)
    units: str = "cm"
    split: str | None = None  # the split they were measured on ("test", ...)

    def __post_init__(self) -> None:
        self.values = _number_map(self.values, "metrics.values")
        if not isinstance(self.baselines, dict):
            raise RepoFormatError("metrics.baselines must be an object of row name -> {name: number}")
        self.baselines = {str(k): _number_map(v, f"metrics.baselines[{k!r}]") for k, v in self.baselines.items()}
        if (self.values or self.baselines) and not (self.dataset and self.command):
            raise RepoFormatError("metrics: measured values need the dataset and the command that measured them")
        if self.baselines and not self.values:
            raise RepoFormatError("metrics: baselines without the model's own values")


@dataclass
class TrainingInfo:
    data: str
    rig: str
    recipe: str | None = None
    teacher: str | None = None


@dataclass
class LicenseInfo:
    id: str = "apache-2.0"
    name: str | None = None
    link: str | None = None

    def __post_init__(self) -> None:
        if self.id == "other" and not (self.name and self.link):
            raise RepoFormatError("license 'other' needs a name and a link")


@dataclass
class RepoConfig:
    """The parsed ``config.json`` (see the module docstring)."""

    name: str
    architecture: str
    model: EPFv2Config
    training: TrainingInfo
    metrics: MetricsInfo = field(default_factory=MetricsInfo)
    license: LicenseInfo = field(default_factory=LicenseInfo)
    weights_dtype: str = WEIGHTS_DTYPES[0]

    def __post_init__(self) -> None:
        check_weights_dtype(self.weights_dtype)

    def to_dict(self) -> dict[str, Any]:
        d = {"format": FORMAT, "name": self.name, "architecture": self.architecture, "model": self.model.to_dict(),
             "metrics": dataclasses.asdict(self.metrics), "training": dataclasses.asdict(self.training),
             "license": dataclasses.asdict(self.license)}
        if self.weights_dtype != WEIGHTS_DTYPES[0]:
            d["weights_dtype"] = self.weights_dtype
        return d

    @classmethod
    def from_dict(cls, data: Any, source: str = "config.json") -> "RepoConfig":
        if not isinstance(data, dict):
            raise RepoFormatError(f"{source}: expected a JSON object, got {type(data).__name__}")
        if data.get("format") != FORMAT:
            raise RepoFormatError(f"{source}: 'format' is {data.get('format')!r}, this version reads {FORMAT!r}"
                                  " (is this an epfv2_zoo repo? upgrade epfv2_zoo if the format is newer)")
        keys = {"format", "name", "architecture", "model", "metrics", "training", "license"}
        unknown, missing = sorted(set(data) - keys - {"weights_dtype"}), sorted(keys - set(data))
        if unknown or missing:
            raise RepoFormatError(f"{source}: unknown keys {unknown}, missing keys {missing}")
        try:
            return cls(name=_str(data["name"], "name"), architecture=_str(data["architecture"], "architecture"),
                       model=EPFv2Config.from_dict(data["model"]),
                       metrics=_sub(MetricsInfo, data["metrics"], "metrics"),
                       training=_sub(TrainingInfo, data["training"], "training"),
                       license=_sub(LicenseInfo, data["license"], "license"),
                       weights_dtype=_str(data.get("weights_dtype", WEIGHTS_DTYPES[0]), "weights_dtype"))
        except (ValueError, TypeError) as e:  # RepoFormatError is a ValueError; config errors too
            raise RepoFormatError(f"{source}: {e}") from None

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2, sort_keys=True) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> "RepoConfig":
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            raise RepoFormatError(f"{path}: not valid JSON: {e}") from None
        return cls.from_dict(data, source=str(path))


def _str(value: Any, key: str) -> str:
    if not isinstance(value, str) or not value:
        raise RepoFormatError(f"{key!r} must be a non-empty string, got {value!r}")
    return value


def _sub(cls: type, data: Any, key: str) -> Any:
    """Strictly build the small dataclass ``cls`` (str / optional str / number-map fields) from ``data``."""
    if not isinstance(data, dict):
        raise RepoFormatError(f"{key!r} must be an object, got {type(data).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    required = {f.name for f in dataclasses.fields(cls)
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING}
    unknown, missing = sorted(set(data) - names), sorted(required - set(data))
    if unknown or missing:
        raise RepoFormatError(f"{key!r}: unknown keys {unknown}, missing keys {missing}")
    for k, v in data.items():
        if k not in ("values", "baselines") and v is not None and not isinstance(v, str):
            raise RepoFormatError(f"{key}.{k} must be a string or null, got {v!r}")
    return cls(**data)


def _strip_training_fields(d: dict[str, Any]) -> dict[str, Any]:
    d = json.loads(json.dumps(d))
    for section, key in TRAINING_ONLY_FIELDS + INPUT_SIZE_FIELDS:
        (d if section is None else d[section]).pop(key, None)
    d.pop("name", None)
    return d


def architecture_of(cfg: EPFv2Config, overrides: dict[str, Any] | None = None) -> str:
    """The registered name whose config, with ``overrides`` (a weight record's), equals ``cfg`` (up to training-only
    fields, the input size and ``name``), else ``custom``."""
    from epfv2_zoo.models.registry import get_config, list_models

    if cfg.name in list_models():
        registered = get_config(cfg.name, **(overrides or {}))
        if _strip_training_fields(registered.to_dict()) == _strip_training_fields(cfg.to_dict()):
            return cfg.name
    return CUSTOM


def config_changes(cfg: EPFv2Config, architecture: str) -> dict[str, Any]:
    """``{"section__field": value}`` where ``cfg`` differs from the registered ``architecture`` (the input size
    included; training-only fields and ``name`` left out): the overrides that turn one into the other. Empty for
    ``custom``."""
    from epfv2_zoo.models.registry import get_config, list_models

    if architecture not in list_models():
        return {}

    def leaves(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in d.items():
            out.update(leaves(value, f"{prefix}{key}__") if isinstance(value, dict) else {f"{prefix}{key}": value})
        return out

    ignored = {"name"} | {f"{section}__{key}" for section, key in TRAINING_ONLY_FIELDS}
    registered, mine = leaves(get_config(architecture).to_dict()), leaves(cfg.to_dict())
    return {k: v for k, v in mine.items() if k not in ignored and registered.get(k) != v}


def inference_config(cfg: EPFv2Config) -> EPFv2Config:
    """``cfg`` as :func:`epfv2_zoo.load` builds it: no timm download (the weights come from safetensors)."""
    return dataclasses.replace(cfg, backbone=dataclasses.replace(cfg.backbone, pretrained=False))

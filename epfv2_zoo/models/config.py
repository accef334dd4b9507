"""Typed configuration of an EPFv2 model.

A config is data: it round-trips through JSON (``config.json`` on the Hub) and YAML (recipes) without loss
(:meth:`EPFv2Config.to_dict` / :meth:`EPFv2Config.from_dict`), and unknown keys are an error, never ignored.
Where the paper is silent the choice is a field here, with the reason in its comment.

The input size is stated once, as ``EPFv2Config.image_size``; the backbone takes it at build time. Files written
before that (``config.json`` of published weights, checkpoints) also carry ``backbone.image_size``: it is accepted
when it equals ``image_size`` and an error otherwise (:func:`legacy_backbone_size`).
"""

from __future__ import annotations

import dataclasses
import json
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from epfv2_zoo.geometry.named_rigs import PAPER_IMAGE_SIZE
from epfv2_zoo.models.backbones import BackboneConfig

QueryKind = Literal["headset", "learned", "image"]
RefineHead = Literal["kpt", "param"]
#: Which network a config builds: EPFv2 itself, or one of the paper's Table 1 baselines (``models/baselines``).
Architecture = Literal["epfv2", "epfv1", "egobody3m_lstm"]


@dataclass
class QueryConfig:
    """The holistic pose query (Sec. 3.2.1).

    ``headset``: MLP over the gravity-aligned, yaw-free headset pose and its motion since the previous frame (Eq. 6).
    ``learned``: one learnable embedding (the "w/o auxiliary information" ablation).
    ``image``: MLP over the concatenated average-pooled view features (single-frame Ego4View variant, following EPFv1).
    """

    kind: QueryKind = "headset"
    hidden_dim: int = 256
    #: Length of the optional identity metadata vector (e.g. 1 = user height in metres); 0 disables it.
    #: It is encoded by its own MLP and added to the query ("identity-conditioned queries").
    identity_dim: int = 0


@dataclass
class DecoderConfig:
    """The two-stage pose decoder (Sec. 3.2.2-3.2.3)."""

    dim: int = 128
    num_heads: int = 8
    ffn_dim: int = 512
    proposal_layers: int = 1
    refine_layers: int = 1
    #: Causal temporal attention in every layer (False: the "w/o temporal attention" ablation / single-frame model).
    temporal: bool = True
    #: Temporal window w: a frame attends to itself and the previous w - 1 frames.
    window: int = 16
    #: Condition the refinement cross-attention on the proposal's projected 2D keypoints (Eq. 8).
    projection_condition: bool = True
    #: Hidden width of the MLP that encodes the concatenated 2D keypoints of one view.
    projection_hidden_dim: int = 256
    #: Kind of 2D image positional encoding Psi added to the keys (Eq. 7): fixed "sine" or "learned".
    position_encoding: Literal["sine", "learned"] = "sine"
    #: Add Psi to the cross-attention values as well as the keys. False is Eq. 7 (values are the bare features F_v).
    #: True is a deviation from the paper: with a frozen convolutional encoder the features say what is in a token but
    #: not where it is, and the single pose query can only read position through the values.
    value_position: bool = False
    #: The projection of backbone features to ``dim`` (:class:`~epfv2_zoo.models.backbones.FeatureProjection`):
    #: ``linear`` (1x1 convolution + GroupNorm) or ``conv`` (3x3 convolution, GELU, 1x1: a non-linear neck,
    #: a trainable non-linearity before the single query's linear keys; docs/results/weights.md measures it). The paper
    #: does not describe its neck.
    neck: Literal["linear", "conv"] = "linear"
    dropout: float = 0.0


@dataclass
class HeadConfig:
    """Task heads (Sec. 3.2.3)."""

    #: ``kpt``: offsets added to the proposal; ``param``: joint rotations + body scales + head-to-headset
    #: transform through forward kinematics.
    refine: RefineHead = "param"
    #: Per-joint Cholesky uncertainty head (False: the "w/o uncertainty" ablation).
    uncertainty: bool = True
    hidden_dim: int = 256
    #: ``param`` head: predict one body-scale vector per sample-frame over the skeleton's scale groups.
    #: Body scales are bounded to ``exp(+-max_log_scale)`` around the rest skeleton.
    max_log_scale: float = 0.5
    #: ``param`` head: initial head-to-headset translation (m), the EgoBody3M sample's mean offset of the base of
    #: the skull (8 cm below, 6.5 cm behind the headset origin, headset frame x left, y up, z forward).
    head_in_headset_init: tuple[float, float, float] = (0.0, -0.076, -0.064)


@dataclass
class EPFv1Config:
    """EgoPoseFormer v1's own parts (``architecture: epfv1``; Sec. 3.1, supplementary figure and table (1)).

    The rest of EPFv1 is read from the shared sections: ``decoder.dim`` (C), ``decoder.num_heads`` (EPFv1: 4),
    ``decoder.ffn_dim`` (512), ``decoder.refine_layers`` (the PRFormer's layers: 3), ``decoder.dropout``, and
    ``heads.hidden_dim`` (the offset MLP's width). ``models/baselines/epfv1.py`` documents each choice.
    """

    #: Deformable-attention sampling points per head around each projected joint (EPFv1: 16).
    num_points: int = 16
    #: Width of the proposal MLP over the concatenated average-pooled view features (EPFv1's ``mlp_dims``: 1024).
    proposal_hidden_dim: int = 1024
    #: Linear layers of that MLP (EPFv1's code: two hidden GELU layers and the output layer).
    proposal_layers: int = 3
    #: Stop the refinement's gradient at the proposal (EPFv1 detaches its anchors; Sec. 3.1 "not fully end-to-end").
    detach_proposal: bool = True


@dataclass
class LSTMConfig:
    """The EgoBody3M model's own parts (``architecture: egobody3m_lstm``; ``models/baselines/lstm.py``).

    Shared sections it reads: ``decoder.dim`` (width of the 1x1 feature projection and of the query token),
    ``query`` (the per-frame token from the headset pose, or image features, concatenated to the LSTM input).
    """

    #: Per-view latent vector length: each projected feature map, flattened, goes through a Linear to this size.
    latent_dim: int = 256
    #: One Linear per camera (True) or one shared by all views (False).
    view_specific: bool = True
    #: LSTM hidden size and number of stacked layers.
    hidden_dim: int = 512
    num_layers: int = 2
    dropout: float = 0.0


@dataclass
class EPFv2Config:
    """Everything needed to build an EPFv2 network (weights excluded), or a Table 1 baseline (``architecture``)."""

    name: str = "epfv2-custom"
    backbone: BackboneConfig = field(default_factory=BackboneConfig)
    query: QueryConfig = field(default_factory=QueryConfig)
    decoder: DecoderConfig = field(default_factory=DecoderConfig)
    heads: HeadConfig = field(default_factory=HeadConfig)
    #: Body model name (``epfv2_zoo.body.get_skeleton``): ``egobody3m`` (26 joints) or ``ego4view`` (16).
    skeleton: str = "egobody3m"
    num_views: int = 4
    #: Input image size (H, W); the inputs must match it exactly. Default: the paper's EgoBody3M input.
    image_size: tuple[int, int] = PAPER_IMAGE_SIZE
    #: Longest clip accepted by the batch forward (the T x T attention mask grows quadratically).
    max_frames: int = 512
    #: ``epfv2`` (this paper), or a Table 1 baseline built from the same parts: ``epfv1`` (EgoPoseFormer v1,
    #: needs ``epfv1``) or ``egobody3m_lstm`` (EgoBody3M's LSTM model, needs ``lstm``). Absent in older config.json
    #: files, which are all EPFv2.
    architecture: Architecture = "epfv2"
    #: EPFv1's own options (only with ``architecture: epfv1``).
    epfv1: EPFv1Config | None = None
    #: The LSTM model's own options (only with ``architecture: egobody3m_lstm``).
    lstm: LSTMConfig | None = None

    def to_dict(self) -> dict[str, Any]:
        return _to_jsonable(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "EPFv2Config":
        return _from_dict(cls, legacy_backbone_size(data), path="config")

    def to_json(self, path: str | Path | None = None) -> str:
        text = json.dumps(self.to_dict(), indent=2, sort_keys=True)
        if path is not None:
            Path(path).write_text(text + "\n")
        return text

    @classmethod
    def from_json(cls, path_or_text: str | Path) -> "EPFv2Config":
        p = Path(path_or_text)
        text = p.read_text() if p.suffix == ".json" or p.exists() else str(path_or_text)
        return cls.from_dict(json.loads(text))


def legacy_backbone_size(data: Any) -> Any:
    """``data`` (a config mapping) without the older duplicate ``backbone.image_size``, checked against the one size.

    Raises:
        ValueError: when ``backbone.image_size`` differs from ``image_size`` (absent: the default, the paper's).
    """
    backbone = data.get("backbone") if isinstance(data, dict) else None
    if not isinstance(backbone, dict) or "image_size" not in backbone:
        return data
    old, size = _listed(backbone["image_size"]), _listed(data.get("image_size", EPFv2Config.image_size))
    if old is not None and old != size:  # None: the older field's default, "the model's size"
        raise ValueError(f"config: backbone.image_size {old} disagrees with image_size {size}; the input "
                         "size is stated once, as image_size (backbone.image_size is its older duplicate: remove it)")
    return {**data, "backbone": {k: v for k, v in backbone.items() if k != "image_size"}}


def _listed(value: Any) -> Any:
    return list(value) if isinstance(value, (list, tuple)) else value


def _to_jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_jsonable(v) for v in value]
    return value


def _from_dict(cls: type, data: Any, path: str) -> Any:
    """Strictly build dataclass ``cls`` from ``data``: unknown keys and wrong types raise ``ValueError``."""
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping for {cls.__name__}, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown} for {cls.__name__}; known: {sorted(names)}")
    kwargs = {k: _coerce(hints[k], v, f"{path}.{k}") for k, v in data.items()}
    return cls(**kwargs)


def _coerce(tp: Any, value: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        return value if isinstance(value, tp) else _from_dict(tp, value, path)
    if origin is Literal:
        if value not in args:
            raise ValueError(f"{path}: {value!r} is not one of {list(args)}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise ValueError(f"{path}: expected a list of {len(args)} values, got {value!r}")
        return tuple(_coerce(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        if value is None and type(None) in args:
            return None
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(a, value, path)
            except ValueError:
                continue
        raise ValueError(f"{path}: {value!r} does not match {tp}")
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{path}: expected a bool, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{path}: expected an int, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{path}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ValueError(f"{path}: expected a string, got {value!r}")
        return value
    return value

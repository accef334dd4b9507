"""Model cards: ``model_cards/template.md`` rendered by a free function from ``config.json`` (+ the facts file).

:func:`render_card` needs only a :class:`~epfv2_zoo.hub.repo_config.RepoConfig` (so a card can be rebuilt from a
repo's ``config.json`` alone); a :class:`~epfv2_zoo.hub.records.WeightRecord` adds the hand-written text (summary,
intended use, limitations, training data). The YAML metadata is built with huggingface_hub's ``ModelCardData`` /
``EvalResult`` (model-index from the measured metrics, license, ``base_model`` = the backbone's timm weights,
tags, ``library_name: epfv2_zoo``) and :func:`check_card` parses a rendered card back with ``ModelCard`` and checks
it offline (``ModelCard.validate`` needs the Hub). Metrics are never invented: without measured values the card
says "Not yet measured" and carries no model-index.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from epfv2_zoo.hub.errors import RepoFormatError
from epfv2_zoo.hub.records import MODEL_CARDS_DIR, WeightRecord, input_contract_of
from epfv2_zoo.hub.repo_config import RepoConfig, config_changes
from epfv2_zoo.metrics.report import BASELINE_ROWS, metric_unit

TEMPLATE_PATH = MODEL_CARDS_DIR / "template.md"
LIBRARY_NAME = "epfv2_zoo"
TASK_TYPE = "keypoint-detection"
TASK_NAME = "Egocentric 3D body pose estimation"
BASE_TAGS = ("epfv2_zoo", "egocentric", "3d-human-pose", "body-tracking", "ar-vr", "pytorch", "safetensors")

#: The card's name of each ``EPFv2Config.architecture``.
ARCHITECTURE_NAMES = {"epfv2": "EgoPoseFormer v2", "epfv1": "EgoPoseFormer v1, a Table 1 baseline",
                      "egobody3m_lstm": "the EgoBody3M LSTM model, a Table 1 baseline"}

#: The papers of the Table 1 baselines, cited on their cards before the EPFv2 paper (the template's).
ARCHITECTURE_CITATIONS = {
    "epfv1": """@inproceedings{yang2024egoposeformer,
  title     = {EgoPoseFormer: A Simple Baseline for Stereo Egocentric 3D Human Pose Estimation},
  author    = {Yang, Chenhongyi and Tkach, Anastasia and Hampali, Shreyas and Zhang, Linguang and Crowley, Elliot J.
               and Keskin, Cem},
  booktitle = {European Conference on Computer Vision (ECCV)},
  year      = {2024}
}""",
    "egobody3m_lstm": """@inproceedings{zhao2024egobody3m,
  title     = {EgoBody3M: Egocentric Body Tracking on a VR Headset using a Diverse Dataset},
  author    = {Zhao, Amy and Tang, Chengcheng and Wang, Lezi and Li, Yijing and Dave, Mihika and Tao, Lingling and
               Twigg, Christopher D. and Wang, Robert Y.},
  booktitle = {European Conference on Computer Vision (ECCV)},
  year      = {2024}
}""",
}

_DEFAULT_INTENDED_USE = ("Research on egocentric 3D body tracking from headset cameras (batch inference on clips or "
                         "frame-by-frame streaming).")
_DEFAULT_LIMITATIONS = ("Only as good as its training data (see above); trained for one camera rig, so another headset "
                        "needs its own rig file and fine-tuning. Not validated for safety-critical use.")
_LICENSE_NOTES = {"dinov3-license": "These weights derive from Meta's DINOv3 (an initialisation or a teacher), so "
                                    "the DINOv3 License's terms apply, not Apache-2.0."}


def base_model_of(repo: RepoConfig) -> str | None:
    """The backbone's pretrained weights on the Hub (``timm/<arch>.<tag>``) when training really started from them
    (``config.json``'s ``backbone.pretrained``); None for a backbone trained from random init."""
    from epfv2_zoo.models.backbones import get_backbone_spec

    if not repo.model.backbone.pretrained:
        return None
    return f"timm/{get_backbone_spec(repo.model.backbone.name).timm_id}"


def model_index(repo: RepoConfig, record: WeightRecord | None = None) -> list[Any]:
    """The card's model-index entries (``huggingface_hub.EvalResult``): one per measured metric id, named with its
    unit, on the split it was measured on. The Hub reads ``dataset.type`` as a dataset id, so entries exist only when
    the record names the real Hub dataset the metrics were measured on (``datasets``); metrics on the synthetic rig
    stay in the card's body table. The baselines never enter the model-index: they are not results of the model."""
    from huggingface_hub import EvalResult

    m = repo.metrics
    if not m.values or record is None or not record.datasets:
        return []
    # the command that measured them is in the card body (EvalResult's source needs a URL we do not have)
    return [EvalResult(task_type=TASK_TYPE, task_name=TASK_NAME, dataset_type=record.datasets[0],
                       dataset_name=record.datasets[0], dataset_split=m.split, metric_type=key,
                       metric_name=f"{key} ({metric_unit(key, m.units)})", metric_value=value)
            for key, value in m.values.items()]


def card_data(repo: RepoConfig, record: WeightRecord | None = None) -> Any:
    """The card's YAML metadata as a ``huggingface_hub.ModelCardData``."""
    from huggingface_hub import ModelCardData

    evals = model_index(repo, record) or None
    tags = [*BASE_TAGS, repo.architecture] + (["auto-labeling", "distillation"] if repo.training.teacher else [])
    return ModelCardData(
        model_name=repo.name, library_name=LIBRARY_NAME, license=repo.license.id, license_name=repo.license.name,
        license_link=repo.license.link, base_model=base_model_of(repo),
        datasets=list(record.datasets) if record and record.datasets else None,
        tags=tags, pipeline_tag=TASK_TYPE, eval_results=evals)


def render_card(repo: RepoConfig, record: WeightRecord | None = None, *, repo_id: str | None = None,
                num_parameters: int | None = None, template_path: str | Path | None = None,
                status: str | None = None, run_config: str | None = None) -> str:
    """The README.md text of a repo: YAML metadata + body rendered from ``template.md``.

    Args:
        repo: the parsed ``config.json``.
        record: the weight's facts (text only; the metrics and license always come from ``repo``).
        repo_id: the Hub repo shown in the card (default: the record's, else "not published").
        num_parameters: shown in the card (default: counted by building the architecture).
        status: how the weights are distributed ("bundled" while the folder is being bundled; default: the
            record's status).
        run_config: the repo file holding the training run's LightningCLI config, linked as provenance.
        template_path: another template (default ``model_cards/template.md``).
    """
    import jinja2

    facts = _model_facts(repo)
    if num_parameters is None:
        num_parameters = facts["num_parameters"]
    cfg = repo.model
    lic = repo.license
    # the known rows in their report order, whatever order config.json (written with sorted keys) gives them
    order = list(BASELINE_ROWS)
    baselines = dict(sorted(repo.metrics.baselines.items(),
                            key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order)))
    license_text = lic.id if lic.id != "other" else f"{lic.name} ({lic.link})"
    ctx = {
        "card_data": card_data(repo, record).to_yaml(),
        "name": repo.name,
        "summary": record.summary if record else f"EgoPoseFormer v2 weights `{repo.name}` ({repo.architecture}).",
        "architecture": repo.architecture,
        "changes": config_changes(cfg, repo.architecture),
        "family": ARCHITECTURE_NAMES[cfg.architecture],
        "architecture_citation": ARCHITECTURE_CITATIONS.get(cfg.architecture, ""),
        "needs_pose": facts["needs_pose"],
        "uncertainty": facts["uncertainty"],
        "stream": facts["stream"],
        "backbone": cfg.backbone.name,
        "base_model": base_model_of(repo),
        "num_parameters": f"{num_parameters / 1e6:.2f} M" if num_parameters >= 1e5 else f"{num_parameters:,}",
        "weights_dtype": repo.weights_dtype,
        "repo_id": repo_id or (record.repo_id if record else "not published"),
        "status": _status_text(record, status),
        "license_text": license_text,
        "license_note": _LICENSE_NOTES.get(lic.name or "", ""),
        "input": input_contract_of(cfg, repo.training.rig),
        "skeleton": cfg.skeleton,
        "load_name": record.name if record else (f"hf-hub:{repo_id}" if repo_id else "path/to/this/folder"),
        "training_data": repo.training.data,
        "teacher": repo.training.teacher,
        "recipe": repo.training.recipe,
        "run_config": run_config,
        "metrics": dict(repo.metrics.values),
        "units": {k: metric_unit(k, repo.metrics.units) for k in repo.metrics.values},
        "baselines": baselines,
        "baseline_notes": {k: BASELINE_ROWS.get(k, "") for k in baselines},
        "metrics_dataset": repo.metrics.dataset,
        "metrics_command": repo.metrics.command,
        "reproduce": list(record.reproduce) if record and record.reproduce else [],
        "intended_use": record.intended_use if record else _DEFAULT_INTENDED_USE,
        "limitations": record.limitations if record else _DEFAULT_LIMITATIONS,
    }
    template = Path(template_path or TEMPLATE_PATH).read_text()
    env = jinja2.Environment(undefined=jinja2.StrictUndefined, keep_trailing_newline=True)
    return env.from_string(template).render(**ctx)


def _status_text(record: WeightRecord | None, status: str | None) -> str:
    """The card renders weights that exist: only a published record is "on the Hub"."""
    status = status or (record.status if record is not None else None)
    if status == "published" and record is not None:
        return f"published, pinned revision `{record.revision}`"
    if status == "bundled":
        return "bundled inside the epfv2_zoo package (loads offline, sha256-checked); not published on the Hub"
    return "trained locally; not published on the Hub"


def _model_facts(repo: RepoConfig) -> dict[str, Any]:
    """What the card says about the network, read from the model ``config.json`` builds (not from the config's
    fields, which a baseline partly ignores): its parameter count, whether it needs the headset poses, whether it
    outputs an uncertainty, and what its tracker carries from frame to frame."""
    from epfv2_zoo.hub.repo_config import inference_config
    from epfv2_zoo.models.baselines.lstm import LSTMState
    from epfv2_zoo.models.build import build_epfv2

    model = build_epfv2(inference_config(repo.model))
    state = model.init_stream_state(1)
    if isinstance(state, LSTMState):
        stream = "frame by frame, carrying the LSTM state"
    elif any(c is not None for c in state.caches):
        stream = "frame by frame with the temporal KV cache"
    else:
        stream = "frame by frame (no temporal model: each frame on its own)"
    return {"num_parameters": sum(p.numel() for p in model.parameters()),
            "needs_pose": model.query.needs_headset_pose, "uncertainty": model.uncertainty_head is not None,
            "stream": stream}


def check_card(text: str, repo: RepoConfig, record: WeightRecord | None = None) -> Any:
    """Parse a rendered card back with huggingface_hub and check its metadata against ``repo``.

    Returns the parsed ``ModelCardData``; raises :class:`RepoFormatError` naming every mismatch.
    """
    from huggingface_hub import ModelCard

    try:
        data = ModelCard(text, ignore_metadata_errors=False).data
    except Exception as e:  # huggingface_hub raises ValueError / YAML errors on malformed metadata
        raise RepoFormatError(f"model card metadata does not parse: {e}") from None
    problems = []
    expect = {"library_name": LIBRARY_NAME, "license": repo.license.id, "base_model": base_model_of(repo),
              "model_name": repo.name, "license_name": repo.license.name, "license_link": repo.license.link}
    for key, value in expect.items():
        if getattr(data, key, None) != value:
            problems.append(f"{key} is {getattr(data, key, None)!r}, expected {value!r}")
    if not data.tags or LIBRARY_NAME not in data.tags:
        problems.append(f"tags {data.tags!r} lack {LIBRARY_NAME!r}")
    parsed = {r.metric_type: float(r.metric_value) for r in (data.eval_results or [])}
    expected = {r.metric_type: r.metric_value for r in model_index(repo, record)}
    if parsed != expected:
        problems.append(f"model-index metrics {parsed} differ from the expected {expected}")
    for key, value in repo.metrics.values.items():
        if f"| {key} | {metric_unit(key, repo.metrics.units)} | {value:.2f} |" not in text:
            problems.append(f"the card's metrics table lacks {key} = {value:.2f}")
    if not repo.metrics.values and "Not yet measured" not in text:
        problems.append("no metrics were measured but the card does not say 'Not yet measured'")
    if problems:
        raise RepoFormatError("model card check failed: " + "; ".join(problems))
    return data

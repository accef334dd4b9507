"""The model-zoo table (README, ``epfv2 info --zoo``), generated from the weight records and the registry.

One row per weight record, i.e. per weight that exists (EPFv2 and the Table 1 baselines, EPFv1 and the EgoBody3M
LSTM): the architecture, its backbone, input (views x H x W), parameter count (counted on the ``meta`` device: nothing
is allocated, so DINOv3-L costs nothing), what it was trained on, its status, the measured test metrics of the record,
and where its model card is. The planned weights (``model_cards/planned/``) follow in a section of their own, one
line each, not as rows of dashes. The README's copy is checked against this in the tests.
"""

from __future__ import annotations

from epfv2_zoo.hub.records import PLANNED_STATUS, WeightRecord, get_record, list_planned, load_records


def _parameters(cfg) -> str:
    import torch

    from epfv2_zoo.models.build import build_model

    with torch.device("meta"):
        n = sum(p.numel() for p in build_model(cfg).parameters())
    return f"{n / 1e6:.2f} M"


def _trained_on(record: WeightRecord) -> str:
    if record.datasets:
        return ", ".join(record.datasets)
    return "synthetic rig (not real data)" if "not real data" in record.training_data else "see card"


def _card(record: WeightRecord) -> str:
    if record.status == "bundled":
        return f"[card](epfv2_zoo/weights/{record.name}/README.md)"
    if record.status == "published":
        return f"[card](https://huggingface.co/{record.repo_id})"
    return "-"


def _metric(record: WeightRecord, key: str) -> str:
    return f"{record.metrics[key]:.2f}" if key in record.metrics else "-"


def zoo_table() -> str:
    """The markdown table and the planned section (module docstring), records sorted loadable first, then by name."""
    records = sorted(load_records().values(), key=lambda r: (r.status not in ("bundled", "published"), r.name))
    lines = ["| weights | architecture | backbone | input (views x H x W) | parameters | trained on | status | "
             "test MPJPE (cm) | test MPJVE (cm/frame) | card |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        cfg = r.config
        h, w = cfg.image_size
        lines.append(f"| `{r.name}` | `{r.architecture}` | `{cfg.backbone.name}` | {cfg.num_views} x {h} x {w} | "
                     f"{_parameters(cfg)} | {_trained_on(r)} | {r.status} | {_metric(r, 'mpjpe')} | "
                     f"{_metric(r, 'mpjve')} | {_card(r)} |")
    return "\n".join(lines) + "\n\n" + planned_section()


def planned_section() -> str:
    """The planned weights, one line each: name, architecture, backbone, input; the section says no weights exist."""
    lines = [f"**Planned** ({PLANNED_STATUS}: the recipe and card text exist, the weights do not; "
             "`epfv2_zoo.load(NAME)` says so):", ""]
    for name in list_planned():
        r = get_record(name)
        cfg = r.config
        h, w = cfg.image_size
        lines.append(f"- `{name}`: `{r.architecture}` (`{cfg.backbone.name}`, {cfg.num_views} x {h} x {w})")
    return "\n".join(lines)

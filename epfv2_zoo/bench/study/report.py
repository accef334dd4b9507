"""The ablation study's report: statistics over seeds, the direction rule, results.json, results.md, the ALS plot.

Direction rule (:func:`direction`). For a row with reference row r (``full`` unless stated), on overall MPJPE:
``d = mean(row) - mean(r)``; the noise threshold is ``max(k * SE, floor * mean(r))`` with
``SE = sqrt(s_row^2 / n_row + s_r^2 / n_r)`` (sample std over seeds, ddof = 1; a row with one seed contributes 0),
``k = 2`` (about a 95% two-sample band) and ``floor = 1%``. ``|d| <= threshold``: "within noise"; else "better"
(lower error) or "worse". With fewer than 2 seeds on either side the noise is not estimated (only the floor applies)
and the verdict is starred. "Holds" (:func:`holds`) compares it with the paper's direction for that row.

Each row is shown beside the paper's numbers (:data:`epfv2_zoo.paper.ABLATIONS`). The paper's direction for a row
(:func:`paper_direction`) is read from those numbers where the paper has the row and its reference; rows it has no
number for (the ALS curve's points, a backbone the paper did not run) state it in their ``Variant``.

The image probe (rows with ``Variant.image_probe``) reports the same weights scored with their own, blank and another
clip's images, and per seed what the blank and the other images cost in overall MPJPE.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from epfv2_zoo.atomic import atomic_write_text
from epfv2_zoo.bench.study.definition import IMAGE_PROBES, METRICS, TEACHER, Study, Variant
from epfv2_zoo.bench.study.runner import write_json_atomic
from epfv2_zoo.paper import ABLATIONS

Direction = Literal["better", "worse", "within noise"]


# ------------------------------------------------------------------------------------------------ statistics
@dataclass(frozen=True)
class Stats:
    """Mean and sample standard deviation (ddof = 1; None for one value) over seeds."""

    mean: float
    std: float | None
    n: int

    @classmethod
    def of(cls, values: Sequence[float]) -> "Stats":
        if not values:
            raise ValueError("Stats.of needs at least one value")
        n = len(values)
        mean = sum(values) / n
        std = math.sqrt(sum((x - mean) ** 2 for x in values) / (n - 1)) if n > 1 else None
        return cls(mean, std, n)

    def text(self) -> str:
        """``"mean ± std"`` to 2 decimals, or just the mean for one value."""
        return f"{self.mean:.2f}" if self.std is None else f"{self.mean:.2f} ± {self.std:.2f}"


@dataclass(frozen=True)
class Verdict:
    direction: Direction
    difference: float
    threshold: float
    noise_estimated: bool


def direction(row: Stats, reference: Stats, k: float = 2.0, floor: float = 0.01) -> Verdict:
    """The rule of the module docstring: is ``row`` (an error, lower is better) better than ``reference``?"""
    var = sum((s.std or 0.0) ** 2 / s.n for s in (row, reference))
    threshold = max(k * math.sqrt(var), floor * abs(reference.mean))
    d = row.mean - reference.mean
    verdict: Direction = "within noise" if abs(d) <= threshold else ("better" if d < 0 else "worse")
    return Verdict(verdict, d, threshold, row.n > 1 and reference.n > 1)


def holds(paper: str | None, verdict: Verdict | None) -> str:
    """"yes" / "no" where the synthetic verdict agrees / disagrees with the paper; "inconclusive" within noise."""
    if paper is None or verdict is None:
        return "-"
    if verdict.direction == "within noise":
        return "inconclusive"
    return "yes" if verdict.direction == paper else "no"


def paper_direction(v: Variant) -> Literal["better", "worse"] | None:
    """The paper's verdict on ``v`` against its reference: from :data:`ABLATIONS` where the paper has both rows."""
    row, ref = ABLATIONS.get(v.name), ABLATIONS.get(v.reference or "")
    if row is not None and ref is not None:
        return "better" if row.overall < ref.overall else "worse"
    return v.paper_direction


# ------------------------------------------------------------------------------------------------ report
def _image_probe(runs: list[dict[str, Any]]) -> dict[str, Any] | None:
    """Own / probe metric stats over seeds and, per seed, what each probe costs in overall MPJPE (cm)."""
    runs = [r for r in runs if all(f"{p}/overall" in r["metrics"] for p in IMAGE_PROBES)]
    if not runs:
        return None
    rows = {"real": {m: dataclasses.asdict(Stats.of([r["metrics"][m] for r in runs])) for m in METRICS}}
    rows |= {p: {m: dataclasses.asdict(Stats.of([r["metrics"][f"{p}/{m}"] for r in runs])) for m in METRICS}
             for p in IMAGE_PROBES}
    cost = {p: {str(r["seed"]): r["metrics"][f"{p}/overall"] - r["metrics"]["overall"] for r in runs}
            for p in IMAGE_PROBES}
    return {"rows": rows, "cost_overall": cost}


def summarise(study: Study, results: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """results.json: per variant the metric stats, paper numbers and verdict; the ALS curve; budget; rule."""
    stats = {name: {m: Stats.of([r["metrics"][m] for r in runs]) for m in METRICS}
             for name, runs in results.items() if runs and name != TEACHER}
    rows = {}
    for v in study.variants:
        s = stats.get(v.name)
        ref = stats.get(v.reference) if v.reference else None
        verdict = direction(s["overall"], ref["overall"]) if s and ref else None
        paper = ABLATIONS.get(v.name)
        expected = paper_direction(v)
        by_seed = {r["seed"]: r["metrics"]["overall"] for r in results.get(v.name, [])}
        ref_by_seed = {r["seed"]: r["metrics"]["overall"] for r in results.get(v.reference or "", [])}
        paired = sorted(set(by_seed) & set(ref_by_seed))
        rows[v.name] = {
            "label": v.label, "group": v.group, "reference": v.reference,
            # paired by seed (same data order and augmentation): in how many seeds the row beat its reference
            "seeds_better": [sum(by_seed[k] < ref_by_seed[k] for k in paired), len(paired)] if paired else None,
            "seeds": sorted(r["seed"] for r in results.get(v.name, [])),
            "metrics": {m: dataclasses.asdict(x) for m, x in s.items()} if s else None,
            "paper": dataclasses.asdict(paper) if paper else None, "paper_direction": expected,
            "verdict": dataclasses.asdict(verdict) if verdict else None, "holds": holds(expected, verdict)}
        if v.image_probe and (probe := _image_probe(results.get(v.name, []))):
            rows[v.name]["image_probe"] = probe
    curve = [{"unlabeled_sequences": n, "variant": name,
              **({"overall": dataclasses.asdict(stats[name]["overall"])} if name in stats else {})}
             for n, name in study.als_curve]
    teacher = results.get(TEACHER)
    return {"budget": dataclasses.asdict(study.budget), "variants": rows, "als_curve": curve,
            "teacher": {m: dataclasses.asdict(Stats.of([r["metrics"][m] for r in teacher])) for m in METRICS}
            if teacher else None,
            "rule": "overall MPJPE vs the reference row: within noise if |d| <= max(2 SE, 1% of the reference), "
                    "SE = sqrt(s_row^2/n_row + s_ref^2/n_ref), sample std over seeds"}


def _cell(m: dict[str, Any] | None) -> str:
    if m is None:
        return "not run"
    return Stats(**m).text()


def _paper_cell(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


#: Metric columns per table: Table 1's six (the paper's order), the others four.
_TABLE1_COLUMNS = ("overall", "mpjve", "wrists", "shoulders", "legs", "feet")
_COLUMNS = ("overall", "wrists", "legs", "mpjve")
_GROUPS = (("table1", "Table 1: EPFv2 against the baselines", _TABLE1_COLUMNS),
           ("table2", "Table 2: components and ALS", _COLUMNS), ("seq_len", "Sequence length", _COLUMNS),
           ("backbone", "Backbone", _COLUMNS), ("als_curve", "ALS curve points", _COLUMNS),
           ("diagnostic", "Diagnostics (not in the paper)", _COLUMNS))
_NAMES = {"overall": "Overall", "mpjve": "MPJVE", "wrists": "Wrists", "shoulders": "Shoulders", "legs": "Legs",
          "feet": "Feet"}
_ABBREVIATIONS = {"overall": "O", "mpjve": "V", "wrists": "W", "shoulders": "S", "legs": "L", "feet": "F"}


def _group_rows(summary: dict[str, Any], group: str) -> list[tuple[str, dict[str, Any]]]:
    """The rows of a table: the group's variants, with the shared rows (mean pose, full, ALS) where it shows them."""
    variants, b = summary["variants"], summary["budget"]
    rows = [(n, r) for n, r in variants.items() if r["group"] == group]
    if not rows:
        return []
    full = variants.get("full")  # absent when --only left it out
    shared: list[tuple[str, dict[str, Any]]] = []
    if group == "table1":
        shared = [(n, variants[n]) for n in ("mean_pose",) if n in variants]
        rows += [(n, {**variants[n], "label": label}) for n, label in
                 (("full", "EPFv2 w/o ALS"), ("als_lunc", "EPFv2 with ALS")) if n in variants]
    elif group == "seq_len" and full:
        shared = [("full", {**full, "label": f"sequence length {b['clip_len']} (full)"})]
    elif group == "backbone" and full:
        shared = [("full", {**full, "label": "backbone of the full model"})]
    return shared + rows


def render_markdown(summary: dict[str, Any]) -> str:
    """results.md: the paper's tables with the synthetic numbers, the paper's, and the direction verdicts."""
    b = summary["budget"]
    seeds = len(b["seeds"])
    encoder = (f", backbone loaded from `{b['encoder_from']}`" + (" and frozen" if b.get("freeze_backbone") else "")
               if b.get("encoder_from") else "")
    lines = ["# EPFv2 and its baselines on the synthetic rig", "",
             f"Model `{b['arch']}`{encoder}, {b['steps']} steps per run, batch {b['batch_size']} clips of "
             f"{b['clip_len']} frames, {b['image_size'][0]}x{b['image_size'][1]} px, {b['train_sequences']} train / "
             f"{b['test_sequences']} test sequences, {seeds} seed(s). Metrics: synthetic test split, headset frame, cm "
             "(MPJVE cm/frame), mean ± std over seeds. Paper: EgoBody3M (Tables 1 and 2, the sequence-length and "
             "backbone tables).", ""]
    any_star = False
    for group, title, columns in _GROUPS:
        rows = _group_rows(summary, group)
        if not rows or all(r["group"] != group for _, r in rows):
            continue
        paper_head = "Paper (" + " / ".join(_ABBREVIATIONS[c] for c in columns) + ")"
        header = ["Variant", *(_NAMES[c] for c in columns), paper_head, "vs", "Paper", "Synthetic", "Holds",
                  "Seeds better"]
        lines += [f"## {title}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for name, r in rows:
            m = r["metrics"] or {}
            p = r["paper"]
            paper = " / ".join(_paper_cell(p.get(k)) for k in columns) if p else "-"
            v = r["verdict"]
            synth = "-" if v is None else v["direction"] + ("" if v["noise_estimated"] else "*")
            any_star |= v is not None and not v["noise_estimated"]
            reference = r["reference"] is None or r["group"] != group
            cells = [r["label"], *(_cell(m.get(c)) for c in columns), paper,
                     "-" if reference else r["reference"], "-" if reference else r["paper_direction"] or "-",
                     "-" if reference else synth, "-" if reference else r["holds"],
                     "-" if reference or not r.get("seeds_better") else "{}/{}".format(*r["seeds_better"])]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    lines += _probe_lines(summary)
    if summary["als_curve"]:
        lines += ["## ALS curve (overall MPJPE against the unlabeled pool)", "", "| Unlabeled sequences | Variant | "
                  "Overall |", "|---|---|---|"]
        for point in summary["als_curve"]:
            lines.append(f"| {point['unlabeled_sequences']} | {point['variant']} | {_cell(point.get('overall'))} |")
        lines += ["", "![ALS curve](als_curve.png)", ""]
    if summary.get("teacher"):
        t = summary["teacher"]
        lines += [f"ALS teacher (backbone `{b['teacher_backbone']}`, {b['teacher_steps']} steps): overall "
                  f"{_cell(t['overall'])} cm.", ""]
    lines += [f"Direction rule: {summary['rule']}; \"vs\" names the reference row, \"Paper\" the paper's direction "
              "against it, \"Holds\" whether the synthetic rig agrees (inconclusive within noise); \"Seeds better\" "
              "in how many seeds the row had a lower overall MPJPE than its reference run of the same seed (same data "
              "order)."]
    if any_star:
        lines.append("\\* fewer than 2 seeds: the seed noise is not estimated, only the 1% floor applies.")
    return "\n".join(lines) + "\n"


def _probe_lines(summary: dict[str, Any]) -> list[str]:
    """The image probe's table per probed row: own / blank / another clip's images, and the cost per seed."""
    lines: list[str] = []
    labels = {"real": "its own", "blank": "blank (each clip's mean intensity)", "other_clip": "another clip's"}
    for name, r in summary["variants"].items():
        probe = r.get("image_probe")
        if not probe:
            continue
        lines += [f"## Image probe: {r['label']}", "", "The same trained weights, scored with other images (headset "
                  "poses and rig stay the clip's own).", "",
                  "| Images | " + " | ".join(_NAMES[c] for c in _TABLE1_COLUMNS) + " |",
                  "|" + "---|" * (len(_TABLE1_COLUMNS) + 1)]
        for key, row in probe["rows"].items():
            lines.append(f"| {labels[key]} | " + " | ".join(_cell(row[c]) for c in _TABLE1_COLUMNS) + " |")
        lines.append("")
        for p, per_seed in probe["cost_overall"].items():
            costs = ", ".join(f"seed {k}: {v:+.2f}" for k, v in per_seed.items())
            lines.append(f"- {labels[p]} images cost overall MPJPE {costs} cm")
        lines.append("")
    return lines


def plot_als_curve(summary: dict[str, Any], path: str | Path) -> bool:
    """Plot overall MPJPE (mean ± std) against the unlabeled pool size to ``path`` (PNG); False if no point ran."""
    from epfv2_zoo.viz.style import new_figure

    pts = [p for p in summary["als_curve"] if "overall" in p]
    if not pts:
        return False
    fig = new_figure(5.0, 3.5)
    ax = fig.add_subplot(1, 1, 1)
    x = [p["unlabeled_sequences"] for p in pts]
    y = [p["overall"]["mean"] for p in pts]
    err = [p["overall"]["std"] or 0.0 for p in pts]
    ax.errorbar(x, y, yerr=err, marker="o", capsize=3)
    ax.set_xlabel("unlabeled sequences (ALS pool)")
    ax.set_ylabel("overall MPJPE (cm)")
    ax.set_title("ALS on the synthetic rig")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(str(path), format="png")
    return True


def write_report(study: Study, results: dict[str, list[dict[str, Any]]], out: str | Path) -> dict[str, Any]:
    """Write results.json, results.md and als_curve.png to ``out``; return the summary."""

    out = Path(out)
    summary = summarise(study, results)
    write_json_atomic(out / "results.json", summary)
    atomic_write_text(out / "results.md", render_markdown(summary))
    plot_als_curve(summary, out / "als_curve.png")
    return summary

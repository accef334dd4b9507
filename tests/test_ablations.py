"""The ablation study machinery: study definition, direction rule, report, resumability, one micro end-to-end run."""

from __future__ import annotations

import dataclasses
import json
import zlib
from pathlib import Path

import pytest

from epfv2_zoo.bench.study.definition import (DEFAULT_BUDGET, MEAN_POSE, METRICS, QUICK_BUDGET, TEACHER, Budget,
                                              RunSpec, paper_study, result_path, run_specs)
from epfv2_zoo.bench.study.report import Stats, direction, holds, render_markdown, summarise, write_report
from epfv2_zoo.bench.study.runner import _DATASETS, execute
from epfv2_zoo.models.backbones import list_backbones
from epfv2_zoo.models.registry import get_config


@pytest.fixture
def quick(tmp_path):
    """QUICK_BUDGET with an encoder file that exists (the executor checks it before any run; the fake runners below
    never read it)."""
    encoder = tmp_path / "encoder.ckpt"
    encoder.write_bytes(b"")
    return dataclasses.replace(QUICK_BUDGET, encoder_from=str(encoder))


@pytest.mark.parametrize("budget", [QUICK_BUDGET, DEFAULT_BUDGET], ids=["quick", "default"])
def test_every_variant_is_a_valid_override_set_of_one_model(budget):
    study = paper_study(budget)
    full = get_config(budget.arch, **study.variant("full").model_overrides(budget))
    assert full.heads.refine == "param" and full.decoder.temporal and full.decoder.projection_condition
    assert full.query.kind == "headset" and full.heads.uncertainty and full.decoder.window == budget.clip_len
    for v in study.variants:
        cfg = get_config(v.arch or budget.arch, **v.model_overrides(budget))  # raises on an unknown key or type
        assert cfg.backbone.name in list_backbones(include_test=True)
        assert cfg.image_size == tuple(budget.image_size) and cfg.num_views == full.num_views
        if v.arch is not None:  # a Table 1 baseline: another architecture on the same backbone
            assert v.group == "table1" and cfg.architecture != full.architecture and cfg.backbone == full.backbone
            continue
        changed = {f for f in ("backbone", "query", "decoder", "heads") if getattr(cfg, f) != getattr(full, f)}
        expected = {"kpt_head": {"heads"}, "no_temporal": {"decoder"}, "no_projection_condition": {"decoder"},
                    "learned_query": {"query"}, "no_uncertainty": {"heads"}, f"seq_len_{budget.short_clip_len}":
                    {"decoder"}, f"backbone_{budget.other_backbone}": {"backbone"}}.get(v.name, set())
        assert changed == expected, v.name
        assert (v.als is not None) == (v.name.startswith("als")), v.name
    assert get_config(budget.arch, **study.variant("kpt_head").model_overrides(budget)).heads.refine == "kpt"
    assert get_config(budget.arch, **study.variant("learned_query").model_overrides(budget)).query.kind == "learned"
    assert study.variant("als_no_lunc").als.lambda_2 == 0 and study.variant("als_lunc").als.lambda_2 > 0
    curve = dict(study.als_curve)
    assert curve[0] == "full" and curve[budget.unlabeled_sequences] == "als_lunc"
    assert [n for n, _ in study.als_curve] == sorted(budget.als_pool_sizes)
    assert all(study.variant(name).als.unlabeled_sequences == n for n, name in study.als_curve if n)
    assert len({v.name for v in study.variants}) == len(study.variants)


def test_budgets_and_run_specs():
    assert len(DEFAULT_BUDGET.seeds) >= 2 and len(QUICK_BUDGET.seeds) == 1
    with pytest.raises(ValueError, match="short_clip_len"):
        dataclasses.replace(QUICK_BUDGET, short_clip_len=QUICK_BUDGET.clip_len)
    budget = dataclasses.replace(QUICK_BUDGET, seeds=(0, 3))
    specs = run_specs(paper_study(budget), "out")
    for seed in (0, 3):
        mine = [s for s in specs if s.seed == seed]
        assert mine[0].variant == TEACHER and mine[0].publish_dir == str(Path("out") / "teacher" / f"seed{seed}")
        assert mine[0].overrides["backbone__name"] == budget.teacher_backbone
        assert all(s.teacher_dir == mine[0].publish_dir for s in mine if s.als is not None)
        assert all(s.teacher_dir is None for s in mine if s.als is None)
        assert {s.batch_size for s in mine} == {budget.batch_size}  # clips per step: the short row sees fewer frames
        assert {s.clip_len for s in mine} == {budget.clip_len, budget.short_clip_len}
        assert {s.encoder_from for s in mine} == {budget.encoder_from} and all(s.freeze_backbone for s in mine)
        assert [s.variant for s in mine if s.image_probe] == ["full"]
        assert {s.variant: s.arch for s in mine if s.arch != budget.arch} == {
            "egobody3m_lstm": "egobody3m-lstm-small", "epfv1": "epfv1-small"}
        assert {s.eval_clip_len for s in mine} == {budget.clip_len}
        assert {s.steps for s in mine[1:] if s.variant != MEAN_POSE} == {budget.steps}
        assert [s.steps for s in mine if s.variant == MEAN_POSE] == [0]  # the no-image baseline trains nothing
    with pytest.raises(ValueError, match="unknown variant"):
        paper_study(budget).select(["full", "nope"])
    with pytest.raises(ValueError, match="freeze a random backbone"):
        dataclasses.replace(QUICK_BUDGET, encoder_from=None)
    with pytest.raises(ValueError, match="cannot load encoder_from"):
        dataclasses.replace(QUICK_BUDGET, other_backbone="resnet18")
    with pytest.raises(ValueError, match="no egobody3m-lstm preset sized like 'epfv2-tiny'"):
        paper_study(dataclasses.replace(QUICK_BUDGET, arch="epfv2-tiny", extra_overrides=(("num_views", 4),)))
    assert all(s.variant != TEACHER for s in run_specs(paper_study(budget).select(["full", "kpt_head"]), "o"))


def test_direction_rule_on_hand_made_numbers():
    ref = Stats.of([4.0, 4.2, 4.4])
    assert ref.mean == pytest.approx(4.2) and ref.std == pytest.approx(0.2) and ref.n == 3
    # 2 SE of the difference = 2 * sqrt(0.04/3 + 0.04/3) = 0.327
    assert direction(Stats.of([4.5, 4.7, 4.9]), ref).direction == "worse"
    assert direction(Stats.of([3.7, 3.8, 3.9]), ref).direction == "better"
    v = direction(Stats.of([4.3, 4.5, 4.7]), ref)
    assert v.direction == "within noise" and v.threshold == pytest.approx(2 * (0.08 / 3) ** 0.5)
    assert v.noise_estimated and v.difference == pytest.approx(0.3)
    one = direction(Stats.of([4.25]), Stats.of([4.2]))  # one seed: only the 1% floor (0.042)
    assert one.direction == "worse" and not one.noise_estimated and one.threshold == pytest.approx(0.042)
    assert direction(Stats.of([4.23]), Stats.of([4.2])).direction == "within noise"
    assert holds("worse", one) == "yes" and holds("better", one) == "no"
    assert holds("better", v) == "inconclusive" and holds(None, v) == "-"
    with pytest.raises(ValueError):
        Stats.of([])


def fake_metrics(spec: RunSpec) -> dict[str, float]:
    """Deterministic made-up numbers per (variant, seed): full 4.0 cm, kpt head and baselines worse, ALS better,
    others near; the probed full model loses 1 cm with blank images and 2 with another clip's."""
    base = {"full": 4.0, "kpt_head": 4.6, "als_lunc": 3.5, "epfv1": 5.0, "egobody3m_lstm": 5.5}.get(spec.variant, 4.02)
    jitter = (zlib.crc32(f"{spec.variant}{spec.seed}".encode()) % 100) / 1000
    if spec.publish_dir is not None:
        Path(spec.publish_dir).mkdir(parents=True, exist_ok=True)
        (Path(spec.publish_dir) / "config.json").write_text("{}")
    own = {"overall": base + jitter, "wrists": base + 1.5, "shoulders": base - 1.0, "legs": base + 2.5,
           "feet": base + 4.0, "mpjve": 0.4}
    probes = {f"{p}/{k}": v + cost for p, cost in (("blank", 1.0), ("other_clip", 2.0)) for k, v in own.items()}
    return own | (probes if spec.image_probe else {})


class CountingRunner:
    def __init__(self) -> None:
        self.calls: list[tuple[str, int]] = []

    def __call__(self, spec: RunSpec) -> dict[str, float]:
        self.calls.append((spec.variant, spec.seed))
        return fake_metrics(spec)


def test_table_rendering_and_files(tmp_path, quick):
    study = paper_study(dataclasses.replace(quick, seeds=(0, 1, 2)))
    study = study.select([v.name for v in study.variants if v.name != "no_uncertainty"])
    results = execute(study, tmp_path, runner=CountingRunner(), log=lambda s: None)
    summary = write_report(study, results, tmp_path)
    md = (tmp_path / "results.md").read_text()
    assert json.loads((tmp_path / "results.json").read_text()) == json.loads(json.dumps(summary))
    assert (tmp_path / "als_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| Variant | Overall | Wrists | Legs | MPJVE |" in md
    kpt = next(line for line in md.splitlines() if line.startswith("| use kpt head"))
    assert "4.35 / 6.02 / 7.17 / -" in kpt and "| worse | worse | yes | 0/3 |" in kpt and " ± " in kpt
    als = next(line for line in md.splitlines() if line.startswith("| + ALS + L_uncertainty |"))
    assert "4.02 / 4.99 / 6.66 / 0.42" in als and "| better | better | yes | 3/3 |" in als
    assert summary["variants"]["als_lunc"]["seeds_better"] == [3, 3] and summary["variants"]["full"]["seeds_better"] is None
    assert "within noise" in md and "inconclusive" in md and "## Sequence length" in md and "## Backbone" not in md
    assert "| Variant | Overall | MPJVE | Wrists | Shoulders | Legs | Feet | Paper (O / V / W / S / L / F) |" in md
    lstm = next(line for line in md.splitlines() if line.startswith("| EgoBody3M LSTM model |"))
    assert "5.18 / 0.54 / 6.14 / 2.80 / 8.40 / 10.25" in lstm and "| full | worse | worse | yes | 0/3 |" in lstm
    table1 = md[md.index("## Table 1"):md.index("## Table 2")]
    assert "| EPFv2 with ALS |" in table1 and "4.02 / 0.42 / 4.99 / 2.33 / 6.66 / 8.69" in table1
    assert "| mean training pose" in table1
    probe = summary["variants"]["full"]["image_probe"]
    assert probe["rows"]["blank"]["overall"]["mean"] == pytest.approx(probe["rows"]["real"]["overall"]["mean"] + 1)
    assert probe["cost_overall"]["other_clip"] == {str(k): pytest.approx(2.0) for k in (0, 1, 2)}
    assert "## Image probe: EPFv2 w/o ALS (full model)" in md and "seed 1: +1.00" in md
    assert "4.17 / 5.74 / 6.91 / 0.42" in md  # the full model's paper row
    assert summary["variants"]["kpt_head"]["metrics"]["overall"]["n"] == 3
    assert [p["unlabeled_sequences"] for p in summary["als_curve"]] == list(QUICK_BUDGET.als_pool_sizes)
    assert summary["teacher"] is not None
    # a partial study renders its missing rows as "not run"
    partial = summarise(paper_study(quick), {k: results[k] for k in ("full", "kpt_head")})
    assert "| w/o uncertainty | not run |" in render_markdown(partial)
    # a study run with --only and without the full model still renders (a seed split over processes)
    only = paper_study(quick).select(["seq_len_2", "als_lunc"])
    assert "| sequence length 2 |" in render_markdown(summarise(only, {"seq_len_2": results["seq_len_2"]}))


def test_finished_runs_are_not_recomputed(tmp_path, quick):
    study = paper_study(quick).select(["full", "kpt_head", "als_lunc"])
    runner = CountingRunner()
    first = execute(study, tmp_path, runner=runner, log=lambda s: None)
    assert runner.calls == [(TEACHER, 0), ("full", 0), ("kpt_head", 0), ("als_lunc", 0)]
    assert first["kpt_head"][0]["metrics"] == {k: pytest.approx(v) for k, v in fake_metrics(
        run_specs(study, tmp_path)[2]).items()}
    runner.calls.clear()
    again = execute(study, tmp_path, runner=runner, log=lambda s: None)
    assert runner.calls == [] and again == first
    result_path(tmp_path, "kpt_head", 0).unlink()
    (tmp_path / "teacher" / "seed0" / "config.json").unlink()  # a lost teacher folder is retrained
    execute(study, tmp_path, runner=runner, log=lambda s: None)
    assert runner.calls == [(TEACHER, 0), ("kpt_head", 0)]
    assert not list(tmp_path.rglob(".tmp-*")), "atomic writes leave no temporary files"
    runner.calls.clear()
    changed = paper_study(dataclasses.replace(quick, steps=7)).select(["kpt_head", "full"])
    result_path(tmp_path, "kpt_head", 0).unlink()
    with pytest.raises(ValueError, match="another run spec"):  # checked before anything runs
        execute(changed, tmp_path, runner=runner, log=lambda s: None)
    assert runner.calls == []


def test_micro_end_to_end_through_the_real_training_code(tmp_path):
    from safetensors.torch import save_file

    from epfv2_zoo.models.registry import create_model

    encoder = tmp_path / "encoder.safetensors"  # a backbone file in the layout encoder_from reads
    save_file({f"model.backbone.{k}": v for k, v in create_model("epfv2-small").backbone.state_dict().items()},
              str(encoder))
    budget = Budget(arch="epfv2-small", steps=3, teacher_steps=1, teacher_backbone="test_resnet", other_backbone=None,
                    encoder_from=str(encoder), freeze_backbone=True, image_size=(64, 96), clip_len=3,
                    short_clip_len=2, stride=3, sequence_length=6, train_sequences=1, test_sequences=2,
                    unlabeled_sequences=1, als_pool_sizes=(0, 1), batch_size=1, eval_batch_size=2, warmup_steps=1,
                    seeds=(0,))
    with pytest.raises(FileNotFoundError, match="epfv2 fit --config synthetic_heatmap"):
        execute(paper_study(dataclasses.replace(budget, encoder_from=str(tmp_path / "missing.ckpt"))), tmp_path)
    study = paper_study(budget).select(["full", "als_lunc"])
    logs: list[str] = []
    results = execute(study, tmp_path, log=logs.append)
    assert set(results) == {TEACHER, "full", "als_lunc"}
    for runs in results.values():
        m = runs[0]["metrics"]
        assert all(0 < m[k] < 1000 for k in METRICS), m
    assert (tmp_path / "teacher" / "seed0" / "config.json").exists()
    train_sets = [d for (cfg, split), d in _DATASETS.items() if split == "train" and cfg.sequence_length == 6]
    assert len(train_sets) == 1, "the three runs share one rendered train split"
    assert results["full"][0]["metrics"]["overall"] != results["als_lunc"][0]["metrics"]["overall"]
    full = results["full"][0]["metrics"]
    assert {"blank/overall", "other_clip/feet"} <= set(full) and full["blank/overall"] != full["overall"]
    summary = write_report(study, results, tmp_path)
    assert summary["variants"]["als_lunc"]["verdict"]["direction"] in ("better", "worse", "within noise")
    assert "+ ALS + L_uncertainty" in (tmp_path / "results.md").read_text()
    logs.clear()
    execute(study, tmp_path, log=logs.append)
    assert sum("skipped" in line for line in logs) == 3


def test_schedule_rows_and_results_written_before_a_spec_field_existed(tmp_path, quick):
    study = paper_study(quick).select(["full", "full_mse_only"])
    specs = {s.variant: s for s in run_specs(study, tmp_path)}
    assert specs["full"].schedule is None and specs["full_mse_only"].schedule == {"w_d_start": 1.0, "w_d_end": 1.0}
    execute(study, tmp_path, runner=CountingRunner(), log=lambda s: None)
    path = result_path(tmp_path, "full", 0)
    record = json.loads(path.read_text())
    del record["spec"]["schedule"]  # as written before RunSpec had the field
    path.write_text(json.dumps(record))
    runner = CountingRunner()
    execute(study, tmp_path, runner=runner, log=lambda s: None)
    assert runner.calls == []  # still recognised as done
    record["spec"]["steps"] += 1
    path.write_text(json.dumps(record))
    with pytest.raises(ValueError, match="another run spec"):
        execute(study, tmp_path, runner=runner, log=lambda s: None)


def test_cli_takes_the_encoder_and_says_how_to_make_a_missing_one(tmp_path, capsys):
    from epfv2_zoo.cli import main

    missing = tmp_path / "missing.ckpt"
    assert main(["bench", "ablations", "--encoder", str(missing), "--only", "full", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert str(missing) in err and "epfv2 fit --config synthetic_heatmap" in err
    assert not (tmp_path / "full").exists()

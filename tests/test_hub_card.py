"""Model cards: rendered from config.json (+ facts), metadata parsed back with huggingface_hub, no invented numbers."""

from __future__ import annotations

import dataclasses

import pytest
from huggingface_hub import ModelCard

from epfv2_zoo.hub import card as C
from epfv2_zoo.hub.errors import RepoFormatError
from epfv2_zoo.hub.records import get_record
from epfv2_zoo.hub.repo_config import LicenseInfo, MetricsInfo, RepoConfig, TrainingInfo
from epfv2_zoo.models.registry import get_config

METRICS = {"mpjpe": 4.0234, "mpjve": 0.4171, "mpjpe_wrists": 6.66}
BASELINES = {"mean training pose": {"mpjpe": 18.34, "mpjve": 1.37}}
DATASET_ID = "example-org/egobody3m"  # a Hub dataset id, as a record on real data would name it


def _repo(name="epfv2-r18.synth", metrics=None, lic=None, teacher=None, pretrained=False, baselines=None) -> RepoConfig:
    rec = get_record(name)
    model = get_config(rec.architecture, backbone__pretrained=pretrained)
    return RepoConfig(name=name, architecture=rec.architecture, model=model,
                      training=TrainingInfo(data=rec.training_data, rig=rec.rig, teacher=teacher or rec.teacher),
                      metrics=MetricsInfo(values=metrics or {}, dataset="the test split" if metrics else None,
                                          command="epfv2 evaluate x.ckpt" if metrics else None,
                                          baselines=baselines or {}, split="test" if metrics else None),
                      license=lic or LicenseInfo(rec.license, rec.license_name, rec.license_link))


def _on_hub_dataset(name="epfv2-r18.synth"):
    return dataclasses.replace(get_record(name), datasets=(DATASET_ID,))


def test_card_of_a_random_init_run_claims_no_base_model():
    repo = _repo(metrics=METRICS, baselines=BASELINES)
    text = C.render_card(repo, get_record("epfv2-r18.synth"), num_parameters=12_200_000)
    data = C.check_card(text, repo, get_record("epfv2-r18.synth"))
    assert data.base_model is None and "base_model" not in text.split("---")[1]
    assert "trained from random initialisation (no pretrained weights)" in text
    # metrics on data without a Hub dataset id stay in the body: no model-index with a made-up dataset
    assert data.eval_results is None and "model-index" not in text
    assert "| mpjpe | cm | 4.02 | 18.34 |" in text and "| mpjve | cm/frame | 0.42 | 1.37 |" in text
    assert "| mpjpe_wrists | cm | 6.66 | - |" in text and "*mean training pose*: the mean pose" in text
    assert "epfv2 evaluate x.ckpt" in text and "Not yet measured" not in text
    assert data.library_name == "epfv2_zoo" and "12.20 M" in text


def test_card_of_a_pretrained_backbone_run_on_a_hub_dataset():
    repo = _repo(metrics=METRICS, pretrained=True, baselines=BASELINES)
    record = _on_hub_dataset()
    text = C.render_card(repo, record, num_parameters=5)
    data = C.check_card(text, repo, record)
    assert data.base_model == "timm/resnet18.tv_in1k" and "initialised from [`timm/resnet18.tv_in1k`]" in text
    parsed = ModelCard(text).data
    assert {r.metric_type: r.metric_value for r in parsed.eval_results} == METRICS  # never a baseline or constant
    assert {r.dataset_type for r in parsed.eval_results} == {DATASET_ID}
    assert {r.dataset_split for r in parsed.eval_results} == {"test"}
    assert {r.metric_name for r in parsed.eval_results} == {"mpjpe (cm)", "mpjve (cm/frame)", "mpjpe_wrists (cm)"}
    assert data.datasets == [DATASET_ID] and data.license == "apache-2.0" and "epfv2_zoo" in data.tags


@pytest.mark.parametrize("name", ["epfv2-r18.synth", "epfv2-r18-sf.ego4view", "epfv2-dinov3-b.synth", "epfv2-mnv4s.als"])
def test_unmeasured_card_says_so(name):
    repo = _repo(name)
    text = C.render_card(repo, get_record(name), num_parameters=1000)
    assert "Not yet measured" in text and "model-index" not in text
    assert get_record(name).summary in text and get_record(name).training_data in text
    C.check_card(text, repo)


def test_dinov3_card_carries_its_license():
    repo = _repo("epfv2-mnv4s.als")
    data = C.check_card(C.render_card(repo, get_record("epfv2-mnv4s.als"), num_parameters=10), repo)
    assert (data.license, data.license_name) == ("other", "dinov3-license")
    text = C.render_card(repo, get_record("epfv2-mnv4s.als"), num_parameters=10)
    assert "DINOv3 License's terms apply" in text and "Teacher (auto-labeling system): `epfv2-dinov3-b.synth`" in text
    assert "distillation" in data.tags


def test_card_from_config_alone():
    repo = _repo(metrics=METRICS)
    text = C.render_card(RepoConfig.from_dict(repo.to_dict()), num_parameters=5)  # no facts file
    C.check_card(text, repo)
    assert repo.training.data in text and "| mpjve | cm/frame | 0.42 |" in text


def test_check_card_catches_tampering():
    repo = _repo(metrics=METRICS)
    record = _on_hub_dataset()
    text = C.render_card(repo, record, num_parameters=5)
    with pytest.raises(RepoFormatError, match="model-index metrics"):
        C.check_card(text.replace("value: 4.0234", "value: 3.0"), repo, record)
    with pytest.raises(RepoFormatError, match="metrics table lacks mpjpe"):
        C.check_card(text.replace("| mpjpe | cm | 4.02 |", "| mpjpe | cm | 3.02 |"), repo, record)
    with pytest.raises(RepoFormatError, match="library_name"):
        C.check_card(text.replace("library_name: epfv2_zoo", "library_name: timm"), repo, record)


def test_metrics_need_provenance():
    with pytest.raises(RepoFormatError, match="dataset and the command"):
        MetricsInfo(values={"mpjpe": 1.0})


def test_repo_config_round_trip_is_strict():
    repo = _repo(metrics=METRICS)
    d = repo.to_dict()
    assert RepoConfig.from_dict(d) == repo
    with pytest.raises(RepoFormatError, match="unknown keys \\['extra'\\]"):
        RepoConfig.from_dict({**d, "extra": 1})
    with pytest.raises(RepoFormatError, match="format"):
        RepoConfig.from_dict({**d, "format": "epfv2_zoo/9"})
    with pytest.raises(RepoFormatError, match="unknown keys"):
        RepoConfig.from_dict({**d, "model": {**d["model"], "bogus": 1}})


@pytest.mark.parametrize("name, family, stream, pose", [
    ("epfv2-r18.synth", "(EgoPoseFormer v2)", "with the temporal KV cache", "required"),
    ("epfv1-r18.synth", "(EgoPoseFormer v1, a Table 1 baseline)", "no temporal model", "optional"),
    ("egobody3m-lstm-r18.synth", "(the EgoBody3M LSTM model, a Table 1 baseline)", "carrying the LSTM state", "required"),
])
def test_card_describes_the_network_it_was_built_from(name, family, stream, pose):
    text = C.render_card(_repo(name), get_record(name), num_parameters=1_000_000)
    assert f"`{get_record(name).architecture}` {family}" in text and stream in text
    assert f"in metres ({pose}" in text
    # only EPFv2's uncertainty head outputs Cholesky factors; the baselines have none
    assert ("Cholesky" in text) == name.startswith("epfv2")
    # a baseline cites its own paper before EPFv2's
    cites = [line.split("{")[1].rstrip(",") for line in text.splitlines() if line.startswith("@")]
    assert cites == {"epfv2": ["li2026egoposeformerv2"], "epfv1": ["yang2024egoposeformer", "li2026egoposeformerv2"],
                     "egobody3m": ["zhao2024egobody3m", "li2026egoposeformerv2"]}[name.split("-")[0]]


def test_baseline_columns_keep_the_report_order_through_config_json(tmp_path):
    """config.json is written with sorted keys, so a card rebuilt from it (a republished folder) would list the
    baselines alphabetically; the card keeps the report's order, a row it does not know last."""
    rows = {"mean training pose": {"mpjpe": 18.3}, "zeta row": {"mpjpe": 1.0}, "another clip's images": {"mpjpe": 20.1},
            "blank images": {"mpjpe": 17.6}}
    _repo(metrics=METRICS, baselines=rows).save(tmp_path / "config.json")
    repo = RepoConfig.load(tmp_path / "config.json")
    assert list(repo.metrics.baselines) == sorted(rows)
    header = next(line for line in C.render_card(repo, num_parameters=5).splitlines() if line.startswith("| Metric"))
    assert header == ("| Metric | Unit | This model | blank images | another clip's images | mean training pose "
                      "| zeta row |")

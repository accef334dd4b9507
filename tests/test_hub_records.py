"""Weight records = model_cards/<arch>.<tag>.yaml facts files (planned ones in model_cards/planned/): schema, honesty
of planned weights, licenses."""

from __future__ import annotations

import pytest
import yaml

from epfv2_zoo.hub import records as R
from epfv2_zoo.hub.errors import RepoFormatError, UnknownModelError
from epfv2_zoo.models.backbones import get_backbone_spec
from epfv2_zoo.models.registry import get_config, list_models

#: Planned weights (not trained anywhere: no record), and the weights that ship inside the package (records).
UNTRAINED_NAMES = ["egobody3m-lstm-r18.synth", "epfv1-r18.synth", "epfv2-dinov3-b.synth", "epfv2-mnv4s.als",
                   "epfv2-r18-sf.ego4view", "epfv2-r18.als", "epfv2-r50.synth"]
BUNDLED_NAMES = ["egobody3m-lstm-small.synth", "epfv1-small.synth", "epfv2-mnv4s.synth", "epfv2-r18.synth",
                 "epfv2-small.synth"]
DINOV3_DERIVED = {"epfv2-dinov3-b.synth", "epfv2-r18.als", "epfv2-mnv4s.als"}


def _facts(**changes):
    base = R.read_facts_file(R.PLANNED_DIR / "epfv2-r50.synth.yaml")
    data = {k: getattr(base, k) for k in R._FACT_KEYS}
    data["datasets"] = list(data["datasets"])
    data.update(changes)
    return data


def test_records_are_the_weights_that_exist_and_planned_ones_are_apart(monkeypatch):
    monkeypatch.delenv(R.RECORDS_ENV, raising=False)
    assert R.list_weights() == R.list_weights(loadable=True) == BUNDLED_NAMES
    assert R.list_planned() == UNTRAINED_NAMES
    assert {p.stem for p in R.PLANNED_DIR.glob("*.yaml")} == set(UNTRAINED_NAMES)


@pytest.mark.parametrize("name", UNTRAINED_NAMES + BUNDLED_NAMES)
def test_record_is_consistent_with_the_registry(name):
    rec = R.get_record(name)
    assert rec.architecture in list_models()
    assert rec.repo_id == f"{R.HUB_ORG}/{name}"
    cfg = rec.config
    assert cfg == get_config(rec.architecture, **rec.overrides)
    contract = rec.input
    assert (contract.views, contract.channels, contract.image_size) == (cfg.num_views, cfg.backbone.in_chans,
                                                                        tuple(cfg.image_size))
    assert len(contract.mean) == contract.channels and contract.value_range == (0.0, 1.0)
    if rec.teacher is not None:
        assert rec.teacher in R.list_weights() + R.list_planned() and rec.name.endswith(".als")
    assert rec.name.rpartition(".")[0] == rec.architecture  # arch.tag


@pytest.mark.parametrize("name", UNTRAINED_NAMES)
def test_unpublished_records_say_so(name):
    rec = R.get_record(name)
    # nothing has been trained or pushed: no pinned revision, no hashes, no metrics (never invented)
    assert rec.status == "not yet trained"
    assert rec.revision is None and set(rec.files.values()) == {None}
    assert rec.metrics == {} and rec.metrics_command is None
    assert "not real" in rec.training_data or "synthetic" in rec.training_data


@pytest.mark.parametrize("name", UNTRAINED_NAMES + BUNDLED_NAMES)
def test_licenses(name):
    rec = R.get_record(name)
    if name in DINOV3_DERIVED:
        assert (rec.license, rec.license_name, rec.license_link) == ("other", R.DINOV3_LICENSE_NAME,
                                                                    R.DINOV3_LICENSE_LINK)
        assert "DINOv3 License" in rec.limitations
    else:
        assert rec.license == "apache-2.0" and rec.license_name is None


def test_dinov3_backbone_license_agrees_with_timm():
    assert get_backbone_spec(get_config("epfv2-dinov3-b").backbone.name).license == R.DINOV3_LICENSE_NAME


@pytest.mark.parametrize("changes, message", [
    ({"colour": "red"}, "unknown keys"),
    ({"status": "published"}, "pinned revision"),
    ({"status": "bundled"}, "pinned revision"),
    ({"reproduce": "epfv2 fit"}, "list of commands"),
    ({"status": "maybe"}, "not one of"),
    ({"revision": "abc"}, "40-hex"),
    ({"files": {"config.json": None}}, "exactly"),
    ({"metrics": {"mpjpe": 4.0}}, "not yet trained"),
    ({"status": "local-only", "metrics": {"mpjpe": 4.0}}, "metrics_command"),
    ({"license": "other"}, "license_name"),
    ({"name": "epfv2-r50-synth"}, "named '<architecture>.<tag>'"),
    ({"name": "epfv2-r18.synth"}, "named '<architecture>.<tag>'"),
    ({"name": "epfv2-r50.Synth-2"}, "named '<architecture>.<tag>'"),
    ({"overrides": {"decoder__colour": 3}}, "overrides .* do not apply to 'epfv2-r50'.*unknown config field"),
    ({"overrides": ["image_size"]}, "'overrides' must be a mapping"),
])
def test_strict_schema(changes, message):
    with pytest.raises(RepoFormatError, match=message):
        R.record_from_dict(_facts(**changes), "facts")


def test_overrides_give_the_weights_config_and_input_contract():
    rec = R.record_from_dict(_facts(overrides={"image_size": [128, 160], "decoder__window": 8}), "facts")
    assert rec.config == get_config("epfv2-r50", image_size=(128, 160), decoder__window=8)
    assert rec.input.image_size == (128, 160) and R.record_from_dict(_facts(), "facts").input.image_size == (256, 320)


def test_missing_key_is_an_error():
    data = _facts()
    del data["limitations"]
    with pytest.raises(RepoFormatError, match="missing keys \\['limitations'\\]"):
        R.record_from_dict(data, "facts")


def test_published_record_needs_every_hash():
    rec = R.record_from_dict(_facts(status="published", revision="a" * 40,
                                    files={f: "b" * 64 for f in R.REPO_FILES}), "facts")
    assert rec.hub_id == f"hf-hub:{rec.repo_id}@{'a' * 40}"


def test_records_env_adds_and_overrides(tmp_path, monkeypatch):
    extra = _facts(name="epfv2-r50.mine", repo_id="me/my-weights", status="local-only")
    (tmp_path / "epfv2-r50.mine.yaml").write_text(yaml.safe_dump(extra))
    override = _facts(summary="overridden")
    (tmp_path / "epfv2-r50.synth.yaml").write_text(yaml.safe_dump(override))
    monkeypatch.setenv(R.RECORDS_ENV, str(tmp_path))
    assert "epfv2-r50.mine" in R.list_weights() and R.get_record("epfv2-r50.synth").summary == "overridden"
    assert "epfv2-r50.synth" in R.list_planned()  # sorted by status: a planned file stays planned
    (tmp_path / "wrong-name.yaml").write_text(yaml.safe_dump(extra))
    with pytest.raises(RepoFormatError, match="file is named"):
        R.load_records()


def test_unknown_name_suggests_close_ones():
    with pytest.raises(UnknownModelError, match="Did you mean 'epfv2-r18"):
        R.get_record("epfv2-r81")


def test_a_facts_file_in_the_wrong_folder_is_refused(tmp_path, monkeypatch):
    import shutil

    cards = tmp_path / "model_cards"
    shutil.copytree(R.MODEL_CARDS_DIR, cards)
    shutil.move(cards / "planned" / "epfv2-r50.synth.yaml", cards / "epfv2-r50.synth.yaml")
    monkeypatch.setattr(R, "MODEL_CARDS_DIR", cards)
    monkeypatch.setattr(R, "PLANNED_DIR", cards / "planned")
    with pytest.raises(RepoFormatError, match="status 'not yet trained' belongs in .*planned"):
        R.load_records()


def test_a_weight_both_recorded_and_planned_is_refused(tmp_path, monkeypatch):
    """A stale planned file beside the record that replaced it (a wheel built over an old build/ folder) would shadow
    the trained weights with "not yet trained"; it is an error naming both files."""
    import shutil

    cards = tmp_path / "model_cards"
    shutil.copytree(R.MODEL_CARDS_DIR, cards)
    record = R.read_facts_file(cards / "epfv2-small.synth.yaml")
    stale = {k: getattr(record, k) for k in R._FACT_KEYS}
    stale.update(status="not yet trained", revision=None, files={f: None for f in R.REPO_FILES}, metrics={},
                 metrics_dataset=None, metrics_command=None, datasets=[], reproduce=[])
    (cards / "planned" / "epfv2-small.synth.yaml").write_text(yaml.safe_dump(stale))
    monkeypatch.setattr(R, "MODEL_CARDS_DIR", cards)
    monkeypatch.setattr(R, "PLANNED_DIR", cards / "planned")
    with pytest.raises(RepoFormatError, match="'epfv2-small.synth' is both a record and planned"):
        R.load_records()

"""Weight records = model_cards/<name>.yaml facts files: schema, honesty of unpublished records, licenses."""

from __future__ import annotations

import pytest

from epfv2_zoo.hub import records as R
from epfv2_zoo.hub.errors import RepoFormatError, UnknownModelError
from epfv2_zoo.models.backbones import get_backbone_spec
from epfv2_zoo.models.registry import get_config, list_models

#: Records of weights that do not exist yet (not trained anywhere), and the weights that ship inside the package.
UNTRAINED_NAMES = ["epfv2-dinov3-b", "epfv2-mnv4s", "epfv2-mnv4s-als", "epfv2-r18", "epfv2-r18-als", "epfv2-r18-sf",
                   "epfv2-r50", "epfv1-r18", "egobody3m-lstm-r18"]
BUNDLED_NAMES = ["egobody3m-lstm-small", "epfv1-small", "epfv2-small-synth"]
DINOV3_DERIVED = {"epfv2-dinov3-b", "epfv2-r18-als", "epfv2-mnv4s-als"}


def _facts(**changes):
    base = R.read_facts_file(R.MODEL_CARDS_DIR / "epfv2-r18.yaml")
    data = {k: getattr(base, k) for k in R._FACT_KEYS}
    data["datasets"] = list(data["datasets"])
    data.update(changes)
    return data


def test_every_published_name_has_a_record(monkeypatch):
    monkeypatch.delenv(R.RECORDS_ENV, raising=False)
    assert R.list_weights() == sorted(UNTRAINED_NAMES + BUNDLED_NAMES)
    assert R.list_weights(loadable=True) == BUNDLED_NAMES


@pytest.mark.parametrize("name", UNTRAINED_NAMES + BUNDLED_NAMES)
def test_record_is_consistent_with_the_registry(name):
    rec = R.get_record(name)
    assert rec.architecture in list_models()
    assert rec.repo_id == f"{R.HUB_ORG}/{name}"
    cfg = get_config(rec.architecture)
    contract = rec.input
    assert (contract.views, contract.channels, contract.image_size) == (cfg.num_views, cfg.backbone.in_chans,
                                                                        tuple(cfg.image_size))
    assert len(contract.mean) == contract.channels and contract.value_range == (0.0, 1.0)
    if rec.teacher is not None:
        assert rec.teacher in R.list_weights() and rec.name.endswith("-als")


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
])
def test_strict_schema(changes, message):
    with pytest.raises(RepoFormatError, match=message):
        R.record_from_dict(_facts(**changes), "facts")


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
    import yaml

    extra = _facts(name="my-weights", repo_id="me/my-weights")
    (tmp_path / "my-weights.yaml").write_text(yaml.safe_dump(extra))
    override = _facts(summary="overridden")
    (tmp_path / "epfv2-r18.yaml").write_text(yaml.safe_dump(override))
    monkeypatch.setenv(R.RECORDS_ENV, str(tmp_path))
    assert "my-weights" in R.list_weights() and R.get_record("epfv2-r18").summary == "overridden"
    (tmp_path / "wrong-name.yaml").write_text(yaml.safe_dump(extra))
    with pytest.raises(RepoFormatError, match="file is named"):
        R.load_records()


def test_unknown_name_suggests_close_ones():
    with pytest.raises(UnknownModelError, match="Did you mean 'epfv2-r18'"):
        R.get_record("epfv2-r81")

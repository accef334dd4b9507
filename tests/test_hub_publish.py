"""`epfv2 publish`: checkpoint -> repo folder with measured metrics in the card; --install; --push in ONE commit.

The remote is replaced only for the upload itself: ``HfApi.create_repo`` / ``HfApi.create_commit`` are
monkeypatched to record their calls; everything else (CommitOperationAdd, the folder, the card) is real.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest
import torch
import yaml
from huggingface_hub import CommitOperationAdd, HfApi, ModelCard, constants

from epfv2_zoo.cli import main
from epfv2_zoo.hub import load
from epfv2_zoo.hub.local_repo import file_sha256
from epfv2_zoo.models.registry import create_model

METRICS = {"values": {"mpjpe": 7.25, "pa_mpjpe": 5.5}, "dataset": "synthetic rig, test clips",
           "command": "epfv2 evaluate x.ckpt --recipe tiny", "baselines": {"mean training pose": {"mpjpe": 18.0}},
           "units": "cm", "split": "test"}


@pytest.fixture
def checkpoint(tmp_path, tiny_model_and_rig, write_checkpoint):
    model, rig = tiny_model_and_rig()
    return write_checkpoint(tmp_path / "student.ckpt", model, rig, teacher=create_model("epfv2-tiny")), model


@pytest.fixture
def fake_remote(monkeypatch):
    calls = []

    def create_repo(self, repo_id, **kw):
        calls.append(("create_repo", repo_id, kw))

    def create_commit(self, repo_id, operations, **kw):
        ops = list(operations)
        calls.append(("create_commit", repo_id, ops, kw))
        return SimpleNamespace(oid="c" * 40)

    monkeypatch.setattr(HfApi, "create_repo", create_repo)
    monkeypatch.setattr(HfApi, "create_commit", create_commit)
    return calls


def test_publish_with_metrics_install_and_push(checkpoint, tmp_path, fake_remote, monkeypatch, capsys):
    ckpt, model = checkpoint
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path / "cache"))
    (tmp_path / "m.json").write_text(json.dumps(METRICS))
    out = tmp_path / "out"
    with pytest.warns(UserWarning, match="teacher"):
        rc = main(["publish", str(ckpt), "--name", "my-tiny", "--repo-id", "me/my-tiny", "--out", str(out),
                   "--metrics-file", str(tmp_path / "m.json"), "--training-data", "random weights (test)",
                   "--install", "--push"])
    assert rc == 0
    # the card carries the measured metrics (in its table: the data has no Hub dataset id) and parses back
    card = ModelCard.load(out / "README.md")
    assert card.data.eval_results is None and card.data.library_name == "epfv2_zoo"
    assert "| mpjpe | cm | 7.25 | 18.00 |" in card.text and "| pa_mpjpe | cm | 5.50 | - |" in card.text
    assert METRICS["command"] in card.text and "`me/my-tiny`" in card.text
    assert json.loads((out / "config.json").read_text())["metrics"] == METRICS
    # --push: the repo is created (exist_ok) and the four files go up in a single commit
    assert [c[0] for c in fake_remote] == ["create_repo", "create_commit"]
    assert fake_remote[0][1] == "me/my-tiny" and fake_remote[0][2]["exist_ok"] is True
    _, repo_id, ops, kw = fake_remote[1]
    assert repo_id == "me/my-tiny" and all(isinstance(op, CommitOperationAdd) for op in ops)
    assert sorted(op.path_in_repo for op in ops) == ["README.md", "config.json", "model.safetensors", "rig.json"]
    assert {op.path_in_repo: op.path_or_fileobj for op in ops}["model.safetensors"] == str(out / "model.safetensors")
    printed = capsys.readouterr().out
    assert f"revision: {'c' * 40}" in printed and file_sha256(out / "model.safetensors") in printed
    # --install: loadable offline by its Hub id, same weights
    loaded = load("hf-hub:me/my-tiny")
    for name, p in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[name], p), name


def test_checkpoint_validation_metrics_never_reach_the_card(checkpoint, tmp_path, tiny_model_and_rig,
                                                            write_checkpoint):
    from epfv2_zoo.hub import publish_checkpoint

    _, model = checkpoint
    _, rig = tiny_model_and_rig()
    ckpt = write_checkpoint(tmp_path / "m.ckpt", model, rig, metrics={"val/mpjpe": 9.5})
    folder = publish_checkpoint(ckpt, tmp_path / "o", "x", training_data="t")
    assert folder.config.metrics.values == {} and "Not yet measured" in (folder.path / "README.md").read_text()


def test_a_published_folder_republishes_with_new_metrics(checkpoint, tmp_path):
    """`epfv2 publish FOLDER`: the same weights, rig and run config, the card's numbers replaced."""
    from epfv2_zoo.hub import publish_checkpoint
    from epfv2_zoo.hub.errors import RepoFormatError

    ckpt, _ = checkpoint
    with pytest.warns(UserWarning, match="teacher"):
        first = publish_checkpoint(ckpt, tmp_path / "a", "x", training_data="t")
    (tmp_path / "m.json").write_text(json.dumps(METRICS))
    assert main(["publish", str(first.path), "--name", "x", "--repo-id", "me/x", "--out", str(tmp_path / "b"),
                 "--metrics-file", str(tmp_path / "m.json"), "--training-data", "t"]) == 0
    again = json.loads((tmp_path / "b" / "config.json").read_text())
    assert again["metrics"] == METRICS and again["model"] == json.loads((first.path / "config.json").read_text())["model"]
    for f in ("model.safetensors", "rig.json"):
        assert file_sha256(tmp_path / "b" / f) == first.sha256[f], f
    (first.path / "rig.json").unlink()
    with pytest.raises(RepoFormatError, match="rig.json missing"):
        publish_checkpoint(first.path, tmp_path / "c", "x", training_data="t")


def test_dinov3_teacher_gives_the_student_dinov3_terms(checkpoint, tmp_path):
    from epfv2_zoo.hub import publish_checkpoint

    ckpt, _ = checkpoint
    with pytest.warns(UserWarning):
        folder = publish_checkpoint(ckpt, tmp_path / "o", "x", training_data="t", teacher="epfv2-dinov3-b")
    assert (folder.config.license.id, folder.config.license.name) == ("other", "dinov3-license")
    assert "DINOv3 License" in (tmp_path / "o" / "README.md").read_text()


def test_metrics_file_without_provenance_is_refused(checkpoint, tmp_path, capsys):
    ckpt, _ = checkpoint
    (tmp_path / "m.json").write_text(json.dumps({"mpjpe": 1.0}))
    with pytest.warns(UserWarning):
        rc = main(["publish", str(ckpt), "--name", "x", "--repo-id", "me/x", "--out", str(tmp_path / "o"),
                   "--metrics-file", str(tmp_path / "m.json"), "--training-data", "t"])
    assert rc == 2 and "dataset and the command" in capsys.readouterr().err


def test_a_resumed_runs_config_is_published_without_its_resume_point():
    """config.yaml is there for `epfv2 fit --config config.yaml` to repeat the run: a resume point of the machine that
    trained it would make that look for a checkpoint the user does not have; the comment keeps the provenance."""
    from epfv2_zoo.hub.publish import repeatable_run_config

    text = "trainer:\n  max_steps: 9000\nckpt_path: runs/x/checkpoints/epoch=19-step=7600.ckpt\n"
    out = repeatable_run_config(text)
    assert yaml.safe_load(out) == {"trainer": {"max_steps": 9000}, "ckpt_path": None}
    assert "resumed from runs/x/checkpoints/epoch=19-step=7600.ckpt" in out
    assert repeatable_run_config("ckpt_path: null\n") == "ckpt_path: null\n"
    assert repeatable_run_config(out) == out  # a republished folder's config keeps its one comment


def test_float16_storage_halves_the_file_and_loads_back_as_float32(checkpoint, tmp_path):
    """`epfv2 publish --dtype float16`: every floating-point tensor is stored as float16 (integer buffers keep their
    dtype), config.json and the card say so, `load` returns float32 parameters equal to the float16-rounded ones, and
    a republish of the folder keeps the stored file byte for byte."""
    from safetensors import safe_open

    ckpt, model = checkpoint
    full, half = tmp_path / "full", tmp_path / "half"
    with pytest.warns(UserWarning, match="teacher"):
        assert main(["publish", str(ckpt), "--name", "x", "--repo-id", "me/x", "--out", str(full),
                     "--training-data", "t"]) == 0
    with pytest.warns(UserWarning, match="teacher"):
        assert main(["publish", str(ckpt), "--name", "x", "--repo-id", "me/x", "--out", str(half),
                     "--training-data", "t", "--dtype", "float16"]) == 0
    with safe_open(str(half / "model.safetensors"), "pt") as f:
        stored = {k: f.get_tensor(k) for k in f.keys()}
    assert {v.dtype for v in stored.values() if v.is_floating_point()} == {torch.float16}
    state = model.state_dict()
    assert all(stored[k].dtype == v.dtype for k, v in state.items() if not v.is_floating_point())
    ratio = (half / "model.safetensors").stat().st_size / (full / "model.safetensors").stat().st_size
    assert 0.45 < ratio < 0.55, ratio
    assert json.loads((half / "config.json").read_text())["weights_dtype"] == "float16"
    assert "weights_dtype" not in json.loads((full / "config.json").read_text())  # float32 repos read as before
    assert "| Weights | `model.safetensors`, float16 (half the size of float32)" in (half / "README.md").read_text()
    loaded = load(half)
    for name, p in state.items():
        got = loaded.state_dict()[name]
        if p.is_floating_point():
            assert got.dtype == torch.float32 and torch.equal(got, p.half().float()), name
    again = tmp_path / "again"
    assert main(["publish", str(half), "--name", "x", "--repo-id", "me/x", "--out", str(again),
                 "--training-data", "t"]) == 0
    assert file_sha256(again / "model.safetensors") == file_sha256(half / "model.safetensors")


def test_a_weights_dtype_that_is_not_the_stored_one_is_refused(checkpoint, tmp_path, capsys):
    from epfv2_zoo.hub.errors import RepoFormatError

    ckpt, _ = checkpoint
    with pytest.warns(UserWarning, match="teacher"):
        rc = main(["publish", str(ckpt), "--name", "x", "--repo-id", "me/x", "--out", str(tmp_path / "o"),
                   "--training-data", "t", "--dtype", "bfloat16"])
    assert rc == 2 and "'bfloat16' is not one of float32, float16" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    with pytest.warns(UserWarning, match="teacher"):
        assert main(["publish", str(ckpt), "--name", "x", "--repo-id", "me/x", "--out", str(tmp_path / "f"),
                     "--training-data", "t"]) == 0
    config = json.loads((tmp_path / "f" / "config.json").read_text())
    (tmp_path / "f" / "config.json").write_text(json.dumps({**config, "weights_dtype": "float16"}))
    with pytest.raises(RepoFormatError, match="says weights_dtype float16, but .* stored as torch.float32"):
        load(tmp_path / "f")
    from epfv2_zoo.hub.weights import save_weights

    with pytest.raises(RepoFormatError, match="'bfloat16' is not one of float32, float16"):
        save_weights(create_model("epfv2-tiny"), tmp_path / "w.safetensors", "bfloat16")  # the public writer alone
    assert not (tmp_path / "w.safetensors").exists()

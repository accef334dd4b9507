"""publish -> install into a temporary HF cache -> load (by name, hf-hub id, folder) -> identical outputs; errors.

Everything runs offline on the tiny preset: the "Hub" is a Hugging Face cache laid out by ``install_to_cache`` and
read back through huggingface_hub itself (``hf_hub_download``, ``try_to_load_from_cache``, ``scan_cache_dir``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
import yaml
from huggingface_hub import constants, hf_hub_download, scan_cache_dir, try_to_load_from_cache
from safetensors.torch import load_file, save_file

from epfv2_zoo.hub import (
    HashMismatchError,
    HubUnreachableError,
    NotYetTrainedError,
    RepoFormatError,
    RevisionNotFoundError,
    UnknownModelError,
    WeightsMismatchError,
    install_to_cache,
    load,
    publish_checkpoint,
    publish_model,
)
from epfv2_zoo.hub import records as R
from epfv2_zoo.hub.local_repo import file_sha256
from epfv2_zoo.models.registry import create_model

REPO_ID = "local-test/epfv2-test-tiny"
NAME = "epfv2-tiny.test"


def fixed_input(rig):
    g = torch.Generator().manual_seed(1)
    images = torch.rand(1, 3, 2, 1, 64, 80, generator=g)
    return images, rig.to_batch(1), torch.eye(4).expand(1, 3, 4, 4).clone()


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)


@pytest.fixture(scope="module")
def hub(tmp_path_factory, tiny_model_and_rig, write_checkpoint, facts):
    """The tiny model, its published folder, a temp HF cache holding it and a records file pinning it."""
    root = tmp_path_factory.mktemp("hub")
    model, rig = tiny_model_and_rig()
    teacher = create_model("epfv2-tiny")
    ckpt = write_checkpoint(root / "als.ckpt", model, rig, teacher=teacher)
    with pytest.warns(UserWarning, match="dropped .* 'teacher.' keys"):
        folder = publish_checkpoint(ckpt, root / "repo", NAME, training_data="random init (test)")
    cache = root / "cache"
    commit = install_to_cache(folder.path, REPO_ID, cache_dir=cache)
    records = root / "records"
    records.mkdir()
    pinned = {f: folder.sha256[f] for f in R.REPO_FILES}
    (records / f"{NAME}.yaml").write_text(yaml.safe_dump(facts(NAME, REPO_ID, revision=commit, files=pinned)))
    bad = dict(pinned, **{"model.safetensors": "0" * 64})
    (records / "epfv2-tiny.bad.yaml").write_text(yaml.safe_dump(facts("epfv2-tiny.bad", REPO_ID, revision=commit,
                                                                      files=bad)))
    (records / "epfv2-tiny.untrained.yaml").write_text(
        yaml.safe_dump(facts("epfv2-tiny.untrained", "local-test/untrained", status="not yet trained")))
    return dict(root=root, model=model, rig=rig, folder=folder.path, cache=cache, commit=commit, records=records)


@pytest.fixture
def records_env(hub, monkeypatch):
    monkeypatch.setenv(R.RECORDS_ENV, str(hub["records"]))


def test_published_folder_holds_the_student_only(hub):
    names = sorted(p.name for p in hub["folder"].iterdir())
    assert names == ["README.md", "config.json", "model.safetensors", "rig.json"]
    state = load_file(hub["folder"] / "model.safetensors")
    assert set(state) == set(hub["model"].state_dict())
    assert json.loads((hub["folder"] / "config.json").read_text())["architecture"] == "epfv2-tiny"


def test_cache_layout_is_read_by_huggingface_hub(hub):
    info = scan_cache_dir(hub["cache"])
    (repo,) = [r for r in info.repos if r.repo_id == REPO_ID]
    (rev,) = repo.revisions
    assert rev.commit_hash == hub["commit"] and rev.refs == frozenset({"main"})
    assert {f.file_name for f in rev.files} == {"README.md", "config.json", "model.safetensors", "rig.json"}
    cached = try_to_load_from_cache(REPO_ID, "model.safetensors", cache_dir=hub["cache"])
    assert cached is not None and file_sha256(cached) == file_sha256(hub["folder"] / "model.safetensors")
    path = hf_hub_download(REPO_ID, "config.json", cache_dir=hub["cache"], local_files_only=True)
    assert Path(path).parent.name == hub["commit"]
    # the LFS file's blob is named by its sha256, as on the Hub
    assert (hub["cache"] / "models--local-test--epfv2-test-tiny" / "blobs" /
            file_sha256(hub["folder"] / "model.safetensors")).is_file()
    assert install_to_cache(hub["folder"], REPO_ID, cache_dir=hub["cache"]) == hub["commit"]  # deterministic


def test_load_by_name_in_a_fresh_offline_process_matches(hub, tmp_path):
    images, rig_batch, pose = fixed_input(hub["rig"])
    with torch.no_grad():
        expected = hub["model"](images, rig_batch, pose)
    torch.save({"images": images, "pose": pose}, tmp_path / "input.pt")
    # Bitwise equality needs the same CPU thread count (reduction order) in both processes; an earlier test may have
    # changed this process's, so the child uses whatever it is now.
    script = textwrap.dedent(f"""
        import sys, torch
        torch.set_num_threads({torch.get_num_threads()})
        import epfv2_zoo
        folder_model = epfv2_zoo.load({str(hub['folder'])!r})
        assert 'lightning' not in sys.modules, 'loading from a folder imported lightning'
        model = epfv2_zoo.load({NAME!r})
        assert 'lightning' not in sys.modules, 'loading by name imported lightning'
        info = model.hub_info
        assert (info.source, info.commit, info.verified) == ("hub", {hub['commit']!r}, True), info
        assert not model.training and folder_model.hub_info.source == "folder"
        x = torch.load({str(tmp_path / 'input.pt')!r}, weights_only=True)
        with torch.no_grad():
            out = model(x["images"], model.default_rig.to_batch(1), x["pose"])
            out2 = folder_model(x["images"], folder_model.default_rig.to_batch(1), x["pose"])
        torch.save({{"a": out.joints_headset, "b": out2.joints_headset, "u": out.cholesky}},
                   {str(tmp_path / 'out.pt')!r})
    """)
    env = dict(os.environ, HF_HUB_OFFLINE="1", HF_HOME=str(tmp_path / "hf_home"), HF_HUB_CACHE=str(hub["cache"]),
               **{R.RECORDS_ENV: str(hub["records"])})
    res = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    got = torch.load(tmp_path / "out.pt", weights_only=True)
    assert torch.equal(got["a"], expected.joints_headset) and torch.equal(got["b"], expected.joints_headset)
    assert torch.equal(got["u"], expected.cholesky)


def test_load_hf_hub_id_and_commit(hub):
    for target in (f"hf-hub:{REPO_ID}", f"hf-hub:{REPO_ID}@main", f"hf-hub:{REPO_ID}@{hub['commit']}"):
        model = load(target, cache_dir=hub["cache"])
        assert model.hub_info.commit == hub["commit"] and not model.hub_info.verified
        assert model.default_rig == hub["rig"]
        for name, p in model.state_dict().items():
            assert torch.equal(p, hub["model"].state_dict()[name]), name


def test_hash_mismatch(hub, records_env):
    with pytest.raises(HashMismatchError, match="model.safetensors has sha256 .* record pins 0000"):
        load("epfv2-tiny.bad", cache_dir=hub["cache"])


def test_unpublished_record_loads_a_local_install_or_says_not_trained(hub, records_env, tmp_path):
    cache = tmp_path / "cache"
    with pytest.raises(NotYetTrainedError,
                       match="not yet trained: no weights for it exist anywhere.*epfv2 publish CHECKPOINT.*--install"):
        load("epfv2-tiny.untrained", cache_dir=cache)
    install_to_cache(hub["folder"], "local-test/untrained", cache_dir=cache)
    model = load("epfv2-tiny.untrained", cache_dir=cache)
    assert model.hub_info.source == "cache" and "unpinned" in model.hub_info.notes[0]


def test_real_record_not_yet_trained(tmp_path):
    with pytest.raises(NotYetTrainedError, match="'epfv2-r50.synth' is not yet trained.*a planned weight"):
        load("epfv2-r50", cache_dir=tmp_path)  # the bare architecture: its default tag
    with pytest.raises(NotYetTrainedError, match="'epfv2-tiny' has no weights.*create_model\\('epfv2-tiny'\\)"):
        load("epfv2-tiny", cache_dir=tmp_path)  # neither trained nor planned


def test_unknown_name(tmp_path):
    with pytest.raises(UnknownModelError, match="Did you mean 'epfv2-r18"):
        load("epfv2-r81")
    with pytest.raises(UnknownModelError, match="hf-hub:some/folder"):
        load("some/folder")


def test_nothing_cached_offline(tmp_path):
    with pytest.raises(HubUnreachableError) as e:
        load("hf-hub:nobody/nothing", cache_dir=tmp_path)
    for hint in ("HF_ENDPOINT", "hf download", "local folder", "epfv2 publish"):
        assert hint in str(e.value)


def test_hub_unreachable_online(tmp_path):
    """Not offline, but HF_ENDPOINT points at a closed local port: the same actionable error."""
    script = textwrap.dedent("""
        import time
        time.sleep = lambda seconds: None  # huggingface_hub backs off ~25 s over 5 retries: skip the waits
        import epfv2_zoo
        from epfv2_zoo.hub import HubUnreachableError
        try:
            epfv2_zoo.load("hf-hub:nobody/nothing")
        except HubUnreachableError as e:
            assert "could not reach the Hub at http://127.0.0.1:9" in str(e) and "HF_ENDPOINT" in str(e), e
        else:
            raise SystemExit("no error")
    """)
    env = {k: v for k, v in os.environ.items() if k != "HF_HUB_OFFLINE"}
    env.update(HF_ENDPOINT="http://127.0.0.1:9", HF_HUB_CACHE=str(tmp_path), HF_HOME=str(tmp_path),
               HF_HUB_ETAG_TIMEOUT="2", HF_HUB_DOWNLOAD_TIMEOUT="2")
    res = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr + res.stdout


def test_revision_that_does_not_exist(hub):
    with pytest.raises(RevisionNotFoundError, match="'v9' of local-test/epfv2-test-tiny is not in the local cache.*main"):
        load(f"hf-hub:{REPO_ID}@v9", cache_dir=hub["cache"])
    with pytest.raises(RevisionNotFoundError):
        load(f"hf-hub:{REPO_ID}", revision="f" * 40, cache_dir=hub["cache"])


def _copy(hub, tmp_path) -> Path:
    return Path(shutil.copytree(hub["folder"], tmp_path / "copy"))


def test_weights_not_fitting_the_config(hub, tmp_path):
    folder = _copy(hub, tmp_path)
    cfg = json.loads((folder / "config.json").read_text())
    cfg["model"]["heads"]["hidden_dim"] = 48
    (folder / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(WeightsMismatchError, match="shape mismatches: .*weights \\(64"):
        load(folder)


def test_missing_and_unexpected_keys(hub, tmp_path):
    folder = _copy(hub, tmp_path)
    state = load_file(folder / "model.safetensors")
    dropped = sorted(state)[0]
    del state[dropped]
    state["extra.weight"] = torch.zeros(2)
    save_file(state, folder / "model.safetensors")
    with pytest.raises(WeightsMismatchError) as e:
        load(folder)
    assert f"1 missing keys: {dropped}" in str(e.value) and "1 unexpected keys: extra.weight" in str(e.value)
    with pytest.warns(UserWarning, match="strict=False"):
        model = load(folder, strict=False)
    assert torch.equal(model.state_dict()[sorted(state)[1]], state[sorted(state)[1]])


def test_bad_folders_and_configs(hub, tmp_path):
    folder = _copy(hub, tmp_path)
    with pytest.raises(ValueError, match="no revisions"):
        load(folder, revision="main")
    cfg = json.loads((folder / "config.json").read_text())
    (folder / "config.json").write_text(json.dumps({**cfg, "extra": 1}))
    with pytest.raises(RepoFormatError, match="unknown keys \\['extra'\\]"):
        load(folder)
    (folder / "rig.json").unlink()
    with pytest.raises(RepoFormatError, match="rig.json is missing"):
        load(folder)


def test_a_weight_name_means_the_registered_weights_beside_a_folder_of_that_name(tmp_path, monkeypatch):
    """`epfv2 demo --out epfv2-small.synth` makes such a folder: the name still loads the bundled weights, the folder
    is reached as a path, and the ambiguity is said."""
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    (tmp_path / "epfv2-small.synth").mkdir()
    with pytest.warns(UserWarning, match="a weight name and a folder here"):
        model = load("epfv2-small.synth")
    assert model.hub_info.source == "bundled"
    with pytest.raises(RepoFormatError, match="config.json is missing"):
        load("./epfv2-small.synth")


def test_checkpoint_errors(hub, tmp_path, write_checkpoint):
    model, rig = hub["model"], hub["rig"]
    bad = tmp_path / "bad.ckpt"
    torch.save({"state_dict": {"model.x": torch.zeros(1)}}, bad)
    with pytest.raises(RepoFormatError, match="'state_dict' and 'epfv2'"):
        publish_checkpoint(bad, tmp_path / "o", "x", training_data="t")
    ckpt = write_checkpoint(tmp_path / "c.ckpt", model, rig)
    data = torch.load(ckpt, weights_only=True)
    data["state_dict"]["ema.w"] = torch.zeros(1)
    torch.save(data, ckpt)
    with pytest.raises(RepoFormatError, match="outside 'model.' / 'teacher.': \\['ema.w'\\]"):
        publish_checkpoint(ckpt, tmp_path / "o", "x", training_data="t")
    other = create_model("epfv2-tiny", decoder__dim=16, decoder__num_heads=2)
    ckpt = write_checkpoint(tmp_path / "d.ckpt", other, rig)
    data = torch.load(ckpt, weights_only=True)
    data["epfv2"]["model_config"] = model.cfg.to_dict()  # weights of another config
    torch.save(data, ckpt)
    with pytest.raises(WeightsMismatchError, match="shape mismatches"):
        publish_checkpoint(ckpt, tmp_path / "o", "x", training_data="t")
    with pytest.raises(RepoFormatError, match="record 'epfv2-r50.synth' is architecture 'epfv2-r50'.*'epfv2-tiny'"):
        publish_checkpoint(write_checkpoint(tmp_path / "e.ckpt", model, rig), tmp_path / "o", "epfv2-r50.synth")


def test_a_planned_weight_by_name_from_a_local_install(tmp_path):
    """A planned weight: a (random-weight) epfv1-r18.synth published and installed locally loads as
    load("epfv1-r18")."""
    rigs = pytest.importorskip("epfv2_zoo.data.synthetic.rigs")
    model = create_model("epfv1-r18").eval()
    folder = publish_model(model, rigs.default_rig((256, 320)), tmp_path / "r18", "epfv1-r18.synth")
    assert "trained locally; not published on the Hub" in (folder.path / "README.md").read_text()
    commit = install_to_cache(folder.path, R.get_record("epfv1-r18").repo_id, cache_dir=tmp_path / "cache")
    loaded = load("epfv1-r18", cache_dir=tmp_path / "cache")
    assert (loaded.hub_info.source, loaded.hub_info.commit) == ("cache", commit)
    assert loaded.default_rig.name == "synthetic_egobody3m"
    for name, p in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[name], p), name

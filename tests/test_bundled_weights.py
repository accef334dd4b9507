"""The weights bundled inside the package: offline load straight from the package with hash checks (the Hugging Face
cache untouched), and the card's numbers measured again from them.

The card of ``epfv2-small.synth`` states its synthetic test metrics beside the blank-image probe and the mean pose;
the test re-measures every one of them from the bundled weights with the card's own command (``epfv2 evaluate``, the
whole 8-sequence test split: about 10 s). Tolerance: 0.05 (cm, or the metric's unit): the measurement is the same
code on the same data, so only float32 summation order across CPUs and thread counts moves it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest
import torch
import yaml
from huggingface_hub import constants

import epfv2_zoo
from epfv2_zoo.evaluation.synthetic import evaluate_synthetic, synthetic_config_of_recipe
from epfv2_zoo.hub import HashMismatchError, RepoFormatError, get_record, load
from epfv2_zoo.hub.bundled import WEIGHTS_DIR, bundled_folder
from epfv2_zoo.hub.local_repo import file_sha256, folder_commit
from epfv2_zoo.hub.repo_config import RepoConfig

NAME = "epfv2-small.synth"
#: The paper's deployment model at a CPU size (4 x 128 x 160), trained in the world that needs the images.
MNV4S = "epfv2-mnv4s.synth"
#: The paper's benchmarking model, trained as MNV4S (its recipes with the ResNet-18 backbone), stored as float16.
R18 = "epfv2-r18.synth"
#: The paper-sized architectures, shipped on the issue's goals (image reliance, held-out motion kinds).
GOALS = (MNV4S, R18)
#: Every weight that ships inside the package: the small model, the two Table 1 baselines at its size, MNV4S and R18.
BUNDLED = (NAME, "epfv1-small.synth", "egobody3m-lstm-small.synth", MNV4S, R18)
TOLERANCE = 0.05


@pytest.fixture
def empty_cache(tmp_path, monkeypatch):
    cache = tmp_path / "hf-cache"
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(cache))
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    return cache


def test_the_package_lists_loadable_weights_at_the_top_level():
    assert NAME in epfv2_zoo.list_models(pretrained=True)
    assert "epfv2-small" in epfv2_zoo.list_models() and NAME not in epfv2_zoo.list_models()
    assert epfv2_zoo.list_models(pretrained=True) == epfv2_zoo.list_weights(loadable=True)


def test_every_bundled_record_has_its_folder():
    assert {name for name in epfv2_zoo.list_weights() if get_record(name).status == "bundled"} == set(BUNDLED)
    assert {p.name for p in WEIGHTS_DIR.iterdir() if p.is_dir()} == set(BUNDLED)


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_folder_matches_its_record_and_is_small(name):
    record = get_record(name)
    folder = bundled_folder(name)
    assert record.status == "bundled" and folder == WEIGHTS_DIR / name
    assert folder_commit(folder) == record.revision
    assert {f: file_sha256(folder / f) for f in record.files} == record.files
    # a few MB at most: float32, or float16 where float32 would be more (ResNet-18's 3.7 M parameters)
    assert sum(p.stat().st_size for p in folder.iterdir()) < 8 * 2**20
    repo = RepoConfig.load(folder / "config.json")
    assert repo.architecture == record.architecture
    assert repo.metrics.values == record.metrics and repo.metrics.command == record.metrics_command
    assert repo.training.recipe in record.metrics_dataset and (folder / "config.yaml").is_file()
    assert yaml.safe_load((folder / "config.yaml").read_text())["ckpt_path"] is None  # it repeats the run
    card = (folder / "README.md").read_text()
    for key, value in repo.metrics.values.items():
        assert f"| {key} |" in card and f"{value:.2f}" in card
    assert "blank images" in card and "mean training pose" in card and "epfv2 fit --config synthetic_heatmap" in card


def test_the_bundled_weights_keep_the_wheel_small():
    total = sum(p.stat().st_size for p in WEIGHTS_DIR.rglob("*") if p.is_file())
    assert total < 30 * 2**20  # the wheel (compressed) stays under 40 MB with the rest of the package


def test_load_reads_the_package_and_checks_every_file(empty_cache):
    model = load(NAME)
    info = model.hub_info
    assert info.source == "bundled" and info.verified and info.commit == get_record(NAME).revision
    assert info.folder == WEIGHTS_DIR / NAME and info.name == NAME
    assert model.provenance.source == "bundled" and model.default_rig.name == "synthetic_egobody3m"
    assert not model.training and model.cfg.name == "epfv2-small"
    assert not empty_cache.exists()  # nothing was installed into the Hugging Face cache


def test_loading_bundled_weights_leaves_the_hugging_face_home_empty(tmp_path):
    """A fresh interpreter whose HF_HOME is an empty folder: ``load`` writes nothing there (no made-up repo)."""
    home = tmp_path / "hf-home"
    home.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("HF_")}
    env.update(HF_HOME=str(home), HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1")
    code = f"import epfv2_zoo; m = epfv2_zoo.load({NAME!r}); assert m.hub_info.source == 'bundled'"
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert list(home.rglob("*")) == []


def test_a_corrupted_bundled_file_is_refused(empty_cache, tmp_path, monkeypatch):
    fake = tmp_path / "weights"
    shutil.copytree(WEIGHTS_DIR, fake)
    weights = fake / NAME / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:-4] + b"\0\0\0\0")
    monkeypatch.setattr("epfv2_zoo.hub.bundled.WEIGHTS_DIR", fake)
    with pytest.raises(HashMismatchError, match="model.safetensors has sha256"):
        load(NAME)


def test_a_bundled_folder_missing_a_file_is_refused(tmp_path, monkeypatch):
    fake = tmp_path / "weights"
    shutil.copytree(WEIGHTS_DIR, fake)
    (fake / NAME / "rig.json").unlink()
    monkeypatch.setattr("epfv2_zoo.hub.bundled.WEIGHTS_DIR", fake)
    with pytest.raises(RepoFormatError, match=r"missing \['rig.json'\].*install is broken"):
        load(NAME)


@pytest.mark.parametrize("name", BUNDLED)
def test_the_card_numbers_are_measured_again_from_the_bundled_weights(empty_cache, name):
    model = load(name)
    repo = model.hub_info.config
    data_cfg, batch_size = synthetic_config_of_recipe(repo.training.recipe)
    measured = evaluate_synthetic(model, data_cfg, recipe=repo.training.recipe, batch_size=batch_size, progress=False)
    assert measured.dataset == repo.metrics.dataset
    for key, value in repo.metrics.values.items():
        assert measured.values[key] == pytest.approx(value, abs=TOLERANCE), key
    for row, values in repo.metrics.baselines.items():
        for key, value in values.items():
            assert measured.baselines[row][key] == pytest.approx(value, abs=TOLERANCE), (row, key)
    # what the card says the model does: better than the mean pose, and better with its images than blank
    assert measured.values["mpjpe"] < measured.baselines["mean training pose"]["mpjpe"]
    assert measured.values["mpjpe"] < measured.baselines["blank images"]["mpjpe"]
    if name == NAME:  # the zoo's default, clearly
        assert measured.values["mpjpe"] < 0.6 * measured.baselines["mean training pose"]["mpjpe"]


@pytest.mark.parametrize("name", GOALS)
def test_the_paper_sized_weights_meet_the_image_reliance_goals_their_card_states(empty_cache, name):
    """The goals each was shipped on, re-measured from the bundled weights: MPJPE at most 0.45 of the mean pose, blank
    images at least 1.3x (wrists 1.5x), and on the held-out motion kinds (crawling and jumping, never in training) at
    most 1.5x its test-split MPJPE, the number its card's limitations state."""
    model = load(name)
    card = (WEIGHTS_DIR / name / "README.md").read_text()
    repo = model.hub_info.config
    test_cfg, batch_size = synthetic_config_of_recipe(repo.training.recipe)
    test = repo.metrics
    blank, mean = test.baselines["blank images"], test.baselines["mean training pose"]
    assert test.values["mpjpe"] <= 0.45 * mean["mpjpe"]
    assert blank["mpjpe"] >= 1.3 * test.values["mpjpe"] and blank["mpjpe_wrists"] >= 1.5 * test.values["mpjpe_wrists"]
    held_out = evaluate_synthetic(model, test_cfg, split="held_out", recipe=repo.training.recipe,
                                  batch_size=batch_size, progress=False)
    assert "motion kinds crawl, jump only" in held_out.dataset
    ratio = held_out.values["mpjpe"] / test.values["mpjpe"]
    assert ratio <= 1.5
    stated = f"its MPJPE is {held_out.values['mpjpe']:.2f} cm, {ratio:.2f}x its test split's"
    assert stated in " ".join(get_record(name).limitations.split()) and "held_out" in card


def test_demo_and_track_run_the_weights_that_meet_the_goals():
    from epfv2_zoo.cli import build_parser
    from epfv2_zoo.commands.flags import DEFAULT_WEIGHTS

    assert DEFAULT_WEIGHTS == MNV4S  # measured against the goals above
    assert build_parser("track").parse_args(["track", "rec", "--rig", "rig.json"]).model == MNV4S


@pytest.mark.slow
def test_demo_train_publishes_its_own_name_and_leaves_the_bundled_weights_in_place(empty_cache, tmp_path):
    """`epfv2 demo --train` (one step) publishes `epfv2-r18.demo` into its output folder and streams that model; the
    name `epfv2-r18` still loads the bundled, pinned weights, and nothing is written to the Hugging Face cache."""
    from epfv2_zoo.cli import main

    out = tmp_path / "demo"
    assert main(["demo", "--train", "--train-steps", "1", "--sequences", "1", "--gif-frames", "2", "--quiet",
                 "--out", str(out)]) == 0
    published = out / "published" / "epfv2-r18.demo"
    repo = RepoConfig.load(published / "config.json")
    assert repo.name == "epfv2-r18.demo" and "by `epfv2 demo --train`" in repo.training.data
    report = json.loads((out / "report.json").read_text())
    assert report["model"] == "epfv2-r18" and report["sequences"] == 1
    bundled = load("epfv2-r18").hub_info
    assert (bundled.name, bundled.source, bundled.verified) == (R18, "bundled", True)
    assert not empty_cache.exists() or not any(empty_cache.iterdir())


@pytest.mark.parametrize("name", GOALS)
def test_a_weight_with_overrides_is_its_architecture_with_them(empty_cache, name):
    """The paper-sized weights are their registered architecture with their record's overrides: the card lists them,
    ``create_model`` with them builds a network its weights load into, strictly."""
    from epfv2_zoo import create_model
    from epfv2_zoo.hub.repo_config import config_changes

    record, model = get_record(name), load(name)
    assert config_changes(model.cfg, record.architecture) == record.overrides
    assert record.input.image_size == (128, 160) == tuple(model.cfg.image_size)
    rebuilt = create_model(record.architecture, **record.overrides)
    rebuilt.load_state_dict(model.state_dict(), strict=True)
    card = (WEIGHTS_DIR / name / "README.md").read_text()
    assert all(f"`{key}=" in card for key in record.overrides)


def test_the_resnet18_weights_are_stored_as_float16_and_load_as_float32(empty_cache):
    from safetensors import safe_open

    with safe_open(str(WEIGHTS_DIR / R18 / "model.safetensors"), "pt") as f:
        stored = {f.get_slice(k).get_dtype() for k in f.keys()}
    assert "F16" in stored and "F32" not in stored
    assert RepoConfig.load(WEIGHTS_DIR / R18 / "config.json").weights_dtype == "float16"
    assert "float16 (half the size of float32)" in (WEIGHTS_DIR / R18 / "README.md").read_text()
    assert {p.dtype for p in load(R18).parameters()} == {torch.float32}


def test_evaluate_command_writes_the_publishable_metrics_file(empty_cache, tmp_path, capsys):
    from epfv2_zoo.cli import main

    out = tmp_path / "metrics.json"
    assert main(["evaluate", "--model", NAME, "--test-sequences", "2", "--quiet", "--device", "cpu", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| this model (its own images) |" in printed and "| mean training pose |" in printed
    data = json.loads(out.read_text())
    assert data["command"] == f"epfv2 evaluate --model {NAME} --test-sequences 2" and data["split"] == "test"
    assert set(data["baselines"]) == {"blank images", "another clip's images", "mean training pose"}
    assert "2 held-out subjects" in data["dataset"] and "streamed frame by frame" in data["dataset"] and not any(k.endswith("_expected") for k in data["values"])


def test_evaluate_on_held_out_motion_kinds(empty_cache, tmp_path, capsys):
    from epfv2_zoo.cli import main

    out = tmp_path / "held_out.json"
    argv = ["evaluate", "--model", NAME, "--split", "held_out", "--motion-kinds", "wide", "--held-out-kinds", "crawl,jump",
            "--test-sequences", "2", "--quiet", "--out", str(out)]
    assert main(argv) == 0
    data = json.loads(out.read_text())
    assert data["split"] == "held_out" and "motion kinds crawl, jump only" in data["dataset"]
    assert data["command"] == (f"epfv2 evaluate --model {NAME} --split held_out --motion-kinds wide "
                               "--held-out-kinds crawl,jump --test-sequences 2")
    # the bundled model never saw crawling or jumping, and still beats the mean training pose on them
    assert data["values"]["mpjpe"] < data["baselines"]["mean training pose"]["mpjpe"]
    capsys.readouterr()
    assert main(["evaluate", "--model", NAME, "--split", "held_out", "--quiet"]) == 2
    assert "--held-out-kinds" in capsys.readouterr().err

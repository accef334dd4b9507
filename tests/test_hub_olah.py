"""A real self-hosted Hub mirror: ``olah`` serves the published folder from a local git repo over HTTP, and
``epfv2_zoo.load`` fetches it through ``HF_ENDPOINT`` (not offline): pinned and sha256-verified by name, by commit,
after the branch moved, a revision that does not exist, and a corrupted download, each with its error.

olah is in the dev extras. Without it (or git) the tests skip, except under CI (``CI`` set), where they fail: CI must
exercise ``huggingface_hub`` over HTTP.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import textwrap
import time
import urllib.request
from pathlib import Path

import pytest
import torch
import yaml

from epfv2_zoo.hub import records as R
from epfv2_zoo.hub.publish import publish_model

OLAH = shutil.which("olah-cli") or str(Path(sys.executable).with_name("olah-cli"))
MISSING = not Path(OLAH).exists() or shutil.which("git") is None


@pytest.fixture(autouse=True)
def _needs_olah():
    if MISSING:
        if os.environ.get("CI"):
            pytest.fail("olah (the dev extras) or git is not installed: CI must test the Hub path over HTTP")
        pytest.skip("olah (pip install olah) or git not installed")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _git(cwd: Path, *args: str) -> str:
    return subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=cwd, check=True,
                          capture_output=True, text=True).stdout.strip()


@pytest.fixture
def mirror(tmp_path, tiny_model_and_rig):
    """olah serving ``models/local-test/tiny`` (a git repo of the published folder); yields (endpoint, ...)."""
    model, rig = tiny_model_and_rig()
    repo = tmp_path / "mirrors" / "models" / "local-test" / "tiny"
    published = publish_model(model, rig, repo, "tiny", training_data="random weights (test)")
    _git(repo, "init", "-q", "-b", "main")
    _git(repo, "add", ".")
    _git(repo, "commit", "-q", "-m", "publish")
    commit = _git(repo, "rev-parse", "HEAD")
    port = _free_port()
    (tmp_path / "olah.toml").write_text(textwrap.dedent(f"""
        [basic]
        host = "127.0.0.1"
        port = {port}
        mirrors-path = ["{tmp_path / 'mirrors'}"]
        repos-path = "{tmp_path / 'olah_repos'}"
        [accessibility]
        offline = true
    """))
    server = subprocess.Popen([OLAH, "-c", str(tmp_path / "olah.toml")], cwd=tmp_path, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    endpoint = f"http://127.0.0.1:{port}"
    try:
        for _ in range(100):
            try:
                urllib.request.urlopen(f"{endpoint}/local-test/tiny/resolve/main/config.json", timeout=1)
                break
            except OSError:
                time.sleep(0.2)
        else:
            pytest.fail("olah did not start within 20 s")
        yield endpoint, commit, published, model, tmp_path
    finally:
        server.terminate()
        server.wait(timeout=10)


def test_load_through_a_self_hosted_mirror(mirror, facts):
    endpoint, commit, published, model, tmp_path = mirror
    pinned = {f: published.sha256[f] for f in R.REPO_FILES}
    (tmp_path / "records").mkdir()
    (tmp_path / "records" / "epfv2-tiny.mirrored.yaml").write_text(
        yaml.safe_dump(facts("epfv2-tiny.mirrored", "local-test/tiny", revision=commit, files=pinned)))
    torch.save(model.state_dict(), tmp_path / "expected.pt")
    script = textwrap.dedent(f"""
        import torch, epfv2_zoo
        model = epfv2_zoo.load("epfv2-tiny.mirrored")
        assert model.hub_info.verified and model.hub_info.commit == {commit!r}, model.hub_info
        expected = torch.load({str(tmp_path / 'expected.pt')!r}, weights_only=True)
        assert all(torch.equal(v, expected[k]) for k, v in model.state_dict().items())
    """)
    env = {k: v for k, v in os.environ.items() if k != "HF_HUB_OFFLINE"}
    env.update(HF_ENDPOINT=endpoint, HF_HUB_CACHE=str(tmp_path / "hf_cache"), HF_HOME=str(tmp_path / "hf_home"),
               **{R.RECORDS_ENV: str(tmp_path / "records")})
    res = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "hf_cache" / "models--local-test--tiny" / "snapshots" / commit / "model.safetensors").exists()


def test_revisions_over_http_commit_moved_branch_missing_revision_corruption(mirror, facts, tiny_model_and_rig):
    """One fresh interpreter per case list (HF_ENDPOINT is read at import): every case prints its outcome."""
    endpoint, first, published, model, tmp_path = mirror
    repo = tmp_path / "mirrors" / "models" / "local-test" / "tiny"
    (tmp_path / "records").mkdir()
    pinned = {f: published.sha256[f] for f in R.REPO_FILES}
    wrong = dict(pinned, **{"model.safetensors": "0" * 64})
    (tmp_path / "records" / "epfv2-tiny.wrong_hash.yaml").write_text(
        yaml.safe_dump(facts("epfv2-tiny.wrong_hash", "local-test/tiny", revision=first, files=wrong)))
    (tmp_path / "records" / "epfv2-tiny.pinned.yaml").write_text(
        yaml.safe_dump(facts("epfv2-tiny.pinned", "local-test/tiny", revision=first, files=pinned)))
    env = {k: v for k, v in os.environ.items() if k != "HF_HUB_OFFLINE"}
    env.update(HF_ENDPOINT=endpoint, HF_HUB_CACHE=str(tmp_path / "hf_cache"), HF_HOME=str(tmp_path / "hf_home"),
               **{R.RECORDS_ENV: str(tmp_path / "records")})

    def run(script: str) -> dict:
        code = textwrap.dedent('''
            import json, epfv2_zoo
            def outcome(target):
                try:
                    m = epfv2_zoo.load(target)
                    return {"commit": m.hub_info.commit, "verified": m.hub_info.verified,
                            "w": float(sum(p.double().sum() for p in m.state_dict().values()))}
                except Exception as e:
                    return {"error": type(e).__name__, "message": str(e)}
        ''') + textwrap.dedent(script)
        res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=180)
        assert res.returncode == 0, res.stderr
        return json.loads(res.stdout.strip().splitlines()[-1])

    before = run(f"""
        print(json.dumps({{"main": outcome("hf-hub:local-test/tiny"), "commit": outcome("hf-hub:local-test/tiny@{first}"),
                          "missing": outcome("hf-hub:local-test/tiny@no-such-branch"),
                          "wrong": outcome("epfv2-tiny.wrong_hash")}}))
    """)
    assert before["main"]["commit"] == first and before["commit"]["commit"] == first
    assert before["missing"]["error"] == "RevisionNotFoundError" and "no-such-branch" in before["missing"]["message"]
    assert before["wrong"]["error"] == "HashMismatchError" and "model.safetensors" in before["wrong"]["message"]
    # the branch moves: new weights in a new commit on main
    torch.manual_seed(7)
    other, rig = tiny_model_and_rig()
    for p in other.parameters():
        p.data.add_(torch.randn_like(p) * 0.01)
    publish_model(other, rig, repo, "tiny", training_data="random weights (test), second commit")
    _git(repo, "commit", "-q", "-am", "new weights")
    second = _git(repo, "rev-parse", "HEAD")
    after = run(f"""
        print(json.dumps({{"main": outcome("hf-hub:local-test/tiny"), "old": outcome("hf-hub:local-test/tiny@{first}"),
                          "pinned": outcome("epfv2-tiny.pinned")}}))
    """)
    assert after["main"]["commit"] == second != first and after["main"]["w"] != before["main"]["w"]
    assert after["old"]["commit"] == first and after["old"]["w"] == before["main"]["w"]
    assert after["pinned"]["verified"] and after["pinned"]["commit"] == first  # a record stays on its commit
    # a download corrupted in the cache is caught by the pinned record's hashes
    snapshot = tmp_path / "hf_cache" / "models--local-test--tiny" / "snapshots" / first / "model.safetensors"
    blob = snapshot.resolve()
    blob.write_bytes(blob.read_bytes()[:-8] + b"\0" * 8)
    corrupted = run("""print(json.dumps({"pinned": outcome("epfv2-tiny.pinned")}))""")
    assert corrupted["pinned"]["error"] == "HashMismatchError", corrupted

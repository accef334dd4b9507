"""The README is the front door: it stays short enough to read top to bottom, every Python snippet in it runs, its
model-zoo table equals the one generated from the records, its links resolve, and the test command CI runs is the
README's."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from huggingface_hub import constants

from epfv2_zoo.hub.zoo_table import zoo_table

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()
SNIPPETS = re.findall(r"```python\n(.*?)```", README, flags=re.S)
#: The README is the user path (issue 30); measurements and their history go to docs/results, not into it.
MAX_README_LINES = 250


def test_the_readme_is_at_most_250_lines():
    lines = len(README.splitlines())
    assert lines <= MAX_README_LINES, (
        f"README.md has {lines} lines, more than {MAX_README_LINES}: move details to docs/ and measurements to "
        "docs/results/ (dated), and link them")


def test_the_readme_has_python_snippets():
    assert len(SNIPPETS) >= 2


@pytest.mark.parametrize("index", range(len(SNIPPETS)))
def test_every_python_snippet_runs(index, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path / "hf-cache"))
    exec(compile(SNIPPETS[index], f"README.md python snippet {index}", "exec"), {"__name__": "__readme__"})
    assert capsys.readouterr().out  # every snippet prints what it shows


def test_the_zoo_table_is_the_generated_one():
    block = README.split("<!-- zoo-table:start -->\n", 1)[1].split("<!-- zoo-table:end -->", 1)[0]
    assert block.strip() == zoo_table().strip(), "regenerate it with `epfv2 info --zoo`"


def test_links_resolve():
    for target in re.findall(r"\]\(((?!https?://)[^)#]+)\)", README):
        assert (REPO / target).exists(), target


@pytest.mark.parametrize("page", sorted((REPO / "docs").rglob("*.md")), ids=lambda p: str(p.relative_to(REPO)))
def test_links_of_the_docs_pages_resolve(page):
    # the README links its details and measurements there: what it linked before must stay reachable
    for target in re.findall(r"\]\(((?!https?://)[^)#]+)\)", page.read_text()):
        assert (page.parent / target).exists(), f"{page.relative_to(REPO)}: {target}"


def test_ci_runs_the_readme_test_command():
    assert "make demo" in README and "make test" in README
    assert "make test" in (REPO / ".ci" / "run").read_text()

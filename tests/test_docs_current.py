"""The generated pages of docs/ (scripts/make_docs.py: a page per task and per algorithm, and
docs/reference-results.md) are current, and every relative link in README.md, CONTRIBUTING.md
and docs/ points to a file (and heading) that exists."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def make_docs():
    spec = importlib.util.spec_from_file_location("make_docs", REPO / "scripts" / "make_docs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_committed_pages_are_current(make_docs):
    try:
        generated = make_docs.pages(REPO / "reference")
    except make_docs.PluginsMissing as exc:  # the pages hold every built-in plugin's part
        pytest.skip(str(exc))
    assert not make_docs.stale(generated), (
        f"not current: {', '.join(make_docs.stale(generated))}; run python scripts/make_docs.py")
    registry = make_docs._registry()
    for name in registry.tasks:  # a page per task and per algorithm, each option on it
        page = generated[f"tasks/{name}.md"]
        config = registry.tasks[name].Config
        assert all(f"`task.{f}`" in page for f in config.__dataclass_fields__), name
    for name in registry.algorithms:
        assert f"algorithms/{name}.md" in generated


def test_every_relative_link_resolves(make_docs):
    assert make_docs.broken_links() == []


def test_the_readme_is_short():
    assert len((REPO / "README.md").read_text(encoding="utf-8").splitlines()) <= 250

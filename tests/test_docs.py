"""The generated documents stay in sync with the code."""

from pathlib import Path

from raven_wbc.robots.raven.assumptions import assumptions_document

ROOT = Path(__file__).resolve().parents[1]


def test_assumptions_document_is_current():
    text = (ROOT / "docs" / "ASSUMPTIONS.md").read_text()
    assert text == assumptions_document(), "run: python -m raven_wbc.robots.raven.assumptions"


def test_readme_quick_start_is_two_commands():
    readme = (ROOT / "README.md").read_text()
    start = readme.index("## Quick start")
    block = readme[start:].split("```")[1]
    commands = [line.strip() for line in block.splitlines()[1:] if line.strip()]
    assert commands == ["make demo", "make test"]

"""Study files for the system tests: the shipped ones with edits."""
from __future__ import annotations

from pathlib import Path

STUDIES = Path(__file__).parents[2] / "studies"


def forrester_variant(tmp_path: Path, name: str, *edits: tuple[str, str]) -> Path:
    """The shipped forrester study renamed to `name`, with (old, new) text edits; its path."""
    text = (STUDIES / "forrester.toml").read_text()
    for old, new in (('name = "forrester"', f'name = "{name}"'), *edits):
        assert old in text, old
        text = text.replace(old, new)
    study = tmp_path / f"{name}.toml"
    study.write_text(text)
    return study

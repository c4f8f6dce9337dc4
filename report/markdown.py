"""Render the report as Markdown: sections of text, tables and figure links (relative to DIR)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


def table(rows: list[list[str]] | list[tuple[str, str]], header: bool = True) -> str:
    """A pipe table; with header=False the first row is a plain row under an empty 2-column header."""
    rows = [list(r) for r in rows]
    if not header:
        rows = [["", ""]] + rows
    out = ["| " + " | ".join(rows[0]) + " |", "|" + "|".join("---" for _ in rows[0]) + "|"]
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in rows[1:]]
    return "\n".join(out)


@dataclass
class Document:
    title: str
    parts: list[str] = field(default_factory=list)

    def heading(self, text: str, level: int = 2) -> None:
        self.parts.append("#" * level + " " + text)

    def text(self, text: str) -> None:
        self.parts.append(text)

    def table(self, rows, header: bool = True) -> None:
        self.parts.append(table(rows, header))

    def figure(self, path: Path | None, caption: str, base: Path) -> None:
        if path is not None:
            self.parts.append(f"![{caption}]({path.relative_to(base).as_posix()})\n\n*{caption}*")

    def render(self) -> str:
        return f"# {self.title}\n\n" + "\n\n".join(self.parts) + "\n"

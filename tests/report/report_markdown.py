"""Reading the report's Markdown back in the report tests."""
from __future__ import annotations


def run_rows(report: str) -> dict[str, str]:
    """The two-column table of the report's "## Run" section: {what: value}."""
    rows = {}
    for line in report.split("## Run", 1)[1].split("##", 1)[0].splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 2 and cells[0]:
            rows[cells[0]] = cells[1]
    return rows

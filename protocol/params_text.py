"""The command line's text form of a parameter set: "ankle_tilt.p=0.5,ankle_tilt.d=0.1".

One parser for every command that takes one (`simreal trials submit --params`, `simreal trial --params`
and `--sequence`), so that they refuse the same mistakes with the same words. Whether the names and
values fit a study or a scenario is the caller's check; this only reads the text.
"""
from __future__ import annotations


def parse_params(text: str, flag: str = "--params") -> dict[str, float]:
    """"a=1,b=2.5" → {"a": 1.0, "b": 2.5}; a ValueError naming `flag` for an item that is not NAME=VALUE,
    a value that is not a number, or a name given twice (blanks around items are ignored)."""
    out: dict[str, float] = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"{flag}: {item!r} is not NAME=VALUE")
        if name in out:
            raise ValueError(f"{flag}: {name} given twice")
        try:
            out[name] = float(value)
        except ValueError:
            raise ValueError(f"{flag}: {name}={value.strip()!r} is not a number") from None
    return out


def format_params(params: dict[str, float]) -> str:
    """The inverse of parse_params, 6 significant digits: {"a": 1.0} → "a=1"."""
    return ",".join(f"{k}={v:.6g}" for k, v in params.items())

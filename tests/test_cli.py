"""The `simreal` command: every subcommand that is installed builds its parser and shows help."""
import subprocess
import sys

import pytest

from simreal.cli.main import SUBCOMMANDS, _available, build_parser


def test_parser_builds_with_every_available_subcommand():
    parser = build_parser()
    help_text = parser.format_help()
    for words, module, _ in SUBCOMMANDS:
        if _available(module):
            assert words[0] in help_text


def test_help_runs_as_a_process():
    out = subprocess.run([sys.executable, "-m", "simreal.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "usage: simreal" in out.stdout


def test_unknown_subcommand_is_an_error():
    with pytest.raises(SystemExit) as err:
        build_parser().parse_args(["no-such-command"])
    assert err.value.code == 2

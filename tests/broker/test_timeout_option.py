"""--timeout of the commands that ask the broker: a number of seconds that can pass, or a usage error."""
from __future__ import annotations

import argparse

import pytest

from simreal.broker import status_cli, trials_cli


def _parser(module) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="simreal")
    module.add_arguments(parser)
    return parser


@pytest.mark.parametrize("value", ["nan", "inf", "-1", "0", "five"])
@pytest.mark.parametrize("module, args", [(status_cli, []), (trials_cli, ["list"]), (trials_cli, ["retry", "t1"])])
def test_a_timeout_that_cannot_pass_is_a_usage_error(module, args: list[str], value: str, capsys) -> None:
    # a NaN timeout was taken, and with no broker there `simreal status` then waited for ever
    with pytest.raises(SystemExit) as exc:
        _parser(module).parse_args([*args, "--timeout", value])
    assert exc.value.code == 2 and "--timeout" in capsys.readouterr().err
    assert _parser(module).parse_args([*args, "--timeout", "2.5"]).timeout == 2.5

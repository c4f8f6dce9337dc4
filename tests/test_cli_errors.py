"""What a user sees when a command cannot do its job: one `error: ...` line on stderr and a non-zero exit
code, not a Python traceback (cli/main.py). Real processes; the broker endpoint is a free loopback port
on which nothing listens."""
import os
import subprocess
import sys

import pytest

from simreal.broker.processes import free_port

SIMREAL = [sys.executable, "-m", "simreal.cli"]


def _run(*args: str, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([*SIMREAL, *args], capture_output=True, text=True, timeout=120, **kwargs)


def test_optimize_without_a_broker_is_an_error_line_not_a_traceback():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    out = _run("optimize", "forrester", "--connect", endpoint, "--timeout", "1")
    assert out.returncode == 1, out
    assert "Traceback" not in out.stderr, out.stderr
    # where it looked and the likely reasons, before Zenoh's own words ("Unable to connect to any of [Single(...)]!")
    assert out.stderr.strip().splitlines()[-1].startswith(
        f"error: cannot open a Zenoh session to the broker at {endpoint}: no broker answered (is `simreal broker` "
        "running there?"), out.stderr


@pytest.mark.parametrize("via", ["--connect", "SIMREAL_CONNECT"])
def test_a_worker_stopped_while_it_waits_for_the_broker_says_so_without_a_traceback(tmp_path, via):
    import signal
    import time

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    flags = ["--connect", endpoint] if via == "--connect" else []
    env = {**os.environ, "SIMREAL_CONNECT": endpoint} if via == "SIMREAL_CONNECT" else None
    # (with the endpoint from the environment, its notice said "no broker answers at None")
    proc = subprocess.Popen([*SIMREAL, "worker", "function", "--function", "forrester", *flags], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(6.5)  # imported and retrying the session (a worker waits for its broker) past its notice
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err  # stopped, as asked: no failure (it said "error: cannot open ..." and exit 1)
    assert "Traceback" not in err and "error" not in err, err
    assert "stopped before a broker answered at tcp/127.0.0.1:" in err.strip().splitlines()[-1], err
    # it said, once, that it was waiting, with the endpoint (a wrong port is the usual reason)
    assert err.count(f"no broker answers at {endpoint} yet") == 1, err


def test_an_os_error_of_the_command_is_an_error_line(tmp_path):
    link = tmp_path / "no_such_dir" / "tty"
    out = _run("fake-robot", "--link", str(link), "--backend", "simple", "--duration", "1")
    assert out.returncode == 1, out
    assert "Traceback" not in out.stderr, out.stderr
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("error: ") and "No such file or directory" in last, out.stderr


def test_a_closed_stdout_is_no_traceback(tmp_path):
    """`simreal trials list ... | head`: the reader went away before the command wrote."""
    from simreal.broker.ledger import Ledger

    ledger = tmp_path / "ledger.sqlite"
    Ledger(str(ledger)).close()  # an empty ledger: `trials list` prints "no trials"
    read, write = os.pipe()
    os.close(read)  # every write to `write` now fails with EPIPE
    try:
        proc = subprocess.run([*SIMREAL, "trials", "list", "--ledger", str(ledger)], stdout=write,
                              stderr=subprocess.PIPE, text=True, timeout=60)
    finally:
        os.close(write)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert "BrokenPipeError" not in proc.stderr, proc.stderr
    assert proc.returncode != 0  # the output did not reach its reader


def test_a_malformed_endpoint_is_an_error_line(tmp_path):
    out = _run("broker", "--listen", "not-an-endpoint", "--ledger", str(tmp_path / "ledger.sqlite"))
    assert out.returncode != 0, out
    assert "Traceback" not in out.stderr, out.stderr
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("error: ") and "not-an-endpoint" in last, out.stderr


def test_an_endpoint_zenoh_refuses_is_an_error_at_once_not_a_wait_for_ever():
    """`--connect bogus` (or $SIMREAL_CONNECT set so) can never open: workers retried it for ever, saying only
    that no broker answered yet."""
    env = {**os.environ, "SIMREAL_CONNECT": "nonsense"}
    for args, kwargs, endpoint in [(("worker", "sim", "--connect", "bogus"), {}, "bogus"),
                                   (("worker", "sim"), {"env": env}, "nonsense"),
                                   (("status",), {"env": env}, "nonsense")]:
        out = _run(*args, **kwargs)  # a worker that waited for ever would hit _run's timeout
        assert out.returncode == 1, out
        lines = out.stderr.strip().splitlines()
        assert lines[-1].startswith(f"error: Zenoh refuses the configuration to reach the broker at {endpoint}: "
                                    "Endpoints must be of the form"), out.stderr
        assert ".rs:" not in out.stderr and "Traceback" not in out.stderr, out.stderr


def test_a_misspelt_flag_shows_the_subcommands_usage_not_the_top_levels():
    out = subprocess.run([*SIMREAL, "worker", "sim", "--jobz", "2"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    # it showed `usage: simreal [-h] COMMAND ...`, which lists none of the worker's flags
    assert out.stderr.startswith("usage: simreal worker sim [-h]") and "--jobs JOBS" in out.stderr, out.stderr
    assert out.stderr.strip().splitlines()[-1] == "simreal worker sim: error: unrecognized arguments: --jobz 2"

"""Zenoh configurations for the broker (router) and for clients and workers, from CLI options.

A lab's own JSON5 file (`--zenoh-config`, e.g. with TLS or `transport/auth/usrpwd`, REFERENCE.md §9)
is the base; options given on the command line override its endpoints. Multicast scouting is off so a
deployment connects only where it is told to.
"""
from __future__ import annotations

import json
import os

import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
ENV_CONNECT = "SIMREAL_CONNECT"


def _base(zenoh_config: str | None) -> zenoh.Config:
    if zenoh_config is None:
        return zenoh.Config()
    if not os.path.isfile(zenoh_config):
        raise FileNotFoundError(f"Zenoh config file {zenoh_config!r} does not exist")
    return zenoh.Config.from_file(zenoh_config)


def _endpoints_in(config: zenoh.Config, section: str) -> list[str]:
    try:
        value = json.loads(config.get_json(f"{section}/endpoints"))
    except Exception:  # noqa: BLE001 - an absent section reads as "none given"
        return []
    if isinstance(value, dict):  # per-mode form {"router": [...], "peer": [...]}
        return []
    return list(value or [])


def connect_endpoints(connect: str | list[str] | None, config: zenoh.Config | None = None) -> list[str]:
    """Endpoints to dial: the argument, else $SIMREAL_CONNECT (comma-separated), else the config
    file's own, else tcp/127.0.0.1:7447."""
    if isinstance(connect, str):
        connect = [connect]
    if connect:
        return list(connect)
    env = os.environ.get(ENV_CONNECT, "").strip()
    if env:
        return [e.strip() for e in env.split(",") if e.strip()]
    if config is not None and _endpoints_in(config, "connect"):
        return _endpoints_in(config, "connect")
    return [DEFAULT_ENDPOINT]


def _common(config: zenoh.Config) -> None:
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/delay", "0")


def client_config(connect: str | list[str] | None = None, zenoh_config: str | None = None,
                  open_timeout: float | None = None) -> zenoh.Config:
    """A client-mode session that dials the broker and re-dials quickly after it restarts. `open_timeout`:
    seconds the session's handshake may take at most (Zenoh's default is 10 s, which a broker that accepts
    the connection but does not answer, frozen or overloaded, makes every open wait)."""
    config = _base(zenoh_config)
    if open_timeout is not None:  # never longer than the lab's own config says
        ms = min(max(1, int(open_timeout * 1000)), int(json.loads(config.get_json("transport/unicast/open_timeout"))))
        config.insert_json5("transport/unicast/open_timeout", str(ms))
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", json.dumps(connect_endpoints(connect, config)))
    config.insert_json5(
        "connect/retry", json.dumps({"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5})
    )
    _common(config)
    return config


def broker_config(
    listen: list[str] | None = None, connect: list[str] | None = None, zenoh_config: str | None = None
) -> zenoh.Config:
    """The broker's session: a router listening on `listen` (default loopback), or, with `connect`,
    a client of an existing Zenoh router."""
    config = _base(zenoh_config)
    if connect:
        config.insert_json5("mode", '"client"')
        config.insert_json5("connect/endpoints", json.dumps(list(connect)))
        config.insert_json5(
            "connect/retry", json.dumps({"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5})
        )
        if listen:
            config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    else:
        config.insert_json5("mode", '"router"')
        if listen or zenoh_config is None or not _endpoints_in(config, "listen"):
            config.insert_json5("listen/endpoints", json.dumps(list(listen or [DEFAULT_ENDPOINT])))
    _common(config)
    return config

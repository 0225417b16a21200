"""``vergecal serve``: start the service (thin shell over ``backend.main``)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from backend.cli.errors import CliError


def add_parser(commands: Any) -> None:
    """Add ``serve`` to the top-level sub-parser action ``commands``."""
    serve = commands.add_parser(
        "serve",
        help="start the dashboard and API (simulated rig by default)",
        description="Serve the dashboard and the API on http://HOST:PORT with the simulated rig, "
        "the data under $VERGECAL_DATA_DIR (default ./var). Settings are VERGECAL_* variables "
        "or a --config file (docs/service.md): VERGECAL_CAMERAS and VERGECAL_SERIAL for real "
        "hardware, VERGECAL_DATABASE_URL for PostgreSQL, VERGECAL_ADMIN_PASSWORD for the first "
        "admin (else a random password is printed once on the first start).",
    )
    serve.add_argument("--host", help="address to bind (default 127.0.0.1)")
    serve.add_argument("--port", type=int, help="HTTP port (default 8000)")
    serve.add_argument(
        "--config",
        type=Path,
        help="env-style file of VERGECAL_* settings (config/real-rig.env is an example); "
        "VERGECAL_* variables in the environment take precedence",
    )
    serve.add_argument(
        "--check",
        action="store_true",
        help="try the cameras and the controller once, print a table and exit "
        "(0: both work, 1: not) without serving",
    )
    serve.set_defaults(run=run_serve)


def run_serve(args: argparse.Namespace) -> int:
    """Run uvicorn on the application until interrupted (or, with ``--check``, probe the rig)."""
    if args.port is not None and not 0 < args.port < 65536:
        raise CliError(f"port {args.port} is not between 1 and 65535")
    import uvicorn
    from pydantic import ValidationError

    from backend.config import FRONTEND_DIR, ConfigFileError, load_settings
    from backend.hardware_checks import ConfigError, check_urls

    try:
        settings = load_settings(args.config, host=args.host, port=args.port)
    except ConfigFileError as exc:
        raise CliError(str(exc)) from None
    except ValidationError as exc:
        raise CliError(f"bad settings: {_one_line(exc)}") from exc
    try:
        check_urls(settings)
    except ConfigError as exc:
        raise CliError(f"bad settings: {exc}") from None
    if args.check:
        return _run_check(settings)
    from backend.main import create_app
    from backend.monitor.rules import RulesError

    _check_free(settings.host, settings.port)
    _check_key_file(settings)
    built = (settings.frontend_dir / "index.html").is_file()
    if not built and settings.frontend_dir != FRONTEND_DIR:  # the checkout's own: a 503 page
        raise CliError(f"no dashboard at {settings.frontend_dir} (set VERGECAL_FRONTEND_DIR)")
    try:
        app = create_app(settings)
    except RulesError as exc:
        raise CliError(str(exc)) from exc
    from backend.cli.ws_protocol import WebSocketProtocol
    from backend.log_format import uvicorn_log_config

    # one log format for uvicorn's lines and vergecal's own (backend, hw, calib_store) at INFO:
    # ISO time, level, logger (backend.log_format)
    uvicorn.run(
        app,
        host=settings.host,
        port=settings.port,
        log_config=uvicorn_log_config(),
        ws=WebSocketProtocol,
    )
    return 0


def _run_check(settings: Any) -> int:
    """Print a ``part  ok  detail`` table of one try of each part; 0 if all work, else 1."""
    from backend.hardware_checks import probe

    results = probe(settings)
    width = max(len(r.part) for r in results)
    print(f"{'part':<{width}}  ok   detail")
    for r in results:
        print(f"{r.part:<{width}}  {'yes' if r.ok else 'NO ':<3}  {r.detail}")
    return 0 if all(r.ok for r in results) else 1


_SECRET_SETTINGS = frozenset({"VERGECAL_SECRET_KEY", "VERGECAL_ADMIN_PASSWORD"})


def _one_line(exc: Any) -> str:
    """A pydantic ``ValidationError`` as ``VERGECAL_PORT: <why> (got 'abc')``, one line."""
    parts = []
    for error in exc.errors():
        name = "VERGECAL_" + "_".join(str(p) for p in error["loc"]).upper()
        if name in _SECRET_SETTINGS:
            parts.append(f"{name}: {error['msg']}")  # never echo a secret
            continue
        parts.append(f"{name}: {error['msg']} (got {error.get('input')!r})")
    return "; ".join(parts)


def _check_key_file(settings: Any) -> None:
    """Refuse a token signing key file in the data directory that cannot be used (one line)."""
    from backend.auth.secret import SECRET_FILE, SecretError, signing_key

    if settings.secret_key is not None or not (settings.data_dir / SECRET_FILE).exists():
        return  # a configured key was checked with the settings; a missing file is generated
    try:
        signing_key(None, settings.data_dir)
    except (SecretError, OSError, UnicodeDecodeError) as exc:
        raise CliError(f"token signing key: {exc}") from None


def _check_free(host: str, port: int) -> None:
    """Raise ``CliError`` if ``host:port`` cannot be bound (in use, or not an address here)."""
    import socket

    try:
        with socket.create_server((host, port)):
            pass
    except OSError as exc:
        raise CliError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from exc

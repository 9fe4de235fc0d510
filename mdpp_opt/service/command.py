"""``mdpp serve``: its arguments (:func:`add_parser`) and its start (:func:`run`).

The parser is built from static values and imports nothing: FastAPI, uvicorn and the rest of
the service load only when ``mdpp serve`` runs.
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import sys
from pathlib import Path

EXIT_OK = 0
EXIT_USAGE = 2

TOKEN_VARIABLE = "MDPP_TOKEN"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``serve`` to the ``mdpp`` sub-commands; the new parser."""
    serve = subparsers.add_parser(
        "serve",
        help="run the planning service (HTTP API and web page)",
        description=(
            "An HTTP API for plan jobs (with re-planning) and a web page at /, on FastAPI and "
            "uvicorn. Jobs are kept in DATA/jobs.sqlite, their files in DATA/plans/<id>/; a "
            "restart keeps finished jobs, marks running ones interrupted and runs queued ones. "
            "Binds 127.0.0.1 unless told otherwise; another address needs a token "
            f"(--token or {TOKEN_VARIABLE}), which every /v1 call but health then needs as "
            "'Authorization: Bearer <token>'. API schema at /docs."
        ),
        epilog=(
            "examples:\n  mdpp serve --data ~/mdpp-data\n"
            "  MDPP_TOKEN=s3cret mdpp serve --host 0.0.0.0 --port 8080 --workers 4"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    serve.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    serve.add_argument("--port", type=_port, default=8000, help="port (default 8000; 0: any free)")
    serve.add_argument(
        "--data", default="mdpp-data", metavar="DIR", help="data folder (default ./mdpp-data)"
    )
    serve.add_argument(
        "--workers", type=_positive_int, metavar="N", help="jobs at once (default: the cores)"
    )
    serve.add_argument("--token", help=f"bearer token (default: ${TOKEN_VARIABLE})")
    serve.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="run the jobs on this Dask cluster (tcp://host:8786) instead of local workers; "
        "its workers need mdpp-opt, not the server's disk",
    )
    serve.add_argument(
        "--max-upload",
        type=_positive_float,
        default=16.0,
        metavar="MB",
        help="largest request body in MB (default 16; 413 above)",
    )
    serve.add_argument(
        "--max-time-limit",
        type=_positive_float,
        default=300.0,
        metavar="S",
        help="largest time limit a job may ask for (default 300 s; 422 above)",
    )
    serve.add_argument(
        "--max-queue",
        type=_positive_int,
        default=1000,
        metavar="N",
        help="most jobs waiting at once (default 1000; 429 above)",
    )
    serve.add_argument(
        "--wall-margin",
        type=_positive_float,
        default=120.0,
        metavar="S",
        help="seconds a job may run past 1.5 x its time limit before its worker is killed "
        "(default 120)",
    )
    serve.add_argument("-q", "--quiet", action="store_true", help="no access log")
    serve.set_defaults(run=run)
    return serve


def run(args: argparse.Namespace) -> int:
    """Check the arguments, then serve until Ctrl-C or SIGTERM; the exit code."""
    token = args.token if args.token is not None else os.environ.get(TOKEN_VARIABLE) or None
    if not _loopback(args.host) and not token:
        print(
            f"error: --host {args.host} is not a loopback address: give --token or set"
            f" {TOKEN_VARIABLE} (every /v1 call will need it)",
            file=sys.stderr,
        )
        return EXIT_USAGE
    data = Path(args.data)
    try:
        data.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"error: cannot use --data {args.data!r}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    import uvicorn

    from mdpp_opt.errors import MdppError
    from mdpp_opt.service.app import Service, Settings, create_app

    settings = Settings(
        data=data,
        workers=args.workers or os.cpu_count() or 1,
        token=token,
        max_upload=int(args.max_upload * 2**20),
        max_time_limit=args.max_time_limit,
        max_queue=args.max_queue,
        wall_margin=args.wall_margin,
        scheduler=args.scheduler,
    )
    service = Service(settings)
    try:
        service.open()  # before serving: a cluster that cannot be used is one line, exit 2
    except MdppError as exc:
        print(f"error: {exc}", file=sys.stderr)
        service.store.close()
        return EXIT_USAGE
    app = create_app(settings, service)
    config = uvicorn.Config(
        app,
        host=args.host,
        port=args.port,
        log_level="warning" if args.quiet else "info",
        access_log=not args.quiet,
        timeout_graceful_shutdown=5,
    )
    server = uvicorn.Server(config)
    try:
        server.run()
    finally:
        service.close()  # if the lifespan did not (a port in use ends before it starts)
    return EXIT_OK if server.started else EXIT_USAGE


def _loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port must be a whole number, got {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port must be from 0 to 65535, got {value}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value

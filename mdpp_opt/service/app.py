"""The FastAPI application of ``mdpp serve``: the routes of DESIGN.md's "Planning service".

The event loop only reads and writes records and files: a submitted instance is checked by
the CLI's readers in a thread (``asyncio.to_thread``), plans are made in the worker processes
of :mod:`mdpp_opt.service.pool`, and figures are drawn in a thread when first asked for.
Every error is JSON ``{"error": "<one line>"}``.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import json
import re
import secrets
import threading
from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import dataclass
from email.parser import BytesParser
from email.policy import HTTP
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Depends, FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from mdpp_opt.errors import MdppError
from mdpp_opt.service import models
from mdpp_opt.service.dask_pool import DaskPool, inline_payload
from mdpp_opt.service.instances import build_instance, map_folder
from mdpp_opt.service.jobs import PLAN_FILES, RESULT, mcap_writer
from mdpp_opt.service.maps import DISPLAY, map_info, save_map
from mdpp_opt.service.pool import Pool
from mdpp_opt.service.store import JobStore

STATIC = Path(__file__).with_name("static")
JOB_ID = re.compile(r"[0-9a-f]{16}")
FLEET_ROUTE = re.compile(r"route\.(\d{1,4})\.yaml")
MEDIA = {
    ".json": "application/json",
    ".geojson": "application/geo+json",
    ".yaml": "application/yaml",
    ".mcap": "application/octet-stream",
    ".svg": "image/svg+xml",
    ".png": "image/png",
}
CHECKS_AT_ONCE = 2
"""Instances checked at the same time (threads; more would only share the two cores)."""


@dataclass(frozen=True)
class Settings:
    """What ``mdpp serve`` was started with.

    Attributes
    ----------
    data
        The data folder: ``jobs.sqlite``, ``plans/<id>/``, ``maps/<id>/``.
    workers
        Jobs run at once (worker processes).
    token
        The bearer token every ``/v1`` call but health needs (``None``: none).
    max_upload
        Largest request body, bytes (413 above).
    max_time_limit
        Largest time limit a job may ask for, seconds (422 above); also a job's time limit
        when it asks for none.
    max_queue
        Most jobs waiting at once (429 above).
    wall_margin
        Seconds a job may run past its time limit before its worker is killed (the geometry
        is not bounded by the time limit).
    scheduler
        A Dask scheduler's address to run the jobs on instead of local workers.
    """

    data: Path
    workers: int = 2
    token: str | None = None
    max_upload: int = 16 << 20
    max_time_limit: float = 300.0
    max_queue: int = 1000
    wall_margin: float = 120.0
    scheduler: str | None = None


class ServiceError(Exception):
    """An error answer: its status and one line."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


def error(status: int, message: str) -> JSONResponse:
    """``{"error": message}`` with ``status``; the message made one line."""
    return JSONResponse({"error": " ".join(message.split())}, status_code=status)


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The error answers of a route for the OpenAPI schema (401 only applies with a token)."""
    return {code: {"model": models.ErrorBody} for code in (401, *codes)}


class Service:
    """The state behind the routes: settings, job store, worker pool, drawing lock."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.plans = settings.data / "plans"
        self.maps = settings.data / "maps"
        self.plans.mkdir(parents=True, exist_ok=True)
        self.maps.mkdir(parents=True, exist_ok=True)
        self.store = JobStore(settings.data / "jobs.sqlite")
        self.checks = asyncio.Semaphore(CHECKS_AT_ONCE)
        self.drawing = threading.Lock()
        self.pool: Pool | DaskPool
        if settings.scheduler:
            self.pool = DaskPool(
                self.store, settings.scheduler, self.inline_payload, self.wall_limit, self.folder
            )
        else:
            self.pool = Pool(self.store, settings.workers, self.payload, self.wall_limit)
        self.opened = False
        self.closed = False

    def inline_payload(self, record: dict[str, Any]) -> dict[str, Any]:
        """The payload of a job for a Dask worker, which cannot read the server's disk."""
        return inline_payload(self.payload(record), self.maps, self.plans)

    def open(self) -> None:
        """Recover the jobs and start the workers (or connect to the cluster).

        Raises
        ------
        MdppError
            If the Dask cluster cannot be used (:class:`~mdpp_opt.batch.errors.ClusterError`).
        """
        if self.opened:
            return
        # The instance checks' modules (numpy, shapely, the readers) load now, not during the
        # first submits.
        import mdpp_opt.geometry.freespace
        import mdpp_opt.readers.json_instance
        import mdpp_opt.solve  # noqa: F401

        queued = self.store.recover()
        for job in self.store.list("interrupted"):
            self.adopt_saved_plan(job)
        self.pool.start(queued)
        self.opened = True

    def close(self) -> None:
        """Stop the workers and close the store (once; later calls do nothing)."""
        if self.closed:
            return
        self.closed = True
        if self.opened:
            self.pool.close()
        self.store.close()

    def folder(self, job_id: str) -> Path:
        return self.plans / job_id

    def payload(self, record: dict[str, Any]) -> dict[str, Any]:
        """What the worker needs to run the job of ``record``."""
        request = record["request"]
        payload = {
            "id": record["id"],
            "kind": record["kind"],
            "folder": str(self.folder(record["id"])),
            "maps": str(self.maps),
            "instance": request["instance"],
            "solver": record["solver"],
            "time_limit": record["time_limit"],
            "seed": record["seed"],
            "robots": request.get("robots"),
            "objective": request.get("objective"),
        }
        if record["kind"] == "replan":
            payload["parent_folder"] = str(self.folder(record["parent"]))
            payload["events"] = request["events"]
        return payload

    def wall_limit(self, record: dict[str, Any]) -> float:
        limit = record["time_limit"] or self.settings.max_time_limit
        return 1.5 * limit + self.settings.wall_margin

    def adopt_saved_plan(self, job: dict[str, Any]) -> dict[str, Any]:
        """An interrupted job's record, with the plan its worker saved after the server
        died (``result.json``) taken in."""
        if job["has_plan"]:
            return job
        with contextlib.suppress(OSError, ValueError, TypeError):
            result = json.loads((self.folder(job["id"]) / RESULT).read_text())
            fields = {k: result.get(k) for k in ("plan_status", "plan_solver", "length")}
            fields.update(
                makespan=result.get("makespan"),
                lower_bound=result.get("lower_bound"),
                gap=result.get("gap"),
                has_plan=True,
            )
            self.store.amend(job["id"], **fields)
            job = {**job, **fields}
        return job

    def job(self, job_id: str) -> dict[str, Any]:
        job = self.store.get(job_id) if JOB_ID.fullmatch(job_id) else None
        if job is None:
            raise ServiceError(404, f"no job {job_id!r}")
        if job["status"] == "interrupted":
            job = self.adopt_saved_plan(job)
        return job

    def status(self, job: dict[str, Any]) -> models.JobStatus:
        progress = self.progress(job)
        return models.JobStatus(
            id=job["id"],
            kind=job["kind"],
            parent=job["parent"],
            status=job["status"],
            solver=job["solver"],
            plan_solver=job["plan_solver"],
            plan_status=job["plan_status"],
            length=job["length"],
            makespan=job["makespan"],
            lower_bound=job["lower_bound"],
            gap=job["gap"],
            error=job["error"],
            time_limit=job["time_limit"],
            seed=job["seed"],
            created=job["created"],
            started=job["started"],
            finished=job["finished"],
            progress=progress,
            files=self.files(job),
        )

    def progress(self, job: dict[str, Any]) -> models.Progress:
        status = job["status"]
        if status == "running":
            now = self.pool.progress(job["id"]) or {"stage": "starting"}
            return models.Progress(**{k: now.get(k) for k in models.Progress.model_fields})
        elapsed = None
        if job["started"] is not None and job["finished"] is not None:
            elapsed = job["finished"] - job["started"]
        best = job["makespan"] if job["makespan"] is not None else job["length"]
        return models.Progress(
            stage=status, best_length=best, bound=job["lower_bound"], elapsed=elapsed
        )

    def files(self, job: dict[str, Any]) -> dict[str, str]:
        if not job["has_plan"]:
            return {}
        folder = self.folder(job["id"])
        names = [n for n in PLAN_FILES if (folder / n).is_file() or n.startswith("plot.")]
        names += sorted(p.name for p in folder.glob("route.*.yaml"))
        return {name: f"/v1/plans/{job['id']}/{name}" for name in names}


def create_app(settings: Settings, service: Service | None = None) -> FastAPI:
    """The application for ``settings`` (the pool starts with the app's lifespan)."""
    from mdpp_opt import __name__ as package

    service = service or Service(settings)

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        await asyncio.to_thread(service.open)
        try:
            yield
        finally:
            await asyncio.to_thread(service.close)

    app = FastAPI(
        title="mdpp-opt planning service",
        version=version(),
        description=(
            "Plan jobs for robots' shortest collision-free routes through many task points "
            f'({package}). Errors are JSON {{"error": "<one line>"}}.'
        ),
        lifespan=lifespan,
        # /docs is the package's own page (FastAPI's Swagger UI loads from a CDN).
        docs_url=None,
        redoc_url=None,
    )
    app.state.service = service
    _install_error_handlers(app)
    app.add_middleware(BodyLimit, limit=settings.max_upload)

    @app.get("/v1/health", response_model=models.Health, tags=["service"])
    async def health() -> models.Health:
        """Whether the service is up; never needs the token."""
        return models.Health(version=version())

    app.include_router(_v1(service), dependencies=[Depends(_auth(settings.token))])
    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/", include_in_schema=False)
    async def page() -> FileResponse:
        return FileResponse(STATIC / "index.html", media_type="text/html")

    @app.get("/docs", include_in_schema=False)
    async def docs() -> FileResponse:
        """The API reference, drawn from ``/openapi.json`` by the package's own script."""
        return FileResponse(STATIC / "docs.html", media_type="text/html")

    return app


def _auth(token: str | None) -> Callable[[Request], Awaitable[None]]:
    expected = f"Bearer {token}".encode() if token else None

    async def check(request: Request) -> None:
        if expected is None:
            return
        given = request.headers.get("authorization", "").encode("latin-1", "replace")
        if not hmac.compare_digest(given, expected):
            raise ServiceError(401, "this call needs the header 'Authorization: Bearer <token>'")

    return check


def _v1(service: Service) -> APIRouter:
    router = APIRouter(prefix="/v1")
    settings = service.settings

    @router.post(
        "/maps",
        status_code=201,
        response_model=models.MapInfo,
        tags=["maps"],
        openapi_extra={
            "requestBody": {
                "required": True,
                "content": {
                    "multipart/form-data": {
                        "schema": {
                            "type": "object",
                            "required": ["yaml", "image"],
                            "properties": {
                                "yaml": {"type": "string", "format": "binary"},
                                "image": {"type": "string", "format": "binary"},
                            },
                        }
                    }
                },
            }
        },
        responses=errors(413, 422),
    )
    async def upload_map(request: Request) -> JSONResponse:
        """Upload a ROS map_server map (its YAML and image); instances refer to it as
        ``"map": "map:<id>"``. Checked as ``mdpp solve`` reads maps."""
        parts = _multipart(request.headers.get("content-type", ""), await request.body())
        for name in ("yaml", "image"):
            if name not in parts:
                raise ServiceError(422, f"the upload has no '{name}' part (multipart form)")
        (yaml_name, yaml_data), (_, image_data) = parts["yaml"], parts["image"]
        try:
            info = await asyncio.to_thread(save_map, service.maps, yaml_data, yaml_name, image_data)
        except MdppError as exc:
            raise ServiceError(422, str(exc)) from None
        return JSONResponse(info, status_code=201)

    @router.get(
        "/maps/{map_id}", response_model=models.MapInfo, tags=["maps"], responses=errors(404)
    )
    async def get_map(map_id: str) -> dict[str, Any]:
        """An uploaded map's description."""
        info = map_info(service.maps, map_id)
        if info is None:
            raise ServiceError(404, f"no map {map_id!r}")
        return info

    @router.get(
        "/maps/{map_id}/image.png",
        response_class=FileResponse,
        tags=["maps"],
        responses={200: {"content": {"image/png": {}}}, **errors(404)},
    )
    async def map_image(map_id: str) -> FileResponse:
        """The map as a PNG (free white, occupied black, unknown grey) for drawing."""
        if map_info(service.maps, map_id) is None:
            raise ServiceError(404, f"no map {map_id!r}")
        return FileResponse(map_folder(service.maps, map_id) / DISPLAY, media_type="image/png")

    @router.post(
        "/plans",
        status_code=202,
        response_model=models.JobCreated,
        tags=["plans"],
        responses=errors(413, 422, 429),
    )
    async def submit(body: models.PlanRequest) -> models.JobCreated:
        """Queue a plan job; the instance is checked first, as ``mdpp solve`` checks it."""
        limit = _time_limit(body.time_limit, settings)
        _queue_room(service)
        await _check_instance(service, body.instance, body.robots, body.objective, body.solver)
        request = {"instance": body.instance, "robots": body.robots, "objective": body.objective}
        job_id = await asyncio.to_thread(
            _record, service, "solve", body.solver, limit, body.seed, request, None
        )
        return models.JobCreated(id=job_id, status="queued")

    @router.get("/plans", response_model=models.JobList, tags=["plans"], responses=errors(422))
    async def list_jobs(
        status: Annotated[models.Status | None, Query()] = None,  # type: ignore[valid-type]
        limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    ) -> models.JobList:
        """The jobs, newest first (of one status when given)."""
        jobs = await asyncio.to_thread(service.store.list, status, limit)
        return models.JobList(jobs=[service.status(job) for job in jobs])

    @router.get(
        "/plans/{job_id}", response_model=models.JobStatus, tags=["plans"], responses=errors(404)
    )
    async def get_job(job_id: str) -> models.JobStatus:
        """A job's status, result and progress."""
        return service.status(service.job(job_id))

    @router.delete(
        "/plans/{job_id}",
        response_model=models.JobStatus,
        tags=["plans"],
        responses=errors(404, 409),
    )
    async def cancel(job_id: str) -> models.JobStatus:
        """Stop a job (within about two seconds); its best plan is kept, status
        ``cancelled``. A job that has ended is left as it is (409)."""
        job = service.job(job_id)
        # In a thread: on a Dask cluster cancelling is a call to its scheduler.
        if job["status"] not in ("queued", "running") or not await asyncio.to_thread(
            service.pool.cancel, job_id
        ):
            job = service.job(job_id)
            if job["status"] not in ("queued", "running"):
                raise ServiceError(409, f"job {job_id} has ended ({job['status']})")
        return service.status(service.job(job_id))

    @router.post(
        "/plans/{job_id}/replan",
        status_code=202,
        response_model=models.JobCreated,
        tags=["plans"],
        responses=errors(404, 409, 413, 422, 429),
    )
    async def replan(job_id: str, body: models.ReplanRequest) -> models.JobCreated:
        """Queue a new job on the instance re-planned from this job's plan and ``body``'s
        events (``mdpp replan``)."""
        parent = service.job(job_id)
        folder = service.folder(job_id)
        if not parent["has_plan"] or not (folder / "plan.json").is_file():
            raise ServiceError(
                409, f"job {job_id} has no plan to re-plan from (status {parent['status']})"
            )
        limit = _time_limit(
            body.time_limit if body.time_limit is not None else parent["time_limit"], settings
        )
        _queue_room(service)
        try:
            instance = json.loads((folder / "instance.json").read_text())
        except (OSError, ValueError):
            raise ServiceError(409, f"job {job_id} has no instance to re-plan from") from None
        first = parent["kind"] == "solve"
        request = {
            "instance": instance,
            "robots": parent["request"].get("robots") if first else None,
            "objective": parent["request"].get("objective") if first else None,
            "events": body.events(),
        }
        solver = body.solver or parent["solver"]
        seed = body.seed if body.seed is not None else parent["seed"]
        new_id = await asyncio.to_thread(
            _record, service, "replan", solver, limit, seed, request, job_id
        )
        return models.JobCreated(id=new_id, status="queued")

    @router.get(
        "/plans/{job_id}/{name}",
        response_class=Response,
        tags=["plans"],
        responses={
            200: {"content": {m: {} for m in sorted(set(MEDIA.values()))}},
            **errors(404, 409),
        },
    )
    async def job_file(job_id: str, name: str) -> Response:
        """A job's file: ``plan.json``, ``plan.geojson``, ``route.yaml`` (fleets:
        ``route.<n>.yaml``), ``route.mcap``, ``plot.svg``, ``plot.png``, ``instance.json``.
        404 while there is none yet, 409 for a failed job; a cancelled or interrupted job
        serves its best plan."""
        job = service.job(job_id)
        if name not in (*PLAN_FILES, "instance.json") and not FLEET_ROUTE.fullmatch(name):
            raise ServiceError(404, f"no file {name!r} (jobs have {', '.join(PLAN_FILES)})")
        if job["status"] == "failed":
            raise ServiceError(409, f"job {job_id} failed: {job['error']}")
        path = service.folder(job_id) / name
        if name != "instance.json" and not job["has_plan"]:
            raise ServiceError(404, f"job {job_id} has no plan yet (status {job['status']})")
        if name == "route.mcap" and not path.is_file() and mcap_writer() is None:
            raise ServiceError(404, "this installation has no route.mcap writer")
        if (
            name == "route.yaml"
            and not path.is_file()
            and any(service.folder(job_id).glob("route.*.yaml"))
        ):
            raise ServiceError(
                404, "a fleet plan has one Nav2 file per robot: route.<n>.yaml, n = 0, 1, ..."
            )
        if name.startswith("plot.") and not path.is_file():
            await asyncio.to_thread(_draw, service, job, name)
        if not path.is_file():
            raise ServiceError(404, f"job {job_id} has no {name}")
        return FileResponse(path, media_type=MEDIA[Path(name).suffix])

    return router


def _time_limit(value: float | None, settings: Settings) -> float:
    """The job's time limit: the server's maximum when none is given; 422 above it."""
    if value is None:
        return settings.max_time_limit
    if value > settings.max_time_limit:
        raise ServiceError(
            422,
            f"time_limit {value:g} s is above this server's maximum of"
            f" {settings.max_time_limit:g} s",
        )
    return float(value)


def _queue_room(service: Service) -> None:
    if service.store.count("queued") >= service.settings.max_queue:
        raise ServiceError(
            429, f"the queue is full ({service.settings.max_queue} jobs waiting); retry later"
        )


async def _check_instance(
    service: Service, data: Any, robots: int | None, objective: str | None, solver: str
) -> None:
    """422 with the CLI's message for an instance ``mdpp solve`` would refuse."""

    def check() -> None:
        from mdpp_opt.solve import check_size

        check_size(build_instance(data, service.maps, robots, objective), solver)

    async with service.checks:
        try:
            await asyncio.to_thread(check)
        except MdppError as exc:
            raise ServiceError(422, str(exc)) from None


def _record(
    service: Service,
    kind: str,
    solver: str,
    time_limit: float,
    seed: int,
    request: dict[str, Any],
    parent: str | None,
) -> str:
    """Create the job's folder and record (committed), then queue it; its id."""
    from mdpp_opt.writers.atomic import write_atomic

    job_id = secrets.token_hex(8)
    folder = service.folder(job_id)
    folder.mkdir(parents=True)
    if kind == "solve":
        write_atomic(folder / "instance.json", json.dumps(request["instance"]))
    service.store.create(job_id, kind, solver, time_limit, seed, request, parent)
    service.pool.submit(job_id)
    return job_id


def _draw(service: Service, job: dict[str, Any], name: str) -> None:
    """Draw ``plot.svg`` / ``plot.png`` of a job's plan (once; then it is a file)."""
    from mdpp_opt.plotting import render_figure
    from mdpp_opt.readers.plan_json import load_plan
    from mdpp_opt.writers.atomic import write_atomic

    folder = service.folder(job["id"])
    with service.drawing:
        if (folder / name).is_file():
            return
        try:
            data = json.loads((folder / "instance.json").read_text())
        except (OSError, ValueError):
            return
        request = job["request"] if job["kind"] == "solve" else {}
        instance = build_instance(
            data, service.maps, request.get("robots"), request.get("objective"), check=False
        )
        plan = load_plan(folder / "plan.json", instance)
        write_atomic(folder / name, render_figure(instance, plan, name.rsplit(".", 1)[1]))


def _multipart(content_type: str, body: bytes) -> dict[str, tuple[str | None, bytes]]:
    """The parts of a ``multipart/form-data`` body: name -> (file name, bytes).

    The standard library's MIME parser; no part is ever written anywhere by its file name.
    """
    if not content_type.lower().startswith("multipart/form-data"):
        raise ServiceError(422, "a map upload is multipart/form-data with parts yaml and image")
    header = f"Content-Type: {content_type}\r\nMIME-Version: 1.0\r\n\r\n".encode("latin-1")
    message = BytesParser(policy=HTTP).parsebytes(header + body)
    if not message.is_multipart():
        raise ServiceError(422, "the multipart body cannot be read")
    parts: dict[str, tuple[str | None, bytes]] = {}
    for part in message.iter_parts():
        name = part.get_param("name", header="content-disposition")
        if isinstance(name, str) and name not in parts:
            payload = part.get_payload(decode=True)
            parts[name] = (part.get_filename(), payload if isinstance(payload, bytes) else b"")
    return parts


def _install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(ServiceError)
    async def service_error(request: Request, exc: ServiceError) -> JSONResponse:
        headers = {"WWW-Authenticate": "Bearer"} if exc.status == 401 else None
        response = error(exc.status, str(exc))
        if headers:
            response.headers.update(headers)
        return response

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        return error(422, _validation_line(exc))

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        return error(exc.status_code, str(exc.detail))


def _validation_line(exc: RequestValidationError) -> str:
    """Pydantic's first complaint as one line: ``time_limit: Input should be greater than 0``."""
    problems = exc.errors()
    if not problems:
        return "invalid request"
    first = problems[0]
    where = ".".join(str(p) for p in first.get("loc", ()) if p != "body")
    message = first.get("msg", "invalid")
    more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
    return f"{where}: {message}{more}" if where else f"{message}{more}"


class BodyLimit:
    """ASGI middleware: a request body above ``limit`` bytes is 413 (before it is parsed).

    ``Content-Length`` is checked first; a body sent without it is counted as it arrives.
    """

    def __init__(self, app: Any, limit: int) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        too_large = error(413, f"the request body is larger than {_size(self.limit)}")
        headers = dict(scope.get("headers") or [])
        length = headers.get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.limit:
            await too_large(scope, receive, send)
            return
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":
                break
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.limit:
                await too_large(scope, receive, send)
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        delivered = False

        async def replay() -> dict[str, Any]:
            nonlocal delivered
            if not delivered:
                delivered = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)


def _size(limit: int) -> str:
    return f"{limit / 2**20:g} MB" if limit >= 1 << 20 else f"{limit} bytes"


def version() -> str:
    """The installed mdpp-opt version (``unknown`` when it is not installed)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as installed

    try:
        return installed("mdpp-opt")
    except PackageNotFoundError:
        return "unknown"

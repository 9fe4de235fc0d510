"""What a worker does with one job: read the instance, plan it, write the job's files.

Runs in a worker process (:mod:`mdpp_opt.service.pool`) or on a Dask worker, never in the
server's event loop. The plan comes from the public :func:`mdpp_opt.solve` (or
:func:`mdpp_opt.replan` for a replan job) with an incumbent and a stop request, as
``mdpp solve`` calls it, so a job's plan is the plan ``mdpp solve`` writes for the same
instance, solver, time limit and seed. Its files are written together and atomically
(:func:`mdpp_opt.writers.outputs.write_all`) under ``DATA/plans/<id>/``, ``result.json`` with
them, from which a restarted server learns about a plan written after it died.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import inspect
import json
import logging
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mdpp_opt.errors import MdppError, SearchInterrupted
from mdpp_opt.service.instances import build_instance, stored_instance

if TYPE_CHECKING:
    from mdpp_opt.instance import Instance
    from mdpp_opt.ordering.result import Incumbent
    from mdpp_opt.ordering.stop import StopRequest
    from mdpp_opt.plan import FleetPlan, Plan

Report = Callable[[dict[str, Any]], None]

PROGRESS_EVERY = 0.25
"""Seconds between two progress reports of a running job."""

RESULT = "result.json"
PLAN_FILES = ("plan.json", "plan.geojson", "route.yaml", "route.mcap", "plot.svg", "plot.png")

MCAP_WRITERS = (
    ("mdpp_opt.writers.ros2_bag", "plan_to_mcap"),
    ("mdpp_opt.writers.mcap", "plan_to_mcap"),
)
"""Where the ``route.mcap`` writer may be (issue 26): ``plan_to_mcap(plan, instance) -> bytes``.
Without one, jobs write no ``route.mcap`` and the service answers 404 for it."""


def mcap_writer() -> Callable[..., bytes] | None:
    """The first MCAP writer of :data:`MCAP_WRITERS` that is installed, else ``None``."""
    for module, name in MCAP_WRITERS:
        try:
            found = importlib.util.find_spec(module)
        except (ImportError, ValueError):
            continue
        if found is not None:
            writer = getattr(importlib.import_module(module), name, None)
            if writer is not None:
                return writer
    return None


def run_job(payload: dict[str, Any], request: StopRequest, report: Report) -> dict[str, Any]:
    """Plan one job and write its files; its result record.

    Parameters
    ----------
    payload
        ``id``, ``kind`` (``solve`` or ``replan``), ``folder`` (the job's files), ``maps``
        (``DATA/maps``), ``instance`` (the request's document), ``solver``, ``time_limit``,
        ``seed``, ``robots``, ``objective``; a replan also ``parent_folder`` and ``events``.
    request
        Set to stop the search: the best plan so far is kept (status ``cancelled``).
    report
        Called with progress dicts (``stage``, ``message``, ``best_length``, ``bound``,
        ``elapsed``) while the job runs, from another thread.

    Returns
    -------
    dict
        ``status`` (``done``, ``cancelled`` or ``failed``) and the fields of
        :data:`mdpp_opt.service.store.RESULT_FIELDS`.
    """
    from mdpp_opt.ordering.result import Incumbent

    began = time.monotonic()
    incumbent = Incumbent()
    folder = Path(payload["folder"])
    with _progress(incumbent, report, began) as stage:
        try:
            stage("reading", "reading the instance")
            if payload["kind"] == "replan":
                instance, plan = _replan(payload, incumbent, request)
                _write_instance(folder, instance, payload)
            else:
                instance = build_instance(
                    payload["instance"],
                    Path(payload["maps"]),
                    payload.get("robots"),
                    payload.get("objective"),
                )
                plan = _solve(instance, payload, incumbent, request)
            stage("writing", "writing the plan files")
            result = summary(plan)
            result["status"] = "cancelled" if request.is_set else "done"
            write_plan_files(folder, plan, instance, result)
            return result
        except SearchInterrupted as exc:
            return {"status": "cancelled", "error": _one_line(exc), "has_plan": False}
        except MdppError as exc:
            return {"status": "failed", "error": _one_line(exc), "has_plan": False}


def summary(plan: Plan | FleetPlan) -> dict[str, Any]:
    """The job record's fields of ``plan``."""
    return {
        "plan_status": plan.status,
        "plan_solver": plan.solver,
        "length": plan.length,
        "makespan": getattr(plan, "makespan", None),
        "lower_bound": plan.lower_bound,
        "gap": plan.gap,
        "error": None,
        "has_plan": True,
    }


def write_plan_files(
    folder: Path, plan: Plan | FleetPlan, instance: Instance, result: dict[str, Any]
) -> None:
    """Render every plan file in memory, then write them all at once (or none)."""
    from mdpp_opt.writers.outputs import write_all
    from mdpp_opt.writers.plan_geojson import plan_to_geojson
    from mdpp_opt.writers.plan_json import plan_to_json

    outputs: list[tuple[Path, str | bytes]] = [
        (folder / "plan.json", plan_to_json(plan)),
        (folder / "plan.geojson", plan_to_geojson(plan, instance, base=folder)),
    ]
    if instance.fleet:
        from mdpp_opt.writers.nav2 import fleet_plan_to_nav2

        files = fleet_plan_to_nav2(plan, instance)  # type: ignore[arg-type]
        for index, (_, text) in enumerate(files):
            outputs.append((folder / f"route.{index}.yaml", text))
    else:
        from mdpp_opt.writers.nav2 import plan_to_nav2

        outputs.append((folder / "route.yaml", plan_to_nav2(plan, instance)))  # type: ignore[arg-type]
    writer = mcap_writer()
    if writer is not None:
        outputs.append((folder / "route.mcap", writer(plan, instance)))
    outputs.append((folder / RESULT, json.dumps(result)))  # last: it says the rest is there
    write_all(outputs)


def _solve(
    instance: Instance, payload: dict[str, Any], incumbent: Incumbent, request: StopRequest
) -> Plan | FleetPlan:
    from mdpp_opt import solve
    from mdpp_opt.ordering.stop import Stop

    return solve(
        instance,
        solver=payload["solver"],
        time_limit=payload.get("time_limit"),
        seed=payload["seed"],
        incumbent=incumbent,
        stop=Stop(requests=(request,)),
    )


def _replan(
    payload: dict[str, Any], incumbent: Incumbent, request: StopRequest
) -> tuple[Instance, Plan | FleetPlan]:
    """``mdpp_opt.replan`` on the parent job's instance and plan (imported here: it is issue
    24's, and the service must run without it)."""
    import mdpp_opt
    from mdpp_opt.ordering.stop import Stop
    from mdpp_opt.readers.plan_json import load_plan

    try:
        replan = mdpp_opt.replan  # type: ignore[attr-defined]
    except AttributeError:
        raise MdppError("re-planning is not available in this installation") from None
    instance = build_instance(
        payload["instance"], Path(payload["maps"]), payload.get("robots"), payload.get("objective")
    )
    plan = load_plan(Path(payload["parent_folder"]) / "plan.json", instance)
    offered = {
        "solver": payload["solver"],
        "time_limit": payload.get("time_limit"),
        "seed": payload["seed"],
        "incumbent": incumbent,
        "stop": Stop(requests=(request,)),
    }
    accepted = inspect.signature(replan).parameters
    kwargs = {k: v for k, v in offered.items() if k in accepted}
    new_instance, new_plan = replan(instance, plan, payload["events"], **kwargs)
    return new_instance, new_plan


def _write_instance(folder: Path, instance: Instance, payload: dict[str, Any]) -> None:
    from mdpp_opt.service.instances import map_reference
    from mdpp_opt.writers.atomic import write_atomic

    data = stored_instance(instance, map_reference(payload["instance"]))
    write_atomic(folder / "instance.json", json.dumps(data))


@contextlib.contextmanager
def _progress(
    incumbent: Incumbent, report: Report, began: float
) -> Iterator[Callable[[str, str], None]]:
    """Report the job's stage and its incumbent every :data:`PROGRESS_EVERY` seconds.

    The stage comes from the library's stage log records (:func:`mdpp_opt.progress.stage`):
    a handler on the package logger catches them for the length of the job.
    """
    state = {"stage": "reading", "message": "reading the instance"}
    lock = threading.Lock()
    done = threading.Event()

    def set_stage(name: str, message: str) -> None:
        with lock:
            state["stage"], state["message"] = name, message
        send()

    def send() -> None:
        best = incumbent.best
        with lock:
            snapshot: dict[str, Any] = dict(state)
        snapshot["best_length"] = best.value if best is not None else None
        snapshot["bound"] = best.lower_bound if best is not None else None
        snapshot["elapsed"] = time.monotonic() - began
        with contextlib.suppress(Exception):  # a closed channel must not break the job
            report(snapshot)

    class StageCatcher(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if getattr(record, "mdpp_stage", False):
                message = record.getMessage().rstrip(".")
                set_stage(_stage_name(message), message)

    def loop() -> None:
        while not done.wait(PROGRESS_EVERY):
            send()

    logger = logging.getLogger("mdpp_opt")
    handler = StageCatcher(logging.INFO)
    previous = logger.level
    logger.addHandler(handler)
    if logger.getEffectiveLevel() > logging.INFO:
        logger.setLevel(logging.INFO)
    ticker = threading.Thread(target=loop, name="mdpp-progress", daemon=True)
    ticker.start()
    try:
        yield set_stage
    finally:
        done.set()
        ticker.join()
        logger.removeHandler(handler)
        logger.setLevel(previous)


def _stage_name(message: str) -> str:
    """A stage's short name from its log message (``building visibility graph...``)."""
    lowered = message.lower()
    if lowered.startswith("ordering"):
        return "ordering"
    if "visibility" in lowered or "distances" in lowered or "free space" in lowered:
        return "geometry"
    if "preparing" in lowered:
        return "preparing"
    return lowered.split(" ", 1)[0] or "running"


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__

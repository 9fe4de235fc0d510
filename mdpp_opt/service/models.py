"""The pydantic models of every request and response of the planning service.

They make the OpenAPI schema at ``/openapi.json`` (shown at ``/docs``) that clients can be
generated from. Field checks here give 422 with a one-line ``error``; what only the CLI's
readers can judge (the instance itself) is checked by them, with their message.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from mdpp_opt.ordering.registry import SOLVER_NAMES

SolverName = Literal[SOLVER_NAMES]  # type: ignore[valid-type]
Status = Literal["queued", "running", "done", "failed", "cancelled", "interrupted"]
Point = list[float]
TaskRef = str | int


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ErrorBody(BaseModel):
    """Every error answer: one line, naming what is wrong."""

    error: str = Field(examples=["task 7 at (3.0, 4.0) lies inside obstacle 2"])


class Health(BaseModel):
    """``GET /v1/health``."""

    status: Literal["ok"] = "ok"
    version: str


class MapInfo(BaseModel):
    """An uploaded map: refer to it in an instance as ``"map": reference``."""

    id: str
    reference: str = Field(description='"map:<id>", the value of an instance\'s "map"')
    name: str = Field(description="the YAML's file name, as messages name the map")
    resolution: float
    origin: list[float] = Field(description="[x, y, yaw] of the lower-left cell's corner")
    width: int = Field(description="cells")
    height: int = Field(description="cells")
    known: list[float] | None = Field(
        None, description="[x0, y0, x1, y1] around the cells that are not unknown"
    )


class PlanRequest(_Strict):
    """``POST /v1/plans``: what ``mdpp solve`` is given, with the instance inline."""

    instance: dict[str, Any] = Field(
        description="instance JSON (or a GeoJSON FeatureCollection) as mdpp solve reads it; "
        'a map is "map:<id>" of an uploaded map'
    )
    solver: SolverName = "auto"  # type: ignore[valid-type]
    time_limit: float | None = Field(
        10.0, gt=0, description="seconds for the ordering search (at most the server's maximum)"
    )
    seed: int = Field(0, ge=0, lt=2**31)
    objective: Literal["makespan", "total"] | None = None
    robots: int | None = Field(None, ge=1, le=1000, description="as mdpp solve --robots N")


class RobotEvents(_Strict):
    """One robot's events in a fleet replan."""

    position: Point | None = None
    done: list[TaskRef] = []
    keep: int | None = Field(None, ge=0)


class ReplanRequest(_Strict):
    """``POST /v1/plans/{id}/replan``: the EVENTS of ``mdpp replan`` (DESIGN.md,
    "Re-planning"), and optionally another solver, time limit or seed than the job's."""

    position: Point | None = None
    done: list[TaskRef] | None = None
    add: list[Any] | None = None
    remove: list[TaskRef] | None = None
    keep: int | None = Field(None, ge=0)
    robots: dict[str, RobotEvents] | None = None
    solver: SolverName | None = None  # type: ignore[valid-type]
    time_limit: float | None = Field(None, gt=0)
    seed: int | None = Field(None, ge=0, lt=2**31)

    def events(self) -> dict[str, Any]:
        """The EVENTS document for :func:`mdpp_opt.replan` (the fields given)."""
        data = self.model_dump(exclude_none=True, exclude={"solver", "time_limit", "seed"})
        if self.robots is not None:
            data["robots"] = {
                key: value.model_dump(exclude_none=True) for key, value in self.robots.items()
            }
        return data


class JobCreated(BaseModel):
    """202: the job is recorded and queued."""

    id: str
    status: Status


class Progress(BaseModel):
    """A job's progress: its stage, the best route so far and its bound."""

    stage: str = Field(examples=["queued", "geometry", "ordering", "done"])
    message: str | None = None
    best_length: float | None = Field(None, description="best objective value found so far")
    bound: float | None = None
    elapsed: float | None = Field(None, description="seconds since the job started")


class JobStatus(BaseModel):
    """``GET /v1/plans/{id}``."""

    id: str
    kind: Literal["solve", "replan"]
    parent: str | None = Field(None, description="the job a replan started from")
    status: Status
    solver: str = Field(description="the solver asked for (the plan's own: plan_solver)")
    plan_solver: str | None = None
    plan_status: str | None = Field(None, description="optimal or feasible")
    length: float | None = None
    makespan: float | None = None
    lower_bound: float | None = None
    gap: float | None = None
    error: str | None = None
    time_limit: float | None = None
    seed: int
    created: float
    started: float | None = None
    finished: float | None = None
    progress: Progress
    files: dict[str, str] = Field(description="the job's files: name -> URL")


class JobList(BaseModel):
    """``GET /v1/plans``: newest first."""

    jobs: list[JobStatus]

"""The load run shared by ``tests/test_service_load.py`` and ``benchmarks/service.py``.

``clients`` threads, each with its own HTTP connection, submit ``jobs`` jobs between them over
``distinct`` small instances (held-karp: exact, so every job of an instance must give the very
plan ``mdpp solve`` gives it) and poll each until it ends, timing every submit and status call.
"""

from __future__ import annotations

import json
import statistics
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

SOLVER = "held-karp"


@dataclass
class LoadResult:
    """What a load run saw."""

    jobs: dict[str, tuple[int, dict[str, Any]]] = field(default_factory=dict)
    """job id -> (instance number, its plan JSON)."""
    submit: list[float] = field(default_factory=list)
    """Seconds per ``POST /v1/plans``."""
    status: list[float] = field(default_factory=list)
    """Seconds per ``GET /v1/plans/{id}``."""
    errors: list[str] = field(default_factory=list)
    seconds: float = 0.0


def instances(folder: Path, distinct: int, tasks: int = 8) -> list[Path]:
    """``distinct`` small random instances written to ``folder`` (fixed seeds)."""
    from mdpp_opt.generate import generate_instance
    from mdpp_opt.writers.instance_json import instance_to_json

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in range(distinct):
        instance = generate_instance(6, tasks, seed=100 + k, name=f"load-{k}")
        path = folder / f"load-{k}.json"
        path.write_text(instance_to_json(instance, base=folder))
        paths.append(path)
    return paths


def run_load(url: str, files: list[Path], jobs: int, clients: int) -> LoadResult:
    """Submit ``jobs`` jobs from ``clients`` concurrent clients; wait for every one."""
    documents = [json.loads(path.read_text()) for path in files]
    result = LoadResult()
    lock = threading.Lock()
    counter = iter(range(jobs))

    def client_loop() -> None:
        with httpx.Client(base_url=url, timeout=60) as client:
            while True:
                with lock:
                    n = next(counter, None)
                if n is None:
                    return
                k = n % len(documents)
                body = {"instance": documents[k], "solver": SOLVER, "seed": 0, "time_limit": 30}
                began = time.perf_counter()
                answer = client.post("/v1/plans", json=body)
                took = time.perf_counter() - began
                with lock:
                    result.submit.append(took)
                if answer.status_code != 202:
                    with lock:
                        result.errors.append(f"submit {answer.status_code}: {answer.text}")
                    continue
                job_id = answer.json()["id"]
                while True:
                    began = time.perf_counter()
                    job = client.get(f"/v1/plans/{job_id}").json()
                    took = time.perf_counter() - began
                    with lock:
                        result.status.append(took)
                    if job["status"] not in ("queued", "running"):
                        break
                    time.sleep(0.05)
                if job["status"] != "done":
                    with lock:
                        result.errors.append(f"job {job_id}: {job['status']} {job['error']}")
                    continue
                plan = client.get(f"/v1/plans/{job_id}/plan.json").json()
                with lock:
                    result.jobs[job_id] = (k, plan)

    began = time.perf_counter()
    threads = [threading.Thread(target=client_loop) for _ in range(clients)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    result.seconds = time.perf_counter() - began
    return result


def percentile(values: list[float], q: float) -> float:
    """The ``q``-th percentile (0-100) of ``values``, by linear interpolation."""
    if len(values) == 1:
        return values[0]
    return statistics.quantiles(values, n=100, method="inclusive")[int(q) - 1]

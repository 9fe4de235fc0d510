"""Latency of the planning service: p50 / p99 of submit and status calls under load.

Starts ``mdpp serve`` (``--workers 2``) on a free loopback port, then ``--clients`` threads
submit ``--jobs`` small held-karp jobs between them and poll each until it ends
(``tests/service_load.py``, the load test's own code: every plan is also checked against
``mdpp solve``). Reported: jobs per second, and the p50 / p99 latency of ``POST /v1/plans``
(which checks the instance with the CLI's readers before answering) and of
``GET /v1/plans/{id}``, under that load and on an idle server::

    python benchmarks/service.py > benchmarks/results/service.txt

Absolute milliseconds on the shared two-core machines are noise; compare runs made together.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.service_load import SOLVER, instances, percentile, run_load  # noqa: E402
from tests.service_support import cli_plan, running  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=200)
    parser.add_argument("--clients", type=int, default=20)
    parser.add_argument("--distinct", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--idle-calls", type=int, default=300)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="mdpp-service-bench-") as tmp:
        folder = Path(tmp)
        files = instances(folder / "instances", args.distinct)
        expected = [cli_plan(path, "--solver", SOLVER, "--seed", "0") for path in files]
        with running(folder / "data", "--workers", str(args.workers)) as server:
            result = run_load(server.url, files, args.jobs, args.clients)
            with server.client() as client:
                job_id = next(iter(result.jobs))
                idle = []
                for _ in range(args.idle_calls):
                    began = time.perf_counter()
                    client.get(f"/v1/plans/{job_id}").raise_for_status()
                    idle.append(time.perf_counter() - began)
    equal = sum(
        (plan["order"], plan["length"]) == (expected[k]["order"], expected[k]["length"])
        for k, plan in result.jobs.values()
    )
    print(
        f"mdpp serve --workers {args.workers}: {args.jobs} {SOLVER} jobs ({args.distinct}"
        f" instances of 8 tasks, 6 obstacles) from {args.clients} concurrent clients"
    )
    print(
        f"done {len(result.jobs)} / {args.jobs}, equal to mdpp solve {equal}, errors"
        f" {len(result.errors)}; {result.seconds:.1f} s, {len(result.jobs) / result.seconds:.1f}"
        " jobs/s"
    )
    print()
    print("| call | calls | p50 ms | p99 ms | max ms |")
    print("|---|---:|---:|---:|---:|")
    for name, values in (
        ("POST /v1/plans (under load)", result.submit),
        ("GET /v1/plans/{id} (under load)", result.status),
        ("GET /v1/plans/{id} (idle server)", idle),
    ):
        ms = [1000 * v for v in values]
        print(
            f"| {name} | {len(ms)} | {percentile(ms, 50):.1f} | {percentile(ms, 99):.1f} |"
            f" {max(ms):.1f} |"
        )
    return 0 if len(result.jobs) == args.jobs == equal and not result.errors else 1


if __name__ == "__main__":
    sys.exit(main())

"""A real ``mdpp serve`` for the service tests: started on a free loopback port, stopped after.

:class:`Server` runs ``python -m mdpp_opt serve`` as a child in its own session (process
group), waits for ``/v1/health``, and on :meth:`Server.stop` ends it with SIGTERM, then kills
whatever of its group is left (worker processes orphaned by a ``kill -9`` included): every
test stops the processes it starts.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "instances" / "paper.json"
ROOMS = ROOT / "tests" / "data" / "maps" / "rooms.yaml"
ROOMS_IMAGE = ROOT / "tests" / "data" / "maps" / "rooms.pgm"
FINAL = ("done", "failed", "cancelled", "interrupted")


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    """One ``mdpp serve`` process.

    Parameters
    ----------
    data
        Its ``--data`` folder.
    args
        More arguments (``--workers 1``, ``--token T``, ...).
    """

    def __init__(self, data: Path, *args: str, env: dict[str, str] | None = None) -> None:
        self.data = data
        self.args = list(args)
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = env
        self.process: subprocess.Popen[bytes] | None = None
        self.log = data.parent / f"{data.name}-server-{self.port}.log"

    def start(self, timeout: float = 90.0) -> Server:
        environment = {**os.environ, **(self.env or {})}
        environment["PYTHONPATH"] = os.pathsep.join(
            [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
        )
        with self.log.open("ab") as log:
            self.process = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "mdpp_opt",
                    "serve",
                    "--data",
                    str(self.data),
                    "--port",
                    str(self.port),
                    "--quiet",
                    *self.args,
                ],
                stdout=log,
                stderr=subprocess.STDOUT,
                env=environment,
                start_new_session=True,
            )
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"mdpp serve exited: {self.log.read_text()[-2000:]}")
            with contextlib.suppress(httpx.HTTPError):
                if httpx.get(f"{self.url}/v1/health", timeout=2).status_code == 200:
                    return self
            time.sleep(0.2)
        self.stop()
        raise RuntimeError(f"mdpp serve did not answer in {timeout} s")

    def kill_server_only(self) -> None:
        """``kill -9`` of the server process alone (its workers are left to notice)."""
        assert self.process is not None
        self.process.kill()
        self.process.wait(10)

    def stop(self) -> None:
        """SIGTERM, then SIGKILL for the server's whole process group."""
        if self.process is None:
            return
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(20)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(10)
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.process.pid, signal.SIGKILL)

    def client(self, token: str | None = None) -> httpx.Client:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=30)


@contextlib.contextmanager
def running(data: Path, *args: str, env: dict[str, str] | None = None) -> Iterator[Server]:
    """A started :class:`Server`, stopped when the block ends."""
    server = Server(data, *args, env=env)
    try:
        yield server.start()
    finally:
        server.stop()


def wait_for(
    client: httpx.Client, job_id: str, statuses: tuple[str, ...] = FINAL, timeout: float = 120
) -> dict[str, Any]:
    """Poll a job until its status is one of ``statuses``; its last status."""
    deadline = time.monotonic() + timeout
    while True:
        job = client.get(f"/v1/plans/{job_id}").json()
        if job["status"] in statuses:
            return job
        if time.monotonic() > deadline:
            raise AssertionError(f"job {job_id} still {job['status']} after {timeout} s")
        time.sleep(0.1)


def cli_plan(instance_file: Path, *args: str) -> dict[str, Any]:
    """The plan JSON ``mdpp solve INSTANCE --json ARGS`` prints (a separate process)."""
    done = subprocess.run(
        [sys.executable, "-m", "mdpp_opt", "solve", str(instance_file), "--json", *args],
        capture_output=True,
        text=True,
        check=False,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def cli_error(instance_file: Path, *args: str) -> str:
    """The one line (without ``error: ``) that ``mdpp solve`` refuses the instance with."""
    done = subprocess.run(
        [sys.executable, "-m", "mdpp_opt", "solve", str(instance_file), *args],
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=300,
    )
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    return lines[0][len("error: ") :]


def long_instance(tasks: int = 400, seed: int = 7) -> dict[str, Any]:
    """An instance whose routing search uses all of a time limit of several seconds."""
    import random

    rng = random.Random(seed)
    points = [[round(rng.uniform(1, 199), 3), round(rng.uniform(1, 199), 3)] for _ in range(tasks)]
    return {
        "name": f"long-{tasks}",
        "boundary": [[0, 0], [200, 0], [200, 200], [0, 200]],
        "obstacles": [[[60, 60], [140, 60], [140, 62], [60, 62]]],
        "start": [0.5, 0.5],
        "tasks": [p for p in points if not (59 <= p[0] <= 141 and 59 <= p[1] <= 63)],
    }

"""Dask preload for the batch's own local workers: run once in every worker process at start
(restarts included), before it takes a task.

- Ctrl-C on a terminal reaches the whole process group, the worker processes too. The batch
  (client) handles it: it keeps the finished plans, writes the summary and shuts its workers
  down. A worker that died of the same Ctrl-C first would only add noise (and "worker died"
  rows), so workers ignore SIGINT.
- The job's modules are imported now (:func:`~mdpp_opt.batch.job.warm_up`), while the cluster
  starts, rather than when the first instance arrives.
"""

from __future__ import annotations

import signal
import threading


def dask_setup(worker: object) -> None:
    """Dask's preload hook (``distributed`` calls it with the worker, before it joins the
    scheduler: a worker is listed only once it is ready)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    from mdpp_opt.batch.job import warm_up

    warm_up()

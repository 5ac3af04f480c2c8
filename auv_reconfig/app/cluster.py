"""The Dask engine of the offline commands: a local cluster on 127.0.0.1, or an existing one.

``auv-reconfig study`` (a design study's points) and ``auv-reconfig plan`` (a
mission plan's searches) submit independent, deterministic jobs here. Without
``--scheduler`` the cluster is a ``LocalCluster`` bound to 127.0.0.1: one
single-threaded worker process per core under nannies that restart a worker
that dies, no dashboard, so nothing listens on any other interface. Every
worker loads the compiled kernels once, when it starts (``WarmKernels``), and
runs numba on one thread; a job's result depends on its own inputs alone, so
which worker ran it, and how many there were, changes nothing.
"""

import asyncio
import contextlib
import dataclasses
import logging
import os
import threading
import time

from distributed.diagnostics.plugin import WorkerPlugin

from auv_reconfig.app.common import UsageError

_WARM = {"count": 0, "seconds": 0.0}
_WARM_LOCK = threading.Lock()


# -- on the workers ------------------------------------------------------------------------


def warm_kernels(vehicle, task):
    """Compile (or load from numba's cache) the rollout kernels, once per process.

    Returns the seconds it took (0.0 when this process had done it already).
    """
    import numba

    from auv_reconfig.core.rollout import Rollout

    with _WARM_LOCK:
        if _WARM["count"]:
            return 0.0
        t0 = time.perf_counter()
        numba.set_num_threads(1)
        Rollout(vehicle, dataclasses.replace(task, duration=1.0)).run(
            [vehicle.baseline_configuration])
        _WARM["count"] += 1
        _WARM["seconds"] = time.perf_counter() - t0
        return _WARM["seconds"]


def kernels_loaded():
    """How often this process loaded the kernels (0 or 1)."""
    return _WARM["count"]


def worker_state():
    """The pid of this process and how often it loaded the kernels (for tests, the bench)."""
    return {"pid": os.getpid(), **_WARM}


class WarmKernels(WorkerPlugin):
    """Load the compiled kernels when a worker starts, before it runs a point."""

    idempotent = True
    name = "auv-reconfig-warm-kernels"

    def __init__(self, vehicle, task):
        self.vehicle = vehicle
        self.task = task

    async def setup(self, worker):
        """Warm the kernels in a thread, so the worker keeps answering its scheduler."""
        await asyncio.get_running_loop().run_in_executor(None, warm_kernels, self.vehicle,
                                                         self.task)


# -- the cluster ---------------------------------------------------------------------------


def cores():
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


@contextlib.contextmanager
def dask_client(scheduler=None, workers=None):
    """A Dask Client: of a new LocalCluster on 127.0.0.1, or of the cluster at ``scheduler``.

    The local cluster has ``workers`` single-threaded worker processes (default:
    one per core) under nannies that restart a worker that dies, and no
    dashboard; every socket it opens listens on 127.0.0.1 only.
    """
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="30s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise UsageError(f"--scheduler: cannot reach {scheduler} ({exc})") from None
        with client:
            yield client
        return
    with LocalCluster(n_workers=workers or cores(), threads_per_worker=1, processes=True,
                      host="127.0.0.1", scheduler_port=0, dashboard_address=None,
                      worker_dashboard_address=None, env={"NUMBA_NUM_THREADS": "1"},
                      # No dashboard; the scheduler's own HTTP routes (health, metrics)
                      # on a free loopback port, not on 8787 where another may be.
                      scheduler_kwargs={"dashboard": False,
                                        "dashboard_address": "127.0.0.1:0"},
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        try:
            yield client
        except BaseException:
            # Ctrl-C or an error: a point may compute for minutes, and closing the cluster
            # would wait for it. Its result is lost anyway (never half written).
            kill_workers(cluster)
            raise


def kill_workers(cluster):
    """SIGKILL the local cluster's worker processes, their nannies told not to restart them."""
    import psutil  # a dependency of distributed

    procs = []
    for nanny in list(cluster.workers.values()):
        with contextlib.suppress(AttributeError):
            nanny.close_gracefully()  # (only sets a status: safe from this thread)
        with contextlib.suppress(AttributeError, psutil.Error, TypeError):
            worker = psutil.Process(nanny.pid)
            procs += [worker, *worker.children(recursive=True)]
    for proc in procs:
        with contextlib.suppress(psutil.Error):
            proc.kill()
    psutil.wait_procs(procs, timeout=10)

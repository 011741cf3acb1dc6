"""The Dask cluster that sweeps and calibrations run on (docs/sweeps.md).

Four ways, chosen on the command line: an existing scheduler (``--scheduler ADDRESS``: a
``dask scheduler`` started by hand, or a dask-jobqueue cluster on SLURM/PBS); one local worker per
GPU (``--gpus N``); no cluster (``--serial``: the tasks one after another in this process, for a
machine without Dask, such as a bare GPU node); or, by default, a LocalCluster of single-threaded
worker processes, one per core. Every worker runs one task at a time: a valve build is
single-threaded SuperLU and a run owns its device, so more threads per worker would only make tasks
wait for each other's cores.
"""

from __future__ import annotations

import contextlib
import logging
import os

from zfwarp.config.errors import ConfigError

# Numerical libraries would each start a thread per core in every worker and oversubscribe the machine.
SINGLE_THREADED = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}


def _distributed():
    """Dask's distributed scheduler, an optional dependency: a one-line error where it is missing."""
    try:
        import distributed
    except ImportError:
        raise ConfigError("this needs Dask: pip install 'zfwarp[dask]', or pass --serial") from None
    return distributed


def local_cluster(workers: int | None = None):
    """A LocalCluster of ``workers`` processes (default: one per core), one thread each."""
    return _distributed().LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                        dashboard_address=None, silence_logs=logging.ERROR, env=SINGLE_THREADED)


def gpu_cluster(gpus: int):
    """One worker per GPU: worker i sees only GPU i (CUDA_VISIBLE_DEVICES) and offers the resource GPU = 1."""
    dask = _distributed()
    Nanny, Scheduler, SpecCluster = dask.Nanny, dask.Scheduler, dask.SpecCluster
    workers = {f"gpu{i}": {"cls": Nanny, "options": {
        "nthreads": 1, "resources": {"GPU": 1}, "silence_logs": logging.ERROR,
        "env": {**SINGLE_THREADED, "CUDA_VISIBLE_DEVICES": str(i)}}} for i in range(gpus)}
    scheduler = {"cls": Scheduler, "options": {"dashboard_address": None}}
    return SpecCluster(workers=workers, scheduler=scheduler, silence_logs=logging.ERROR)


class SerialFuture:
    """A task of ``SerialClient``: run when its result is first asked for, in this process."""

    def __init__(self, fn, args, kwargs):
        self._call = (fn, args, kwargs)
        self._outcome = None

    def result(self):
        if self._outcome is None:
            fn, args, kwargs = self._call
            try:
                self._outcome = (True, fn(*args, **kwargs))
            except Exception as err:  # noqa: BLE001 - kept and raised to the caller, as a Dask future does
                self._outcome = (False, err)
        ok, value = self._outcome
        if not ok:
            raise value
        return value


class SerialClient:
    """What the commands use of a Dask Client, without Dask: ``submit`` defers the call, the tasks run
    one after another as ``as_completed`` hands them out (in the order submitted)."""

    SCHEDULING = ("key", "pure", "resources", "retries", "workers", "priority")

    def submit(self, fn, *args, **kwargs) -> SerialFuture:
        return SerialFuture(fn, args, {k: v for k, v in kwargs.items() if k not in self.SCHEDULING})

    def scheduler_info(self) -> dict:
        return {"workers": {"this process": {"resources": {}}}}


def as_completed(futures):
    """Dask's ``as_completed`` for its futures; the submitted order for ``SerialClient``'s."""
    futures = list(futures)
    if all(isinstance(f, SerialFuture) for f in futures):
        return iter(futures)
    dask_as_completed = _distributed().as_completed
    return dask_as_completed(futures)


def add_arguments(parser) -> None:
    group = parser.add_argument_group("where the tasks run (default: a LocalCluster, one worker per core)")
    group.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://host:8786")
    group.add_argument("--workers", type=int, help="LocalCluster worker processes (default: one per core)")
    group.add_argument("--gpus", type=int, help="a local cluster of one worker per GPU (resource GPU = 1 each)")
    group.add_argument("--serial", action="store_true",
                       help="no Dask: the tasks one after another in this process (where Dask is not installed)")


@contextlib.contextmanager
def client_for(args):
    """The Client that ``add_arguments``'s options ask for, closed (with its cluster) on leaving.

    Yields (client, a few words saying what it is).
    """
    for name in ("workers", "gpus"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise ConfigError(f"--{name} {value}: expected a positive number")
    chosen = [f"--{name}" for name in ("scheduler", "workers", "gpus", "serial") if getattr(args, name)]
    if len(chosen) > 1:
        raise ConfigError(f"{' and '.join(chosen)}: expected at most one of --scheduler, --workers, --gpus, --serial")
    if args.serial:
        yield SerialClient(), "this process, one task after another"
        return
    Client = _distributed().Client
    if args.scheduler:
        try:
            client = Client(args.scheduler, timeout="10s")
        except (OSError, TimeoutError) as err:
            raise ConfigError(f"--scheduler {args.scheduler}: cannot connect ({err})") from None
        with client:
            yield client, f"scheduler {args.scheduler}"
        return
    cluster = gpu_cluster(args.gpus) if args.gpus else local_cluster(args.workers)
    with cluster, Client(cluster) as client:
        kind = f"{args.gpus} GPU workers" if args.gpus else f"LocalCluster of {len(cluster.workers)} worker processes"
        yield client, kind


def device_resources(device: str) -> dict:
    """What a task that runs on ``device`` asks of its worker: one GPU for CUDA (so that two runs never
    share one under ``--gpus N``), nothing for the CPU."""
    return {"GPU": 1} if device.startswith("cuda") else {}


def check_resources(client, resources: dict) -> None:
    """Tasks that ask for a resource no worker offers would wait forever: say so instead (in-process
    tasks take what the process has)."""
    if isinstance(client, SerialClient):
        return
    offered = [w.get("resources", {}) for w in client.scheduler_info()["workers"].values()]
    for name, amount in resources.items():
        if not any(r.get(name, 0) >= amount for r in offered):
            raise ConfigError(f"resources {name} = {amount}: no worker offers it (start workers with "
                              f"--resources {name}={amount}, or pass --gpus N for one local worker per GPU)")

"""One fan-out for every independent job (training runs, hover trials, the ablation, flights):
Ray tasks, on an embedded local Ray or on a running cluster.

With no address, `FanOut` starts an embedded Ray sized to this machine the first time it is
used and stops it when its `with` block ends. That Ray is loopback only: its node address is
127.0.0.1, so Ray binds every server there and no packet leaves the machine; no dashboard, no
usage statistics, no log lines. With `address` (`auto`, HOST:PORT, or the RAY_ADDRESS
variable) the same jobs run on a cluster someone started (`ray start`, `ray up`); its nodes
need vectorpilot installed, as the driver has it.

A job is a picklable function and its arguments. Results come back in job order and every job
carries its own seed, so a result does not depend on the number of workers or where they run.
An exception in a job is raised again in the caller as itself.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import socket
import sys
from typing import Any, Callable, Iterable, Sequence

from vectorpilot.config import ConfigError

ADDRESS_VARIABLE = "RAY_ADDRESS"


class FanOutError(ConfigError):
    """No Ray to run on: an unreachable address, or a malformed one."""


def machine_cpus() -> int:
    """The CPUs this process may run on (the embedded Ray's size)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


@dataclasses.dataclass
class FanOut:
    """Where jobs run. `workers`: the embedded Ray's CPUs (default: all of this machine's);
    on a cluster, at most this many jobs at once (default: as many as the cluster takes)."""

    address: str | None = None
    workers: int | None = None
    progress: bool = False       # a progress bar on stderr while jobs run
    _started_here: bool = dataclasses.field(default=False, init=False, repr=False)

    def __post_init__(self):
        if self.address is None:
            self.address = os.environ.get(ADDRESS_VARIABLE) or None
        if self.workers is not None and self.workers < 1:
            raise FanOutError(f"workers must be at least 1, got {self.workers}")

    @property
    def embedded(self) -> bool:
        return self.address is None

    def __enter__(self) -> "FanOut":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stop the embedded Ray (a cluster's connection is only dropped)."""
        if self._started_here:
            import ray

            ray.shutdown()
            self._started_here = False

    def connect(self) -> None:
        """Start the embedded Ray, or connect to the cluster, unless this process already has one."""
        if self._started_here:
            return
        if not self.embedded:
            _check_reachable(self.address)
        else:
            # Ray takes the node address from this before it is imported: 127.0.0.1, not the
            # address other machines would reach it on.
            os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
            # Ray starts its workers at nice 15, to keep a shared head node's daemons responsive.
            # Here the workers are the command's own compute: at 15, a training beside a hover
            # score starved its workers to 3% of a core (over 11 minutes for a score of 40 s).
            # At 0 they run at the command's own priority.
            os.environ.setdefault("RAY_worker_niceness", "0")
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        import logging

        import ray

        if ray.is_initialized():
            return
        quiet = dict(include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False)
        try:
            if self.embedded:
                # "local": a Ray of this command's own, even where `ray start` left one running.
                with _without_cluster_daemons():
                    ray.init(address="local", num_cpus=self.workers or machine_cpus(), _node_ip_address="127.0.0.1",
                             **quiet)
            else:
                ray.init(address=self.address, logging_level=logging.ERROR, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise FanOutError(f"cannot connect to the Ray cluster at {self.address}: {_first_line(exc)}") from None
        self._started_here = True

    def capacity(self) -> int:
        """How many jobs run at once: `workers`, or the CPUs Ray has (starting it if need be)."""
        if self.workers:
            return self.workers
        self.connect()
        import ray

        return max(1, int(ray.cluster_resources().get("CPU", 1)))

    def map(self, fn: Callable[..., Any], jobs: Iterable[Sequence[Any]], *, label: str = "jobs") -> list:
        """`fn(*job)` for every job, on Ray; the results in job order. A job's exception is raised
        at once. The jobs still running are not cancelled: Ray 2.61's driver aborts the whole
        process (a failed RAY_CHECK, "Tried to complete task that was not pending") when a task
        is cancelled while its reply is being filed. They stop when the FanOut closes: the
        embedded Ray shuts down, and a cluster ends the tasks of a driver that disconnects."""
        jobs = [tuple(job) for job in jobs]
        if not jobs:
            return []
        self.connect()
        import ray

        remote = _remote_call()
        limit = self.workers if (self.workers and not self.embedded) else len(jobs)
        pending, results, order, submitted = {}, [None] * len(jobs), iter(range(len(jobs))), 0
        bar = _progress_bar(len(jobs), label) if self.progress else None
        try:
            while submitted < len(jobs) or pending:
                while submitted < len(jobs) and len(pending) < limit:
                    index = next(order)
                    pending[remote.remote(fn, jobs[index])] = index
                    submitted += 1
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    results[pending.pop(ref)] = _result(ref)
                    if bar is not None:
                        bar.update(1)
        finally:
            if bar is not None:
                bar.close()
        return results


def add_arguments(parser) -> None:
    """`--address` and `--workers`, for every command that fans out."""
    parser.add_argument("--address", metavar="auto|HOST:PORT", help="run the jobs on this running Ray cluster "
                        f"(default: ${ADDRESS_VARIABLE}, else an embedded loopback-only Ray on this machine)")
    parser.add_argument("--workers", type=int, metavar="N", help="jobs at once (default: every CPU of this machine, "
                        "or of the cluster)")


def from_arguments(args, progress: bool = False) -> FanOut:
    return FanOut(address=args.address, workers=args.workers, progress=progress)


def run_jobs(fn: Callable[..., Any], jobs: Iterable[Sequence[Any]], fanout: FanOut | None, *, label: str = "jobs") -> list:
    """Jobs on `fanout`, or one after another in this process when there is none (a library
    caller that scores a handful of starts)."""
    if fanout is None:
        return [fn(*job) for job in jobs]
    return fanout.map(fn, jobs, label=label)


def _call(fn: Callable[..., Any], args: tuple) -> Any:
    return fn(*args)


_REMOTE = None


def _remote_call():
    """One Ray task that calls any picklable function (builtins and partials too), one CPU each;
    a job whose worker died runs again (Ray's default retries)."""
    global _REMOTE
    if _REMOTE is None:
        import ray

        _REMOTE = ray.remote(num_cpus=1)(_call)
    return _REMOTE


def _result(ref):
    import ray

    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, BaseException):
            raise cause from None
        raise


@contextlib.contextmanager
def _without_cluster_daemons():
    """Inside: a head node Ray starts has no autoscaler monitor, no log monitor and no dashboard
    API server. `ray start` has switches for the first two (--no-monitor, --include-log-monitor
    false), ray.init none; the API server it starts even with include_dashboard=False, and goes
    on without when that server fails to start, which is the state this leaves it in. A single
    fixed-size node has nothing to scale, with log_to_driver off no log lines to forward, and
    nobody asks its state or jobs API (the command's own node, on loopback). Ray's start is
    CPU-bound here, each of the three a Python process importing Ray: start and first tasks took
    a median of 4.88 s with all three, 3.55 s without the monitors and 2.93 s without the server
    too (tools/fanout_bench.py tasks, each step against the one before in the same hour). The
    monitor also made the stop a second longer: on SIGTERM it takes Ray's whole grace period.
    Where a later Ray lays its node out otherwise, it starts (and stops) as ray.init has it."""
    try:
        from ray._private import node as ray_node

        original, api_server = ray_node.Node.__init__, ray_node.Node.start_api_server
    except (ImportError, AttributeError):
        yield   # a Ray laid out otherwise: its node as ray.init starts it
        return

    def lean_head(node, ray_params, *args, head: bool = False, **kwargs):
        if head and hasattr(ray_params, "no_monitor") and hasattr(ray_params, "include_log_monitor"):
            ray_params.no_monitor, ray_params.include_log_monitor = True, False
        original(node, ray_params, *args, head=head, **kwargs)

    def no_api_server(node, *args, **kwargs):
        node._webui_url = None

    ray_node.Node.__init__ = lean_head
    ray_node.Node.start_api_server = no_api_server
    try:
        yield
    finally:
        ray_node.Node.__init__, ray_node.Node.start_api_server = original, api_server


def _check_reachable(address: str) -> None:
    """Fail at once, in one line, where Ray itself would retry for a minute."""
    if address == "auto":
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        raise FanOutError(f"a Ray address is auto or HOST:PORT, got {address!r}")
    try:
        with socket.create_connection((host, int(port)), timeout=3.0):
            pass
    except OSError as exc:
        raise FanOutError(f"no Ray cluster answers at {address} ({exc.strerror or exc})") from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _progress_bar(total: int, label: str):
    from tqdm import tqdm

    return tqdm(total=total, unit=label.rstrip("s") or "job", desc=label, file=sys.stderr, dynamic_ncols=True, leave=False)

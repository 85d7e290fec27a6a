"""The one fan-out (vectorpilot.fanout): results in job order, errors as themselves, one-line
errors for an address that cannot be used, and the same jobs on a real two-node cluster."""

import operator
import os
import subprocess
import sys
import time

import pytest

from vectorpilot.fanout import FanOut, FanOutError

# Jobs are functions the workers can import: this module is not on their path, the library's are.


def test_embedded_ray_returns_results_in_job_order_from_worker_processes():
    with FanOut(workers=2) as fanout:
        squares = fanout.map(pow, [(i, 2) for i in range(12)])
        pids = fanout.map(os.getpid, [()] * 4)
    assert squares == [i * i for i in range(12)]
    assert os.getpid() not in pids


def test_the_embedded_rays_workers_run_at_the_commands_priority_not_below_it():
    """Ray's default of nice 15 let any other process on the machine starve a command's jobs."""
    with FanOut(workers=2) as fanout:
        niceness = fanout.map(os.nice, [(0,)] * 4)
    assert niceness == [os.nice(0)] * 4


def test_the_embedded_ray_starts_no_cluster_daemons_and_leaves_none_of_its_processes_running():
    """A single fixed node starts no autoscaler monitor, no log monitor and no dashboard API
    server (each a second of CPU at every command's start), and nothing of it (its daemons, its
    workers) may outlive the command."""
    from ray._private import ray_constants, worker

    with FanOut(workers=2) as fanout:
        workers = set(fanout.map(os.getpid, [()] * 4))
        started = dict(worker._global_node.all_processes)
        daemons = {info.process.pid for infos in started.values() for info in infos}
    assert ray_constants.PROCESS_TYPE_RAYLET in started
    assert ray_constants.PROCESS_TYPE_MONITOR not in started
    assert ray_constants.PROCESS_TYPE_LOG_MONITOR not in started
    assert ray_constants.PROCESS_TYPE_DASHBOARD not in started
    assert daemons and workers
    deadline = time.monotonic() + 20.0
    while (alive := [pid for pid in daemons | workers if _running(pid)]) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not alive, f"still running after close: {alive}"


def _running(pid: int) -> bool:
    """A process that exists and is not a zombie waiting to be reaped."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_a_failing_job_raises_its_own_exception_in_the_caller():
    with FanOut(workers=1) as fanout, pytest.raises(KeyError, match="wheel"):
        fanout.map(operator.getitem, [({}, "wheel")])


FAILING_BESIDE_FINISHING = """
import operator
from vectorpilot.fanout import FanOut
with FanOut(workers=2) as fanout:
    for _ in range(100):
        try:
            fanout.map(operator.getitem, [({}, "wheel")] + [({"a": 1}, "a")] * 3)
        except KeyError:
            pass
    print(fanout.map(pow, [(3, 2)]))
"""


def test_a_job_failing_while_others_finish_raises_in_the_caller_and_the_process_goes_on():
    """Cancelling the jobs left when one fails raced their replies, and Ray's driver aborted the
    whole process (in a subprocess here, since that abort would take pytest with it)."""
    result = subprocess.run([sys.executable, "-c", FAILING_BESIDE_FINISHING], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0 and result.stdout.strip() == "[9]", result.stderr[-2000:]


def test_an_unreachable_or_malformed_address_is_a_one_line_error():
    with pytest.raises(FanOutError, match="no Ray cluster answers at 127.0.0.1:9"):
        FanOut(address="127.0.0.1:9").connect()
    with pytest.raises(FanOutError, match="auto or HOST:PORT"):
        FanOut(address="cluster-without-port").connect()


def test_commands_say_so_in_one_line_and_exit_2_for_an_unreachable_address(tmp_path):
    done = subprocess.run([sys.executable, "-m", "vectorpilot_cli", "hover", "--trials", "2", "--address", "127.0.0.1:9"],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == ["vectorpilot hover: no Ray cluster answers at 127.0.0.1:9 (Connection refused)"]


def test_jobs_run_on_both_nodes_of_a_loopback_cluster(ray_cluster):
    script = ("from vectorpilot.fanout import FanOut\n"
              "import ray, time\n"
              "def node(i):\n"
              "    time.sleep(0.5)\n"
              "    return ray.get_runtime_context().get_node_id()\n"
              f"print(len(set(FanOut(address='{ray_cluster.address}').map(node, [(i,) for i in range(6)]))))\n")
    done = ray_cluster.ns.run([sys.executable, "-c", script], env=ray_cluster.env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "2"


TINY_RECIPE = "\n".join(["total_steps: 1024", "num_envs: 8", "num_steps: 32", "minibatch_size: 64", "update_epochs: 2",
                         "checkpoint_every: 2", ""])


def _policies(root) -> dict:
    """Every array of every policy file under `root`, by run folder (the zip's timestamps differ)."""
    import numpy as np

    out = {}
    for path in sorted(root.glob("*/policy.npz")):
        with np.load(path) as data:
            out[path.parent.name] = {name: data[name].tobytes() for name in data.files}
    return out


def _experiment(args: list[str], out, cwd) -> list[dict]:
    import json

    done = subprocess.run([sys.executable, "-m", "vectorpilot_cli", "experiment", *args, "--out", str(out)],
                          capture_output=True, text=True, timeout=600, cwd=cwd)
    assert done.returncode == 0, done.stderr
    return [{k: r[k] for k in ("seed", "method", "steps")} for r in json.loads((out / "experiment.json").read_text())["runs"]]


def test_an_experiment_trains_the_same_policies_on_one_worker_two_workers_and_a_cluster(tmp_path, ray_cluster):
    recipe = tmp_path / "tiny.yaml"
    recipe.write_text(TINY_RECIPE)
    common = ["--seeds", "0", "1", "--config", str(recipe)]
    one = _experiment([*common, "--workers", "1"], tmp_path / "one", tmp_path)
    two = _experiment([*common, "--workers", "2"], tmp_path / "two", tmp_path)
    done = ray_cluster.vectorpilot(["experiment", *common, "--out", str(tmp_path / "cluster")], cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert one == two
    assert len(_policies(tmp_path / "one")) == 6   # 2 seeds x quadcopter, developmental, conventional
    assert _policies(tmp_path / "one") == _policies(tmp_path / "two") == _policies(tmp_path / "cluster")


def test_the_documented_cluster_file_is_a_valid_ray_up_configuration():
    from pathlib import Path

    import yaml
    from ray.autoscaler._private.util import prepare_config, validate_config

    config = yaml.safe_load((Path(__file__).parents[1] / "docs" / "ray-cluster.yaml").read_text())
    validate_config(prepare_config(config))
    assert config["provider"]["type"] == "local"

"""The one fan-out (vectorpilot.fanout): results in job order, errors as themselves, one-line
errors for an address that cannot be used, and the same jobs on a real two-node cluster."""

import operator
import os
import subprocess
import sys

import pytest

from vectorpilot.fanout import FanOut, FanOutError

# Jobs are functions the workers can import: this module is not on their path, the library's are.


def test_embedded_ray_returns_results_in_job_order_from_worker_processes():
    with FanOut(workers=2) as fanout:
        squares = fanout.map(pow, [(i, 2) for i in range(12)])
        pids = fanout.map(os.getpid, [()] * 4)
    assert squares == [i * i for i in range(12)]
    assert os.getpid() not in pids


def test_a_failing_job_raises_its_own_exception_in_the_caller():
    with FanOut(workers=1) as fanout, pytest.raises(KeyError, match="wheel"):
        fanout.map(operator.getitem, [({}, "wheel")])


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

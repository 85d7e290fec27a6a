"""A real two-node Ray cluster for the tests, on loopback only.

Ray takes a node's address from the interface that routes to the internet, so on an
ordinary machine a second node (`ray start --address`) would talk over the machine's
network. Here every node, and every command the test runs against them, lives in a network
namespace of its own that has nothing but loopback: the kernel keeps the cluster on
127.0.0.1. The namespace is also a PID namespace, so closing it ends every process started
in it, whatever state the test left them in.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

# Brings the namespace's loopback up (SIOCGIFFLAGS / SIOCSIFFLAGS), says so, and lives until its
# standard input closes: when the test process ends, however it ends, the holder (the PID
# namespace's first process) exits and the kernel ends everything else in the namespace.
_HOLDER = """
import fcntl, socket, struct, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
flags = struct.unpack("16sH", fcntl.ioctl(s, 0x8913, struct.pack("16sH22x", b"lo", 0))[:18])[1]
fcntl.ioctl(s, 0x8914, struct.pack("16sH22x", b"lo", flags | 1))
print("ready", flush=True)
sys.stdin.read()
"""

RAY = str(Path(sys.executable).with_name("ray"))
VECTORPILOT = str(Path(sys.executable).with_name("vectorpilot"))


def namespaces_available() -> bool:
    return shutil.which("unshare") is not None and shutil.which("nsenter") is not None


class LoopbackNamespace:
    """Commands run inside a loopback-only network namespace (and PID namespace)."""

    def __init__(self):
        self._unshare = subprocess.Popen(["unshare", "-n", "--pid", "--fork", "--kill-child", "--mount-proc",
                                          sys.executable, "-c", _HOLDER], stdin=subprocess.PIPE,
                                         stdout=subprocess.PIPE, text=True)
        line = self._unshare.stdout.readline().strip()
        if line != "ready":
            self.close()
            raise RuntimeError(f"could not make a loopback namespace (unshare said {line!r})")
        self.pid = _child_of(self._unshare.pid)

    def argv(self, argv: list[str]) -> list[str]:
        return ["nsenter", "-t", str(self.pid), "-n", "-p", "-m", "--", *argv]

    def run(self, argv: list[str], timeout: float = 300, **kwargs) -> subprocess.CompletedProcess:
        return subprocess.run(self.argv(argv), capture_output=True, text=True, timeout=timeout, **kwargs)

    def popen(self, argv: list[str], **kwargs) -> subprocess.Popen:
        return subprocess.Popen(self.argv(argv), **kwargs)

    def close(self) -> None:
        if self._unshare.poll() is None:
            self._unshare.send_signal(signal.SIGKILL)
            self._unshare.wait(timeout=30)


class LoopbackCluster:
    """`ray start --head` on a free port plus a second node joining it, one CPU each."""

    def __init__(self, namespace: LoopbackNamespace, temp_dir: Path, cpus_per_node: int = 1):
        self.ns = namespace
        self.port = _free_port()
        self.address = f"127.0.0.1:{self.port}"
        # Token authentication as a real cluster has it: every node and driver holds the token.
        env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "RAY_AUTH_MODE": "token",
               "RAY_AUTH_TOKEN": secrets.token_hex(16)}
        for name in ("RAY_ADDRESS", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"):  # the latter: set by an embedded Ray
            env.pop(name, None)
        self.env = env
        common = ["--num-cpus", str(cpus_per_node), "--node-ip-address", "127.0.0.1", "--disable-usage-stats"]
        self._start(["--head", "--port", str(self.port), "--include-dashboard", "false",
                     "--temp-dir", str(temp_dir), *common])
        self._start(["--address", self.address, *common])
        self._wait_for_nodes(2)

    def _start(self, args: list[str]) -> None:
        done = self.ns.run([RAY, "start", *args], env=self.env, timeout=120)
        if done.returncode != 0:
            raise RuntimeError(f"ray start {' '.join(args)} failed:\n{done.stdout}\n{done.stderr}")

    def _wait_for_nodes(self, count: int, timeout_s: float = 60) -> None:
        script = ("import ray, logging; ray.init(address='%s', logging_level=logging.ERROR, log_to_driver=False); "
                  "print(sum(n['Alive'] for n in ray.nodes()))" % self.address)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            done = self.ns.run([sys.executable, "-c", script], env=self.env, timeout=120)
            if done.returncode == 0 and done.stdout.strip().splitlines()[-1:] == [str(count)]:
                return
            time.sleep(1)
        raise RuntimeError(f"the cluster at {self.address} never had {count} nodes alive")

    def vectorpilot(self, args: list[str], timeout: float = 600, **kwargs) -> subprocess.CompletedProcess:
        """`vectorpilot ARGS --address` this cluster, run inside the namespace."""
        return self.ns.run([VECTORPILOT, *args, "--address", self.address], env=self.env, timeout=timeout, **kwargs)



def _child_of(pid: int) -> int:
    """The namespace's first process (the holder), as this namespace numbers it."""
    path = Path(f"/proc/{pid}/task/{pid}/children")
    for _ in range(100):
        children = path.read_text().split() if path.exists() else []
        if children:
            return int(children[0])
        time.sleep(0.05)
    raise RuntimeError("the namespace's holder process did not start")


def _free_port() -> int:
    # The namespace has its own port space: any port is free there; pick one the way the OS would.
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]

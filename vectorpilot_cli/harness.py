"""The process harness: a sitl and autopilot pair started on free loopback ports, and stopped.

`vectorpilot fly`, the benchmarks and the tests all start their flights through it. The
autopilot is always told its estimator: the truth unless a caller asks (the benchmarks' and
the tests' figures were measured on it); `fly` asks for the sensors, as a real vehicle flies.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import random
import socket
import subprocess
import sys
import threading
from pathlib import Path

AUTOPILOT_SUMMARY = "autopilot_summary.json"


LOWEST_PORT = 10_000
EPHEMERAL_RANGE = Path("/proc/sys/net/ipv4/ip_local_port_range")
_PORT_CHOICE = random.SystemRandom()  # not the `random` module's generator, which a caller may have seeded
# The ports this process handed out lately: each is free when handed out, not bound until its
# process starts, so drawing it again would give two processes one port (a simulator and its
# autopilot's ground link once did, and the simulator could not bind).
_HANDED_OUT: collections.deque[int] = collections.deque(maxlen=1024)
_HANDING_OUT = threading.Lock()


def first_ephemeral_port() -> int:
    """The lowest port the kernel hands to a socket bound to port 0 (LOWEST_PORT where unknown)."""
    try:
        return int(EPHEMERAL_RANGE.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return LOWEST_PORT


def free_port() -> int:
    """A UDP port free on loopback now, for a process about to start, and below the kernel's
    ephemeral range: a port there can be handed to any socket bound to port 0 before its
    process binds it (a flight's autopilot once got its simulator's port for its ground link).
    Where that range leaves no room below it, a port the kernel picks. Never one of the last
    1,024 this process handed out."""
    first_ephemeral = first_ephemeral_port()
    room_below = first_ephemeral > LOWEST_PORT + 100
    with _HANDING_OUT:
        for _ in range(100):
            port = _PORT_CHOICE.randrange(LOWEST_PORT, first_ephemeral) if room_below else 0
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                try:
                    s.bind(("127.0.0.1", port))
                except OSError:
                    continue
                port = s.getsockname()[1]
            if port not in _HANDED_OUT:
                _HANDED_OUT.append(port)
                return port
    raise OSError("no free UDP port on 127.0.0.1")


@dataclasses.dataclass
class Processes:
    """A running sitl and autopilot pair on loopback, and where to find them."""

    sitl: subprocess.Popen
    autopilot: subprocess.Popen
    sim_port: int
    gcs_port: int            # where the autopilot sends telemetry: listen here (udpin)
    log_path: Path
    state_dir: Path
    sitl_summary: Path       # the simulator's JSON summary, written when it stops (sitl/summary.py)

    @property
    def autopilot_summary(self) -> Path:
        """The autopilot's JSON summary, written when it stops (`autopilot.summary.AutopilotSummary`)."""
        return self.log_path.parent / AUTOPILOT_SUMMARY

    def stop(self, simulator_first: bool = False) -> None:
        """SIGTERM the autopilot (it closes its log), then end the simulator; `simulator_first`
        for a measurement, so the simulator's counters end with the flight, not the teardown."""
        order = [self.sitl, self.autopilot] if simulator_first else [self.autopilot, self.sitl]
        for process in order:  # each prints its counters on SIGTERM
            process.terminate()
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def end_simulator(sitl: subprocess.Popen, timeout_s: float = 30.0) -> None:
    """Wait for a simulator to end its flight, and kill it if it does not: a lockstep simulator
    whose autopilot failed resends its frame and polls for the answer until one comes."""
    try:
        sitl.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        sitl.kill()
        sitl.wait()


def start_autopilot(out: Path, vehicle: str, sim_port: int, gcs_ports: list[int], *, controller: str = "policy",
                    policy: str | None = None, estimator: str = "truth", extra: list[str] = (),
                    log_name: str = "flight.mcap") -> subprocess.Popen:
    command = [sys.executable, "-m", "autopilot", "--vehicle", vehicle, "--controller", controller, "--estimator", estimator,
               "--sim-port", str(sim_port), "--gcs-bind", "127.0.0.1:0", "--state-dir", str(out / "state"),
               "--log", str(out / log_name), "--summary", str(out / AUTOPILOT_SUMMARY), *extra]
    for port in gcs_ports:
        command += ["--gcs-target", f"127.0.0.1:{port}"]
    if policy:
        command += ["--policy", policy]
    return subprocess.Popen(command, stdout=open(out / "autopilot.log", "a"), stderr=subprocess.STDOUT)


def launch(out: Path, vehicle: str = "tiltrotor", *, controller: str = "policy", policy: str | None = None, seed: int = 0,
           estimator: str = "truth", sitl_args: list[str] = (), autopilot_args: list[str] = (),
           extra_gcs_ports: list[int] = ()) -> Processes:
    """Start sitl and autopilot on free loopback ports, logs and state under `out`; `autopilot_args`
    come after the harness's own flags, so they win (`--estimator` included)."""
    from sitl.cli import parse_arguments

    out.mkdir(parents=True, exist_ok=True)
    sim_port, gcs_port = free_port(), free_port()
    sitl_argv = ["--vehicle", vehicle, "--port", str(sim_port), "--seed", str(seed), "--duration", "3600",
                 "--summary", str(out / "sitl_summary.json"), *sitl_args]
    simulated = parse_arguments(sitl_argv)
    notes = _simulator_notes(seed, sitl_args, simulated)
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", *sitl_argv], stdout=open(out / "sitl.log", "w"),
                            stderr=subprocess.STDOUT)
    pilot = start_autopilot(out, vehicle, sim_port, [gcs_port, *extra_gcs_ports], controller=controller, policy=policy,
                            estimator=estimator, extra=[*notes, *autopilot_args])
    return Processes(sitl, pilot, sim_port, gcs_port, out / "flight.mcap", out / "state", Path(simulated.summary))


def _simulator_notes(seed: int, sitl_args: list[str], simulated: argparse.Namespace) -> list[str]:
    """The autopilot's --log-meta flags that record the simulator: a note for people (`sitl`), and
    its seed and faults as data (`sitl_seed`, `sitl_faults`, JSON) for re-simulation."""
    from sitl.cli import simulator_faults

    notes = {"sitl": " ".join(["--seed", str(seed), *sitl_args]), "sitl_seed": str(simulated.seed),
             "sitl_faults": simulator_faults(simulated).to_json()}
    return [flag for key, value in notes.items() for flag in ("--log-meta", f"{key}={value}")]

"""sitl and autopilot as real processes on a loopback UDP sim link, in lockstep; each run read
back from the processes' JSON summaries."""

import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from autopilot.summary import AutopilotSummary
from sitl.summary import SimSummary
from vectorpilot_cli.harness import end_simulator, free_port


def fly(vehicle: str, controller: str = "pid", seconds: float = 4.0, seed: int = 0, sitl_args=(), autopilot_args=()):
    port = free_port()
    with tempfile.TemporaryDirectory(prefix="vp-lockstep-") as folder:
        folder = Path(folder)
        sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--vehicle", vehicle, "--port", str(port),
                                 "--duration", str(seconds), "--seed", str(seed), "--summary", str(folder / "sitl.json"),
                                 *sitl_args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            pilot = subprocess.run([sys.executable, "-m", "autopilot", "--vehicle", vehicle, "--controller", controller,
                                    "--estimator", "truth", "--sim-port", str(port), "--hover", "0", "0", "2", "--timeout", "1",
                                    "--gcs-bind", "127.0.0.1:0", "--gcs-target", f"127.0.0.1:{free_port()}",
                                    "--state-dir", str(folder / "state"), "--summary", str(folder / "autopilot.json"),
                                    *autopilot_args],
                                   capture_output=True, text=True, timeout=120)
            _, sitl_err = sitl.communicate(timeout=30)
        finally:
            sitl.kill()
        assert pilot.returncode == 0, pilot.stderr
        assert sitl.returncode == 0, sitl_err
        return AutopilotSummary.read(folder / "autopilot.json"), SimSummary.read(folder / "sitl.json")


@pytest.mark.parametrize("vehicle", ["quadcopter", "tiltrotor"])
def test_autopilot_takes_off_and_holds_position_over_the_sim_link(vehicle):
    pilot, sitl = fly(vehicle)
    assert pilot.ticks == 400  # one control tick per 10 ms frame, none lost
    assert pilot.hover_error_m < 0.05, pilot.describe()
    assert (sitl.commands_applied, sitl.stale_dropped, sitl.malformed) == (400, 0, 0)


def test_two_seeded_lockstep_runs_end_in_the_identical_state():
    first, _ = fly("tiltrotor", seconds=2.0)
    second, _ = fly("tiltrotor", seconds=2.0)
    assert first.final_position_m == second.final_position_m


def test_lost_duplicated_and_delayed_packets_do_not_change_a_lockstep_flight():
    clean, _ = fly("tiltrotor", seconds=2.0)
    faulty, sitl = fly("tiltrotor", seconds=2.0, sitl_args=["--loss", "0.05", "--duplicate", "0.05", "--delay-ms", "1"])
    assert clean.final_position_m == faulty.final_position_m
    assert sitl.link_dropped > 5 and sitl.link_duplicated > 5


def test_processes_that_sleep_instead_of_polling_fly_the_identical_lockstep_flight():
    """--spin-us 0 (a campaign's setting, where flights outnumber the cores) changes only how
    each process waits for the other, never what is flown."""
    polling, _ = fly("tiltrotor", seconds=2.0)
    sleeping, _ = fly("tiltrotor", seconds=2.0, sitl_args=["--spin-us", "0"], autopilot_args=["--spin-us", "0"])
    assert sleeping.ticks == polling.ticks == 200
    assert sleeping.final_position_m == polling.final_position_m


def test_a_lockstep_simulator_whose_autopilot_never_answers_is_killed_by_the_harness():
    """A lockstep sitl waits for its autopilot for ever (one may start later, or restart);
    `end_simulator` gives it its time and then ends it, so a failed benchmark leaves none behind."""
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--vehicle", "quadcopter", "--port", str(free_port()),
                             "--duration", "5"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    end_simulator(sitl, timeout_s=3.0)
    assert sitl.returncode == -signal.SIGKILL   # still waiting when its time was up: it never ends by itself

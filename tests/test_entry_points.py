"""What each entry point imports: the simulator nothing of the autopilot, the autopilot neither
the physics nor the learning stack, the program's help none of the processes.

Each entry point runs in a child Python through `runpy.run_module(..., run_name="__main__")`, as
`python -m` runs it, and the child writes `sorted(sys.modules)` as JSON when the entry point exits.
"""

import json
import subprocess
import sys

import pytest

from vectorpilot_cli.harness import free_port

# Runs the entry point named by argv[2] with the arguments after it, then writes its exit code
# and every module it imported to the file argv[1] (JSON), whatever way it exited.
REPORTING_RUNNER = """
import json, runpy, sys
report, module, *arguments = sys.argv[1:]
sys.argv = [module, *arguments]
code = 0
try:
    runpy.run_module(module, run_name="__main__", alter_sys=True)
except SystemExit as exit:
    code = exit.code
with open(report, "w") as file:
    json.dump({"exit": code, "modules": sorted(sys.modules)}, file)
"""

SIMULATOR_MAY_NOT_IMPORT = ("autopilot", "learn", "vectorpilot_cli")
AUTOPILOT_MAY_NOT_IMPORT = ("mujoco", "torch", "sitl", "learn", "vectorpilot_cli")
PROGRAM_HELP_MAY_NOT_IMPORT = ("sitl", "autopilot", "learn", "mujoco", "torch")

HELP_CASES = {
    "python -m sitl --help": ("sitl", ["--help"], SIMULATOR_MAY_NOT_IMPORT),
    "python -m autopilot --help": ("autopilot", ["--help"], AUTOPILOT_MAY_NOT_IMPORT),
    "python -m vectorpilot --help": ("vectorpilot", ["--help"], PROGRAM_HELP_MAY_NOT_IMPORT),
    "vectorpilot --help": ("vectorpilot_cli", ["--help"], PROGRAM_HELP_MAY_NOT_IMPORT),
    "vectorpilot sitl --help": ("vectorpilot_cli", ["sitl", "--help"], ("autopilot", "learn")),
    "vectorpilot autopilot --help": ("vectorpilot_cli", ["autopilot", "--help"], ("mujoco", "torch", "sitl", "learn")),
}


def runner(report, module: str, arguments: list[str]) -> list[str]:
    return [sys.executable, "-c", REPORTING_RUNNER, str(report), module, *arguments]


def read_report(report) -> tuple[int, list[str]]:
    data = json.loads(report.read_text())
    return data["exit"], data["modules"]


def imported(modules: list[str], packages) -> list[str]:
    """The modules of `packages` (a package and everything under it) that were imported."""
    return [m for m in modules if m.split(".")[0] in packages]


@pytest.mark.parametrize("case", HELP_CASES)
def test_an_entry_point_s_help_imports_nothing_it_must_not(tmp_path, case):
    module, arguments, forbidden = HELP_CASES[case]
    report = tmp_path / "report.json"
    result = subprocess.run(runner(report, module, arguments), cwd=tmp_path, capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    code, modules = read_report(report)
    assert code == 0 and result.stdout.startswith("usage: "), result.stderr
    assert imported(modules, forbidden) == []


@pytest.fixture(scope="module")
def flight_imports(tmp_path_factory):
    """A one-second lockstep hover, each process run through the reporting runner: what each imported."""
    folder = tmp_path_factory.mktemp("flight")
    port = free_port()
    sitl = subprocess.Popen(runner(folder / "sitl.json", "sitl", ["--duration", "1", "--port", str(port)]),
                            cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        pilot = subprocess.run(runner(folder / "autopilot.json", "autopilot",
                                      ["--sim-port", str(port), "--hover", "0", "0", "1", "--timeout", "1",
                                       "--gcs-bind", "127.0.0.1:0", "--gcs-target", f"127.0.0.1:{free_port()}",
                                       "--state-dir", str(folder / "state")]),
                               cwd=folder, capture_output=True, text=True, timeout=120)
        sitl_output, _ = sitl.communicate(timeout=30)
    finally:
        sitl.kill()
    assert pilot.returncode == 0, pilot.stdout + pilot.stderr
    assert sitl.returncode == 0, sitl_output  # lockstep: it ends only after serving its whole second
    return {"sitl": read_report(folder / "sitl.json"), "autopilot": read_report(folder / "autopilot.json")}


def test_the_simulator_flies_without_importing_the_autopilot(flight_imports):
    code, modules = flight_imports["sitl"]
    assert code == 0
    assert "mujoco" in modules  # the physics ran in the process the report describes
    assert imported(modules, SIMULATOR_MAY_NOT_IMPORT) == []


def test_the_autopilot_flies_without_importing_physics_learning_or_the_simulator(flight_imports):
    code, modules = flight_imports["autopilot"]
    assert code == 0
    assert imported(modules, AUTOPILOT_MAY_NOT_IMPORT) == []

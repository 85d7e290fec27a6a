"""The wheel: what an installed VectorPilot needs besides its code (missions, vehicles, models,
policies) is inside it, and a bundled mission is found from the installed package."""

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# folder in the source -> the suffixes of the data files that must ship from it
SHIPPED_DATA = {
    "vectorpilot/missions": (".plan", ".waypoints"),
    "vectorpilot/vehicles": (".yaml",),
    "sitl/models": (".xml",),
    "autopilot/policies": (".npz", ".json"),
    "autopilot/policies/flight": (".npz", ".json"),
    "autopilot/config": (".yaml",),
    "learn/configs": (".yaml",),
    "learn/sweeps": (".yaml",),
    "vectorpilot/faults": (".yaml",),
    "vectorpilot/campaigns": (".yaml",),
}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """A wheel built offline from a copy of the packages, so the build writes nothing into the checkout."""
    work = tmp_path_factory.mktemp("wheel")
    source = work / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    for package in ROOT.iterdir():
        if (package / "__init__.py").is_file():
            shutil.copytree(package, source / package.name, ignore=shutil.ignore_patterns("__pycache__"))
    result = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                             "--quiet", "-w", str(work / "dist"), str(source)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    [built] = (work / "dist").glob("vectorpilot-*.whl")
    return built


@pytest.mark.parametrize("folder", SHIPPED_DATA)
def test_the_wheel_holds_every_data_file_of_the_source(wheel, folder):
    expected = {f"{folder}/{path.name}" for path in (ROOT / folder).iterdir() if path.suffix in SHIPPED_DATA[folder]}
    assert expected, f"{folder} has no data files"
    with zipfile.ZipFile(wheel) as archive:
        assert expected <= set(archive.namelist())


def test_the_installed_wheel_finds_a_bundled_mission_away_from_any_checkout(wheel, tmp_path):
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as archive:
        archive.extractall(site)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    script = ("import json, vectorpilot\n"
              "from vectorpilot.missionfile import bundled_missions, find_mission, load_mission\n"
              "print(json.dumps({'package': vectorpilot.__file__, 'found': str(find_mission('missions/square.plan')),"
              " 'items': len(load_mission(find_mission('square')).items), 'bundled': bundled_missions()}))\n")
    result = subprocess.run([sys.executable, "-c", script], cwd=elsewhere, capture_output=True, text=True, timeout=60,
                            env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"})
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert Path(report["package"]).is_relative_to(site)
    assert Path(report["found"]) == site / "vectorpilot" / "missions" / "square.plan"
    assert report["items"] == 6
    assert report["bundled"] == ["headings", "hover", "paper_tour", "square", "survey"]

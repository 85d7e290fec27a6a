"""The bundled training recipes by name, and the run folders named after them.

Light on purpose (no torch, no MuJoCo), so a command line's help text can list them.
"""

from __future__ import annotations

from pathlib import Path

CONFIG_DIR = Path(__file__).parent / "configs"

FLIGHT_RECIPES = {"tiltrotor": "flight_tiltrotor_gusts", "quadcopter": "flight_gusts"}
"""The flight-task recipe each vehicle's shipped pilot trains on (the longest job first)."""


def bundled_recipes() -> str:
    """The names `--config` and `base:` take without a path."""
    return ", ".join(sorted(p.stem for p in CONFIG_DIR.glob("*.yaml")))


def find_recipe(name: str, folder: Path | None = None) -> Path | None:
    """A bundled recipe by name (`flight`), else a YAML file relative to `folder`, else a path."""
    candidates = [CONFIG_DIR / f"{name}.yaml"] + ([folder / name] if folder is not None else []) + [Path(name)]
    return next((path for path in candidates if path.is_file()), None)


def run_name(vehicle: str, recipe: str, seed: int, developmental: bool = False) -> str:
    """A run's folder name, as `vectorpilot train` names it by default: <vehicle>-<recipe>[-dev]-seed<N>."""
    return f"{vehicle}-{Path(recipe).stem}{'-dev' if developmental else ''}-seed{seed}"

"""The import arrows between the project's top-level packages, read from the source (every
import statement, at module level or inside a function), with how many modules draw each.

    python tools/package_imports.py [ROOT]

Also lists the modules of `sitl` and `autopilot` that import what the architecture keeps
from them (docs/architecture.md): the autopilot never imports sitl, learn, mujoco or torch;
the simulator never the autopilot or learn; the shared core none of the others.
"""

from __future__ import annotations

import ast
import sys
from collections import defaultdict
from pathlib import Path

PACKAGES = ("vectorpilot", "vectorpilot_cli", "sitl", "autopilot", "learn", "replay")
FORBIDDEN = {"vectorpilot": {"sitl", "autopilot", "learn", "replay", "vectorpilot_cli"},
             "sitl": {"autopilot", "learn", "vectorpilot_cli"},
             "autopilot": {"sitl", "learn", "vectorpilot_cli", "mujoco", "torch"},
             "replay": {"autopilot", "vectorpilot_cli"}}


def imported_roots(path: Path) -> set[str]:
    roots = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            roots |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
    return roots


def main(root: Path) -> int:
    arrows: dict[tuple[str, str], set[str]] = defaultdict(set)
    breaches = []
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")) if (root / package).is_dir() else []:
            if path.name == "__main__.py":
                continue  # an entry point is run, never imported
            roots = imported_roots(path)
            for target in roots & (set(PACKAGES) - {package}):
                arrows[(package, target)].add(str(path.relative_to(root)))
            breaches += [(str(path.relative_to(root)), bad) for bad in sorted(roots & FORBIDDEN.get(package, set()))]
    for (source, target), modules in sorted(arrows.items()):
        print(f"{source:>15} -> {target:<15} {len(modules)} modules")
    print(f"breaches of the architecture: {len(breaches)}")
    for module, bad in breaches:
        print(f"  {module} imports {bad}")
    return 1 if breaches else 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1]))

"""The largest classes and functions of the project's packages, in lines: where a module has
grown into a place that does everything.

    python tools/largest_definitions.py [ROOT] [--top N]
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

PACKAGES = ("vectorpilot", "vectorpilot_cli", "sitl", "autopilot", "learn", "replay")


def definitions(root: Path) -> list[tuple[int, str, str]]:
    """(lines, kind, path:name) of every class and function, nested ones too."""
    found = []
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                    kind = "class" if isinstance(node, ast.ClassDef) else "function"
                    found.append((node.end_lineno - node.lineno + 1, kind, f"{path.relative_to(root)}:{node.name}"))
    return sorted(found, reverse=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", nargs="?", type=Path, default=Path(__file__).resolve().parents[1])
    parser.add_argument("--top", type=int, default=5)
    args = parser.parse_args()
    for lines, kind, name in definitions(args.root)[:args.top]:
        print(f"{lines:5d}  {kind:<8}  {name}")


if __name__ == "__main__":
    main()

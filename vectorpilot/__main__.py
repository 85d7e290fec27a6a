"""`python -m vectorpilot`: the `vectorpilot` command, kept for existing scripts (the program
lives in `vectorpilot_cli`; this entry point is run, never imported)."""

import runpy

runpy.run_module("vectorpilot_cli", run_name="__main__")

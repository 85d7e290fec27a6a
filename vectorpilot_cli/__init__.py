"""The `vectorpilot` program: the command line, its subcommands and the process harness.

It may import every package; nothing imports it.
"""

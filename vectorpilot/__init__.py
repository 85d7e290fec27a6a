"""VectorPilot's shared core: the definitions that sitl, autopilot, learn and replay all import.

Typed messages, events and the tick record; the sim link; frames; observation and action;
missions and mission files; the flight log's format and reader; config metadata. Nothing
here imports `sitl`, `autopilot`, `learn`, `replay` or the program (`vectorpilot_cli`).
"""

__version__ = "0.1.0"

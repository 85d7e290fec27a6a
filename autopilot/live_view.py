"""The flight log's channels served live over the Foxglove WebSocket protocol, on loopback only.

The server (foxglove-sdk's) is one more sink on the log's foxglove `Context`
(`autopilot.log_writer.FlightLog`): the same channels and schemas as the MCAP file, each
message built and encoded once, in the tick. The SDK puts a message on the queue of each
client subscribed to its channel and returns at once: a client whose queue is full loses its
oldest messages, one that vanishes is dropped, and the tick never waits on either. A channel
no client subscribes to sends nothing (and, without a log file, encodes nothing).
"""

from __future__ import annotations

import collections

import foxglove
from foxglove.websocket import ChannelView, Client, ServerListener

from vectorpilot.config import ConfigError

HOST = "127.0.0.1"
BACKLOG = 4096  # messages queued per client: 1.5 s of a lockstep flight at full rate, 15 s in real time


class LiveView(ServerListener):
    """A Foxglove WebSocket server on `context`'s channels at ws://127.0.0.1:PORT (0: a free port)."""

    def __init__(self, context: foxglove.Context, port: int):
        self.subscribers: collections.Counter[str] = collections.Counter()   # topic -> clients subscribed now
        self.clients: set[int] = set()                                        # every client that subscribed
        self.subscriptions = 0                                                # subscriptions made, in all
        try:
            self.server = foxglove.start_server(name="vectorpilot autopilot", host=HOST, port=port, context=context,
                                                server_listener=self, message_backlog_size=BACKLOG)
        except RuntimeError as exc:
            raise ConfigError(f"--foxglove {port}: cannot serve on {HOST}:{port} ({exc})") from None
        self.port = self.server.port

    @property
    def url(self) -> str:
        return f"ws://{HOST}:{self.port}"

    # called by the server's thread, with the GIL, when a client (un)subscribes or goes away
    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.subscribers[channel.topic] += 1
        self.clients.add(client.id)
        self.subscriptions += 1

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        self.subscribers[channel.topic] -= 1

    def describe(self) -> str:
        return (f"live view {self.url}: {len(self.clients)} clients subscribed {self.subscriptions} times; "
                f"{sum(n > 0 for n in self.subscribers.values())} channels subscribed now")

    def close(self) -> None:
        self.server.stop()

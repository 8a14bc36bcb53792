"""A live Foxglove view of a recording while it is made (`tiltlog record --foxglove`).

A Foxglove WebSocket server (foxglove-sdk) with one channel per topic of the recording layout,
each with the file's JSON schema, byte for byte. The recording writer hands this view every
message it writes (RecordingWriter.listener), so what a viewer receives is the file's own
message at the file's log_time; the high-rate topics are thinned for viewing, the file keeps
every sample.

Why the recorder never waits for a viewer: the SDK's server (Rust) gives each client a bounded
queue (``start_server(message_backlog_size=)``) and, when it is full, drops that client's
oldest message (a non-blocking ``try_send`` in its ``send_lossy``); logging a message only
enqueues it on the recorder's thread. A slow or vanished client therefore loses live
messages, never the file's.
"""

from __future__ import annotations

import logging
from bisect import bisect_left

from tiltlog.errors import ConfigError
from tiltlog.recording import layout

DEFAULT_ADDRESS = "127.0.0.1:8765"  # Foxglove's own default; local only unless asked
# /imu, /tilt and /truth carry every sample (up to 1 kHz); a viewer gets one of each every
# 1/VIEW_RATE_HZ of device time. 50 Hz is about what a screen shows (Foxglove redraws its
# panels at display rate), the rate /tf already has, and it cuts what each client is sent at
# 1 kHz twentyfold, so the recorder's cost stays small.
VIEW_RATE_HZ = 50
DECIMATED = frozenset({layout.IMU.topic, layout.TILT.topic, layout.TRUTH.topic})
# Each client's queue (the SDK's default is 1024): at about 200 messages a second of live view,
# some 2.5 s; a client further behind than that is shown the latest, not the backlog.
MESSAGE_BACKLOG = 512

_STEP_NS = 1_000_000_000 // VIEW_RATE_HZ


def parse_address(text: str) -> tuple[str, int]:
    """'HOST:PORT' ('[::1]:8765' for IPv6; port 0: any free port) -> (host, port)."""
    host, sep, port_text = text.strip().rpartition(":")
    host = host.strip("[]")
    try:
        port = int(port_text)
    except ValueError:
        port = -1
    if not sep or not host or not 0 <= port <= 65535:
        raise ConfigError(
            f"--foxglove-address must be HOST:PORT, e.g. {DEFAULT_ADDRESS}, not {text!r}."
        )
    return host, port


class LiveView:
    """The server and its channels; ``send`` is the recording writer's listener."""

    def __init__(self, server, context, channels: dict, host: str) -> None:
        self._server = server
        self._context = context  # the channels close when their context is dropped
        self._channels = channels  # topic -> foxglove.Channel
        self._host = host
        self._next_ns = dict.fromkeys(DECIMATED, 0)  # log_time of the next one to show

    @classmethod
    def start(cls, address: str) -> LiveView:
        """Serves the layout's topics on address; a ConfigError if it cannot listen there."""
        host, port = parse_address(address)
        import foxglove  # only for --foxglove: it loads the SDK's native library

        # The SDK logs through Python's logging, and a viewer closed without a goodbye is an
        # ERROR there ("Connection reset by peer"): on the recorder's stderr it would break
        # the live panel and the one-sentence errors, for nothing the recording needs.
        logging.getLogger("foxglove").setLevel(logging.CRITICAL)
        context = foxglove.Context()  # ours alone: nothing else logs to this server
        channels = {}
        # Built from the layout, so every topic the file has (a new one too) is served.
        for topic in layout.RECORDED_TOPICS:
            schema = foxglove.Schema(
                name=topic.schema, encoding="jsonschema", data=layout.schema_bytes(topic.schema)
            )
            channels[topic.topic] = foxglove.Channel(
                topic.topic,
                schema=schema,
                message_encoding="json",
                context=context,
                metadata={"description": topic.description},
            )
        try:
            server = foxglove.start_server(
                name="tiltlog",
                host=host,
                port=port,
                context=context,
                message_backlog_size=MESSAGE_BACKLOG,
            )
        except RuntimeError as err:  # the SDK's FoxgloveError: the bind or the name lookup
            reason = str(err).rpartition("Failed to bind port: ")[2] or str(err)
            raise ConfigError(
                f"The Foxglove live view cannot listen on {address} ({reason}); close the "
                "program using it or choose another with --foxglove-address HOST:PORT."
            ) from err
        return cls(server, context, channels, host)

    @property
    def url(self) -> str:
        """ws://HOST:PORT with the port it listens on (port 0 asks for any free one)."""
        host = f"[{self._host}]" if ":" in self._host else self._host
        return f"ws://{host}:{self._server.port}"

    def send(self, topic: str, log_times: list[int], bodies: list[bytes]) -> None:
        """Messages of one topic as the file got them: all of them, or for the high-rate
        topics one every 1/VIEW_RATE_HZ of log_time (ascending within a call)."""
        channel = self._channels.get(topic)
        if channel is None:
            return
        if topic not in DECIMATED:
            for log_time, body in zip(log_times, bodies):
                channel.log(body, log_time=log_time)
            return
        next_ns = self._next_ns[topic]
        if log_times[-1] < next_ns:
            return
        i = bisect_left(log_times, next_ns)
        while i < len(log_times):
            log_time = log_times[i]
            channel.log(bodies[i], log_time=log_time)
            next_ns = log_time + _STEP_NS
            i = bisect_left(log_times, next_ns, i + 1)
        self._next_ns[topic] = next_ns

    def stop(self) -> None:
        """Closes every client's connection and the listening socket."""
        self._server.stop()

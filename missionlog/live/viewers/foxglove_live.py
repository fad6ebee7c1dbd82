"""A live Foxglove WebSocket server (foxglove-sdk) streaming a mission's topics as they are recorded.

Every recorded topic becomes a channel with the recording's schema (JSON Schema, JSON
encoding), so Foxglove's panels show the live mission as they show the file. The server
advertises the Client Publish capability: what Foxglove's Publish panel sends on
``/operator/input`` goes to the mission's operator inputs and what it sends on
``/uas/detection`` to its detections, each validated and logged accepted or rejected like a
line on stdin; anything published on another topic is refused with a status message. The last
message of the map and mission-start topics is re-sent when a client subscribes, so a viewer
that connects mid-flight sees the current map. Every topic of a recording is advertised from the
start, so that a client is subscribed before the first message of a topic is sent.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import foxglove
from foxglove import Schema
from foxglove.websocket import Capability, Client, ClientChannel, ServerListener, StatusLevel

from missionlog.core.errors import InputError
from missionlog.log import topics
from missionlog.log.schemas import schema_bytes, schema_name
from missionlog.log.schemas.base import LogModel

OPERATOR_INPUT_TOPIC = topics.OPERATOR_INPUT
DETECTION_TOPIC = "/uas/detection"
LATCHED = (topics.MISSION_START, topics.FUSION_MAP, topics.FUSION_REWARD_GRID, topics.OPERATOR_GEOJSON)
MAX_PUBLISH_BYTES = 1_000_000


def parse_host_port(value: str, flag: str = "--foxglove") -> tuple[str, int]:
    """``[HOST:]PORT`` -> (host, port), 127.0.0.1 unless a host is given; InputError when bad."""
    host, sep, port_text = value.rpartition(":")
    host = host if sep else "127.0.0.1"
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise InputError(f"{flag}: {value!r} must be [HOST:]PORT with a port 0..65535")
    if not host:
        raise InputError(f"{flag}: {value!r} has an empty host")
    return host, int(port_text)


class _Publish(ServerListener):
    """Routes what clients publish to the mission's input and detection feeds."""

    def __init__(self, owner: FoxgloveLive) -> None:
        self.owner = owner
        self.channels: dict[tuple[int, int], str] = {}

    def on_client_advertise(self, client: Client, channel: ClientChannel) -> None:
        self.channels[(client.id, channel.id)] = channel.topic

    def on_client_unadvertise(self, client: Client, client_channel_id: int) -> None:
        self.channels.pop((client.id, client_channel_id), None)

    def on_subscribe(self, client: Client, channel: object) -> None:
        self.owner.resend_latched(getattr(channel, "topic", None))

    def on_message_data(self, client: Client, client_channel_id: int, data: bytes) -> None:
        topic = self.channels.get((client.id, client_channel_id))
        self.owner.received(topic, bytes(data))


class FoxgloveLive:
    """The live Foxglove server: a listener of the mission (see the module docstring)."""

    def __init__(self, host: str, port: int, *, on_input: Callable[[str], None] | None = None,
                 on_detection: Callable[[str], None] | None = None, name: str = "missionlog live") -> None:
        self.context = foxglove.Context()
        self._publish = _Publish(self)
        self.on_input = on_input
        self.on_detection = on_detection
        self._channels: dict[str, foxglove.Channel] = {}
        self._latched: dict[str, tuple[bytes, int]] = {}
        self._lock = threading.Lock()
        self.refused: list[str] = []  # publishes that went nowhere (unknown topic, too big)
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port, context=self.context,
                                                capabilities=[Capability.ClientPublish],
                                                supported_encodings=["json"], server_listener=self._publish)
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types on bind failures
            raise InputError(f"--foxglove: cannot serve on {host}:{port} ({' '.join(str(exc).split())})") from None
        self.host = host
        for topic, model in topics.TOPIC_MODELS.items():  # advertised from the start: a client subscribes before data flows
            self._channel(topic, model)

    @property
    def port(self) -> int:
        return int(self.server.port)

    # --- the listener side ----------------------------------------------------------------------
    def _channel(self, topic: str, model: type[LogModel]) -> foxglove.Channel:
        ch = self._channels.get(topic)
        if ch is None:
            schema = Schema(name=schema_name(model), encoding="jsonschema", data=schema_bytes(model))
            ch = foxglove.Channel(topic, schema=schema, message_encoding="json", context=self.context)
            self._channels[topic] = ch
        return ch

    def advertise(self, topic: str, model: type[LogModel]) -> None:
        """Announce ``topic`` now, before its first message (a fleet's ``/uas/<name>/...`` topics)."""
        with self._lock:
            self._channel(topic, model)

    def on_message(self, topic: str, model: type[LogModel], data: bytes, log_time_ns: int) -> None:
        with self._lock:
            ch = self._channel(topic, model)
            if topic in LATCHED:
                self._latched[topic] = (bytes(data), int(log_time_ns))
        ch.log(bytes(data), log_time=int(log_time_ns))

    def on_step_end(self, step: int) -> None:
        return None

    def resend_latched(self, topic: str | None) -> None:
        """Re-send the last message of a latched topic (a client just subscribed to it)."""
        with self._lock:
            item = self._latched.get(topic) if topic else None
            ch = self._channels.get(topic) if topic else None
        if item is not None and ch is not None:
            ch.log(item[0], log_time=item[1])

    # --- the publish side -----------------------------------------------------------------------
    def received(self, topic: str | None, data: bytes) -> None:
        """A client published ``data`` on ``topic``: hand it to the feed of that topic, or refuse it."""
        if len(data) > MAX_PUBLISH_BYTES:
            self._refuse(f"{topic}: message of {len(data)} bytes is over {MAX_PUBLISH_BYTES}")
            return
        text = data.decode("utf-8", "surrogateescape").strip()  # undecodable bytes: the parser rejects the line
        if topic == OPERATOR_INPUT_TOPIC and self.on_input is not None:
            self.on_input(text)
        elif topic == DETECTION_TOPIC and self.on_detection is not None:
            self.on_detection(text)
        else:
            self._refuse(f"{topic}: not a topic this mission takes; publish on {OPERATOR_INPUT_TOPIC} "
                         f"or {DETECTION_TOPIC}")

    def _refuse(self, why: str) -> None:
        self.refused.append(why)
        try:
            self.server.publish_status(why, StatusLevel.Warning)
        except Exception:  # noqa: BLE001 - a status message is a courtesy
            pass

    def close(self) -> None:
        """Stop the server."""
        try:
            self.server.stop()
        except Exception:  # noqa: BLE001
            pass

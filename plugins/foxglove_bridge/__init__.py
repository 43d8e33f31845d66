"""The graph, live in the Foxglove app: a Foxglove WebSocket server (the maintained
``foxglove-sdk``'s) that serves the bus's topics and takes a viewer's goals back.

Each key the bridge hears becomes a channel with the schema and form the recorder writes
(``sojourn.core.recording.record_codec``): Foxglove's own protobuf schemas where there is a
Foxglove form — FrameTransforms, LaserScan, PointCloud, RawImage, Grid, PosesInFrame, Log — so the
3D panel draws them and an image or a cloud travels as its bytes, not base64; the sojourn
message's JSON Schema elsewhere (``encoding: json`` serves everything as JSON). A key silent for
``idle_s`` is withdrawn, and comes back with its next message.
Messages are encoded only for channels a viewer subscribes to; a slow viewer loses its oldest messages
(the server's ``backlog`` per client) and the bus side keeps ``queue`` per key, dropping the
oldest (counted by the node runtime): the graph never waits for a viewer.

A viewer may publish on the ``publish`` topics only (``goal`` and ``nav/cancel`` by default), each
with its sojourn type: in Foxglove's form of it (a PoseInFrame for a goal: the 3D panel's pose
tool or a Publish panel) or in sojourn's own JSON. A message that is not valid is refused with a
warning in the log, which the viewer sees on the ``log`` channel; the bridge keeps running.

Bound to loopback by default, like the bus; ``host: 0.0.0.0`` opens it to the LAN.
"""

from __future__ import annotations

import json
import threading
import time

import foxglove
from typing import Literal

from pydantic import BaseModel, Field, ValidationError

from sojourn.core import bus, codec, foxglove as forms
from sojourn.core.message import message_type
from sojourn.core.plugin import Plugin
from sojourn.core.recording import record_codec


class FoxgloveBridge(Plugin):
    """Serves the graph's topics to the Foxglove app (WebSocket protocol) and takes goals from it."""

    class Params(BaseModel):
        host: str = Field("127.0.0.1", description="address to listen on; 0.0.0.0 opens it to the LAN")
        port: int = Field(8765, ge=0, le=65535, description="TCP port (0: any free one, logged)")
        topics: list[str] = Field(default_factory=lambda: ["**"], min_length=1,
                                  description="key expressions served, relative to the namespace")
        publish: dict[str, str] = Field(default_factory=lambda: {"goal": "sojourn/PoseStamped",
                                                                 "nav/cancel": "sojourn/NavCancel"},
                                        description="topics a viewer may publish on → their sojourn type")
        idle_s: float = Field(10.0, gt=0, description="a key silent this long (wall s) is withdrawn")
        queue: int = Field(50, ge=1, description="messages kept per key expression on the bus side")
        backlog: int = Field(1024, ge=1, description="messages kept per viewer; the oldest go first")
        encoding: Literal["protobuf", "json"] = Field("protobuf", description="how the types with a Foxglove form "
                                                      "are served (the rest is JSON): protobuf, as the recorder "
                                                      "writes them, or JSON for a viewer that reads only that")
        robot_model: str = Field("", description="a URDF file: its links' boxes and cylinders as a SceneUpdate "
                                 "on <namespace>/foxglove/robot_model, each locked to its link's TF frame")

    def on_start(self) -> None:
        p = self.params
        self._lock = threading.Lock()
        self._channels: dict[str, tuple[object, str, float]] = {}    # key → (Channel, type, last heard)
        self._client_channels: dict[tuple[int, int], tuple[str, type, str]] = {}
        self._publishers: dict[str, object] = {}
        self.refused = 0
        self._allowed = {}
        for topic, type_name in p.publish.items():
            try:
                self._allowed[bus.resolve_key(self.namespace, topic)] = message_type(type_name)
            except KeyError:
                raise ValueError(f"publish: {topic!r} has an unknown type {type_name!r}") from None
        self.context = foxglove.Context()
        self.server = foxglove.start_server(
            name=f"sojourn {self.namespace}", host=p.host, port=p.port, context=self.context,
            capabilities=[foxglove.Capability.ClientPublish], supported_encodings=[forms.ENCODING],
            server_listener=_Listener(self), message_backlog_size=p.backlog)
        for topic in p.topics:
            self.subscribe(bus.resolve_key(self.namespace, topic), self.on_payload, raw=True, queue=p.queue)
        self.every(1.0, self._withdraw_idle)
        if p.robot_model:
            self._model_channel()
        self.log.info("Foxglove: open ws://%s:%d in the Foxglove app (Open connection → Foxglove WebSocket)",
                      p.host if p.host != "0.0.0.0" else "<this machine>", self.server.port)

    # -- bus → viewer ------------------------------------------------------------------------------
    def on_payload(self, payload: bytes, key: str, receive_ns: int) -> None:
        try:
            type_name = codec.peek_type(payload)
            writer = record_codec(type_name, self.params.encoding)
            name, schema = writer.schema_for(type_name)
        except (codec.DecodeError, KeyError):
            return                                  # not a sojourn message, or a type this process lacks
        with self._lock:
            entry = self._channels.get(key)
            if entry is None or entry[1] != type_name:
                if entry is not None:
                    entry[0].close()
                channel = foxglove.Channel(key, schema=foxglove.Schema(name=name, encoding=writer.SCHEMA_ENCODING,
                                                                       data=schema),
                                           message_encoding=writer.ENCODING, context=self.context,
                                           metadata={"sojourn_type": type_name})
            else:
                channel = entry[0]
            self._channels[key] = (channel, type_name, time.monotonic())
        if not channel.has_sinks():
            return                                  # advertised, but no viewer subscribes: nothing to encode
        try:
            msg = codec.decode(payload)
        except codec.DecodeError:
            return
        data = writer.to_record(msg)[2]
        stamp = getattr(getattr(msg, "header", None), "stamp", 0)
        channel.log(data, log_time=stamp if isinstance(stamp, int) and stamp > 0 else receive_ns)

    def _model_channel(self) -> None:
        from sojourn.plugins.foxglove_bridge.robot_model import scene_update

        doc, skipped = scene_update(self.params.robot_model)
        if skipped:
            self.log.warning("robot model: mesh visuals of %s not shown (boxes and cylinders only)",
                             ", ".join(sorted(set(skipped))))
        schema = json.dumps({"title": "foxglove.SceneUpdate", "type": "object"}).encode()
        channel = foxglove.Channel(bus.resolve_key(self.namespace, "foxglove/robot_model"),
                                   schema=foxglove.Schema(name="foxglove.SceneUpdate", encoding=forms.SCHEMA_ENCODING,
                                                          data=schema),
                                   message_encoding=forms.ENCODING, context=self.context)
        data = json.dumps(doc).encode()
        # Sent again every 2 s, so a viewer that subscribes later has the model within that.
        self.every(2.0, lambda: channel.has_sinks() and channel.log(data, log_time=self.now()))
        self.log.info("robot model: %d links from %s", len(doc["entities"]), self.params.robot_model)

    def _withdraw_idle(self) -> None:
        now = time.monotonic()
        with self._lock:
            for key in [k for k, (_, _, t) in self._channels.items() if now - t > self.params.idle_s]:
                self._channels.pop(key)[0].close()

    # -- viewer → bus (through _Listener) ------------------------------------------------------------
    def on_client_advertise(self, client, channel) -> None:
        cls = self._allowed.get(channel.topic)
        if cls is None:
            self.refused += 1
            self.log.warning("Foxglove: a viewer may not publish on %s (allowed: %s)", channel.topic,
                             ", ".join(sorted(self._allowed)) or "nothing")
            return
        self._client_channels[(client.id, channel.id)] = (channel.topic, cls, channel.schema_name or "")

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        self._client_channels.pop((client.id, client_channel_id), None)

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        entry = self._client_channels.get((client.id, client_channel_id))
        if entry is None:
            return                                  # refused when advertised (said then)
        key, cls, schema_name = entry
        try:
            msg = self._from_viewer(cls, bytes(data), schema_name)
        except (ValueError, ValidationError, TypeError) as e:
            self.refused += 1
            self.log.warning("Foxglove: refused a %s on %s: %s", cls.__type_name__, key, str(e).splitlines()[0])
            return
        pub = self._publishers.get(key)
        if pub is None:
            pub = self._publishers[key] = self.session.declare_publisher(key)
        pub.put(codec.encode(msg))

    @staticmethod
    def _from_viewer(cls, data: bytes, schema_name: str):
        form = forms.FORMS.get(cls.__type_name__)
        if form is not None and (schema_name == form.schema or not schema_name):
            try:
                return forms.from_record(cls.__type_name__, data, form.schema)
            except (KeyError, ValidationError, ValueError):
                if schema_name:
                    raise
        return cls.model_validate(json.loads(data))

    def on_stop(self) -> None:
        server = getattr(self, "server", None)
        if server is not None:
            server.stop()


class _Listener(foxglove.ServerListener):
    """The server's callbacks (on its threads), handed to the bridge."""

    def __init__(self, bridge: FoxgloveBridge):
        self.bridge = bridge

    def on_client_advertise(self, client, channel) -> None:
        self.bridge.on_client_advertise(client, channel)

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        self.bridge.on_client_unadvertise(client, client_channel_id)

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        self.bridge.on_message_data(client, client_channel_id, data)

"""The Foxglove bridge over a real socket: a WebSocket client speaking Foxglove's protocol (foxglove.sdk.v1)
sees the graph's channels, subscribes, decodes a scan with the advertised schema (Foxglove's protobuf
LaserScan, or its JSON form with ``--encoding json``), and publishes a
goal that reaches the bus typed and validated; what it may not publish, or sends malformed, is
refused without a crash."""

from __future__ import annotations

import asyncio
import json
import socket
import struct
from pathlib import Path

import base64

import jsonschema
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from conftest import Collector, launched, wait_for
from helpers_recording import FOXGLOVE_SCHEMAS
from sojourn.core import bus
from sojourn.plugins.foxglove_bridge.robot_model import scene_update
from sojourn.schemas import PoseStamped

URDF = Path(__file__).resolve().parents[1] / "plugins" / "sim" / "rover.urdf"

websockets = pytest.importorskip("websockets")


LAUNCH = """
plugins:
  - name: scanner
    plugin: synthetic_scan
    params: {rate_hz: 10}
  - name: foxglove
    plugin: foxglove_bridge
    params: {port: WSPORT, robot_model: URDF}
"""


async def _session(url: str, namespace: str) -> dict:
    out: dict = {}
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        channels: dict[str, dict] = {}
        while not {f"{namespace}/scan", f"{namespace}/foxglove/robot_model"} <= set(channels):
            msg = json.loads(await asyncio.wait_for(ws.recv(), 20))
            if msg["op"] == "advertise":
                channels.update({c["topic"]: c for c in msg["channels"]})
        out["channels"] = channels
        scan = channels[f"{namespace}/scan"]
        model = channels[f"{namespace}/foxglove/robot_model"]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": scan["id"]},
                                                                      {"id": 8, "channelId": model["id"]}]}))
        while "scan" not in out or "model" not in out:
            frame = await asyncio.wait_for(ws.recv(), 20)
            if isinstance(frame, bytes) and frame[0] == 0x01:
                sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                if sub_id == 7:
                    out["scan"] = frame[13:]
                else:
                    out["model"] = json.loads(frame[13:])
        # A goal as Foxglove's 3D panel sends one (a PoseInFrame), a malformed one, and one on a
        # topic the bridge does not take.
        await ws.send(json.dumps({"op": "advertise", "channels": [
            {"id": 1, "topic": f"{namespace}/goal", "encoding": "json", "schemaName": "foxglove.PoseInFrame"},
            {"id": 2, "topic": f"{namespace}/cmd_vel", "encoding": "json", "schemaName": "foxglove.Twist"}]}))
        await asyncio.sleep(0.5)
        goal = {"timestamp": {"sec": 3, "nsec": 0}, "frame_id": "map",
                "pose": {"position": {"x": 4.5, "y": -2.0, "z": 0.0},
                         "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}
        await ws.send(b"\x01" + struct.pack("<I", 1) + b"{not json")
        await ws.send(b"\x01" + struct.pack("<I", 2) + json.dumps({"linear": {"x": 1}}).encode())
        await ws.send(b"\x01" + struct.pack("<I", 1) + json.dumps(goal).encode())
        await asyncio.sleep(1.0)
    return out


def test_a_websocket_client_sees_subscribes_decodes_and_publishes_a_goal(tmp_path, namespace, port):
    ws_port = bus.free_port()
    body = LAUNCH.replace("WSPORT", str(ws_port)).replace("URDF", json.dumps(str(URDF)))
    with launched(tmp_path, namespace, port, body, "scanner", "foxglove") as run:
        goals = Collector(run.session, f"{namespace}/goal", PoseStamped)
        out = asyncio.run(_session(f"ws://127.0.0.1:{ws_port}", namespace))
        scan_channel = out["channels"][f"{namespace}/scan"]
        assert scan_channel["encoding"] == "protobuf" and scan_channel["schemaName"] == "foxglove.LaserScan"
        # The scan decodes with the schema the bridge advertised (a FileDescriptorSet, base64 in the
        # advertisement): Foxglove's LaserScan fields, filled.
        scan = _decoded(out["scan"], scan_channel)
        assert len(scan.ranges) > 10 and scan.frame_id == "laser" and scan.timestamp.seconds > 0
        assert scan.end_angle > scan.start_angle and all(r > 0 for r in scan.ranges)
        assert out["channels"][f"{namespace}/foxglove/robot_model"]["schemaName"] == "foxglove.SceneUpdate"
        assert {e["frame_id"] for e in out["model"]["entities"]} >= {"base_link", "wheel_link_rear_right"}
        wait_for(lambda: len(goals) >= 1, timeout=10, what="the goal on the bus")
        goal = goals.items[0]
        assert goal.header.frame_id == "map" and goal.header.stamp == 3_000_000_000
        assert (goal.pose.position.x, goal.pose.position.y) == (4.5, -2.0)
        assert len(goals) == 1                       # the malformed one went nowhere
    assert "refused a sojourn/PoseStamped" in run.out and "may not publish on" in run.out
    assert "Traceback" not in run.out
    assert "[launch]   foxglove" in run.out and "exit 0" in run.out.split("[launch]   foxglove")[1].splitlines()[0]


def _decoded(data: bytes, channel: dict):
    assert channel["schemaEncoding"] == "protobuf"
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))
    return cls.FromString(data)


async def _advertised(url: str) -> dict:
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        channels: dict = {}
        for _ in range(200):
            msg = json.loads(await asyncio.wait_for(ws.recv(), 20))
            if msg["op"] == "advertise":
                channels.update({c["topic"]: c for c in msg["channels"]})
                if any(t.endswith("/scan") for t in channels):
                    return channels
        return channels


def test_sojourn_foxglove_serves_a_running_graph_on_loopback(tmp_path, namespace, port):
    from conftest import start, stop_launcher

    ws_port = bus.free_port()
    body = "plugins:\n  - name: scanner\n    plugin: synthetic_scan\n"
    with launched(tmp_path, namespace, port, body, "scanner"):
        bridge = start("foxglove", "--port", str(ws_port), "--connect", f"tcp/127.0.0.1:{port}", "-n", namespace,
                       "--topics", "scan", "--encoding", "json")
        try:
            wait_for(lambda: _listening(ws_port), timeout=20, what="the bridge's port")
            channels = asyncio.run(_advertised(f"ws://127.0.0.1:{ws_port}"))
            assert list(channels) == [f"{namespace}/scan"]          # --topics: the scan alone
            scan = channels[f"{namespace}/scan"]
            assert (scan["encoding"], scan["schemaEncoding"], scan["schemaName"]) == ("json", "jsonschema",
                                                                                    "foxglove.LaserScan")
        finally:
            out = stop_launcher(bridge)
    assert f"ws://127.0.0.1:{ws_port}" in out and "Traceback" not in out


def _listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_the_rover_model_is_a_scene_update_of_its_links():
    doc, skipped = scene_update(URDF)
    assert skipped == []
    by_link = {e["frame_id"]: e for e in doc["entities"]}
    assert len(by_link) == 15 and all(e["frame_locked"] for e in by_link.values())
    wheel = by_link["wheel_link_middle_left"]["cylinders"][0]
    assert wheel["size"]["x"] == pytest.approx(0.13) and wheel["size"]["x"] == wheel["size"]["y"]   # r 0.065 m
    body = by_link["base_link"]["cubes"][0]
    assert body["size"] == {"x": 0.42, "y": 0.26, "z": 0.14} and body["pose"]["position"]["z"] == 0.12
    official = FOXGLOVE_SCHEMAS / "SceneUpdate.json"
    if official.is_file():       # the official schema, where the checkout has it beside (../shared)
        jsonschema.validate(doc, json.loads(official.read_text()))


def test_the_mission_layout_in_docs_is_the_generated_one():
    from sojourn.plugins.foxglove_bridge.layout import SCENE, layout_json

    committed = (Path(__file__).resolve().parents[1] / "docs" / "foxglove" / "mission-layout.json").read_text()
    assert committed == layout_json("rover"), "regenerate: python -m sojourn.plugins.foxglove_bridge.layout docs/foxglove/mission-layout.json"
    doc = json.loads(committed)
    scene = doc["content"]["items"][0]["content"]
    assert scene["panelType"] == "ThreeDee" and set(scene["config"]["topics"]) == {f"rover/{t}" for t in SCENE}
    assert scene["config"]["publish"]["poseTopic"] == "rover/goal"      # the navigator's goal input

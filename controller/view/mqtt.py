"""The page fed from MQTT telemetry (`khepera view --mqtt URL [--robot-id ID …]`).

Subscribes to `khepera/<id>/{sensors,odometry,state,status}` (`controller.telemetry`), for the
robots named or, without names, for every robot that publishes (`khepera/+/…`); each robot gets
its own `Hub` and the page a link per robot. The pose is the robot's odometry (it is labelled
so); readings come as often as the robot publishes them (`khepera run --telemetry-hz 20` for a
smooth page). The connection is retried with back-off, so a broker that restarts costs a gap.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
from collections.abc import Callable
from typing import Any

import aiomqtt

from controller.telemetry import TelemetryConfig
from controller.view.hub import Hub
from controller.view.server import ViewServer, parse_view
from controller.view.state import Json, scene
from protocol.robot_model import RobotModel

log = logging.getLogger(__name__)
LEAVES = ("sensors", "odometry", "state", "status")
BACKOFF_MIN_S, BACKOFF_MAX_S = 0.2, 5.0


class RemoteRobot:
    """The newest of each telemetry topic of one robot, merged into one snapshot."""

    def __init__(self, robot_id: str, hub: Hub) -> None:
        self.robot_id, self.hub = robot_id, hub
        self.sensors: Json = {}
        self.odometry: Json = {}
        self.state: Json = {}
        self.status: str | None = None

    def receive(self, leaf: str, text: str) -> None:
        if leaf == "status":
            self.status = text
        else:
            try:
                payload = json.loads(text)
            except ValueError:
                log.warning("MQTT view: %s/%s is not JSON; ignored", self.robot_id, leaf)
                return
            if not isinstance(payload, dict):
                return
            setattr(self, leaf, payload)
        # A step's telemetry comes as sensors, odometry, then state (`Telemetry.on_step`):
        # showing it at its state keeps the step number and the readings of one step together.
        if leaf in ("state", "status"):
            self.hub.publish(self.snapshot)

    def snapshot(self) -> Json:
        odo, sensors, state = self.odometry, self.sensors, self.state
        pose = [odo.get("x", 0.0), odo.get("y", 0.0), odo.get("theta", 0.0)]
        out: Json = {
            "type": "step", "t": sensors.get("t", odo.get("t", 0.0)),
            "step": state.get("step", 0), "pose": pose, "pose_kind": "odometry",
            "odometry": pose, "ir": sensors.get("proximity"),
            "encoders": sensors.get("encoders"), "command": state.get("command"),
            "behaviour": state.get("behaviour", "?"), "phase": state.get("phase", ""),
            "missed": state.get("missed"), "distance_mm": odo.get("distance_mm"),
            "status": self.status,
        }
        if "camera" in sensors:
            out["blobs"] = sensors["camera"]
        if "end" in state:
            out["loop"] = {"ended": state["end"]}
        return out


class MqttView:
    """Hubs per robot fed by one MQTT subscription, served at `address`. `await run()`."""

    def __init__(self, config: TelemetryConfig, robot_ids: list[str], address: str,
                 model: RobotModel, announce: Callable[[str], None] | None = None) -> None:
        host, port = parse_view(address)
        self.config, self.robot_ids, self.model = config, list(robot_ids), model
        self.hubs: dict[str, Hub] = {}
        self.robots: dict[str, RemoteRobot] = {}
        for robot_id in self.robot_ids:
            self._robot(robot_id)
        self.server = ViewServer(self.hubs, host, port)
        self.announce = announce
        self.connected = asyncio.Event()

    def _robot(self, robot_id: str) -> RemoteRobot:
        robot = self.robots.get(robot_id)
        if robot is None:
            hub = Hub(scene(self.model, None, f"mqtt {self.config.host}:{self.config.port}",
                            "odometry", robot_id=robot_id))
            self.hubs[robot_id] = hub
            robot = self.robots[robot_id] = RemoteRobot(robot_id, hub)
            for other in self.hubs.values():  # every page's robot list grows
                other.set_scene(other.scene)
        return robot

    def topics(self) -> list[str]:
        ids = self.robot_ids or ["+"]
        return [f"khepera/{robot_id}/{leaf}" for robot_id in ids for leaf in LEAVES]

    def receive(self, topic: str, payload: Any) -> None:
        parts = topic.split("/")
        if len(parts) != 3 or parts[0] != "khepera" or parts[2] not in LEAVES:
            return
        text = payload.decode("utf-8", "replace") if isinstance(payload, bytes | bytearray) \
            else str(payload)
        self._robot(parts[1]).receive(parts[2], text)

    async def run(self) -> None:
        """Serve the page and follow the telemetry until cancelled."""
        async with self.server:
            if self.announce is not None:
                self.announce(f"view: {self.server.url}")
            await self._follow()

    async def _follow(self) -> None:
        cfg = self.config
        backoff = BACKOFF_MIN_S
        while True:
            try:
                async with aiomqtt.Client(
                        cfg.host, cfg.port, username=cfg.username, password=cfg.password,
                        identifier=f"khepera-view-{os.getpid()}", tls_context=cfg.tls_context(),
                        tls_insecure=cfg.tls_insecure if cfg.tls else None,
                        keepalive=cfg.keepalive_s, timeout=2.0) as client:
                    for topic in self.topics():
                        await client.subscribe(topic, qos=0)
                    self.connected.set()
                    backoff = BACKOFF_MIN_S
                    log.info("MQTT view: following %s:%d", cfg.host, cfg.port)
                    async for message in client.messages:
                        self.receive(str(message.topic), message.payload)
            except aiomqtt.MqttError as exc:
                self.connected.clear()
                log.warning("MQTT view: %s; reconnecting in %.1f s", exc, backoff)
            await asyncio.sleep(backoff)
            backoff = min(BACKOFF_MAX_S, backoff * 2)

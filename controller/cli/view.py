"""`khepera view --mqtt URL [--robot-id ID …]`: the live page fed from MQTT telemetry.

Argument parsing only; the view is `controller.view.mqtt`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from controller.cli.app import app, run_async
from controller.experiments.errors import InputError


@app.command("view")
def view_cmd(
    mqtt: Annotated[str, typer.Option("--mqtt", help="mqtt://[user:pass@]host:port or "
                    "mqtts://… of the broker the robots publish telemetry to")],
    robot_id: Annotated[list[str] | None, typer.Option("--robot-id", help="robot to watch "
                        "(repeat for several; default: every robot that publishes)")] = None,
    view: Annotated[str, typer.Option("--view", help="serve the page on HOST:PORT")
                    ] = "127.0.0.1:8080",
    robot: Annotated[str, typer.Option("--robot", help="robot preset or JSON file (its IR "
                     "sensor layout is drawn)")] = "khepera2",
    ca_file: Annotated[Path | None, typer.Option("--mqtt-ca", help="CA file for TLS.")] = None,
) -> None:
    """Watch robots live in a browser, from their MQTT telemetry (`khepera run --mqtt`)."""
    from controller.telemetry import TelemetryConfig
    from controller.view.mqtt import MqttView
    from protocol import load_robot_model

    try:
        config = TelemetryConfig.from_url(mqtt, ca_file=str(ca_file) if ca_file else None)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    ids = list(robot_id or [])
    bad = [i for i in ids if not i or "/" in i or "+" in i or "#" in i]
    if bad:
        raise InputError(f"--robot-id {bad[0]!r}: must not be empty or hold / + #")
    page = MqttView(config, ids, view, load_robot_model(robot),
                    announce=lambda line: typer.echo(line, err=True))
    run_async(page.run())

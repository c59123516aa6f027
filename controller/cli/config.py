"""`khepera config check FILE`: validate a deployment config and print what takes effect."""

from __future__ import annotations

import json
import os
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from controller.behaviours import CAMERA_BEHAVIOURS
from controller.cli.app import app
from controller.config import (
    ENV_PREFIX,
    ConfigError,
    KheperaSettings,
    load_settings_with_sources,
    masked_dump,
    toml_line,
)

config_app = typer.Typer(name="config", help="Deployment configuration.", no_args_is_help=True)
app.add_typer(config_app)


class Format(StrEnum):
    table = "table"
    toml = "toml"


@config_app.command()
def check(
    file: Annotated[Path, typer.Argument(help="The TOML file, e.g. /etc/khepera/khepera.toml.")],
    output: Annotated[Format, typer.Option("--format", help="Print a table (with each value's "
                                           "source) or TOML.")] = Format.table,
) -> None:
    """Validate FILE (with KHEPERA_* variables applied); print it with secrets as ***."""
    try:
        settings, sources = load_settings_with_sources(file, {})
    except ConfigError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(1) from None
    data = masked_dump(settings)
    if output is Format.toml:
        typer.echo(to_toml(data), nl=False)
    else:
        table = Table("setting", "value", "source", title=f"effective configuration: {file}")
        for key, value in flatten(data):
            shown = "-" if value is None else str(value)
            source = sources.get(key, "default")
            if source == f"file {file}":  # the full path is in the title: name and line here
                line = toml_line(file, key)
                source = f"{file.name} line {line}" if line else file.name
            table.add_row(key, shown, source)
        Console(width=max(120, Console().width)).print(table)
    for warning in deployment_warnings(settings):
        typer.echo(f"warning: {warning}", err=True)
    typer.echo(f"ok: {file} is valid", err=True)


def deployment_warnings(settings: KheperaSettings) -> list[str]:
    """Things that validate but will surprise someone running on hardware."""
    notes = []
    if settings.port is None:
        notes.append("no port: `khepera run` will need --port or --sim")
    elif settings.port.startswith("/") and not Path(settings.port).exists():
        notes.append(f"{settings.port} does not exist now (adapter unplugged? udev rule?)")
    if settings.behaviour in CAMERA_BEHAVIOURS and settings.camera is None:
        notes.append(f"behaviour {settings.behaviour!r} needs a camera and none is set")
    if settings.mqtt.url and "@" in settings.mqtt.url.partition("://")[2]:
        notes.append("credentials in mqtt.url: prefer KHEPERA_MQTT__PASSWORD in an "
                     "EnvironmentFile readable only by the service")
    for name in sorted(os.environ):
        head = name[len(ENV_PREFIX):].partition("__")[0].lower()
        if name.upper().startswith(ENV_PREFIX) and head not in KheperaSettings.model_fields:
            notes.append(f"environment variable {name} is not a setting: ignored")
    return notes


def flatten(data: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    rows: list[tuple[str, Any]] = []
    for key, value in data.items():
        if isinstance(value, dict):
            rows.extend(flatten(value, f"{prefix}{key}."))
        else:
            rows.append((f"{prefix}{key}", value))
    return rows


def to_toml(data: dict[str, Any]) -> str:
    """Scalars first, then one `[table]` per nested model; unset values as comments."""
    lines: list[str] = []
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    for key, value in data.items():
        if key not in tables:
            lines.append(_toml_entry(key, value))
    for name, table in tables.items():
        lines.extend(["", f"[{name}]"])
        lines.extend(_toml_entry(key, value) for key, value in table.items())
    return "\n".join(lines) + "\n"


def _toml_entry(key: str, value: Any) -> str:
    if value is None:
        return f"# {key} = (unset)"
    if isinstance(value, bool):
        return f"{key} = {'true' if value else 'false'}"
    if isinstance(value, int | float):
        return f"{key} = {value!r}"
    return f"{key} = {json.dumps(str(value))}"  # a JSON string is a valid TOML basic string

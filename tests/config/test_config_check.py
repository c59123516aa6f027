"""`khepera config check FILE` through the Typer app: masking, sources, exit codes."""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from pathlib import Path

from typer.testing import CliRunner

from controller.cli import app
from controller.config import load_settings

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"
WriteToml = Callable[..., Path]
SECRET = "hunter2-Zq9"
URL_SECRET = "urlpass-Xy7"
WITH_SECRETS = f"""
port = "/dev/khepera"
baud = 38400

[mqtt]
url = "mqtt://bob:{URL_SECRET}@broker.lan:1883"
password = "{SECRET}"
"""


def check(*args: str, env: dict[str, str] | None = None) -> tuple[int, str, str]:
    result = CliRunner(env=env).invoke(app, ["config", "check", *args])
    return result.exit_code, result.stdout, result.stderr


def test_table_masks_secrets_and_names_sources(write_toml: WriteToml) -> None:
    path = write_toml(WITH_SECRETS)
    code, out, _ = check(str(path), env={"KHEPERA_BAUD": "19200"})
    assert code == 0
    assert SECRET not in out and URL_SECRET not in out
    rows = {line.split("│")[1].strip(): [c.strip() for c in line.split("│")[2:4]]
            for line in out.splitlines() if line.count("│") == 4}
    assert rows["mqtt.password"] == ["***", "khepera.toml line 7"]
    assert rows["mqtt.url"] == ["mqtt://bob:***@broker.lan:1883", "khepera.toml line 6"]
    assert rows["port"] == ["/dev/khepera", "khepera.toml line 2"]
    assert rows["baud"] == ["19200", "environment KHEPERA_BAUD"]
    assert rows["retries"] == ["2", "default"]


def test_toml_output_is_masked_and_reloads_to_the_same_settings(
    write_toml: WriteToml, tmp_path: Path,
) -> None:
    path = write_toml(WITH_SECRETS)
    code, out, err = check(str(path), "--format", "toml",
                           env={"KHEPERA_MQTT__PASSWORD": "from-env-pw"})
    assert code == 0, err
    assert "from-env-pw" not in out and SECRET not in out and URL_SECRET not in out
    data = tomllib.loads(out)
    assert data["mqtt"]["password"] == "***"
    assert (data["port"], data["baud"], data["behaviour"]) == ("/dev/khepera", 38400,
                                                                "wall-follow")
    # The printed file is itself a valid config (the masked password stands in for the real).
    again = tmp_path / "again.toml"
    again.write_text(out)
    reloaded = load_settings(again, {})
    assert reloaded.model_dump(exclude={"mqtt"}) == load_settings(path, {}).model_dump(
        exclude={"mqtt"})


def test_invalid_file_exits_1_naming_field_and_line(write_toml: WriteToml) -> None:
    path = write_toml('port = "/dev/khepera"\n[mqtt]\nrate_hz = 0\n')
    code, out, err = check(str(path))
    assert code == 1
    assert f"{path} line 3: mqtt.rate_hz: Input should be greater than 0" in err
    assert out == ""


def test_broken_toml_exits_1_naming_the_line(write_toml: WriteToml) -> None:
    path = write_toml('port = "/dev/khepera"\n\nbaud = 38400 38400\n')
    code, _, err = check(str(path))
    assert code == 1
    assert f"{path} line 3: not valid TOML" in err


def test_the_example_deploy_config_validates() -> None:
    example = DEPLOY / "khepera.toml"
    settings = load_settings(example, {})
    assert (settings.port, settings.baud, settings.robot) == ("/dev/khepera", 38400, "khepera2")
    assert (settings.camera, settings.behaviour) == ("/dev/video0", "wall-follow")
    assert settings.mqtt.url is None  # MQTT is commented out
    code, _, err = check(str(example))
    assert code == 0, err
    assert f"ok: {example} is valid" in err


def test_a_mistyped_top_level_variable_is_reported(write_toml: WriteToml) -> None:
    path = write_toml('port = "/dev/khepera"\n')
    code, _, err = check(str(path), env={"KHEPERA_BAUDRATE": "9600"})
    assert code == 0
    assert "environment variable KHEPERA_BAUDRATE is not a setting: ignored" in err

"""`load_settings`: precedence (file < env < CLI), nesting, path resolution, clear errors."""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Callable
from datetime import datetime
from pathlib import Path

import pytest

import protocol
from controller.config import ConfigError, load_settings, load_settings_with_sources, mask_url
from controller.telemetry import TelemetryConfig

WriteToml = Callable[..., Path]

LAYERED = """
port = "/dev/ttyS1"
baud = 9600
camera = "/dev/video2"
behaviour = "braitenberg"
robot_id = "from-file"

[mqtt]
url = "mqtt://broker.lan:1884"
rate_hz = 2.0
"""


@pytest.mark.parametrize(
    ("key", "env_name", "env_value", "cli_value", "file_value", "env_result"),
    [
        ("baud", "KHEPERA_BAUD", "19200", 57600, 9600, 19200),
        ("port", "KHEPERA_PORT", "/dev/ttyUSB3", "socket://127.0.0.1:4000", "/dev/ttyS1",
         "/dev/ttyUSB3"),
        ("camera", "KHEPERA_CAMERA", "1", "http://cam:8080/stream.mjpg", "/dev/video2", 1),
        ("robot_id", "KHEPERA_ROBOT_ID", "from-env", "from-cli", "from-file", "from-env"),
        ("mqtt.rate_hz", "KHEPERA_MQTT__RATE_HZ", "3.5", 7.0, 2.0, 3.5),
    ],
)
def test_cli_beats_env_beats_file(
    write_toml: WriteToml, monkeypatch: pytest.MonkeyPatch, key: str, env_name: str,
    env_value: str, cli_value: object, file_value: object, env_result: object,
) -> None:
    path = write_toml(LAYERED)

    def value(overrides: dict[str, object]) -> object:
        node: object = load_settings(path, overrides)
        for part in key.split("."):
            node = getattr(node, part)
        return node

    assert value({}) == file_value
    monkeypatch.setenv(env_name, env_value)
    assert value({}) == env_result
    assert value({key: cli_value}) == cli_value
    assert value({key: None}) == env_result  # an option not given does not clobber


def test_unset_fields_fall_back_to_defaults_and_sources_are_reported(
    write_toml: WriteToml, monkeypatch: pytest.MonkeyPatch,
) -> None:
    path = write_toml(LAYERED)
    monkeypatch.setenv("KHEPERA_BAUD", "19200")
    settings, sources = load_settings_with_sources(path, {"behaviour": "wall-follow"})
    assert (settings.retries, settings.reply_timeout_s, settings.robot) == (2, 0.2, "khepera2")
    assert settings.control_period_s is None  # the preset's period applies
    assert sources["port"] == f"file {path}"
    assert sources["baud"] == "environment KHEPERA_BAUD"
    assert sources["behaviour"] == "CLI option"
    assert "retries" not in sources


def test_nested_env_merges_with_the_file_table(
    write_toml: WriteToml, monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
) -> None:
    policy = tmp_path / "policy.npz"
    policy.write_bytes(b"x")
    path = write_toml(LAYERED)
    monkeypatch.setenv("KHEPERA_MQTT__USERNAME", "robot")
    monkeypatch.setenv("KHEPERA_MQTT__PASSWORD", "s3cret")
    monkeypatch.setenv("KHEPERA_MODELS__RL", str(policy))
    settings = load_settings(path, {"behaviour": "rl"})
    assert settings.mqtt.url == "mqtt://broker.lan:1884"  # the file's value survives the merge
    assert settings.mqtt.rate_hz == 2.0
    assert settings.mqtt.username == "robot"
    assert settings.mqtt.password is not None
    assert settings.mqtt.password.get_secret_value() == "s3cret"
    assert "s3cret" not in repr(settings)
    assert settings.models.rl == policy


def test_telemetry_options_build_the_mqtt_client_config(
    write_toml: WriteToml, monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
) -> None:
    ca = tmp_path / "ca.crt"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2",
                    "-subj", "/CN=test CA", "-keyout", "ca.key", "-out", "ca.crt"],
                   cwd=tmp_path, check=True, capture_output=True)  # from_url loads it
    path = write_toml('robot_id = "k7"\n[mqtt]\nurl = "mqtts://user1@broker.lan"\n'
                      'ca_file = "ca.crt"\nrate_hz = 4\n')
    monkeypatch.setenv("KHEPERA_MQTT__PASSWORD", "pw")
    settings = load_settings(path, {})
    assert settings.mqtt.url is not None
    config = TelemetryConfig.from_url(settings.mqtt.url, **settings.telemetry_options())
    assert (config.host, config.port, config.tls) == ("broker.lan", 8883, True)
    assert (config.username, config.password) == ("user1", "pw")  # URL user kept
    assert (config.robot_id, config.rate_hz, config.ca_file) == ("k7", 4.0, str(ca))


def test_relative_paths_are_relative_to_the_file(tmp_path: Path) -> None:
    conf = tmp_path / "etc"
    conf.mkdir()
    (conf / "efsm.pt").write_bytes(b"x")
    (conf / "models").mkdir()
    (conf / "models" / "policy.npz").write_bytes(b"x")
    preset = Path(protocol.__file__).parent / "presets" / "khepera1.json"
    shutil.copy(preset, conf / "my-robot.json")
    path = conf / "khepera.toml"
    path.write_text('robot = "my-robot.json"\nrecord = "runs/r.jsonl"\n[models]\n'
                    'rl = "models/policy.npz"\nefsm = "efsm.pt"\n')
    settings = load_settings(path, {})
    assert settings.robot == str(conf / "my-robot.json")
    assert settings.models.rl == conf / "models" / "policy.npz"
    assert settings.models.efsm == conf / "efsm.pt"
    assert settings.record == conf / "runs" / "r.jsonl"


def test_record_path_fills_in_the_start_time() -> None:
    settings = load_settings(None, {"record": "/var/lib/khepera/run-%Y%m%d-%H%M%S.jsonl"})
    when = datetime(2024, 5, 1, 12, 30, 5)
    assert settings.record_path(when) == Path("/var/lib/khepera/run-20240501-123005.jsonl")
    assert load_settings(None, {}).record_path(when) is None


def test_camera_index_and_sources() -> None:
    assert load_settings(None, {"camera": "0"}).camera == 0
    assert load_settings(None, {"camera": "/dev/video0"}).camera == "/dev/video0"
    with pytest.raises(ConfigError, match="camera: a V4L2 index is >= 0"):
        load_settings(None, {"camera": -1})


def test_mask_url_hides_only_the_password() -> None:
    assert mask_url("mqtt://bob:hunter2@host:1883") == "mqtt://bob:***@host:1883"
    assert mask_url("mqtt://host:1883") == "mqtt://host:1883"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('port = "/dev/khepera"\ncolour = "red"\n', r"line 2: colour: unknown setting"),
        ('[mqtt]\nurl = "mqtt://h"\nqos = 1\n', r"line 3: mqtt\.qos: unknown setting"),
        ('baud = "fast"\n', r"line 1: baud: Input should be a valid integer"),
        ('port = "/dev/k"\n\nbaud = 38401\n', r"line 3: baud: 38401 is not a rate"),
        ('[mqtt]\nrate_hz = -1\n', r"line 2: mqtt\.rate_hz: Input should be greater than 0"),
        ('version = 2\n', r"line 1: version: Input should be 1"),
        ('robot = "khepera9"\n', r"line 1: robot: unknown robot preset 'khepera9'"),
        ('behaviour = "dance"\n', r"line 1: behaviour: unknown behaviour 'dance'"),
        ('port = "http://robot"\n', r"line 1: port: URL scheme 'http' is not one pyserial"),
        ('[mqtt]\nurl = "http://broker"\n', r"line 2: mqtt\.url: must look like mqtt://"),
        ('[mqtt]\nurl = "mqtt://h"\nca_file = "/etc/hosts"\n', r"mqtt: ca_file set but TLS"),
        ('[mqtt]\nurl = "mqtt://h"\npassword = "x"\n', r"mqtt: password needs a username"),
        ('behaviour = "rl"\n', r"behaviour 'rl' needs models\.rl"),
        ('[models]\nrl = "missing.npz"\n', r"line 2: models\.rl: Path does not point to a file"),
    ],
)
def test_bad_values_name_the_field_file_and_line(
    write_toml: WriteToml, text: str, expected: str,
) -> None:
    path = write_toml(text)
    with pytest.raises(ConfigError, match=expected) as info:
        load_settings(path, {})
    assert str(path) in str(info.value)


def test_broken_toml_names_file_and_line(write_toml: WriteToml) -> None:
    path = write_toml('port = "/dev/khepera"\nbaud = 38400\nbehaviour = wall-follow\n')
    with pytest.raises(ConfigError, match=rf"{path} line 3: not valid TOML"):
        load_settings(path, {})


def test_unreadable_file_is_named(tmp_path: Path) -> None:
    missing = tmp_path / "nope.toml"
    with pytest.raises(ConfigError, match=rf"cannot read config file {missing}"):
        load_settings(missing, {})
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ConfigError, match=rf"cannot read config file {binary}"):
        load_settings(binary, {})


def test_bad_env_and_cli_values_name_their_source(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("KHEPERA_MQTT__RATE_HZ", "often")
    with pytest.raises(ConfigError, match=r"environment KHEPERA_MQTT__RATE_HZ: mqtt\.rate_hz"):
        load_settings(None, {})
    monkeypatch.delenv("KHEPERA_MQTT__RATE_HZ")
    with pytest.raises(ConfigError, match=r"CLI option: retries: Input should be less than"):
        load_settings(None, {"retries": 11})


def test_a_bad_password_is_not_echoed(write_toml: WriteToml) -> None:
    path = write_toml('[mqtt]\nurl = "mqtt://h"\nusername = "u"\npassword = 12345678\n')
    with pytest.raises(ConfigError, match=r"mqtt\.password") as info:
        load_settings(path, {})
    assert "12345678" not in str(info.value)


def test_camera_colours_from_a_toml_list_or_commas_in_the_environment(
        write_toml: WriteToml, monkeypatch: pytest.MonkeyPatch) -> None:
    path = write_toml('colours = ["red", "yellow", "green", "blue"]\n')
    assert load_settings(path).colours == ("red", "yellow", "green", "blue")
    monkeypatch.setenv("KHEPERA_COLOURS", "orange, cyan")
    assert load_settings(path).colours == ("orange", "cyan")
    monkeypatch.delenv("KHEPERA_COLOURS")
    assert load_settings(write_toml("")).colours is None  # unset: the default camera


@pytest.mark.parametrize(("text", "named"), [
    ('colours = ["red", "purple"]', "unknown colour 'purple'"),
    ('colours = ["red", "red"]', "names a colour twice"),
    ("colours = []", "at least one colour"),
])
def test_bad_camera_colours_are_named(write_toml: WriteToml, text: str, named: str) -> None:
    with pytest.raises(ConfigError, match=f"colours.*{named}"):
        load_settings(write_toml(text + "\n"))


def test_a_robots_rig_gets_the_configured_colours() -> None:
    from controller.config import KheperaSettings
    from controller.experiments.rigs import build_rig
    from controller.features import FeatureConfig, HueThreshold

    settings = KheperaSettings(port="/dev/null", colours=("red", "yellow", "blue"))
    rig = build_rig(None, settings, robot_given=False, seed=0, want_camera=False)
    assert rig.features == FeatureConfig(colours=("red", "yellow", "blue"))
    assert isinstance(rig.features.rule("yellow"), HueThreshold)  # not red by dominance
    default = build_rig(None, KheperaSettings(port="/dev/null"), False, 0, False)
    assert default.features is None  # the controller's default red, green and blue

"""What a deployment can set: the settings schema, its checks, and how secrets are shown.

The values come from `controller.config.sources`, which reads them and remembers where each one
came from. Environment variables (`KHEPERA_*`) nest with `__`: `KHEPERA_MQTT__PASSWORD`.
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Annotated, Any, Literal
from urllib.parse import urlsplit

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    FilePath,
    SecretStr,
    field_validator,
    model_validator,
)
from pydantic_settings import (
    BaseSettings,
    NoDecode,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
)

from controller.behaviours import BEHAVIOURS
from protocol.errors import KheperaError
from protocol.robot_model import RobotModelError, load_robot_model

VERSION: Literal[1] = 1
ENV_PREFIX = "KHEPERA_"
MASK = "***"
BAUD_RATES = (9600, 19200, 38400, 57600, 115200)  # what the robot's jumpers select
PYSERIAL_SCHEMES = ("socket", "rfc2217", "loop", "spy", "alt", "hwgrep", "cp2110")
MODEL_BEHAVIOURS = {"rl": "rl"}  # behaviour name -> the `models` entry it loads
# Keys whose relative paths in a TOML file are taken relative to the file's directory.
PATH_KEYS = ("record", "models.rl", "models.efsm", "mqtt.ca_file", "mqtt.cert_file",
             "mqtt.key_file")


class ConfigError(KheperaError, ValueError):
    """A configuration that cannot be read or does not validate; the message says where."""


class MqttSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")
    url: str | None = None  # mqtt://host[:port] or mqtts://host[:port]; None: no telemetry
    username: str | None = None
    password: SecretStr | None = None
    tls: bool = False  # implied by mqtts://
    ca_file: FilePath | None = None
    cert_file: FilePath | None = None
    key_file: FilePath | None = None
    tls_insecure: bool = False  # skip host name verification (self-signed brokers only)
    rate_hz: float = Field(default=5.0, gt=0, le=100)  # telemetry messages per second

    @field_validator("url")
    @classmethod
    def _url(cls, url: str | None) -> str | None:
        if url is None:
            return None
        parts = urlsplit(url)
        if parts.scheme not in ("mqtt", "mqtts") or not parts.hostname:
            raise ValueError(f"must look like mqtt://[user:pass@]host[:port], got {url!r}")
        try:
            parts.port  # noqa: B018  (raises on a port that is not a number in range)
        except ValueError:
            raise ValueError(f"{url!r} has an invalid port") from None
        return url

    @property
    def uses_tls(self) -> bool:
        return self.tls or (self.url or "").startswith("mqtts://")

    @model_validator(mode="after")
    def _consistent(self) -> MqttSettings:
        files = [n for n in ("ca_file", "cert_file", "key_file") if getattr(self, n) is not None]
        if files and not self.uses_tls:
            raise ValueError(f"{', '.join(files)} set but TLS is off: use an mqtts:// URL "
                             "or tls = true")
        if self.key_file is not None and self.cert_file is None:
            raise ValueError("key_file needs cert_file")
        url_user = urlsplit(self.url).username if self.url else None
        if self.password is not None and not (self.username or url_user):
            raise ValueError("password needs a username")
        return self


class ModelPaths(BaseModel):
    model_config = ConfigDict(extra="forbid")
    rl: FilePath | None = None  # a policy saved by `khepera rl train`
    efsm: FilePath | None = None  # an EFSM model saved by the EFSM trainer


class KheperaSettings(BaseSettings):
    """Everything a deployment sets. Units: seconds, hertz, baud."""

    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, env_nested_delimiter="__",
                                      env_ignore_empty=True, extra="forbid")

    version: Literal[1] = VERSION
    port: str | None = None  # /dev/khepera, a pty path or a pyserial URL (socket://host:port)
    baud: int = 38400
    reply_timeout_s: float = Field(default=0.2, gt=0, le=10)
    retries: int = Field(default=2, ge=0, le=10)
    robot: str = "khepera2"  # a preset name or a RobotModel JSON file
    camera: int | str | None = None  # V4L2 index, device path or stream URL
    # The camera's landmark colours, palette names (`protocol/palette.py`): a list in TOML,
    # commas in the environment (KHEPERA_COLOURS=red,yellow,green,blue). None: red, green and
    # blue, or in simulation the arena's. Set, they win over the arena's, as `robot` does.
    colours: Annotated[tuple[str, ...] | None, NoDecode] = None
    control_period_s: float | None = Field(default=None, gt=0, le=5)  # None: the preset's
    # After the port vanishes (adapter unplugged), wait this long for it to come back and carry
    # on; None: stop the run with an error (the default: a robot left alone is stopped).
    reconnect_s: float | None = Field(default=None, gt=0, le=3600)
    # Consecutive control steps whose exchange failed after the driver's retries that end a
    # run (a single failed step is skipped; see controller/loop.py).
    max_failed_steps: int = Field(default=5, ge=1, le=1000)
    behaviour: str = "wall-follow"
    robot_id: str = Field(default="khepera", pattern=r"^[A-Za-z0-9_.-]+$")
    record: Path | None = None  # strftime codes allowed: run-%Y%m%d-%H%M%S.jsonl
    mqtt: MqttSettings = MqttSettings()
    models: ModelPaths = ModelPaths()

    @field_validator("port")
    @classmethod
    def _port(cls, port: str | None) -> str | None:
        if port is None:
            return None
        port = port.strip()
        if not port:
            raise ValueError("must not be empty")
        scheme, sep, _ = port.partition("://")
        if sep and scheme not in PYSERIAL_SCHEMES:
            raise ValueError(f"URL scheme {scheme!r} is not one pyserial opens; use a device "
                             f"path or one of {', '.join(s + '://' for s in PYSERIAL_SCHEMES)}")
        return port

    @field_validator("baud")
    @classmethod
    def _baud(cls, baud: int) -> int:
        if baud not in BAUD_RATES:
            raise ValueError(f"{baud} is not a rate the robot's jumpers select: "
                             f"{', '.join(map(str, BAUD_RATES))}")
        return baud

    @field_validator("robot")
    @classmethod
    def _robot(cls, robot: str) -> str:
        try:
            load_robot_model(robot)
        except RobotModelError as exc:
            raise ValueError(str(exc)) from None
        return robot

    @field_validator("camera")
    @classmethod
    def _camera(cls, camera: int | str | None) -> int | str | None:
        if isinstance(camera, str):
            camera = camera.strip()
            if not camera:
                raise ValueError("must not be empty; leave it out for no camera")
            if camera.isdigit():
                camera = int(camera)
        if isinstance(camera, int) and camera < 0:
            raise ValueError(f"a V4L2 index is >= 0, got {camera}")
        return camera

    @field_validator("colours", mode="before")
    @classmethod
    def _colours(cls, colours: object) -> object:
        """Checked as the camera will read them (`FeatureConfig.named`)."""
        if colours is None or not isinstance(colours, str | list | tuple):
            return colours  # None, or a type error pydantic names
        from controller.features import FeatureConfig

        return FeatureConfig.named(colours).colours

    @field_validator("behaviour")
    @classmethod
    def _behaviour(cls, name: str) -> str:
        known = sorted({*BEHAVIOURS, *MODEL_BEHAVIOURS})
        if name not in known:
            raise ValueError(f"unknown behaviour {name!r}; behaviours: {', '.join(known)}")
        return name

    @model_validator(mode="after")
    def _models_present(self) -> KheperaSettings:
        needed = MODEL_BEHAVIOURS.get(self.behaviour)
        if needed is not None and getattr(self.models, needed) is None:
            raise ValueError(f"behaviour {self.behaviour!r} needs models.{needed} "
                             f"(env {ENV_PREFIX}MODELS__{needed.upper()})")
        return self

    def record_path(self, now: datetime | None = None) -> Path | None:
        """The recording path with strftime codes filled in, so each (re)start gets a file."""
        if self.record is None:
            return None
        return Path((now or datetime.now()).strftime(str(self.record)))

    def telemetry_options(self) -> dict[str, object]:
        """Keyword arguments for `TelemetryConfig.from_url(settings.mqtt.url, **options)`.

        Only what is set, so a user name in the URL is not overwritten by an unset field.
        """
        m = self.mqtt
        options: dict[str, object] = {"robot_id": self.robot_id, "rate_hz": m.rate_hz}
        if m.username is not None:
            options["username"] = m.username
        if m.password is not None:
            options["password"] = m.password.get_secret_value()
        if m.uses_tls:
            options["tls"] = True
        for name in ("ca_file", "cert_file", "key_file"):
            if (value := getattr(m, name)) is not None:
                options[name] = str(value)
        if m.tls_insecure:
            options["tls_insecure"] = True
        return options

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        # `controller.config.sources` merges CLI options > environment > TOML itself (it has to
        # know each value's source anyway) and passes the result in: nothing is read here.
        return (init_settings,)


def masked_dump(settings: KheperaSettings) -> dict[str, Any]:
    """The settings as plain data with every secret shown as `***` (for printing and logs)."""
    data = settings.model_dump(mode="json")  # SecretStr already dumps as "**********"
    mqtt = data["mqtt"]
    if mqtt["password"] is not None:
        mqtt["password"] = MASK
    if mqtt["url"] is not None:
        mqtt["url"] = mask_url(mqtt["url"])
    return data


def mask_url(url: str) -> str:
    """`mqtt://user:secret@host` -> `mqtt://user:***@host`."""
    parts = urlsplit(url)
    if parts.password is None:
        return url
    user = parts.username or ""
    host = parts.netloc.rpartition("@")[2]
    return parts._replace(netloc=f"{user}:{MASK}@{host}").geturl()

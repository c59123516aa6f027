"""Sensor-motor recordings: one versioned JSON-lines format, appended and flushed every step.

Line 1 is the header (`format`, `version`, the robot model, the period, free metadata); then one
`step` line per control step; a clean end adds an `end` line with the loop summary. A run killed
mid-write leaves at most an unterminated last line: loading tolerates it and reports it
(`Recording.truncated`). Anything else that does not parse is an error naming the line.

A write that fails mid-run (disk full, the medium gone) raises `RecordingWriteFailed` from
`on_step`: the lines already flushed stay, loadable, and the control loop ends the run through
its exit path (motors stopped, summary).
"""

from __future__ import annotations

import base64
import contextlib
import logging
import os
import zlib
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from controller.files import check_header, file_header, sniff_format, wrong_kind
from controller.loop import LoopSummary, StepRecord
from drivers.base import Frame
from drivers.replay import ReplayRobot, ReplayStep
from protocol.datafiles import parse_json, validation_message
from protocol.errors import KheperaError
from protocol.files import OutputError, reason
from protocol.palette import PALETTE_NAMES
from protocol.robot_model import RobotModel

log = logging.getLogger(__name__)

FORMAT = "khepera-recording"
VERSION = 1


class RecordingError(KheperaError, ValueError):
    """A recording that cannot be read (wrong format or version, a damaged line) or written."""


class RecordingWriteFailed(RecordingError, OutputError):
    """The recording could not be written on (disk full, ...); what was flushed is kept."""


class Header(BaseModel):
    model_config = ConfigDict(extra="forbid")
    format: Literal["khepera-recording"]
    version: int
    created: str
    robot: RobotModel
    period_s: float = Field(gt=0)
    meta: dict[str, Any] = Field(default_factory=dict)


class FrameData(BaseModel):
    model_config = ConfigDict(extra="forbid")
    h: int = Field(gt=0)
    w: int = Field(gt=0)
    zlib_b64: str

    # Checked on load, so a damaged frame is reported with its line, not mid-replay.
    @model_validator(mode="after")
    def _decodes(self) -> FrameData:
        try:
            raw = zlib.decompress(base64.b64decode(self.zlib_b64, validate=True))
        except (ValueError, zlib.error) as exc:
            raise ValueError(f"frame does not decode ({exc})") from None
        if len(raw) != self.h * self.w * 3:
            raise ValueError(f"frame holds {len(raw)} bytes, {self.h}x{self.w} RGB needs "
                             f"{self.h * self.w * 3}")
        return self

    def decode(self) -> Frame:
        raw = zlib.decompress(base64.b64decode(self.zlib_b64))
        return np.frombuffer(raw, dtype=np.uint8).reshape(self.h, self.w, 3).copy()


# docs/protocol.md: proximity readings are 10-bit, 0..1023.
Proximity = Annotated[int, Field(ge=0, le=1023)]


class StepLine(BaseModel):
    """One control step. `camera` maps colour → (pixel count, centroid x, centroid y)."""

    model_config = ConfigDict(extra="forbid")
    kind: Literal["step"] = "step"
    step: int = Field(ge=0)
    t: float
    prox: tuple[Proximity, Proximity, Proximity, Proximity, Proximity, Proximity, Proximity,
                Proximity]
    enc: tuple[int, int]
    pose: tuple[float, float, float]  # odometry x mm, y mm, heading rad
    dist: float  # path length mm
    cmd: tuple[int, int]
    behaviour: str
    phase: str
    missed: int = Field(ge=0)
    camera: dict[str, tuple[int, float, float]] | None = None
    frame: FrameData | None = None


class EndLine(BaseModel):
    model_config = ConfigDict(extra="forbid")
    kind: Literal["end"] = "end"
    summary: dict[str, Any]


@dataclass
class Recording:
    path: Path
    header: Header
    steps: list[StepLine]
    end: EndLine | None
    truncated: bool  # the last line was cut short (a killed run) and was dropped

    @property
    def model(self) -> RobotModel:
        return self.header.robot


class RecordingWriter:
    """A `StepObserver` that writes a recording. Each step is one flushed line."""

    def __init__(self, path: str | Path, model: RobotModel, period_s: float,
                 meta: dict[str, Any] | None = None, frames: bool = False) -> None:
        self.path = Path(path)
        self.frames = frames
        self.steps_written = 0
        header = Header(**file_header(FORMAT, VERSION),
                        created=datetime.now(UTC).isoformat(timespec="seconds"),
                        robot=model, period_s=period_s, meta=meta or {})
        try:
            self._file: IO[str] | None = self.path.open("w", encoding="utf-8")
        except OSError as exc:
            raise RecordingError(f"cannot create recording {self.path}: {reason(exc)}") from None
        self._write(header.model_dump_json())

    def _write(self, line: str) -> None:
        if self._file is None:
            raise RecordingError(f"recording {self.path} is already closed")
        try:
            self._file.write(line + "\n")
            self._file.flush()  # a killed process keeps everything up to this line
        except OSError as exc:
            self._abandon()
            raise RecordingWriteFailed(
                f"recording {self.path}: {reason(exc)}; stopped after {self.steps_written} "
                "steps, which are kept", self.path) from None

    def _abandon(self) -> None:
        """Let go of the file without another write: a part-written line stays, and loading
        drops it as it drops the last line of a killed run."""
        file, self._file = self._file, None
        if file is not None:
            # close() flushes the failed tail again (and fails again) but closes the file anyway.
            with contextlib.suppress(OSError):
                file.close()

    def on_step(self, record: StepRecord) -> None:
        obs = record.obs
        camera = None
        if obs.camera is not None:
            camera = {c: (b.count, round(b.cx, 4), round(b.cy, 4))
                      for c, b in obs.camera.blobs.items()}
        frame = None
        if self.frames and obs.frame is not None:
            h, w = obs.frame.shape[:2]
            packed = base64.b64encode(zlib.compress(obs.frame.tobytes(), 1)).decode("ascii")
            frame = FrameData(h=h, w=w, zlib_b64=packed)
        line = StepLine(step=obs.step, t=round(obs.time, 6), prox=obs.proximity,
                        enc=obs.encoders, pose=(obs.pose.x, obs.pose.y, obs.pose.theta),
                        dist=obs.distance_mm, cmd=(record.command.left, record.command.right),
                        behaviour=record.behaviour, phase=record.phase, missed=record.missed,
                        camera=camera, frame=frame)
        self._write(line.model_dump_json(exclude_none=True))
        self.steps_written += 1

    def on_end(self, summary: LoopSummary) -> None:
        if self._file is None:
            return
        self._write(EndLine(summary=asdict(summary)).model_dump_json())
        self.close()

    def close(self) -> None:
        if self._file is not None:
            try:
                os.fsync(self._file.fileno())
                self._file.close()
            except OSError as exc:
                self._abandon()
                raise RecordingWriteFailed(f"recording {self.path}: {reason(exc)} while "
                                           "closing it", self.path) from None
            self._file = None


def load_recording(path: str | Path) -> Recording:
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RecordingError(f"cannot read recording {path}: {reason(exc)}") from None
    other = sniff_format(path)
    if other is not None and other != FORMAT:
        raise RecordingError(wrong_kind(path, other, FORMAT))
    lines = data.split(b"\n")
    unterminated = lines.pop()  # b"" when the file ends with a newline
    if not lines and not unterminated:
        raise RecordingError(f"{path}: empty file, not a recording")
    header = _header(path, lines[0] if lines else unterminated)
    steps: list[StepLine] = []
    end: EndLine | None = None
    for number, raw in enumerate(lines[1:], start=2):
        if end is not None:
            raise RecordingError(f"{path}, line {number}: data after the end line")
        item = _parse(path, number, raw)
        if isinstance(item, EndLine):
            end = item
        else:
            steps.append(item)
    truncated = False
    if unterminated and lines:
        try:
            item = _parse(path, len(lines) + 1, unterminated)
        except RecordingError:
            truncated = True
            log.warning("%s: last line cut short (run killed?); %d complete steps kept",
                        path, len(steps))
        else:
            if isinstance(item, EndLine):
                end = item
            else:
                steps.append(item)
    return Recording(path, header, steps, end, truncated)


def _header(path: Path, raw: bytes) -> Header:
    try:
        obj = parse_json(raw, f"{path}, line 1", RecordingError)
    except RecordingError as exc:
        raise RecordingError(f"{exc}; not a recording") from None
    check_header(obj, path, FORMAT, VERSION, RecordingError)
    try:
        return Header.model_validate(obj)
    except ValidationError as exc:
        raise RecordingError(validation_message(exc, f"{path}, line 1")) from None


def _parse(path: Path, number: int, raw: bytes) -> StepLine | EndLine:
    obj = parse_json(raw, f"{path}, line {number}", RecordingError)
    try:
        if isinstance(obj, dict) and obj.get("kind") == "end":
            return EndLine.model_validate(obj)
        line = StepLine.model_validate(obj)
    except ValidationError as exc:
        raise RecordingError(validation_message(exc, f"{path}, line {number}")) from None
    if line.camera is not None and set(line.camera) - set(PALETTE_NAMES):
        raise RecordingError(f"{path}, line {number}: unknown camera colours "
                             f"{sorted(set(line.camera) - set(PALETTE_NAMES))} (known: "
                             f"{', '.join(PALETTE_NAMES)})")
    return line


def replay_robot(recording: Recording, realtime: bool = False) -> ReplayRobot:
    """A driver that plays the recording's sensor stream back as if live."""
    steps = [ReplayStep(s.t, tuple(s.prox), s.enc, s.frame.decode() if s.frame else None)
             for s in recording.steps]
    return ReplayRobot(recording.model, steps, realtime=realtime)

"""The branching-point dataset: a versioned JSON file, written atomically, validated on load."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from controller.files import check_header, sniff_format, write_text_atomic, wrong_kind
from protocol.datafiles import read_json_file, validation_message
from protocol.errors import KheperaError
from protocol.palette import initial

FORMAT = "khepera-efsm-dataset"
VERSION = 1

FloatArray = npt.NDArray[np.float64]


class DatasetError(KheperaError, ValueError):
    """A dataset file is missing, damaged, of another version, or holds out-of-range values."""


class BranchingPoint(BaseModel):
    """One decision point: what was seen, how far from the previous one, what was decided."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    s: tuple[float, ...] = Field(min_length=1, description="sensory vector, each in [0, 1]")
    d: float = Field(ge=0.0, le=1.0, description="distance since the previous BP / d_max")
    a: Literal[0, 1] = Field(description="decision: 0 wall-bound, 1 object-bound")
    state: str | None = Field(default=None, description="true EFSM state, when known")
    pose: tuple[float, float, float] | None = Field(default=None, description="x mm, y mm, rad")

    @model_validator(mode="after")
    def _unit_interval(self) -> BranchingPoint:
        for i, v in enumerate(self.s):
            if not 0.0 <= v <= 1.0 or not np.isfinite(v):
                raise ValueError(f"s[{i}] = {v} is outside [0, 1]")
        return self


class DatasetMeta(BaseModel):
    """What is needed to interpret the numbers (units, thresholds) and to reproduce the run."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    source: str = Field(description="e.g. 'sim:efsm', 'serial:/dev/ttyUSB0', 'synthetic:chapter'")
    seed: int | None = None
    d_max_mm: float = Field(default=1.0, gt=0, description="d = distance_mm / d_max_mm")
    channels: tuple[str, ...] = ("red", "green", "blue")
    observed_level: float = Field(default=0.5, gt=0, le=1, description="s of 'observed'")
    reached_level: float = Field(default=1.0, gt=0, le=1, description="s of 'reached'")
    symbol_tolerance: float = Field(default=0.2, gt=0, le=0.5)
    notes: dict[str, Any] = Field(default_factory=dict)
    # On-line exploration (`controller.efsm.explore.online`): why it ended, how many BPs, and
    # its record (policy, stopping rule, training rounds, the prequential curve).
    stopped_by: Literal["rule", "budget"] | None = None
    branching_points: int | None = Field(default=None, ge=0)
    exploration: dict[str, Any] | None = None

    @field_validator("channels")
    @classmethod
    def _distinct_letters(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        letters = [initial(c) for c in value]
        if not value or len(set(letters)) != len(letters) or "E" in letters:
            raise ValueError(f"channels {list(value)} give the symbol letters {letters}: "
                             "expected at least one, all different, none 'E' (unclear)")
        return value


class EfsmDataset(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    format: Literal["khepera-efsm-dataset"] = "khepera-efsm-dataset"
    version: int = VERSION
    meta: DatasetMeta
    points: tuple[BranchingPoint, ...]

    @model_validator(mode="after")
    def _consistent(self) -> EfsmDataset:
        if self.version != VERSION:
            raise ValueError(f"version {self.version} is not supported (expected {VERSION})")
        n_s = len(self.meta.channels)
        for i, p in enumerate(self.points):
            if len(p.s) != n_s:
                raise ValueError(f"points[{i}].s has {len(p.s)} values, channels has {n_s}")
        return self

    @property
    def n_s(self) -> int:
        return len(self.meta.channels)

    def __len__(self) -> int:
        return len(self.points)

    def inputs(self) -> FloatArray:
        """(N, n_s + 2): the rows x_t = (s_t, d_t, a_t)."""
        return np.array([[*p.s, p.d, float(p.a)] for p in self.points], dtype=np.float64)

    def training_pairs(self) -> tuple[FloatArray, FloatArray]:
        """Inputs x_0..x_{N−2} and targets y_t = (s_{t+1}, d_{t+1}); needs N ≥ 2."""
        if len(self.points) < 2:
            raise DatasetError(f"a dataset needs at least 2 branching points, has {len(self)}")
        x = self.inputs()
        return x[:-1], x[1:, : self.n_s + 1]

    def with_points(self, points: list[BranchingPoint], **notes: Any) -> EfsmDataset:
        meta = self.meta.model_copy(update={"notes": {**self.meta.notes, **notes}})
        return EfsmDataset(meta=meta, points=tuple(points))


def save_dataset(dataset: EfsmDataset, path: str | Path) -> None:
    """Write atomically: a reader sees the old file or the new one, never half of one."""
    write_text_atomic(Path(path), dataset.model_dump_json(indent=1))


def load_dataset(path: str | Path) -> EfsmDataset:
    path = Path(path)
    other = sniff_format(path)
    if other is not None and other != FORMAT:
        raise DatasetError(wrong_kind(path, other, FORMAT))
    raw = read_json_file(path, DatasetError, "dataset")
    check_header(raw, path, FORMAT, VERSION, DatasetError)
    try:
        return EfsmDataset.model_validate(raw)
    except ValidationError as e:
        raise DatasetError(validation_message(e, str(path))) from None

"""Output symbols and datasets of ten landmark colours: one letter per colour, goals by name,
and channels whose letters would clash refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from controller.efsm.data.dataset import DatasetError, DatasetMeta, load_dataset
from controller.efsm.data.symbols import UNCLEAR, SymbolScheme, parse_goal
from controller.efsm.explore.detector import DetectorConfig, intensity
from controller.features import PALETTE_CONFIG, extract_features
from protocol.palette import PALETTE_NAMES

TEN = SymbolScheme(channels=PALETTE_NAMES)


def test_ten_colours_ten_letters() -> None:
    assert [TEN.short(i, True) for i in range(10)] == list("ROYLGCABVM")
    assert [TEN.short(i, False) for i in range(10)] == [c + "o" for c in "ROYLGCABVM"]
    assert SymbolScheme().short(0, False) == "Ro"  # the chapter's labels, unchanged
    s = np.zeros(10)
    s[1] = 1.0
    assert TEN.symbol(s) == "O" and TEN.long("O") == "orange reached"
    s[1] = 0.5
    assert TEN.symbol(s) == "Oo" and TEN.long("Oo") == "orange observed"
    s[8] = 0.45
    assert TEN.symbol(s) == UNCLEAR  # two colours alike: unclear
    rows = np.eye(10)
    assert list(TEN.symbols(rows)) == list("ROYLGCABVM")
    assert parse_goal("magenta-reached", TEN).symbol == "M"
    assert parse_goal("Ao", TEN).symbol == "Ao"
    assert np.array_equal(TEN.prototype("C"), rows[5])


def test_the_detector_gives_one_value_per_camera_colour() -> None:
    frame = np.full((60, 80, 3), 120, dtype=np.uint8)
    frame[:, :10] = (30, 150, 210)  # 600 azure pixels: reached
    cam = extract_features(frame, PALETTE_CONFIG)
    s = intensity(cam, DetectorConfig())
    assert len(s) == 10 and TEN.symbol(s) == "A"


@pytest.mark.parametrize("channels", [("red", "rose"), ("red", "red"), ("extra",), ()])
def test_channels_whose_letters_clash_are_refused(channels: tuple[str, ...]) -> None:
    with pytest.raises(ValidationError, match="symbol letters"):
        DatasetMeta(source="x", channels=channels)
    if channels:
        with pytest.raises(ValueError, match="symbol letters"):
            SymbolScheme(channels=channels)


def test_a_dataset_with_clashing_channels_is_named(tmp_path: Path) -> None:
    path = tmp_path / "d.json"
    path.write_text(json.dumps({
        "format": "khepera-efsm-dataset", "version": 1,
        "meta": {"source": "x", "channels": ["blue", "black"]},
        "points": [{"s": [0.5, 0.0], "d": 0.1, "a": 0}]}))
    with pytest.raises(DatasetError, match=r"d\.json.*symbol letters"):
        load_dataset(path)

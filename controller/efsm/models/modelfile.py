"""Trained models on disk: a versioned torch file (weights only), written atomically.

Loading looks at the file before torch does: a file that is not a PyTorch archive, or is one of
our other formats (an RL model, a dataset), is one line saying so, and torch only ever unpickles
with `weights_only=True`.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import torch
from pydantic import ValidationError

from controller.efsm.data.dataset import EfsmDataset
from controller.efsm.models.elman import ElmanNet
from controller.efsm.models.gru import GruNet
from controller.efsm.models.heads import LEVELS
from controller.efsm.models.train import make_model
from controller.files import (
    TORCH,
    ModelFileError,
    check_header,
    file_header,
    sniff_format,
    write_bytes_atomic,
    wrong_kind,
)
from protocol.datafiles import validation_message

FORMAT = "khepera-efsm-model"
VERSION = 1

Model = ElmanNet | GruNet

__all__ = ["FORMAT", "VERSION", "Model", "ModelFileError", "load_model", "save_model"]


def save_model(model: Model, path: str | Path, data: EfsmDataset,
               train_info: dict[str, float | int] | None = None) -> None:
    """The training data travel with the model (a few kB): evaluation trains the baselines on
    exactly the same points, and the symbol levels and d_max stay with the weights."""
    blob = {
        **file_header(FORMAT, VERSION), "kind": model.kind,
        "config": model.config.to_dict(), "state": model.state_dict(),
        "data": data.model_dump_json(), "train": dict(train_info or {}),
    }
    buf = io.BytesIO()
    torch.save(blob, buf)
    write_bytes_atomic(Path(path), buf.getvalue())


def load_model(path: str | Path) -> tuple[Model, EfsmDataset, dict[str, Any]]:
    """The model, the data it was trained on, and its training numbers."""
    path = Path(path)
    if not path.exists():
        raise ModelFileError(f"{path}: no such model file")
    if path.is_dir():
        raise ModelFileError(f"{path}: is a folder, not a model file")
    found = sniff_format(path)
    if found is None:
        raise ModelFileError(f"{path}: not a readable model file (not a PyTorch archive)")
    if found not in (FORMAT, TORCH):  # TORCH: a torch file; its header says what it holds
        raise ModelFileError(wrong_kind(path, found, FORMAT))
    try:
        blob = torch.load(path, weights_only=True)
    except Exception as e:
        # A damaged zip can break torch's deserialiser in any way (AssertionError, IndexError,
        # KeyError, UnpicklingError with a page of advice, ...); whatever it raises, the user's
        # answer is the same: the file is bad. The first line of the reason is enough.
        first = str(e).strip().splitlines()[0][:120] if str(e).strip() else ""
        raise ModelFileError(f"{path}: not a readable model file "
                             f"({type(e).__name__}{': ' + first if first else ''})") from None
    check_header(blob, path, FORMAT, VERSION, ModelFileError)
    try:
        cfg = blob["config"]
        # files from before the output heads hold the chapter's sigmoid one
        levels = cfg.get("levels", LEVELS)
        model = make_model(str(blob["kind"]), int(cfg["n_s"]), int(cfg["hidden"]), seed=0,
                           head=cfg.get("head", "sigmoid"),
                           levels=(float(levels[0]), float(levels[1])))
        model.load_state_dict(blob["state"])
        data = EfsmDataset.model_validate_json(blob["data"])
    except ValidationError as e:
        raise ModelFileError(validation_message(e, f"{path}: training data")) from None
    except (KeyError, TypeError, ValueError, RuntimeError) as e:
        raise ModelFileError(f"{path}: damaged model file ({e})") from None
    return model, data, dict(blob.get("train", {}))

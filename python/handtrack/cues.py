"""Image-cue helpers around the compiled core: saving and loading skin models.

A SkinModel is its log-likelihood-ratio table over (Cr, Cb) bins, so an .npz
with that one array (plus a format tag) is the whole model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._core import SkinModel

SKIN_MODEL_FORMAT = "handtrack-skin/1"


def save_skin_model(path: str | Path, model: SkinModel) -> None:
    """Write `model` to an .npz file: `table` (bins, bins) float32, `format`."""
    np.savez(path, table=model.table, format=np.array(SKIN_MODEL_FORMAT))


def load_skin_model(path: str | Path) -> SkinModel:
    """Read a model written by save_skin_model."""
    with np.load(path, allow_pickle=False) as data:
        fmt = str(data["format"]) if "format" in data else None
        if fmt != SKIN_MODEL_FORMAT:
            raise ValueError(f"{path}: expected format {SKIN_MODEL_FORMAT!r}, got {fmt!r}")
        return SkinModel.from_table(data["table"])

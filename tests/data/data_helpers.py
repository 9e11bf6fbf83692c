"""Shared helpers for the data tests: the real sample and small trees built from it."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import numpy as np

SAMPLE = Path(__file__).resolve().parents[1] / "fixtures" / "handovers_rpl_sample" / "handover_sample"
FILES = ("Wrench_giver_saved.csv", "Wrench_taker_saved.csv", "Wrench_interaction_saved.csv")


def sample_table(name: str) -> np.ndarray:
    """(801, 6) table of one of the sample's wrench files, read independently of gripmpc (np.loadtxt)."""
    return np.loadtxt(SAMPLE / name, delimiter=",", skiprows=1)


def sample_grips() -> tuple[np.ndarray, np.ndarray]:
    """(giver, taker) grip [N] of the sample: −Fz of the handle sensors."""
    return -sample_table("Wrench_giver_saved.csv")[:, 2], -sample_table("Wrench_taker_saved.csv")[:, 2]


def copy_sample(dest: Path, rows: slice | None = None) -> Path:
    """Copy the sample's wrench files into ``dest`` (optionally only the data rows ``rows``)."""
    dest.mkdir(parents=True, exist_ok=True)
    for name in FILES:
        if rows is None:
            shutil.copy(SAMPLE / name, dest / name)
        else:
            lines = (SAMPLE / name).read_text().splitlines()
            dest.joinpath(name).write_text("\n".join([lines[0], *lines[1:][rows]]) + "\n")
    return dest


def zip_folder(folder: Path, zip_path: Path, inner: str) -> Path:
    """Zip the files of ``folder`` under ``inner/`` in ``zip_path``."""
    with zipfile.ZipFile(zip_path, "w") as zf:
        for f in sorted(folder.iterdir()):
            zf.write(f, f"{inner}/{f.name}")
    return zip_path

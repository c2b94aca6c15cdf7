"""Where the ASP models that ship with the project live (no torch import: the CLI asks at start-up)."""

from __future__ import annotations

from pathlib import Path

SHIPPED_MODELS_DIR = Path(__file__).resolve().parent / "models"  # trained on the simulated cell, in the repo


def shipped_model_path(name: str = "sim_fm") -> Path:
    """A model that ships with the project: sim_fm (actively learned, the default policy), sim_im (its
    initial model), sim_plain (one plain fit on the same data)."""
    return SHIPPED_MODELS_DIR / f"{name}.pt"

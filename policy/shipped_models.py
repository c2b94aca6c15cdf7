"""Where the ASP models that ship with the project live (no torch import: the CLI asks at start-up)."""

from __future__ import annotations

from pathlib import Path

SHIPPED_MODELS_DIR = Path(__file__).resolve().parent / "models"  # trained on the simulated cell, in the repo


# the cell's default learned policy: of the shipped models, the one that did best on held-out sim scenes
DEFAULT_POLICY_MODEL = "sim_plain"


def shipped_model_path(name: str = DEFAULT_POLICY_MODEL) -> Path:
    """A model that ships with the project: sim_plain (one plain fit, the default policy), sim_im and sim_fm
    (active learning's initial and final models on the same data)."""
    return SHIPPED_MODELS_DIR / f"{name}.pt"

"""Where the ASP models that ship with the project live (no torch import: the CLI asks at start-up)."""

from __future__ import annotations

from pathlib import Path

SHIPPED_MODELS_DIR = Path(__file__).resolve().parent / "models"  # trained on the simulated cell, in the repo


# the cell's default learned policy: the shipped model that chose best on held-out simulated piles
# (docs/benchmarks.md gives the figures)
DEFAULT_POLICY_MODEL = "sim_fm"


def shipped_model_path(name: str = DEFAULT_POLICY_MODEL) -> Path:
    """A model that ships with the project: sim_im and sim_fm, active learning's initial and final models
    on the simulated cell's data (sim_fm is the default policy)."""
    return SHIPPED_MODELS_DIR / f"{name}.pt"

"""Where the ASP models that ship with the project live (no torch import: the CLI asks at start-up)."""

from __future__ import annotations

from pathlib import Path

SHIPPED_MODELS_DIR = Path(__file__).resolve().parent / "models"  # trained on the simulated cell, in the repo


# the cell's default learned policy: of the shipped models, the one that did best on held-out sim piles (on 126
# piles none had seen, its top grasp's dl worked in 87 %, sim_plain's in 72 %, the best FGE one's in 75 %)
DEFAULT_POLICY_MODEL = "sim_fm"


def shipped_model_path(name: str = DEFAULT_POLICY_MODEL) -> Path:
    """A model that ships with the project: sim_plain (one plain fit), sim_im and sim_fm (active learning's
    initial and final models on the same data; sim_fm is the default policy)."""
    return SHIPPED_MODELS_DIR / f"{name}.pt"

"""Physical facts about the cell that every backend shares (built from the cell config)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class BinGeometry:
    """The parts bin: an axis-aligned box in the cell frame; its floor is the cell's z = floor_z_m."""

    center_x_m: float = 0.45  # centre of the floor in the cell frame
    center_y_m: float = 0.0
    size_x_m: float = 0.40  # inside the walls, along cell x
    size_y_m: float = 0.44  # ... and along cell y
    floor_z_m: float = 0.0
    wall_height_m: float = 0.12  # rim above the floor

    def interior_xy(self, margin_m: float) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the bin shrunk by `margin_m` from its walls."""
        return (
            self.center_x_m - self.size_x_m / 2 + margin_m,
            self.center_x_m + self.size_x_m / 2 - margin_m,
            self.center_y_m - self.size_y_m / 2 + margin_m,
            self.center_y_m + self.size_y_m / 2 - margin_m,
        )

    def contains_xy(self, x_m: float, y_m: float, margin_m: float = 0.0) -> bool:
        return (
            abs(x_m - self.center_x_m) <= self.size_x_m / 2 - margin_m
            and abs(y_m - self.center_y_m) <= self.size_y_m / 2 - margin_m
        )


@dataclass(frozen=True)
class GripperGeometry:
    """Two parallel fingers. Opening is the gap between the open fingers, along the closing direction."""

    opening_m: float = 0.040
    finger_width_m: float = 0.012  # across the closing direction
    finger_thickness_m: float = 0.008  # along the closing direction
    finger_length_m: float = 0.030  # how deep the fingers reach below the wrist

"""What every simulated backend records about one grasp, before its own judgement of the outcome."""

from __future__ import annotations

from dataclasses import dataclass

from core.poses import TcpPose


@dataclass
class GraspRecord:
    """One grasp: which attempt of the run, where and when the fingers closed, and what they held."""

    index: int
    grasp_pose: TcpPose
    grasp_s: float
    held_ids: tuple[int, ...] = ()

"""Blackboard keys shared by the pick tree, and the fault record a failing behaviour leaves.

All keys live under the `/cell/` namespace. Each behaviour registers only the keys it
uses, with the access it needs, so py_trees can show who reads and writes what.
"""

from __future__ import annotations

from dataclasses import dataclass

import py_trees

NAMESPACE = "/cell"

FRAME = "frame"  # core.observation.DepthFrame, written by capture
PLAN = "plan"  # policy.plan.Plan, written by plan
BIN_EMPTY = "bin_empty"  # bool: plan found nothing to grasp
GRASP_POSE = "grasp_pose"  # hal.types.TcpPose the fingers close at
HOLDING = "holding"  # bool, after the gripper closed
FORCE_TRACE = "force_trace"  # list of (t_s, |F| N) recorded while lifting and pulling
FORCE_VERDICT = "force_verdict"  # "free" | "entangled" | "dropped", written by force check
RESULT = "result"  # what the end of the attempt did: "placed" | "recovered" | "dropped"
FAULT = "fault"  # Fault, written by whichever behaviour met a hardware or input error

ATTEMPT_KEYS = (FRAME, PLAN, BIN_EMPTY, GRASP_POSE, HOLDING, FORCE_TRACE, FORCE_VERDICT, RESULT, FAULT)


@dataclass(frozen=True)
class Fault:
    phase: str  # the behaviour that met it
    kind: str  # the error type, e.g. DeviceTimeout
    message: str

    def describe(self) -> str:
        return f"{self.kind} during {self.phase}: {self.message}"


def client(behaviour: py_trees.behaviour.Behaviour, reads=(), writes=()) -> py_trees.blackboard.Client:
    bb = behaviour.attach_blackboard_client(name=behaviour.name, namespace=NAMESPACE)
    for key in reads:
        bb.register_key(key=key, access=py_trees.common.Access.READ)
    for key in writes:
        bb.register_key(key=key, access=py_trees.common.Access.WRITE)
    return bb


def reset_attempt(bb: py_trees.blackboard.Client) -> None:
    """Clear every per-attempt key (the runner does this before each attempt)."""
    for key in ATTEMPT_KEYS:
        bb.set(key, None, overwrite=True)
    bb.set(FORCE_TRACE, [], overwrite=True)

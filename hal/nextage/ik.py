"""Damped least-squares IK within joint limits, for any pinocchio model, frame and set of joints.

The same solver serves the NEXTAGE arm and (in the tests) UR5 and Panda from example-robot-data.
Errors are taken in the world frame: position p_target - p, orientation log3(R_target R^T); a radian of
orientation weighs like `orientation_weight_m` metres. Joint limits are kept by an active set: a joint
the step would push past a limit is stopped there and the step is re-solved for the others, so the
solver keeps making progress along the limit instead of stalling against a clamp.

For a redundant chain (more joints than 6), `joint_weights` make some joints dearer to move (the step
minimises sum(w_i dq_i^2)) and `posture_gains` pull joints towards `q_posture` in the null space of
the task, so that the spare freedom does not drift along a path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hal.errors import Unreachable


@dataclass(frozen=True)
class IkParams:
    position_tolerance_m: float = 1e-4
    orientation_tolerance_rad: float = 1e-3
    max_iterations: int = 40
    orientation_weight_m: float = 0.2
    # Damping lambda^2 = damping_floor + damping_gain * |weighted error|^2 (Sugihara's LM): far from the
    # target it is large and the step gradient-like and safe, near it tiny and the step Gauss-Newton fast.
    damping_floor: float = 1e-6
    damping_gain: float = 0.5
    max_step_rad: float = 0.4  # per iteration: keeps a step inside the region where J is a fair model
    restarts: int = 8  # `solve`: random restarts when the seed does not converge
    max_joint_step_rad: float = 0.35  # `solve_path`: a larger change between neighbours is a branch jump
    random_seed: int = 0  # restarts are drawn from a seeded generator: the same query, the same answer


@dataclass(frozen=True)
class IkSolution:
    q: np.ndarray  # active joint vector
    converged: bool
    position_error_m: float
    orientation_error_rad: float
    iterations: int


class DlsIkSolver:
    """IK of one frame over a list of active 1-dof joints; the other joints hold `q_reference`.

    Joint vectors in and out are the active joints only, in `active_joint_names` order.
    `lower` / `upper` default to the model's position limits (pass them tighter for a margin).
    """

    def __init__(
        self,
        model: pin.Model,
        frame_id: int,
        active_joint_names: Sequence[str],
        q_reference: np.ndarray | None = None,
        params: IkParams = IkParams(),
        lower: np.ndarray | None = None,
        upper: np.ndarray | None = None,
        device: str = "arm",
        joint_weights: np.ndarray | None = None,
        posture_gains: np.ndarray | None = None,
        q_posture: np.ndarray | None = None,
    ):
        self.model = model
        self.data = model.createData()
        self.frame_id = frame_id
        self.params = params
        self.device = device
        self.joint_names = tuple(active_joint_names)
        idx_q, idx_v = [], []
        for name in self.joint_names:
            if not model.existJointName(name):
                raise ValueError(f"model {model.name!r} has no joint {name!r}")
            joint = model.joints[model.getJointId(name)]
            if joint.nq != 1 or joint.nv != 1:
                raise ValueError(f"joint {name!r} has nq={joint.nq}, nv={joint.nv}; only 1-dof joints are supported")
            idx_q.append(joint.idx_q)
            idx_v.append(joint.idx_v)
        self._idx_q = np.array(idx_q)
        self._idx_v = np.array(idx_v)
        self._q_full = np.array(pin.neutral(model) if q_reference is None else q_reference, dtype=float).copy()
        self.lower = np.array(model.lowerPositionLimit[self._idx_q] if lower is None else lower, dtype=float)
        self.upper = np.array(model.upperPositionLimit[self._idx_q] if upper is None else upper, dtype=float)
        if np.any(self.lower > self.upper):
            raise ValueError("IK lower limits above upper limits")
        self._weights = np.array([1.0, 1.0, 1.0] + [params.orientation_weight_m] * 3)
        weights = np.ones(self.n) if joint_weights is None else np.asarray(joint_weights, dtype=float)
        if weights.shape != (self.n,) or np.any(weights <= 0):
            raise ValueError(f"joint_weights must be {self.n} positive values")
        self._column_scale = 1.0 / np.sqrt(weights)  # weighted DLS as plain DLS on J * W^-1/2
        self._posture_gains = None
        if posture_gains is not None and self.n > 6:  # a non-redundant chain has no null space to use
            self._posture_gains = np.asarray(posture_gains, dtype=float)
            if self._posture_gains.shape != (self.n,):
                raise ValueError(f"posture_gains must be {self.n} values")
            self._q_posture = np.asarray(self._q_full[self._idx_q] if q_posture is None else q_posture, dtype=float)
        self._rng = np.random.default_rng(params.random_seed)

    @property
    def n(self) -> int:
        return len(self.joint_names)

    def full_configuration(self, q: np.ndarray) -> np.ndarray:
        q_full = self._q_full.copy()
        q_full[self._idx_q] = q
        return q_full

    def forward(self, q: np.ndarray) -> pin.SE3:
        """The frame's pose in the model's world frame at active joints `q`."""
        self._q_full[self._idx_q] = q
        pin.forwardKinematics(self.model, self.data, self._q_full)
        return pin.SE3(pin.updateFramePlacement(self.model, self.data, self.frame_id))

    def within_limits(self, q: np.ndarray, tolerance: float = 1e-9) -> bool:
        return bool(np.all(q >= self.lower - tolerance) and np.all(q <= self.upper + tolerance))

    def solve(self, target: pin.SE3, q_seed: np.ndarray) -> IkSolution:
        """One pose from `q_seed`, with random restarts within the limits if that does not converge."""
        best = self._iterate(target, np.clip(np.asarray(q_seed, dtype=float), self.lower, self.upper))
        for _ in range(self.params.restarts):
            if best.converged:
                break
            attempt = self._iterate(target, self._rng.uniform(self.lower, self.upper))
            if attempt.converged or _residual(attempt) < _residual(best):
                best = attempt
        return best

    def solve_path(self, targets: Sequence[pin.SE3], q_start: np.ndarray) -> np.ndarray:
        """Joint vectors for `targets` in order, each warm-started from the one before (first: `q_start`).

        Every waypoint is checked before anything is returned: one not reached, or reached only by a
        joint jump above `max_joint_step_rad` from its neighbour (another IK branch), raises
        `Unreachable` with its index.
        """
        return self.solve_refined_path(targets, q_start, max_halvings=0)[2]

    def solve_refined_path(
        self, targets: Sequence[pin.SE3], q_start: np.ndarray, max_halvings: int
    ) -> tuple[list[pin.SE3], list[int], np.ndarray]:
        """`solve_path`, but a jump between neighbours first halves the gap there, up to `max_halvings`
        times: a joint that turns fast but continuously (one arm joint meets its limit and the others
        make up for it) passes in small steps, a change of branch stays a jump at any step.

        Returns the poses solved (the targets with any inserted between them), for each the index of
        the target it leads to, and their joint vectors.
        """
        q = np.clip(np.asarray(q_start, dtype=float), self.lower, self.upper)
        T_previous = self.forward(q)
        poses, source, rows = [], [], []
        for i, target in enumerate(targets):
            for pose, q_step in self._step_to(T_previous, target, q, i, max_halvings):
                q = q_step  # the next target starts from the last joints solved
                poses.append(pose)
                source.append(i)
                rows.append(q)
            T_previous = target
        return poses, source, np.array(rows).reshape(len(rows), self.n)

    def _step_to(
        self, T_from: pin.SE3, T_to: pin.SE3, q: np.ndarray, index: int, halvings: int
    ) -> list[tuple[pin.SE3, np.ndarray]]:
        """(pose, joints) from joints q at T_from to T_to, halving the way while a joint jumps."""
        solution = self._iterate(T_to, q)
        if not solution.converged:
            raise Unreachable(
                self.device,
                f"waypoint {index} at {_describe(T_to)} not reached: residual "
                f"{solution.position_error_m * 1000:.1f} mm, "
                f"{math.degrees(solution.orientation_error_rad):.2f} deg "
                f"after {solution.iterations} iterations",
                waypoint_index=index,
            )
        steps = np.abs(solution.q - q)
        worst = int(np.argmax(steps))
        if steps[worst] <= self.params.max_joint_step_rad:
            return [(T_to, solution.q)]
        if halvings == 0:
            raise Unreachable(
                self.device,
                f"waypoint {index} at {_describe(T_to)}: {self.joint_names[worst]} "
                f"jumps {steps[worst]:.2f} rad from the previous waypoint "
                f"(limit {self.params.max_joint_step_rad} rad): the IK changed "
                f"branch",
                waypoint_index=index,
            )
        T_middle = _halfway(T_from, T_to)
        first = self._step_to(T_from, T_middle, q, index, halvings - 1)
        return first + self._step_to(T_middle, T_to, first[-1][1], index, halvings - 1)

    def _iterate(self, target: pin.SE3, q: np.ndarray) -> IkSolution:
        p = self.params
        model, data, fid = self.model, self.data, self.frame_id
        R_target, p_target = target.rotation, target.translation
        w = self._weights
        q = q.copy()
        position_error = orientation_error = math.inf
        for iteration in range(p.max_iterations + 1):
            self._q_full[self._idx_q] = q
            J = pin.computeFrameJacobian(model, data, self._q_full, fid, pin.LOCAL_WORLD_ALIGNED)[:, self._idx_v]
            frame = data.oMf[fid]
            e_position = p_target - frame.translation
            e_orientation = pin.log3(R_target @ frame.rotation.T)
            position_error = math.sqrt(e_position @ e_position)
            orientation_error = math.sqrt(e_orientation @ e_orientation)
            if position_error < p.position_tolerance_m and orientation_error < p.orientation_tolerance_rad:
                return IkSolution(q, True, position_error, orientation_error, iteration)
            if iteration == p.max_iterations:
                break
            error = np.concatenate((e_position, e_orientation)) * w
            Jw = J * w[:, None] * self._column_scale
            damping = p.damping_floor + p.damping_gain * (error @ error)
            q = self._limited_step(q, Jw, error, damping)
        return IkSolution(q, False, position_error, orientation_error, p.max_iterations)

    def _limited_step(self, q: np.ndarray, Jw: np.ndarray, error: np.ndarray, damping: float) -> np.ndarray:
        """q + the DLS step, with joints that would pass a limit stopped at it and the rest re-solved.

        `Jw` is the weighted Jacobian with columns scaled by W^-1/2; steps are scaled back before use.
        """
        scale = self._column_scale
        free = np.ones(self.n, dtype=bool)
        step = np.zeros(self.n)
        residual = error
        for _ in range(self.n):
            Jf = Jw[:, free]
            A = Jf @ Jf.T
            A[np.diag_indices(6)] += damping
            if self._posture_gains is None:
                step_free = (Jf.T @ np.linalg.solve(A, residual)) * scale[free]
            else:
                # pull towards the posture in the task's null space: z - J^+ J z with J^+ = W^-1/2 Jf^T A^-1
                z = (self._posture_gains * (self._q_posture - q))[free]
                solved = np.linalg.solve(A, np.column_stack((residual, Jf @ (z / scale[free]))))
                step_free = (Jf.T @ (solved[:, 0] - solved[:, 1])) * scale[free] + z
            largest = np.max(np.abs(step_free)) if step_free.size else 0.0
            if largest > self.params.max_step_rad:
                step_free *= self.params.max_step_rad / largest
            step[free] = step_free
            q_new = q + step
            hit = free & ((q_new < self.lower) | (q_new > self.upper))
            if not hit.any():
                return q_new
            # stop the offending joints at their limits and let the others make up for them
            step[hit] = np.clip(q_new[hit], self.lower[hit], self.upper[hit]) - q[hit]
            residual = residual - Jw[:, hit] @ (step[hit] / scale[hit])
            free &= ~hit
            if not free.any():
                break
        return np.clip(q + step, self.lower, self.upper)


def _halfway(a: pin.SE3, b: pin.SE3) -> pin.SE3:
    """Halfway along the straight line from a to b, turned half of the way."""
    return pin.SE3(
        a.rotation @ pin.exp3(0.5 * pin.log3(a.rotation.T @ b.rotation)), 0.5 * (a.translation + b.translation)
    )


def _residual(solution: IkSolution) -> float:
    return solution.position_error_m + 0.2 * solution.orientation_error_rad


def _describe(target: pin.SE3) -> str:
    x, y, z = target.translation
    roll, pitch, yaw = np.degrees(pin.rpy.matrixToRpy(target.rotation))
    return f"xyz ({x:.3f}, {y:.3f}, {z:.3f}) m rpy ({roll:.0f}, {pitch:.0f}, {yaw:.0f}) deg"

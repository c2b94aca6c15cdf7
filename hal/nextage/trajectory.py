"""Time-optimal timing of a joint path under velocity and acceleration limits (toppra), verified.

The joint path (one row per dense waypoint) becomes a cubic spline in a chord-length path parameter;
toppra finds the fastest rest-to-rest timing along it. Its default output spline overshoots the limits
between gridpoints, so the constant-acceleration parametrisation (toppra's ParametrizeConstAccel) is used
instead, and every controller tick and every returned sample is re-checked against the position,
velocity and acceleration limits before the trajectory leaves this module. A sample may exceed a
velocity or acceleration limit by `tolerance` (a share of the limit, default 1 %: what is left of the
discretisation error of toppra's grid); a position may not leave the joint range at all.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint

from hal.errors import DeviceFault, Unreachable

logging.getLogger("toppra").setLevel(logging.ERROR)  # toppra logs infeasible problems as warnings; we raise

_MIN_PATH_STEP = 1e-9  # rad: joint rows closer than this are one waypoint
_MAX_REFINEMENTS = 6  # rounds of splitting the grid intervals where a tick broke a limit
# toppra is given this share of the limits: its constant-acceleration segments bulge a few per cent
# past their end values where the path bends, and headroom is far cheaper than a finer grid
_TOPPRA_HEADROOM = 0.95
_SPLIT = 3  # points added inside each such interval per round
_MAX_KNOT_ROUNDS = 4  # rounds of adding knots where the spline swings out of the joint range
_RANGE_SAMPLES = 16  # the spline is checked against the joint range at this many points inside each interval


@dataclass(frozen=True)
class JointLimits:
    lower_rad: np.ndarray
    upper_rad: np.ndarray
    velocity_rad_s: np.ndarray
    acceleration_rad_s2: np.ndarray

    def __post_init__(self):
        for name in ("lower_rad", "upper_rad", "velocity_rad_s", "acceleration_rad_s2"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        n = len(self.lower_rad)
        if not (len(self.upper_rad) == len(self.velocity_rad_s) == len(self.acceleration_rad_s2) == n):
            raise ValueError("joint limits need one value per joint in every array")
        if np.any(self.velocity_rad_s <= 0) or np.any(self.acceleration_rad_s2 <= 0):
            raise ValueError("velocity and acceleration limits must be positive")


@dataclass(frozen=True)
class JointTrajectory:
    """Joint positions, velocities and accelerations sampled at `times_s` (from 0 to `duration_s`)."""

    joint_names: tuple[str, ...]
    times_s: np.ndarray  # (N,)
    positions_rad: np.ndarray  # (N, n)
    velocities_rad_s: np.ndarray  # (N, n)
    accelerations_rad_s2: np.ndarray  # (N, n)

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1])

    @property
    def start(self) -> np.ndarray:
        return self.positions_rad[0]

    @property
    def end(self) -> np.ndarray:
        return self.positions_rad[-1]

    q_end = end  # the name the simulator's motion source asks for

    def q_at(self, t_s: float) -> np.ndarray:
        """Joint positions at time t (linear between samples, clamped to [0, duration])."""
        t = min(max(float(t_s), 0.0), self.duration_s)
        i = int(np.clip(np.searchsorted(self.times_s, t, side="right") - 1, 0, len(self.times_s) - 1))
        if i == len(self.times_s) - 1:
            return self.positions_rad[-1].copy()
        w = (t - self.times_s[i]) / (self.times_s[i + 1] - self.times_s[i])
        return (1.0 - w) * self.positions_rad[i] + w * self.positions_rad[i + 1]

    def __len__(self) -> int:
        return len(self.times_s)


@dataclass(frozen=True)
class TimingParams:
    sample_period_s: float = 0.02  # spacing of the returned samples
    check_period_s: float = 0.005  # limits are also checked at this rate between samples (controller tick)
    tolerance: float = 0.01  # share by which a sampled velocity / acceleration may exceed its limit
    grid_step_rad: float = 0.05  # toppra gridpoints at most this much joint motion (largest joint) apart
    knot_splits: int = 2  # ... and at least this many grid intervals between two path waypoints
    min_grid_points: int = 20
    max_grid_points: int = 600


def time_parametrize(
    path_rad: np.ndarray,
    joint_names: tuple[str, ...],
    limits: JointLimits,
    params: TimingParams = TimingParams(),
    device: str = "arm",
) -> JointTrajectory:
    """The fastest rest-to-rest trajectory along the joint path `path_rad` (M, n), checked against `limits`.

    toppra enforces the limits at its gridpoints only; between them a constant-acceleration segment can
    still overshoot where the path bends sharply (the corners of a primitive). Every controller tick is
    therefore checked, and the grid intervals holding a violation are split and the timing redone.
    Where the path doubles back it is cut, and the stretches are timed one after the other.
    Raises `Unreachable` when toppra finds no timing (nothing can move along this path within the
    limits) and `DeviceFault` when refinement cannot bring the trajectory within the limits.
    """
    path_rad = np.asarray(path_rad, dtype=float)
    if path_rad.ndim != 2 or path_rad.shape[1] != len(joint_names):
        raise ValueError(f"path must be (M, {len(joint_names)}), got {path_rad.shape}")
    if not np.all(np.isfinite(path_rad)):
        raise DeviceFault(device, f"joint path row {int(np.argwhere(~np.isfinite(path_rad))[0, 0])} is not finite")
    _check_positions(path_rad, limits, device, what="path waypoint")
    keep = np.concatenate(([True], np.max(np.abs(np.diff(path_rad, axis=0)), axis=1) > _MIN_PATH_STEP))
    path_rad = path_rad[keep]
    if len(path_rad) == 1:
        zeros = np.zeros((1, path_rad.shape[1]))
        return JointTrajectory(tuple(joint_names), np.zeros(1), path_rad.copy(), zeros, zeros.copy())

    timed = PiecewiseTrajectory(
        [
            _time_piece(path_rad[a : b + 1], joint_names, limits, params, device)
            for a, b in _pieces_between_turns(path_rad)
        ]
    )
    times = _sample_times(timed.duration_s, params.sample_period_s)
    trajectory = JointTrajectory(tuple(joint_names), times, *timed.evaluate(times))
    violation = check_trajectory(trajectory, limits, params.tolerance)  # what leaves, checked as it is
    if violation is not None:
        raise DeviceFault(device, f"timed trajectory breaks the joint limits at a returned sample: {violation}")
    return trajectory


def _pieces_between_turns(path_rad: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) row of each stretch of the path between turning points.

    Where the path doubles back (successive steps more than 90 deg apart in joint space: the ends of a
    spin) the arm has to stop anyway; a spline drawn through such a point swings past it instead, and
    past a joint limit when the turn is at one. Each stretch is timed rest to rest on its own.
    """
    steps = np.diff(path_rad, axis=0)
    turns = [i + 1 for i in range(len(steps) - 1) if float(steps[i] @ steps[i + 1]) < 0.0]
    bounds = [0, *turns, len(path_rad) - 1]
    return list(zip(bounds[:-1], bounds[1:]))


def _time_piece(
    path_rad: np.ndarray, joint_names: tuple[str, ...], limits: JointLimits, params: TimingParams, device: str
) -> ConstAccelTrajectory:
    """toppra's timing of one stretch, its grid refined until every controller tick keeps the limits."""
    path_rad, ss, spline = _spline_inside_range(path_rad, limits)
    gridpoints = _initial_grid(ss, path_rad, params)
    for _ in range(_MAX_REFINEMENTS + 1):
        timed = ConstAccelTrajectory(spline, gridpoints, _toppra_path_velocities(spline, gridpoints, limits, device))
        check_times = _sample_times(timed.duration_s, params.check_period_s)
        broken = _broken_samples(timed, check_times, limits, params.tolerance)
        if not broken.any():
            return timed
        bad_intervals = np.unique(timed.interval_of(check_times[broken]))
        if len(gridpoints) + _SPLIT * len(bad_intervals) > 4 * params.max_grid_points:
            break
        gridpoints = _split_intervals(gridpoints, bad_intervals)
    q, qd, qdd = timed.evaluate(check_times)
    violation = _first_violation(tuple(joint_names), check_times, q, qd, qdd, limits, params.tolerance)
    raise DeviceFault(
        device,
        f"timed trajectory breaks the joint limits after refining toppra's grid to "
        f"{len(gridpoints)} points: {violation}",
    )


def _spline_inside_range(path_rad: np.ndarray, limits: JointLimits):
    """(path, chord-length parameter, spline) for one stretch, the spline kept inside the joint range.

    A joint that runs fast into the limit the IK holds it at (its margin inside the range) makes a kink the
    cubic spline swings past, by more than that margin where the rows are far apart. Where the spline leaves
    the range between two rows, the joint-space midpoints of that interval and its neighbours are added
    as rows, which pulls the spline towards the path there. On the NEXTAGE paths that needed it the added
    rows lie within 2.4 mm of the straight TCP path between their neighbours, as close as the spline keeps
    to it elsewhere on those paths (2.5 mm). A path it never leaves is returned as it came, with the same
    spline. What is still outside after `_MAX_KNOT_ROUNDS` rounds is left to the tick check, which refuses it.
    """
    for knot_round in range(_MAX_KNOT_ROUNDS + 1):
        # chord-length parameter: the spline then moves about evenly between waypoints
        ss = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(path_rad, axis=0), axis=1))))
        spline = toppra.SplineInterpolator(ss, path_rad)
        inner = np.arange(1, _RANGE_SAMPLES + 1) / (_RANGE_SAMPLES + 1)
        q = spline((ss[:-1, None] + np.diff(ss)[:, None] * inner[None, :]).ravel())
        q = q.reshape(len(ss) - 1, _RANGE_SAMPLES, -1)
        outside = np.any((q < limits.lower_rad) | (q > limits.upper_rad), axis=(1, 2))
        if not outside.any() or knot_round == _MAX_KNOT_ROUNDS:
            return path_rad, ss, spline
        widened = outside.copy()
        widened[1:] |= outside[:-1]
        widened[:-1] |= outside[1:]
        at = np.flatnonzero(widened)
        path_rad = np.insert(path_rad, at + 1, 0.5 * (path_rad[at] + path_rad[at + 1]), axis=0)


class PiecewiseTrajectory:
    """Timed stretches played one after the other, each from rest to rest."""

    def __init__(self, pieces: list[ConstAccelTrajectory]):
        self.pieces = pieces
        self.starts_s = np.concatenate(([0.0], np.cumsum([piece.duration_s for piece in pieces])))

    @property
    def duration_s(self) -> float:
        return float(self.starts_s[-1])

    def evaluate(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        which = np.clip(np.searchsorted(self.starts_s, times, side="right") - 1, 0, len(self.pieces) - 1)
        out = None
        for k, piece in enumerate(self.pieces):
            mask = which == k
            if not mask.any():
                continue
            values = piece.evaluate(np.minimum(times[mask] - self.starts_s[k], piece.duration_s))
            if out is None:
                out = tuple(np.empty((len(times), v.shape[1])) for v in values)
            for target, value in zip(out, values):
                target[mask] = value
        return out


class ConstAccelTrajectory:
    """toppra's ParametrizeConstAccel output, vectorised: constant path acceleration between gridpoints.

    Same formulas as toppra.parametrizer.ParametrizeConstAccel (which loops over samples in Python):
    between gridpoints s_i, s_i+1 the squared path speed varies linearly, u_i = (sd_i+1^2 - sd_i^2) /
    (2 (s_i+1 - s_i)), and the segment takes 2 (s_i+1 - s_i) / (sd_i + sd_i+1).
    """

    def __init__(self, spline, gridpoints: np.ndarray, path_velocities: np.ndarray):
        self.spline = spline
        self.gridpoints = np.asarray(gridpoints, dtype=float)
        self.sd = np.asarray(path_velocities, dtype=float)
        ds = np.diff(self.gridpoints)
        self.u = 0.5 * (self.sd[1:] ** 2 - self.sd[:-1] ** 2) / ds
        self.t_grid = np.concatenate(([0.0], np.cumsum(2.0 * ds / (self.sd[:-1] + self.sd[1:]))))

    @property
    def duration_s(self) -> float:
        return float(self.t_grid[-1])

    def interval_of(self, times: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self.t_grid, times, side="right") - 1, 0, len(self.u) - 1)

    def evaluate(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(positions, velocities, accelerations) at `times`."""
        i = self.interval_of(times)
        dt = times - self.t_grid[i]
        u = self.u[i]
        sd = self.sd[i] + dt * u
        s = np.clip(self.gridpoints[i] + dt * self.sd[i] + 0.5 * dt**2 * u, 0.0, self.gridpoints[-1])
        dq_ds, d2q_ds2 = self.spline(s, 1), self.spline(s, 2)
        return self.spline(s), dq_ds * sd[:, None], d2q_ds2 * (sd**2)[:, None] + dq_ds * u[:, None]


def check_trajectory(trajectory: JointTrajectory, limits: JointLimits, tolerance: float) -> str | None:
    """None if every sample keeps the limits (velocity / acceleration within `tolerance`), else what broke."""
    return _first_violation(
        trajectory.joint_names,
        trajectory.times_s,
        trajectory.positions_rad,
        trajectory.velocities_rad_s,
        trajectory.accelerations_rad_s2,
        limits,
        tolerance,
    )


_CONSTRAINTS: dict[tuple[bytes, bytes], list] = {}


def _toppra_constraints(limits: JointLimits) -> list:
    """toppra's velocity and acceleration constraints for `limits`, made once: building them costs more
    than a short stretch's whole timing (toppra formats the limits into log messages it then drops)."""
    key = (limits.velocity_rad_s.tobytes(), limits.acceleration_rad_s2.tobytes())
    if key not in _CONSTRAINTS:
        acceleration_limit = limits.acceleration_rad_s2 * _TOPPRA_HEADROOM
        _CONSTRAINTS[key] = [
            toppra.constraint.JointVelocityConstraint(limits.velocity_rad_s * _TOPPRA_HEADROOM),
            toppra.constraint.JointAccelerationConstraint(np.column_stack((-acceleration_limit, acceleration_limit))),
        ]
    return _CONSTRAINTS[key]


def _toppra_path_velocities(spline, gridpoints: np.ndarray, limits: JointLimits, device: str) -> np.ndarray:
    """toppra's time-optimal path velocities sd at the gridpoints, rest to rest."""
    try:
        instance = toppra.algorithm.TOPPRA(
            _toppra_constraints(limits),
            spline,
            gridpoints=gridpoints,
            solver_wrapper="seidel",
            parametrizer="ParametrizeConstAccel",
        )
        instance.compute_parameterization(0.0, 0.0)
    except (ValueError, ArithmeticError, toppra.exceptions.ToppraError) as failure:
        raise Unreachable(device, f"time parametrisation failed: {failure}") from None
    data = instance.problem_data
    if data.return_code != toppra.algorithm.ParameterizationReturnCode.Ok or data.sd_vec is None:
        raise Unreachable(
            device, f"time parametrisation found no rest-to-rest timing along the path (toppra: {data.return_code})"
        )
    sd = np.maximum(np.asarray(data.sd_vec, dtype=float), 0.0)  # -1e-12 from the solver is a stop
    segment_sd = sd[:-1] + sd[1:]
    if not np.all(np.isfinite(sd)) or np.any(segment_sd <= 0):
        raise Unreachable(device, "time parametrisation returned a path speed of zero inside the path")
    return sd


def _initial_grid(ss: np.ndarray, path_rad: np.ndarray, params: TimingParams) -> np.ndarray:
    """toppra's gridpoints: the spline's knots (where its curvature peaks), each interval split so that no
    joint moves more than `grid_step_rad` between gridpoints (at least `knot_splits` parts per interval)."""
    largest_step = np.max(np.abs(np.diff(path_rad, axis=0)), axis=1)
    parts = np.maximum(params.knot_splits, np.ceil(largest_step / params.grid_step_rad)).astype(int)
    while parts.sum() + 1 > params.max_grid_points and parts.max() > 1:
        parts = np.maximum(1, parts - 1)
    if parts.sum() + 1 < params.min_grid_points:
        parts = parts * math.ceil((params.min_grid_points - 1) / parts.sum())
    pieces = [ss[i] + (ss[i + 1] - ss[i]) * np.arange(parts[i]) / parts[i] for i in range(len(ss) - 1)]
    return np.append(np.concatenate(pieces), ss[-1])


def _split_intervals(gridpoints: np.ndarray, intervals: np.ndarray) -> np.ndarray:
    """The grid with each of `intervals` split into _SPLIT + 1 equal parts."""
    a, b = gridpoints[intervals], gridpoints[intervals + 1]
    inner = a[:, None] + (b - a)[:, None] * (np.arange(1, _SPLIT + 1) / (_SPLIT + 1))[None, :]
    return np.union1d(gridpoints, inner.ravel())


def _sample_times(duration_s: float, period_s: float) -> np.ndarray:
    times = np.arange(0.0, duration_s, period_s)
    if duration_s - times[-1] < 0.25 * period_s and len(times) > 1:
        times = times[:-1]  # no sliver of a step before the end
    return np.append(times, duration_s)


def _broken_samples(
    timed: ConstAccelTrajectory, times: np.ndarray, limits: JointLimits, tolerance: float
) -> np.ndarray:
    """Per sample: does any joint break a limit there."""
    q, qd, qdd = timed.evaluate(times)
    return (
        np.any(q < limits.lower_rad, axis=1)
        | np.any(q > limits.upper_rad, axis=1)
        | np.any(np.abs(qd) > limits.velocity_rad_s * (1 + tolerance) + 1e-9, axis=1)
        | np.any(np.abs(qdd) > limits.acceleration_rad_s2 * (1 + tolerance) + 1e-9, axis=1)
    )


def _first_violation(names, times, q, qd, qdd, limits: JointLimits, tolerance: float) -> str | None:
    checks = (
        ("position", q < limits.lower_rad, q, limits.lower_rad, "rad"),
        ("position", q > limits.upper_rad, q, limits.upper_rad, "rad"),
        ("velocity", np.abs(qd) > limits.velocity_rad_s * (1 + tolerance) + 1e-9, qd, limits.velocity_rad_s, "rad/s"),
        (
            "acceleration",
            np.abs(qdd) > limits.acceleration_rad_s2 * (1 + tolerance) + 1e-9,
            qdd,
            limits.acceleration_rad_s2,
            "rad/s^2",
        ),
    )
    for what, broken, values, limit, unit in checks:
        if broken.any():
            i, j = np.argwhere(broken)[0]
            return f"{names[j]} {what} {values[i, j]:.4f} {unit} at t={times[i]:.3f} s (limit {limit[j]:.4f} {unit})"
    return None


def _check_positions(path_rad: np.ndarray, limits: JointLimits, device: str, what: str) -> None:
    outside = (path_rad < limits.lower_rad) | (path_rad > limits.upper_rad)
    if outside.any():
        i, j = np.argwhere(outside)[0]
        raise Unreachable(
            device,
            f"{what} {i}: joint {j} at {path_rad[i, j]:.4f} rad is outside "
            f"[{limits.lower_rad[j]:.4f}, {limits.upper_rad[j]:.4f}]",
            waypoint_index=int(i),
        )

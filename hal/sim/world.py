"""The simulated bin: the MuJoCo model and data, stepping, grasp welds, parking, attempts, snapshots.

Devices act through here: the arm moves the gripper's mocap body before every step, the gripper switches
welds on and off, the wrist reads the welds' constraint force, the referee reads where harnesses are.
Step listeners run before each physics step (`pre`) with the time the step ends at, and after it (`post`).
"""

from __future__ import annotations

import contextlib
import copy
import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from core.poses import TcpPose
from hal.errors import DeviceFault
from hal.geometry import BinGeometry, GripperGeometry
from hal.sim.config import SimConfig
from hal.sim.delivery import deliver
from hal.sim.drop import pack
from hal.sim.harness import make_layout
from hal.sim.scene import ALL_BITS, STIRRER_PARKED_M, HarnessIndex, Placement, Scene, build_scene
from hal.sim.shuffle import stir_path
from hal.sim.weave import weave
from hal.simulated.attempt import GraspRecord

HELD_PARTS = ("connector", "clip", "cable")  # what a grasp can hold (`SimWorld.held_part`), most rigid first
_SPECULATIVE = int(mujoco.mjtEnableBit.mjENBL_SPECULATIVE)
_DIVERGED = (
    int(mujoco.mjtWarning.mjWARN_BADQACC),
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
)


@dataclass
class AttemptRecord(GraspRecord):
    """What happened to one grasp, as the physics decided it (hidden from the cell, shown to tests)."""

    peak_pull_n: float = 0.0  # largest filtered load on the gripper while holding
    slipped_s: float | None = None  # when the load tore the harness out of the fingers
    placed_ids: tuple[int, ...] = ()  # everything the place motion took out of the bin
    disposition: str = "pending"  # pending | placed | released | slipped | empty

    @property
    def outcome(self) -> str:
        if not self.held_ids:
            return "empty"
        if self.disposition == "placed":
            return "single" if len(self.placed_ids) == 1 else "multiple" if self.placed_ids else "none"
        return self.disposition

    def as_dict(self) -> dict:
        return {
            "index": self.index,
            "grasp": self.grasp_pose.as_list(),
            "held": list(self.held_ids),
            "peak_pull_n": round(self.peak_pull_n, 3),
            "slipped_s": self.slipped_s,
            "placed": list(self.placed_ids),
            "disposition": self.disposition,
            "outcome": self.outcome,
        }


@dataclass
class Snapshot:
    """Everything needed to replay from a moment: physics state and the world's own bookkeeping."""

    data: mujoco.MjData
    eq_data: np.ndarray
    held_welds: tuple[int, ...]
    parked: tuple[int, ...]
    tcp: TcpPose
    gripper_closed: bool
    grip_width_m: float
    load_n: np.ndarray
    attempts: list[AttemptRecord]
    last_placed_count: int


def _joined(h: HarnessIndex, a: int, b: int) -> bool:
    """Segments `a` and `b` of a harness meet at one joint: parent and child, or siblings on the same junction."""
    sa, sb = h.segments[a], h.segments[b]
    return (
        sa.parent == b
        or sb.parent == a
        or (sa.parent == sb.parent and sa.parent >= 0 and sa.at_parent_end == sb.at_parent_end)
    )


class SimWorld:
    def __init__(
        self, config: SimConfig, bin_geometry: BinGeometry, gripper: GripperGeometry, n_objects: int, seed: int
    ):
        self.config = config
        self.bin_geometry = bin_geometry
        self.gripper = gripper
        self._rng = np.random.default_rng([seed, 11])
        self.scene: Scene | None = None
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self.pre_step: list[Callable[[float], None]] = []
        self.post_step: list[Callable[[], None]] = []
        self.finished_listeners: list[Callable[[str], None]] = []
        self.tcp = TcpPose(*config.home_pose)
        self.held_welds: tuple[int, ...] = ()  # weld equality ids switched on
        self.parked: set[int] = set()  # harness list indices taken out to the output bin
        self.gripper_closed = False
        self.grip_width_m = gripper.opening_m
        self.load_n = np.zeros(3)  # filtered force of the held load on the gripper, cell frame
        self._over_limit_s = 0.0
        self.attempt: AttemptRecord | None = None
        self.attempts: list[AttemptRecord] = []
        self.last_placed_count = 0
        self.next_harness_id = 0
        self.settle_time_s = 0.0  # simulated time the last fresh bin took to come to rest
        self.reload(n_objects)

    # ------------------------------------------------------------------ bins

    def reload(self, n_objects: int) -> None:
        """A fresh bin of `n_objects` harnesses, dropped, settled and shuffled; the gripper lets go of anything."""
        layouts = [make_layout(self._rng, self.config) for _ in range(int(n_objects))]
        packing = weave if self.config.drop_packing == "weave" else pack
        self.load(packing(self._rng, layouts, self.config, self.bin_geometry), settle=False)
        self.settle_time_s = self.settle()
        if self.config.shuffle_turns > 0:
            self.settle_time_s += self.shuffle()
        if self.config.rest_shape_set > 0:
            self.set_rest_shapes(self.config.rest_shape_set)
        self.settle_time_s += self.come_to_rest()

    def load(self, placements: list[Placement], settle: bool = True) -> None:
        """A bin holding exactly these harnesses where they are placed (hand-built scenes in tests)."""
        self.scene = build_scene(self.config, self.bin_geometry, self.gripper, placements, self.next_harness_id)
        self.next_harness_id += len(placements)
        self.model = self.scene.model
        time_s = self.data.time if self.data is not None else 0.0
        self.data = mujoco.MjData(self.model)
        self.data.time = time_s
        self.held_welds = ()
        self.parked = set()
        self.load_n = np.zeros(3)
        self.set_gripper_pose(self.tcp)
        mujoco.mj_forward(self.model, self.data)
        self.settle_time_s = self.settle() + self.come_to_rest() if settle else 0.0

    def settle(self) -> float:
        """Let the bin come to rest (speculative contacts on if configured, at the settle tolerance); returns the
        simulated time taken.

        Settling runs outside the cell's clock: filling a bin is an operator's job, not cell time.
        """
        c, m, d = self.config, self.model, self.data
        start, calm_since = d.time, None
        steps_per_check = max(1, int(round(0.05 / c.timestep_s)))
        with self._filling_options():
            while d.time - start < c.settle_time_max_s:
                for _ in range(steps_per_check):
                    mujoco.mj_step(m, d)
                if self.max_speed_m_s() < c.settle_speed_m_s:
                    calm_since = d.time if calm_since is None else calm_since
                    if d.time - calm_since >= 0.2 and d.time - start >= 0.5:
                        break
                else:
                    calm_since = None
        return self._rewind_to(start)

    def come_to_rest(self) -> float:
        """After filling: step under the motions' own solver options until every harness in the bin sleeps, or
        for at most `rest_time_max_s`; returns the simulated time taken. Outside the cell's clock.

        A dense pile that `settle` calls calm still creeps at a few mm/s, and it settles again once the filling
        options are off. Captured then, it is stale by the time the fingers close, and grasps close on nothing.
        """
        c, m, d = self.config, self.model, self.data
        start = d.time
        steps_per_check = max(1, int(round(0.05 / c.timestep_s)))
        while d.time - start < c.rest_time_max_s and not self.bin_is_asleep():
            for _ in range(steps_per_check):
                mujoco.mj_step(m, d)
        return self._rewind_to(start)

    def set_rest_shapes(self, share: float) -> None:
        """Move every cable joint's spring reference `share` of the way to its present bend (a plastic set)."""
        m, d = self.model, self.data
        for j in np.flatnonzero(m.jnt_type == int(mujoco.mjtJoint.mjJNT_BALL)):
            a = m.jnt_qposadr[j]
            made, now = m.qpos_spring[a : a + 4].copy(), d.qpos[a : a + 4].copy()
            if np.dot(made, now) < 0:
                now = -now  # the same rotation, on made's side of the sphere
            blend = (1 - share) * made + share * now  # normalised lerp: the bends are small rotations
            m.qpos_spring[a : a + 4] = blend / np.linalg.norm(blend)

    def bin_is_asleep(self) -> bool:
        """Every harness in the bin asleep (MuJoCo's sleep: a tree at rest drops out of the pipeline)."""
        trees = {self.model.body_treeid[self.harness(i).bodies[0]] for i in self.in_bin_indices()}
        return all(self.data.tree_asleep[t] >= 0 for t in trees)

    def shuffle(self) -> float:
        """Stir the settled bin with the rod (`hal.sim.shuffle`) and let it settle again; returns the simulated
        time taken. Outside the cell's clock, as settling is."""
        m, d = self.model, self.data
        k, lid, start = self.scene.stirrer_mocap, self.scene.lid_geom, d.time
        m.geom_contype[lid], m.geom_conaffinity[lid] = 1, ALL_BITS
        try:
            with self._filling_options(sleep=False):  # a sleeping cable would not feel the rod
                for tip in stir_path(self.config, self.bin_geometry):
                    d.mocap_pos[k] = tip
                    mujoco.mj_step(m, d)
        finally:
            d.mocap_pos[k] = STIRRER_PARKED_M
            m.geom_contype[lid] = m.geom_conaffinity[lid] = 0
        return self._rewind_to(start) + self.settle()

    def _rewind_to(self, start_s: float) -> float:
        """After filling the bin: check the state, set the clock back to `start_s`, return the time filling took."""
        self.check_finite()
        elapsed = self.data.time - start_s
        self.data.time = start_s
        return elapsed

    @contextlib.contextmanager
    def _filling_options(self, sleep: bool = True):
        """The solver options a bin is filled under (settle tolerance, impratio and sliding friction, no
        noslip, speculative contacts if configured)."""
        c, m = self.config, self.model
        flags, tolerance, impratio = m.opt.enableflags, m.opt.tolerance, m.opt.impratio
        noslip = m.opt.noslip_iterations
        sliding, impedance = m.geom_friction[:, 0].copy(), m.geom_solimp[:, :3].copy()
        m.opt.tolerance, m.opt.impratio = c.settle_solver_tolerance, c.settle_friction_impratio
        m.opt.noslip_iterations = 0
        m.geom_friction[:, 0] = c.settle_friction  # all but the fingers, which never collide, are `_contact`'s
        m.geom_solimp[:, :3] = c.settle_contact_impedance
        if c.settle_speculative:
            m.opt.enableflags |= _SPECULATIVE
        if not sleep:
            m.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        try:
            yield
        finally:
            m.opt.enableflags, m.opt.tolerance, m.opt.impratio = flags, tolerance, impratio
            m.opt.noslip_iterations = noslip
            m.geom_friction[:, 0] = sliding
            m.geom_solimp[:, :3] = impedance

    def max_speed_m_s(self, harnesses: list[int] | None = None) -> float:
        """Fastest dof of the given harnesses (all in the bin by default), rotations scaled by their lever."""
        index = self.in_bin_indices() if harnesses is None else harnesses
        if not index:
            return 0.0
        dofs = np.concatenate([np.arange(h.dof_adr, h.dof_adr + h.n_dof) for h in (self.harness(i) for i in index)])
        return float(np.abs(self.data.qvel[dofs] * self.model.dof_length[dofs]).max())

    # ------------------------------------------------------------------ harnesses

    @property
    def harnesses(self) -> list[HarnessIndex]:
        return self.scene.harnesses

    def harness(self, index: int) -> HarnessIndex:
        return self.scene.harnesses[index]

    def in_bin_indices(self) -> list[int]:
        return [i for i in range(len(self.scene.harnesses)) if i not in self.parked]

    def objects_in_bin(self) -> int:
        return len(self.scene.harnesses) - len(self.parked)

    def segment_ends(self, index: int, data: mujoco.MjData | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(S, 3) start and end of every segment's axis, cell frame (in `data`, a copy, if given)."""
        h, d = self.harness(index), self.data if data is None else data
        starts = d.xpos[h.bodies]
        x_axes = d.xmat[h.bodies].reshape(-1, 3, 3)[:, :, 0]
        lengths = np.array([s.length_m for s in h.segments])
        return starts, starts + x_axes * lengths[:, None]

    def contact_harnesses(self, data: mujoco.MjData | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The harness index (-1: none) of each side of every current contact (in `data`, if given)."""
        d, owner = self.data if data is None else data, self.scene.geom_harness
        return owner[d.contact.geom1[: d.ncon]], owner[d.contact.geom2[: d.ncon]]

    def contact_partners(self, index: int, data: mujoco.MjData | None = None) -> np.ndarray:
        """The other harness of every contact between harness `index` and another one (in `data`, if given)."""
        a, b = self.contact_harnesses(data)
        return np.concatenate([b[(a == index) & (b >= 0) & (b != index)], a[(b == index) & (a >= 0) & (a != index)]])

    def park(self, index: int) -> None:
        """Take a harness out to the output bin: its rest shape laid on the table far from the cell."""
        h, m, d = self.harness(index), self.model, self.data
        slot = len(self.parked)
        self.parked.add(index)
        for j in range(m.njnt):
            if m.jnt_bodyid[j] in h.bodies and m.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL:
                d.qpos[m.jnt_qposadr[j] : m.jnt_qposadr[j] + 4] = (1.0, 0.0, 0.0, 0.0)
        rest = h.layout.points()
        origin = np.asarray(self.config.park_origin_m, float) + np.array([slot * self.config.park_spacing_m, 0, 0])
        root_start = h.segments[0].start
        z = self.config.table_z_m + h.radius_m + 0.04 - (rest[:, 2].min() - root_start[2])
        d.qpos[h.qpos_adr : h.qpos_adr + 3] = origin[0], origin[1], z
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(h.segments[0].frame).reshape(9))
        d.qpos[h.qpos_adr + 3 : h.qpos_adr + 7] = quat
        d.qvel[h.dof_adr : h.dof_adr + h.n_dof] = 0.0
        mujoco.mj_forward(m, d)

    # ------------------------------------------------------------------ time

    def step(self) -> None:
        t_next = self.data.time + self.model.opt.timestep
        for listener in self.pre_step:
            listener(t_next)
        if not self._state_is_finite():  # MuJoCo 4.1 crashes stepping a NaN state instead of warning
            self._diverged()
        mujoco.mj_step(self.model, self.data)
        self.update_load()
        for listener in self.post_step:
            listener()

    def advance_to(self, time_s: float) -> None:
        """Step until the physics has reached `time_s` (to within half a step)."""
        half = 0.5 * self.model.opt.timestep
        while self.data.time + half <= time_s:
            self.step()
        self.check_finite()

    def check_finite(self) -> None:
        """A diverged state is a device fault, never silently reset (MuJoCo's auto-reset is off)."""
        if sum(self.data.warning[w].number for w in _DIVERGED) or not self._state_is_finite():
            self._diverged()

    def _state_is_finite(self) -> bool:
        # one sum is NaN or inf if any entry is: half the cost of isfinite over both arrays, on every step
        return math.isfinite(self.data.qpos.sum() + self.data.qvel.sum())

    def _diverged(self):
        raise DeviceFault(
            "sim", f"physics diverged at t = {self.data.time:.3f} s (unstable accelerations or NaN in the state)"
        )

    # ------------------------------------------------------------------ gripper and welds

    def set_gripper_pose(self, pose: TcpPose) -> None:
        self.tcp = pose
        k = self.scene.gripper_mocap
        self.data.mocap_pos[k] = pose.position
        self.data.mocap_quat[k] = (math.cos(pose.yaw_rad / 2), 0.0, 0.0, math.sin(pose.yaw_rad / 2))

    def weld(self, segments: list[tuple[int, int]]) -> None:
        """Hold (harness index, segment) pairs where they are now, relative to the gripper.

        On each harness only the caught segment nearest the TCP is held in full; the others (the next segment
        across a joint, a branch at a junction, a second stretch of the same cable) hold by position with
        `extra_weld_torquescale`. Two full welds on one harness, its main line and a branch at their
        junction, once made a carried harness shake until the state turned to NaN; a caught segment that shares
        a joint with one already held is left to that joint (`weld_joined_segments`)."""
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)  # body poses of the current state (the mocap may have moved since)
        g = self.scene.gripper_body
        p1, R1 = d.xpos[g], d.xmat[g].reshape(3, 3)
        q1_inv = np.zeros(4)
        mujoco.mju_negQuat(q1_inv, d.xquat[g])
        welds = []
        for index in sorted({i for i, _ in segments}):
            h = self.harness(index)
            caught = sorted(
                {k for i, k in segments if i == index}, key=lambda k: np.linalg.norm(d.geom_xpos[h.cable_geoms[k]] - p1)
            )
            nearest, held = caught[0], []
            for segment in caught:
                if not self.config.weld_joined_segments and any(_joined(h, segment, k) for k in held):
                    continue
                held.append(segment)
                body, eq = h.bodies[segment], h.welds[segment]
                rel_quat = np.zeros(4)
                mujoco.mju_mulQuat(rel_quat, q1_inv, d.xquat[body])
                m.eq_data[eq, 0:3] = 0.0  # anchor at the segment's origin
                m.eq_data[eq, 3:6] = R1.T @ (d.xpos[body] - p1)  # ... which sits here in the gripper frame
                m.eq_data[eq, 6:10] = rel_quat
                m.eq_data[eq, 10] = 1.0 if segment == nearest else self.config.extra_weld_torquescale
                d.eq_active[eq] = 1
                welds.append(int(eq))
        self.held_welds = tuple(sorted(set(self.held_welds) | set(welds)))
        self._over_limit_s = 0.0

    def release(self) -> None:
        for eq in self.held_welds:
            self.data.eq_active[eq] = 0
        self.held_welds = ()
        self.load_n = np.zeros(3)

    def held_indices(self) -> list[int]:
        """Harness list indices the gripper holds (through at least one weld)."""
        held = []
        for k, h in enumerate(self.scene.harnesses):
            if any(eq in self.held_welds for eq in h.welds):
                held.append(k)
        return held

    def held_part(self) -> str | None:
        """What the fingers closed on, by the held segments: "connector" (an end segment, which carries a housing),
        "clip" (one with a tab along the line) or "cable"; None if nothing."""
        parts = set()
        for h in map(self.harness, self.held_indices()):
            bodies = {int(h.bodies[s]) for s, eq in enumerate(h.welds) if eq in self.held_welds}
            parts.add("cable")
            for part, geoms in (("connector", h.connector_geoms), ("clip", h.clip_geoms)):
                if bodies & set(self.model.geom_bodyid[geoms].tolist()):
                    parts.add(part)
        return next((p for p in HELD_PARTS if p in parts), None)

    def held_ids(self) -> tuple[int, ...]:
        return tuple(self.harness(i).harness_id for i in self.held_indices())

    def weld_force_n(self) -> np.ndarray:
        """Force the held load exerts on the gripper now (cell frame), from the welds' constraint forces."""
        if not self.held_welds:
            return np.zeros(3)
        d = self.data
        # equality rows come first among the constraint rows (MuJoCo orders them so), d.ne of them. A plain
        # loop: this runs on every step, and np.isin on a few dozen ids costs several times as much
        held = self.held_welds
        rows = [row for row, eq in enumerate(d.efc_id[: d.ne].tolist()) if eq in held]
        force = np.zeros(3)
        # a weld's rows come 3 translational (cell axes) then 3 rotational, per active weld in order; the
        # constraint is body1 (gripper) minus body2 (segment), so its force is what pulls on the gripper
        for start in rows[::6]:
            force += d.efc_force[start : start + 3]
        return force

    def update_load(self) -> None:
        """Filter the welds' force into `load_n`; a pull over the grip limit for long enough slips."""
        if not self.held_welds:
            return
        c = self.config
        alpha = min(1.0, self.model.opt.timestep / max(c.ft_filter_time_s, 1e-9))
        self.load_n = (1 - alpha) * self.load_n + alpha * self.weld_force_n()
        magnitude = math.sqrt(self.load_n.dot(self.load_n))  # np.linalg.norm's own sum, without its overhead
        if self.attempt is not None:
            self.attempt.peak_pull_n = max(self.attempt.peak_pull_n, magnitude)
        self._over_limit_s = self._over_limit_s + self.model.opt.timestep if magnitude > c.grip_force_limit_n else 0.0
        if self._over_limit_s >= c.grip_slip_time_s:
            self.release()  # the pull tore it out of the fingers
            if self.attempt is not None and self.attempt.disposition == "pending":
                self.attempt.disposition = "slipped"
                self.attempt.slipped_s = float(self.data.time)

    # ------------------------------------------------------------------ attempts

    def start_attempt(self, pose: TcpPose, held_ids: tuple[int, ...]) -> AttemptRecord:
        record = AttemptRecord(len(self.attempts), pose, float(self.data.time), held_ids)
        if not held_ids:
            record.disposition = "empty"
        self.attempts.append(record)
        self.attempt = record
        return record

    def motion_finished(self, kind: str) -> None:
        if kind == "place":
            deliver(self)
        for listener in self.finished_listeners:
            listener(kind)

    # ------------------------------------------------------------------ snapshots

    def snapshot(self) -> Snapshot:
        data = mujoco.MjData(self.model)
        mujoco.mj_copyData(data, self.model, self.data)
        return Snapshot(
            data,
            self.model.eq_data.copy(),
            self.held_welds,
            tuple(sorted(self.parked)),
            self.tcp,
            self.gripper_closed,
            self.grip_width_m,
            self.load_n.copy(),
            copy.deepcopy(self.attempts),
            self.last_placed_count,
        )

    def restore(self, snapshot: Snapshot) -> None:
        """Back to a snapshot of this same bin (not across a reload)."""
        if snapshot.data.qpos.shape != self.data.qpos.shape:
            raise ValueError("snapshot belongs to another bin (the model changed with a reload)")
        mujoco.mj_copyData(self.data, self.model, snapshot.data)
        self.model.eq_data[:] = snapshot.eq_data
        self.held_welds = snapshot.held_welds
        self.parked = set(snapshot.parked)
        self.tcp = snapshot.tcp
        self.gripper_closed = snapshot.gripper_closed
        self.grip_width_m = snapshot.grip_width_m
        self.load_n = snapshot.load_n.copy()
        self._over_limit_s = 0.0
        self.attempts = copy.deepcopy(snapshot.attempts)
        self.attempt = self.attempts[-1] if self.attempts else None
        self.last_placed_count = snapshot.last_placed_count

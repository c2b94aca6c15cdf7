"""Every number of the physics-simulated cell in one frozen dataclass (`[backend.sim]` in TOML, field by field).

Fields are plain floats, ints, bools, strings or tuples of floats, like `FakeConfig`, so that a TOML table
maps onto them one to one. Sensor and arm fields share their names with `FakeConfig` where they mean the
same thing (the fake's motion path and depth noise are reused with these values).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from hal.types import MOTION_KINDS


@dataclass(frozen=True)
class HarnessKind:
    """One kind of harness: the paper's training harness and its two unseen kinds (Table IV)."""

    length_m: float  # main line, end connector to end connector
    branches_min: int
    branches_max: int
    loop_diameter_min_m: float  # they lie as loose rings this wide
    loop_diameter_max_m: float


HARNESS_KINDS: dict[str, HarnessKind] = {
    "training": HarnessKind(0.74, 1, 2, 0.20, 0.30),
    "short": HarnessKind(0.45, 1, 1, 0.16, 0.22),
    "long": HarnessKind(1.15, 1, 2, 0.22, 0.32),
}

TRAJECTORY_SOURCES = ("cartesian", "nextage")
DROP_PACKINGS = ("interleave", "weave")


@dataclass(frozen=True)
class SimConfig:
    # --- harnesses (a tree of capsules per harness: free root at the first junction, ball joints) ---
    harness_kind: str = "training"  # one of HARNESS_KINDS
    cable_radius_min_m: float = 0.004  # per harness radius drawn in [min, max]: 8-10 mm bundles
    cable_radius_max_m: float = 0.005
    # Longer branches, Table I dl / tfs at the NEXTAGE default (48 piles a seed; the piles settle differently, so
    # not pile for pile): 0.2-0.3 m gave 60 / 85, 65 / 73, 69 / 83 % on seeds 10, 12, 14 against the default's 75 /
    # 85, 69 / 75, 75 / 90 % (144 piles: 65 / 81 % against 73 / 83 %); 0.25-0.35 m on seed 14 gave 79 / 85 %: no
    # trend with length, within the noise (benchmarks/results/sim_actions_seed1{0,2,4}_nextage_*.jsonl). Kept
    branch_length_min_m: float = 0.10
    branch_length_max_m: float = 0.20
    # capsule length; shorter is smoother and slower. At 4 cm a tfs action ran at 1.8 x real time with 10 objects
    # and 0.65 with 20 (the same 3 piles each), at 6 cm at 3.6 and 1.16; Table I stayed within its noise (71
    # and 69 piles: dl 65 / 70 %, tfs 89 / 84 %)
    segment_length_m: float = 0.06
    # EI of the bundle; joint stiffness is EI / segment length. Stiffer rings keep their loops when lifted and
    # hook more (0.01: few picks succeed by any action), softer ones drape and slide off (0.002: most do). At the
    # NEXTAGE default, 6e-3 gave dl 73, tfs 79 % on seed 10's 48 piles against 75 / 85 % (the piles settle
    # differently, so not pile for pile; benchmarks/results/sim_actions_seed10_nextage_stiffness_6e-3.jsonl)
    bending_stiffness_nm2: float = 4e-3
    # plastic set: once a bin is filled, each cable's rest shape moves this share of the way (per joint) to the
    # shape it lies in, as a taped bundle keeps the bends it was packed in; 0: every harness springs back to its
    # made ring, 1: to how it lies, hooked round its neighbours. Table I at 1, dl / tfs on seeds 10, 12, 14 (144
    # piles, filled the same as at 0): dl 72, tfs 88 % against 73 / 83 % (dl lost 18 piles and won 17, tfs lost 8
    # and won 14): the helix frees set cables more often, the straight lift no less. Stiffening the set cables
    # 2.5-fold besides (a local patch, seed 10) made every action harder: dl 48, tfs 67 %. At 15 consecutive
    # objects the set helped the direct lift most: DL 66.2 %, TFS 83.5 % (seeds 0-15 and 0-14) against 56.8 / 79.7 %
    # at 0 on the same seeds, so TFS - DL fell from +22.9 to +17.3. Kept off
    # (benchmarks/results/sim_actions_seed1{0,2,4}_nextage_rest_set1.jsonl, table_v_sim_nextage_rest_set1/)
    rest_shape_set: float = 0.0
    joint_damping_nms: float = 2e-4  # per ball joint, N m s / rad
    joint_armature_kgm2: float = 2e-6  # per ball joint: keeps 3 g segments stable at 4 ms
    cable_mass_per_m_kg: float = 0.08
    # along the cable, across, high. The real housings are about 30 x 21 mm in the paper's depth images.
    # Tuned on 8 piles of 10 (same seeds): at 20 x 15 x 12 mm dl, h and tfs all succeeded 4 of 8 times (a
    # loop slides over a small block); at this size dl 2, h 2, tfs 6 of 8 (connectors catch on straight lifts).
    # Larger still, 45 x 32 x 22 mm (Table I, seeds 10, 12, 14, 144 piles, filled differently): dl 63, tfs 81 %
    # against 73 / 83 %, dl 56, 69, 65 % by seed: the lever that singles out the straight lift most of all those
    # tried, but on blocks half as large again as the real ones, and dl stays above 50 %. Kept
    # (benchmarks/results/sim_actions_seed1{0,2,4}_nextage_connector_45mm.jsonl)
    connector_size_m: tuple[float, float, float] = (0.035, 0.025, 0.018)
    clips_per_harness: int = 2  # clip tabs along the main line (the real harness has them); without, fewer tangles
    clip_size_m: tuple[float, float, float] = (0.012, 0.012, 0.008)  # along, sticking out, high
    # a head across the tab's outer end (along, out, high), as the real fir-tree clips have: a T whose
    # undercuts can hook a cable; zeros: a plain tab. Probed with a 4 x 16 x 6 mm stem and a 16 x 4 x 8 mm
    # head: every action gets harder, dl no more than the others. Seed 10: dl 33, h 46, hs 58, f 62, fs 67,
    # tf 67, tfs 75 %; seed 12: dl 57, h 52, hs 65, f 61, fs 52, tf 65, tfs 70 %; the 47 piles together dl 45,
    # tfs 72 % (plain tabs, 72 piles: 51 / 79 %). A 12 N grip on top (same piles as seed 10's) lifted dl to
    # 54 % and left tfs at 75 %. Kept off
    clip_head_size_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # a locking latch on top of each connector (along, across, high), at its far end, as automotive housings have:
    # a step a cable can catch on; zeros: a plain block. A 15 x 10 x 6 mm latch on the default housings (Table I,
    # seed 10's 48 piles, filled differently): dl 71, tfs 77 % against 75 / 85 %: both harder, as with clip heads.
    # Kept off (benchmarks/results/sim_actions_seed10_nextage_connector_latch.jsonl)
    connector_latch_size_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    clip_mass_kg: float = 0.0005
    connector_mass_kg: float = 0.002  # a harness then weighs 0.74-0.87 N, as the force check expects
    # sliding friction of cables and connectors on each other and on the bin during motions (and grasps).
    # With an 8 N grip and piles filled at the same value: at 0.5 most direct lifts succeed, at 0.7 tangles
    # lock until the grip slips, whatever the action. With a firmer grip (grip_force_limit_n) a rougher
    # contact lets a straight lift carry hooked harnesses along, while the helix pulls the held one out of
    # them: Table I, dl and tfs on the same 48 piles (sim_actions --seed 10 --trials 12, filled at 0.6),
    # 0.6 / 8 N: dl 71, tfs 75 %; 0.8 / 20 N: 73, 90 %; 1.0 / 30 N: 65, 90 %; 1.3 / 40 N: 67, 88 %
    friction: float = 1.0
    # MuJoCo's impratio: frictional over normal impedance of the elliptic cones. At 1 a loaded contact creeps
    # (hooked cables slowly slide off each other under any steady pull); larger values hold a static hook.
    # Table I at 5 on the same 24 piles as at 1 (seed 10, settled at 1): dl 62 / tfs 71 % against 62 / 83 %; dl
    # flipped 4 piles each way, tf and tfs lost 3 and gained none. Settled at 5 too (other piles): dl 33 / tfs
    # 71 % on seed 10's, 71 / 83 % on seed 12's (at 1: 51 / 79 % on 72 piles). Firmer hooks do not single out
    # the straight lift: kept at 1
    friction_impratio: float = 1.0
    # sliding friction of cables on the bin and the table during motions (the geoms' priority makes theirs count);
    # 0: `friction`, as for every contact before. A real tote is smooth plastic. Table I, dl / tfs on seed 10's first
    # 24 piles (--trials 6), against 71 / 83 % at 0: 0.4 gave 54 / 75 % (dl lost 5 piles, won 1), 0.6 67 / 71 %,
    # 2.0 75 / 83 %: a slippery bin lets a pull drag the others along, whatever the action; at 15 consecutive objects
    # (seeds 0-4) 0.4 left DL and FM where they were (68 / 86 % against 70 / 86 %). Kept off
    bin_friction: float = 0.0
    loop_ellipticity_max: float = 0.15  # rest shape: rings are not circles
    loop_spiral_max: float = 0.15  # rest shape: radius drift per turn, the overlapping ends do not coincide
    loop_pitch_max_m: float = 0.03  # rest shape: a coil rises up to this much per turn (rings are not flat)
    loop_wave_max_m: float = 0.03  # rest shape: up-and-down waves along the main line (1.5-3 per turn)

    # --- how a bin is filled: rings laid out in the bin, let fall, settled, stirred and rested ---
    # weave: rings laid flat, each crossing over or under by the two harnesses' layer values (`hal.sim.weave`),
    # a mat of nested rings as in the paper's depth images; interleave: each rigid, tilted ring lowered into the
    # pile as a whole (`hal.sim.drop`, the default before). Table I dl / tfs at the NEXTAGE default (48 piles a
    # seed, sim_actions --trials 12; the piles differ between packings): interleave 75 / 85 and 69 / 75 % on
    # seeds 10 and 12 (and 75 / 90 % on 14); weave at weave_layer_wave 0: 67 / 88 and 75 / 88 %, 0.2: 71 / 90 and
    # 62 / 85 %, 0.5: 60 / 90 and 50 / 83 %, 1.0: 60 / 81 % on seed 10. Flat rigid rings (interleave at
    # drop_tilt_max_rad 0) gave 71 / 75 % on seed 10: the draped mat frees the helix, not the flat rings. All
    # seven actions on woven piles at 0.5, seeds 10, 12 and 14 (144 piles): dl 60, h 68, hs 74, f 76, fs 80, tf 83, tfs
    # 87 %, in Table I's order on each seed (the paper: 39, 59, 75, 81, 82, 88, 90), which interleaved piles never kept
    # (benchmarks/results/sim_actions_seed1{0,2}_nextage_*.jsonl). But Table V at 15 consecutive objects, seeds 0-15,
    # with the shipped model (trained on interleaved piles): DL 66.0 / 243, TFS 81.5 / 128, FM 78.3 / 149, FM - DL
    # +12.3 against interleave's +23.4 on the same seeds (benchmarks/results/table_v_sim_nextage_weave/): picks
    # loosen a woven mat (worn in by up to 6 picks, seed 10: dl 68, tfs 86 % against 60 / 90 % fresh). A model
    # trained on 200 woven scenes did no better there (FM 75.6 / 144, benchmarks/results/training_weave/), so it stays
    # at interleave: the shipped models, their data and every table are interleave's
    drop_packing: str = "interleave"
    # each harness's layer value is a level drawn in [0, 1] plus a wave of this amplitude along its cable (0.3-0.6 m
    # long): a harness goes over some cables and under others, and two cross both ways. 0: flat rings stacked
    weave_layer_wave: float = 0.5
    # interleave only: tilt of each ring from the horizontal; tilted rings thread into others
    drop_tilt_max_rad: float = 1.3
    drop_clearance_m: float = 0.004  # gap kept between harnesses in the initial packing
    drop_gap_m: float = 0.01  # interleave only: extra height above the packing each harness falls from
    settle_time_max_s: float = 3.0  # simulated seconds a fresh bin may take to come to rest
    settle_speed_m_s: float = 0.01  # ... it is at rest when no point moves faster than this
    settle_speculative: bool = True  # speculative contacts while settling: falling cables do not tunnel
    # then the bin rests under the motions' solver options until every harness sleeps, at most this long
    # (simulated s), before the cell may look at it: a dense pile called settled above still creeps
    # (23 objects: 4.7 mm on average over 5 s) and grasps planned on its capture closed on nothing. 0: no rest.
    # Table I on the same 24 piles (seed 10) against no rest: dl 75, h 83, hs 88, f 83, fs 79, tf 75, tfs 79 %
    # against 62, 67, 79, 75, 71, 79, 83 %: a grasp that finds its part helps the simple actions most
    rest_time_max_s: float = 8.0
    # ... and so does a pile a pick disturbed, before each capture of a run (also at most rest_time_max_s): a pile
    # dragged, fallen back or put back into creeps for tens of seconds under soft contacts, where static friction
    # holds a real one. Without this rest, DL at 15 consecutive objects (seeds 0-1) closed on nothing in 6 of 27
    # attempts, all 6 on frames of a pile still awake (16 of the 27; none of the 11 taken at rest): the harness
    # bodies within 30 mm of the grasp moved up to 14 mm in the 7 s from the capture to the fingers closing.
    # With it: 0 of 20
    rest_before_capture: bool = True
    wall_margin_m: float = 0.005  # the initial packing keeps cables this clear of the inner walls
    # the paper's operators shuffle a reloaded bin by hand: a rod stirs the settled pile this many turns around
    # the bin centre near the floor, then the pile settles again (0: no shuffle). Table I on 72 piles
    # (sim_actions --seed 10 --trials 6 and --seed 12 --trials 12) went from dl 70, h 71, hs 74, f 71, fs 74,
    # tf 87, tfs 84 % unshuffled to dl 51, h 65, hs 65, f 65, fs 67, tf 71, tfs 79 % at 2 turns: in the
    # paper's order, a straight lift now fails as often as it succeeds. 4 turns at the current physics (seed 10,
    # 47 of the 48 piles): dl 74, tfs 85 % against 66 / 91 % at 2 turns: more stirring does not tighten a pile
    shuffle_turns: float = 2.0
    shuffle_rod_radius_m: float = 0.012
    shuffle_circle_share: float = 0.3  # circle radius as a share of the bin's smaller inner side
    shuffle_tip_height_m: float = 0.025  # rod tip above the bin floor while stirring
    shuffle_speed_m_s: float = 0.3

    # --- physics ---
    timestep_s: float = 0.004
    solver_iterations: int = 100  # a cap: CG converges in about 25 on a pile being pulled
    # MuJoCo's noslip post-solver (iterations; 0: off) in the motions and the rests before captures, not while a
    # bin is dropped, stirred and settled: it removes the creep of soft frictional contacts, so a loaded hook holds
    # as static friction holds a real one. Table I at 10 on seed 10's 48 piles (filled the same; 46 grasped the
    # same part): dl 50, tfs 67 % against 71 / 85 % (dl lost 14 piles, won 4; tfs lost 10, won 1; 7 direct lifts
    # slipped in the place), at 1.2 times the wall time. Hooks that hold hold against the helix too: kept off
    # (benchmarks/results/sim_actions_seed10_noslip10.jsonl). With noslip and less friction in the motions, so that
    # only geometry holds a hook (NEXTAGE default, the first 41-42 of seed 10's 48 piles, stopped there; against 78-79
    # / 85-86 % on the same piles): friction 0.6 gave dl 76, tfs 79 %; 0.4 dl 83, tfs 88 %: neither singles out dl
    # (sim_actions_seed10_noslip10_friction0{6,4}.jsonl)
    noslip_iterations: int = 0
    solver_tolerance: float = 1e-4  # during motions (and grasps)
    settle_solver_tolerance: float = 1e-4  # while a fresh bin settles: how the pile lies and holds
    # impratio while a bin is filled (dropped, settled, shuffled): apart from friction_impratio, so that a probe
    # of how hooks hold under a pull runs on the very same piles
    settle_friction_impratio: float = 1.0
    # sliding friction while a bin is filled (dropped, stirred, settled), apart from `friction` for the same
    # reason. Lower than in the motions: a bin is filled by shaking, and cables shaken slide into each other.
    # Filled at 1.0 too, the piles come out looser: dl 83, tfs 88 % (48 other piles, 1.0 / 30 N). Filled at
    # 0.4 they come out tighter, and the helix no longer frees them: dl 56, tfs 75 % against 65 / 90 % at 0.6
    # (sim_actions --seed 10 --trials 12 --actions dl tfs, the same 48 piles' seeds; tfs lost 9, gained 2)
    settle_friction: float = 0.6
    contact_timeconst_s: float = 0.008  # geom solref; at least two timesteps
    # geom solimp (dmin, dmax, width in m) during motions and grasps: how hard a contact is. At MuJoCo's default a
    # cable pulled against the held one sinks into it under load: up to 8 mm of the 8-10 mm two cables span, in
    # direct lifts of seed 12's piles that peaked at 14-25 N, so a hard pull can draw one cable through another.
    # At (0.99, 0.99, 0.001) that fell to 1-6 mm, but Table I (dl / tfs, 48 piles each, filled alike, rested under
    # the harder contacts) fell on seed 12, 73 / 85 % to 56 / 75 % (dl lost 11 piles and won 3, tfs lost 8, won
    # 3), and stayed within noise on seed 10, 71 / 85 % to 73 / 83 % (dl lost 4, won 5): where the straight lift
    # got harder, so did the helix, and the piles took twice the wall time. Kept at MuJoCo's default
    contact_impedance: tuple[float, float, float] = (0.9, 0.95, 0.001)
    settle_contact_impedance: tuple[float, float, float] = (0.9, 0.95, 0.001)  # ... while a bin is filled
    speculative: bool = False  # speculative contacts during motions (settling has its own switch)
    sleep: bool = True  # resting harnesses drop out of the pipeline (the main speed-up in big piles)
    sleep_tolerance_m_s: float = 5e-3  # the pile creeps at 2-3 mm/s under soft contacts; that is rest

    # --- bin and surroundings ---
    bin_wall_thickness_m: float = 0.01
    table_z_m: float = -0.02  # the table the bin stands on, below the bin floor
    park_origin_m: tuple[float, float, float] = (5.0, 0.0, 0.0)  # delivered harnesses are parked here, out of view
    park_spacing_m: float = 1.5

    # --- depth camera (ray cast; same sensor effects as the fake camera) ---
    capture_time_s: float = 1.0  # a structured-light scan and transfer (PhoXi M: about 0.5-1.5 s)
    depth_noise_std_m: float = 0.001
    dropout_fraction: float = 0.015
    dropout_blob_radius_max_px: int = 2
    edge_dropout: bool = True
    edge_dropout_probability: float = 0.1
    edge_jump_m: float = 0.006

    # --- gripper ---
    gripper_close_time_s: float = 0.5  # open and close alike
    grasp_centre_tolerance_m: float = 0.003  # fingertips may be this far above a cable's centre line and hold it
    # a rigid block (connector, clip tab) is clamped by its flat sides: held once the fingertips reach this far
    # below its top (the FGE inserts 9 mm; a round cable needs the tips under its centre line instead)
    block_grip_depth_m: float = 0.005
    # a pull above this (held for grip_slip_time_s) slips out of the fingers (the pull a two-finger grip of
    # some 30 N on a taped bundle holds). At 8 N most failures were the held harness slipping out during the
    # place, whatever the action; at 20 N with friction 0.6 and friction_impratio 5, on 24 piles, dl 79, tfs
    # 88 % (8 N: 62 / 83 %). See `friction` for the pair chosen. It equals the cell's protective stop
    # (cell/safety.py max_force_n), which acts at once: a hard hook can now stop the arm before it slips
    grip_force_limit_n: float = 30.0
    grip_slip_time_s: float = 0.1
    # the fingers caught more than one segment of a harness: the one nearest the TCP is welded in full, the
    # others held at their position with this share of a weld's torque (1: in full, as before it existed).
    # Full welds on a main line and its branch at their junction diverged a run (consecutive 5, seed 4)
    extra_weld_torquescale: float = 0.0
    # ... unless it shares a joint with a segment already held there (its parent, its child, a sibling on the same
    # junction): the joint ties it to the fingers already. Welded as well, the held chain could whip in free air
    # until the state turned to NaN: both divergences inside a motion in the 52 runs at 15 consecutive objects
    # (FM seed 0 in the force check, IM seed 3 in the place) held two adjacent segments. Left to the joint, none
    # of the 112 consecutive runs of `table_v_sim_joined_welds` diverged. True: welded too, as before this existed
    weld_joined_segments: bool = False
    gripper_mass_kg: float = 0.35  # hangs below the wrist sensor; set_bias removes its weight

    # --- arm ---
    # nextage: the NEXTAGE planner's IK and toppra timing, the gripper on forward kinematics, as the robot
    # moves; cartesian: uniform speed along the waypoints over the per-kind durations below (the fake arm's,
    # reaching every pose in the reach box; the earlier default: the results recorded with it say so)
    trajectory_source: str = "nextage"
    home_pose: tuple[float, float, float, float] = (0.45, 0.0, 0.45, 0.0)  # x, y, z, yaw at start
    reach_min_m: tuple[float, float, float] = (0.0, -0.6, -0.005)  # reach box in the cell frame
    reach_max_m: tuple[float, float, float] = (1.0, 0.6, 0.8)
    duration_approach_s: float = 4.0  # used when a motion carries no nominal duration (as the fake's)
    duration_descend_s: float = 1.0
    duration_lift_s: float = 1.2
    duration_helix_s: float = 5.0
    duration_spin_s: float = 0.5
    duration_place_s: float = 5.0
    duration_recover_s: float = 5.0
    duration_home_s: float = 2.0
    duration_waypoints_s: float = 1.5
    yaw_path_radius_m: float = 0.05  # a yaw change counts as this lever of path length when timing a path
    helix_center_xy_m: tuple[float, float] = (0.525, 0.065)  # c_H, for the motion path's helix angle

    # --- wrist force/torque sensor ---
    ft_sample_rate_hz: float = 100.0
    ft_noise_std_n: float = 0.05
    ft_torque_noise_std_nm: float = 0.003
    ft_raw_offset_max_n: float = 2.0  # raw sensor offset before bias, drawn per seed
    tcp_offset_m: float = 0.12  # sensor origin above the TCP: the lever of torques
    ft_filter_time_s: float = 0.02  # the weld force is averaged over this long (one sample of a real sensor)

    # --- referee ---
    out_of_bin_share: float = 0.5  # the held harness is out with more than this share of its length out of the bin
    # any other harness with more than this share out was dragged out with it. Less is still in the bin (a tail
    # draped over the rim, or one lifted a little and fallen back): the pick took one harness, as the paper
    # counts a success. At 0.1 such disturbances failed a pick: on the same 24 piles (sim_actions --seed 10)
    # dl 42 %, tfs 71 % at 0.1 against dl 71 %, tfs 92 % at 0.5
    dragged_share: float = 0.5
    inside_margin_m: float = 0.02  # "inside the bin": within the bin box grown by this much
    output_carry_m: float = 0.3  # after a place the held harness is carried this much further out, then judged
    output_carry_s: float = 3.0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, list):
                object.__setattr__(self, f.name, tuple(float(v) for v in value))
        self._check()

    def _check(self) -> None:
        def bad(name, why):
            raise ValueError(f"backend.sim.{name}: {why} (got {getattr(self, name)!r})")

        if self.harness_kind not in HARNESS_KINDS:
            bad("harness_kind", f"must be one of {', '.join(HARNESS_KINDS)}")
        if self.drop_packing not in DROP_PACKINGS:
            bad("drop_packing", f"must be one of {', '.join(DROP_PACKINGS)}")
        if self.trajectory_source not in TRAJECTORY_SOURCES:
            bad("trajectory_source", f"must be one of {', '.join(TRAJECTORY_SOURCES)}")
        for lo, hi in (("cable_radius_min_m", "cable_radius_max_m"), ("branch_length_min_m", "branch_length_max_m")):
            if getattr(self, lo) > getattr(self, hi):
                bad(lo, f"must not exceed {hi}={getattr(self, hi)!r}")
        for name in (
            "cable_radius_min_m",
            "segment_length_m",
            "bending_stiffness_nm2",
            "cable_mass_per_m_kg",
            "connector_mass_kg",
            "timestep_s",
            "solver_iterations",
            "contact_timeconst_s",
            "capture_time_s",
            "gripper_close_time_s",
            "grip_force_limit_n",
            "ft_sample_rate_hz",
            "settle_time_max_s",
            "park_spacing_m",
            "friction_impratio",
            "block_grip_depth_m",
            "solver_tolerance",
            "settle_solver_tolerance",
            "settle_friction_impratio",
            "settle_friction",
            "shuffle_rod_radius_m",
            "shuffle_speed_m_s",
        ):
            if getattr(self, name) <= 0:
                bad(name, "must be positive")
        if self.contact_timeconst_s < 2 * self.timestep_s:
            bad("contact_timeconst_s", f"must be at least two timesteps ({2 * self.timestep_s} s)")
        if not 0.0 <= self.dropout_fraction < 1.0:
            bad("dropout_fraction", "must be in [0, 1)")
        for name in ("out_of_bin_share", "dragged_share"):
            if not 0.0 < getattr(self, name) < 1.0:
                bad(name, "must be in (0, 1)")
        if not 0.0 <= self.rest_shape_set <= 1.0:
            bad("rest_shape_set", "must be in [0, 1]")
        if not 0.0 <= self.extra_weld_torquescale <= 1.0:
            bad("extra_weld_torquescale", "must be in [0, 1]")
        if not 0.0 <= self.drop_tilt_max_rad <= math.pi / 2:
            bad("drop_tilt_max_rad", "must be in [0, pi/2]")
        for name in ("shuffle_turns", "rest_time_max_s", "bin_friction", "noslip_iterations", "weave_layer_wave"):
            if getattr(self, name) < 0:
                bad(name, "must be >= 0")
        if not 0.0 < self.shuffle_circle_share < 0.5:
            bad(
                "shuffle_circle_share",
                "must be in (0, 0.5): the circle's radius is this share of the bin's smaller "
                "side, so at 0.5 the rod would run along the wall",
            )
        if self.clips_per_harness < 0:
            bad("clips_per_harness", "must be >= 0")
        for name in ("clip_head_size_m", "connector_latch_size_m"):
            sizes = getattr(self, name)
            if any(v < 0 for v in sizes) or (0 < sum(v > 0 for v in sizes) < 3):
                bad(name, "must be three sizes > 0 or all 0 (none)")
        for name, n in (
            ("connector_size_m", 3),
            ("clip_size_m", 3),
            ("clip_head_size_m", 3),
            ("connector_latch_size_m", 3),
            ("helix_center_xy_m", 2),
            ("home_pose", 4),
            ("contact_impedance", 3),
            ("settle_contact_impedance", 3),
            ("reach_min_m", 3),
            ("reach_max_m", 3),
            ("park_origin_m", 3),
        ):
            if len(getattr(self, name)) != n:
                bad(name, f"must have {n} values")
        for name in ("contact_impedance", "settle_contact_impedance"):
            low, high, width = getattr(self, name)
            if not (0.0 < low < 1.0 and 0.0 < high < 1.0 and width > 0):
                bad(name, "must be (dmin, dmax, width): impedances in (0, 1) and a width > 0 in metres")
        for kind in MOTION_KINDS:
            if self.duration_for(kind) <= 0:
                bad(f"duration_{kind}_s", "must be positive")

    @property
    def kind(self) -> HarnessKind:
        return HARNESS_KINDS[self.harness_kind]

    def duration_for(self, kind: str) -> float:
        """Default duration of a motion kind (when the motion carries no nominal duration)."""
        return float(getattr(self, f"duration_{kind}_s", self.duration_waypoints_s))

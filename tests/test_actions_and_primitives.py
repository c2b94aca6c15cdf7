import math

import numpy as np
import pytest

from core.actions import ACTION_NAMES, ACTIONS, MOST_COMPLEX, action_by_name, nominal_phase_durations_s
from core.poses import TcpPose
from hal import primitives
from hal.types import Motion


def test_action_table_matches_paper_table_one():
    assert ACTION_NAMES == ("dl", "h", "hs", "f", "fs", "tf", "tfs")
    assert [a.complexity for a in ACTIONS] == list(range(7))
    assert [a.paper_duration_s for a in ACTIONS] == [1.2, 2.3, 2.8, 5, 5.5, 8.2, 8.7]
    assert [a.paper_successes_of_80 for a in ACTIONS] == [31, 47, 60, 65, 66, 70, 72]
    assert action_by_name("fs").helix_angle_rad == pytest.approx(2 * math.pi)
    assert action_by_name("hs").spin_angle_rad == pytest.approx(math.pi / 2)
    assert MOST_COMPLEX.name == "tfs"
    with pytest.raises(KeyError, match="unknown action 'zz'"):
        action_by_name("zz")


@pytest.mark.parametrize("action", ACTIONS, ids=ACTION_NAMES)
def test_phase_durations_add_up_to_table_time(action):
    lift_s, helix_s, spin_s = nominal_phase_durations_s(action)
    assert lift_s + helix_s + spin_s == pytest.approx(action.paper_duration_s)
    assert (helix_s > 0) == action.has_helix and (spin_s > 0) == action.has_spin


def test_helix_follows_the_ellipse_and_rises_in_proportion():
    helix = primitives.HelixParams()
    start = TcpPose(0.50, 0.05, helix.start_height_m, 0.3)
    for action in ACTIONS[1:]:
        path = primitives.helix_path(start, helix, action.helix_angle_rad)
        end = path[-1]
        assert end.z_m == pytest.approx(helix.start_height_m + helix.rise_m * action.helix_angle_rad / (4 * math.pi))
        # after the blend-in quarter turn every waypoint lies on the ellipse around c_H
        for p in path[len(path) // 2 :]:
            r = ((p.x_m - helix.center_x_m) / helix.radius_x_m) ** 2 + (
                (p.y_m - helix.center_y_m) / helix.radius_y_m
            ) ** 2
            assert r == pytest.approx(1.0, abs=1e-9)
        assert all(p.yaw_rad == start.yaw_rad for p in path)  # gripper keeps the grasp yaw
        steps = np.diff([[p.x_m, p.y_m, p.z_m] for p in (start,) + path], axis=0)
        assert np.linalg.norm(steps, axis=1).max() < 0.08  # continuous: no jump between waypoints


def test_spin_is_two_way_about_the_vertical():
    at = TcpPose(0.5, 0.0, 0.4, 0.2)
    motion = primitives.spin_motion(at, action_by_name("tfs"))
    yaws = [p.yaw_rad - at.yaw_rad for p in motion.waypoints]
    assert yaws == pytest.approx([math.pi / 2, -math.pi / 2, 0.0])
    assert all(p.position.tolist() == at.position.tolist() for p in motion.waypoints)


def test_approach_rises_to_travel_height_before_moving_over():
    geometry = primitives.PickGeometry()
    start = TcpPose(0.2, 0.4, 0.05, 0.0)
    motion = primitives.approach(start, TcpPose(0.5, 0.0, 0.02, 1.0), geometry)
    assert motion.waypoints[0].z_m >= geometry.travel_height_m
    assert motion.waypoints[-1].z_m == pytest.approx(0.02 + geometry.approach_height_m)


def test_motion_rejects_unknown_kind_and_empty_path():
    with pytest.raises(ValueError, match="unknown motion kind"):
        Motion("dance", (TcpPose(0, 0, 0, 0),))
    with pytest.raises(ValueError, match="no waypoints"):
        Motion("lift", ())


def test_after_a_put_back_the_arm_clears_the_bin_by_way_of_travel_height():
    geometry = primitives.PickGeometry()
    released = TcpPose(0.525, 0.065, geometry.recover_height_m, 0.3)
    motion = primitives.clear_of_bin(released, geometry)
    first, *_, last = motion.waypoints
    assert (first.x_m, first.y_m, first.z_m) == (released.x_m, released.y_m, geometry.travel_height_m)  # up first
    assert (last.x_m, last.y_m, last.z_m) == (geometry.place_x_m, geometry.place_y_m, geometry.place_z_m)
    # the attempt's plan holds it: place, or put back and clear, both from where the action ends
    pick = primitives.PickSteps(
        TcpPose(0.5, 0.0, 0.03, 0.0), ACTIONS[0], primitives.HelixParams(), geometry, (0.525, 0.065)
    )
    motions = pick.nominal_motions(released)
    assert [m.kind for _, m in motions][-4:] == ["place", "recover", "home", "home"]
    put_back_clear, empty_grasp_clear = motions[-2][0], motions[-1][0]
    assert put_back_clear.z_m == geometry.recover_height_m  # from where the put-back released it
    assert empty_grasp_clear == pick.grasp  # and from the grasp, should the fingers close on nothing

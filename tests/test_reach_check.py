"""Policies pass over pairs the arm cannot plan: the order of preference, the reasons, and the cell's stop
when nothing is within reach."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cell.experiment import configure
from cell.factory import bin_workspace, make_backend
from cell.safety import SafetyConfig, SafetySupervisor, workspace_fence
from core.actions import ACTIONS, MOST_COMPLEX
from core.poses import TcpPose
from hal import primitives
from policy.asp_policy import AspPolicy, choose_pair, ranked_pairs
from policy.baselines import make_baseline
from policy.collection_policy import CollectionPolicy
from policy.plan import NoReachablePick, first_reachable
from tests.test_safety import ScriptedArm, ScriptedWrist


@pytest.fixture(scope="module")
def scene():
    config = configure(objects=8)
    return make_backend(config, seed=3).camera.capture(3.0), config.fge_params(), bin_workspace(config)


def refusing(*refused_uv):
    """A reach check that refuses the grasps at these pixels, and records every question."""
    asked = []

    def reach(grasp, action):
        asked.append(((grasp.u_px, grasp.v_px), action.name))
        return "out of reach (test)" if (grasp.u_px, grasp.v_px) in refused_uv else None

    return reach, asked


def test_first_reachable_returns_the_first_pair_that_passes_and_why_the_others_did_not():
    grasps = ["g0", "g1", "g2"]

    def reach(g, a):
        return None if g == "g2" else f"{g} blocked"

    index, action, problems = first_reachable([(0, ACTIONS[0]), (1, ACTIONS[3]), (2, ACTIONS[6])], grasps, reach)
    assert (index, action.name) == (2, "tfs")
    assert problems == ("grasp #1 dl: g0 blocked", "grasp #2 f: g1 blocked")
    with pytest.raises(NoReachablePick, match="none of the 2 grasp-action pairs.*g0 blocked"):
        first_reachable([(0, ACTIONS[0]), (1, ACTIONS[0])], grasps, reach)


@pytest.mark.parametrize("name", ["dl", "tfs", "rand"])
def test_a_baseline_takes_the_best_grasp_the_arm_can_plan(scene, name):
    frame, fge, workspace = scene
    policy = make_baseline(name, fge, seed=0, workspace_xy_m=workspace)
    unchecked = policy.plan(frame)
    first, second = unchecked.grasps[0], unchecked.grasps[1]
    reach, asked = refusing((first.u_px, first.v_px))
    plan = make_baseline(name, fge, seed=0, workspace_xy_m=workspace).plan(frame, reach)
    assert plan.grasp == second and plan.action == unchecked.action  # the rule's action, the next grasp
    assert len(asked) == 2 and plan.unreachable == (f"grasp #1 {plan.action.name}: out of reach (test)",)
    assert "the 1 better ones are out of the arm's reach" in plan.reason
    assert plan.as_dict()["unreachable"] == list(plan.unreachable)


def test_a_collection_policy_keeps_its_action_and_moves_on_to_the_next_grasp(scene):
    frame, fge, workspace = scene
    drawn = CollectionPolicy(fge, workspace, grasps="best").plan(frame)
    reach, _ = refusing((drawn.grasp.u_px, drawn.grasp.v_px))
    plan = CollectionPolicy(fge, workspace, grasps="best").plan(frame, reach)
    assert plan.action == drawn.action and plan.grasp == drawn.grasps[1]


@settings(max_examples=200, deadline=None)
@given(
    st.integers(1, 6).flatmap(
        lambda n: st.tuples(
            st.lists(st.lists(st.floats(0, 1), min_size=7, max_size=7), min_size=n, max_size=n),
            st.lists(st.sampled_from([0.1, 0.4, 0.4, 0.9]), min_size=n, max_size=n),
        )
    ),
    st.sampled_from([0.3, 0.5, 0.9]),
)
def test_ranked_pairs_start_with_module_iii_choice_and_end_with_the_fallbacks(table, p_thld):
    scores, fge = np.array(table[0]), np.array(table[1])
    ranked = ranked_pairs(scores, fge, p_thld)
    choice = choose_pair(scores, fge, p_thld)
    assert ranked[0] == (choice.grasp_index, choice.action_index)
    assert len(ranked) == len(set(ranked))
    passing = [(g, a) for g, a in ranked if scores[g, a] >= p_thld]
    assert ranked[: len(passing)] == passing  # every passing pair before any fallback
    complexities = [ACTIONS[a].complexity for _, a in passing]
    assert complexities == sorted(complexities)
    # every grasp's most complex action is in the list: no grasp is ever left out
    assert {g for g, a in ranked if a == ACTIONS.index(MOST_COMPLEX)} == set(range(len(fge)))


class TableScorer:
    """Stands in for the model: a fixed score table (the decision is what is tested here)."""

    def __init__(self, scores):
        self.scores = scores

    def score_pairs(self, frame, workspace, grasps_uv):
        return self.scores[: len(grasps_uv)]


def test_the_learned_policy_takes_the_next_pair_in_module_iii_order(scene):
    frame, fge, workspace = scene
    scores = np.zeros((10, 7))
    scores[0, 1] = 0.9  # grasp #1 with h: the first choice
    scores[1, 1] = 0.8  # grasp #2 with h: the second
    plain = AspPolicy(TableScorer(scores), fge, workspace).plan(frame)
    assert (plain.grasps.index(plain.grasp), plain.action.name) == (0, "h")
    reach, asked = refusing((plain.grasp.u_px, plain.grasp.v_px))
    plan = AspPolicy(TableScorer(scores), fge, workspace).plan(frame, reach)
    assert (plan.grasps.index(plan.grasp), plan.action.name) == (1, "h")
    assert len(plan.unreachable) == 1 and "out of the arm's reach" in plan.reason
    assert plan.pair_scores is not None


def test_the_supervisor_fences_the_whole_attempt_before_the_arm_plans_it():
    config = configure()
    fence = workspace_fence(config.bin, config.pick, SafetyConfig())
    arm = ScriptedArm()
    checked = []
    arm.pick_problem = lambda pick: checked.append(pick) or None
    safety = SafetySupervisor(arm, ScriptedWrist(), fence, SafetyConfig())
    center = (config.bin.center_x_m, config.bin.center_y_m)

    def steps(grasp):
        return primitives.PickSteps(grasp, MOST_COMPLEX, config.helix, config.pick, center)

    assert safety.pick_problem(steps(TcpPose(0.5, 0.05, 0.01, 0.3))) is None and len(checked) == 1
    problem = safety.pick_problem(steps(TcpPose(0.5, 0.05, -0.05, 0.3)))  # below the bin floor
    assert "descend path leaves the workspace fence" in problem and len(checked) == 1  # the arm was not asked
    assert arm.started == []  # nothing moved


def test_a_cell_whose_arm_reaches_nothing_stops_and_says_why(run_cell):
    def unreachable_everywhere(backend):
        backend.arm.pick_problem = lambda pick: "arm: out of reach (test)"

    result, backend = run_cell(configure(objects=3), seed=0, prepare=unreachable_everywhere)
    assert result.fault is not None and result.fault.kind == "Unreachable"
    assert "none of the" in result.fault.message and "out of reach (test)" in result.fault.message
    assert result.summary["attempts"] <= 1 and backend.referee.objects_in_bin() == 3

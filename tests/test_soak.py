from cell.soak import run_soak


def test_short_soak_with_frequent_faults_loses_nothing():
    r = run_soak(picks=80, fault_rate=0.25, seed=4)
    assert r["picks"] >= 80 and r["crashes"] == 0
    assert r["faults_injected"] >= 5  # the soak really did inject
    assert r["stopping_faults_never_struck"] <= 1  # at most one armed at the very end
    assert r["stops_logged_with_reason"] == r["stopping_faults_injected"] - r["stopping_faults_never_struck"]
    assert r["unsafe_commands"] == 0 and r["records_lost"] == 0
    assert r["empty_grasps_logged"] >= r["empty_grasps_injected"]

"""Every fault, armed in every phase of the tree: nothing moves after it, the cell ends as designed, no record lost."""

import pytest

from cell.fault_matrix import FAULTS, PHASES, run_cell_with_fault


@pytest.mark.parametrize("fault", FAULTS)
def test_fault_in_every_phase(fault):
    for phase in PHASES:
        result = run_cell_with_fault(fault, phase)
        assert result.reached, f"{phase} never ran: the matrix cell tests nothing"
        assert result.unsafe_commands == 0, (phase, result.problems)
        assert result.records_lost == 0, phase
        assert result.survived, (phase, result.problems)


def test_the_matrix_detects_a_tree_that_keeps_going_after_a_fault(monkeypatch):
    # Break the rule that a fault aborts the tick: the put-back fault then falls through to
    # the place branch and the matrix must report an unsafe command.
    from py_trees.common import Status

    from behaviors import base

    def record_only(self, kind, message):
        self.bb.set(base.keys.FAULT, base.keys.Fault(self.name, kind, message), overwrite=True)
        return Status.FAILURE

    def update(self):
        try:
            return self.step()
        except (base.HalError, base.BadObservation) as error:
            return record_only(self, type(error).__name__, str(error))

    monkeypatch.setattr(base.CellBehaviour, "update", update)
    result = run_cell_with_fault("unreachable", "put back")
    assert result.unsafe_commands > 0 or not result.survived

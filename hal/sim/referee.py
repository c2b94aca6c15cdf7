"""Ground truth of the simulated bin, judged from the physics, plus the record of each attempt."""

from __future__ import annotations

from collections.abc import Callable

from hal.sim.world import SimWorld
from hal.simulated.referee import WorldReferee


class SimReferee(WorldReferee):
    """A place delivers every harness out of the bin once it is carried off (`hal.sim.delivery.deliver`):
    one is a success, more means others were dragged out with the target."""

    def __init__(self, world: SimWorld, on_reload: Callable[[], None] = lambda: None):
        super().__init__(world, on_reload)

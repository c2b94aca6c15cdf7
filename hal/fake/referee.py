"""Ground truth of the fake bin, as an operator would report it, plus the hidden record of each attempt."""

from __future__ import annotations

from hal.fake.bin import BinWorld
from hal.simulated.referee import WorldReferee


class FakeReferee(WorldReferee):
    """Each `AttemptRecord` holds features, latent, when the target came free and how the attempt ended."""

    def __init__(self, world: BinWorld):
        super().__init__(world)

"""How deep harnesses sink into each other during Table I actions on the simulated cell.

    .venv/bin/python -m research.sim_penetration [--seed 12] [--piles 6:2 10:1 12:5] [--actions dl tfs]
        [--set key=value ...]

For each pile (objects:trial, the piles of `sim_actions.py --seed S`) it grasps as that protocol does, runs
each action from the same saved state and prints its outcome, its peak wrist load and the deepest contact
between two harnesses over the action, once for any two and once for the held harness and another. Two cables
span 8-10 mm across their centre lines, so a depth near that means one was drawn through the other: MuJoCo's
contacts are soft, and a hard pull presses them together (`--set contact_impedance=...` hardens them).
"""

from __future__ import annotations

import argparse

from benchmarks.sim_actions import parse_overrides, pile_seed
from cell.sim_protocol import grasp_pile, ready_pile, run_action
from core.actions import ACTION_NAMES
from hal.sim import SimConfig


class DeepestContact:
    """Watches every physics step: the deepest harness-harness contact, overall and against one harness."""

    def __init__(self, world, held: int):
        self.world, self.held = world, held
        self.any_m = self.held_m = 0.0

    def __call__(self) -> None:
        a, b = self.world.contact_harnesses()
        between = (a >= 0) & (b >= 0) & (a != b)
        depth = -self.world.data.contact.dist[: len(a)]
        if between.any():
            self.any_m = max(self.any_m, float(depth[between].max()))
        with_held = between & ((a == self.held) | (b == self.held))
        if with_held.any():
            self.held_m = max(self.held_m, float(depth[with_held].max()))


def parse_pile(text: str) -> tuple[int, int]:
    objects, _, trial = text.partition(":")
    try:
        return int(objects), int(trial)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: a pile is OBJECTS:TRIAL, e.g. 10:1") from None


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=12)
    parser.add_argument(
        "--piles", type=parse_pile, nargs="+", default=[(6, 2), (10, 1), (10, 4), (12, 5), (18, 11), (10, 9)]
    )
    parser.add_argument("--actions", nargs="+", default=["dl", "tfs"], choices=ACTION_NAMES)
    parser.add_argument("--set", dest="overrides", nargs="+", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    config = SimConfig(**parse_overrides(args.overrides))
    print(f"{'pile':>6} {'action':>6} {'outcome':>9} {'peak N':>7} {'any mm':>7} {'held mm':>8}")
    for objects, trial in args.piles:
        backend = ready_pile(config, objects, pile_seed(args.seed, objects, trial))
        grasp = grasp_pile(backend)
        if grasp is None:
            print(f"{objects:>3}:{trial:<2} no grasp held one harness")
            continue
        start, world = backend.snapshot(), backend.world
        for name in args.actions:
            backend.restore(start)
            watch = DeepestContact(world, world.held_indices()[0])
            world.post_step.append(watch)
            try:
                record = run_action(backend, grasp, name, judge="settled")
            finally:
                world.post_step.remove(watch)
            print(
                f"{objects:>3}:{trial:<2} {name:>6} {record['outcome']:>9} {record['peak_n']:7.1f} "
                f"{1000 * watch.any_m:7.1f} {1000 * watch.held_m:8.1f}",
                flush=True,
            )


if __name__ == "__main__":
    main()

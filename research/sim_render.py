"""Frames of one Table I action on one simulated pile, as a PNG contact sheet: a colour per harness.

    MUJOCO_GL=egl .venv/bin/python -m research.sim_render --objects 10 --trial 0 [--seed 10] [--action tfs]
        [--every 0.5] [--set key=value ...] [--out frames.png]

The pile and the grasp are those `sim_actions.py` tries with the same --seed, --objects and --trial (and
--set), so a failure seen in its table can be looked at. The action runs as there (lift, helix, spin,
hold, the place judged once settled); a frame is taken every --every simulated seconds from above the
front of the bin, the held harness in red, the gripper in blue. Each frame says its time since the grasp
and how much the gripper is pulled. Needs an offscreen GL: `MUJOCO_GL=egl` (Mesa) works on a machine
without a display.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2
import mujoco
import numpy as np

from benchmarks.sim_actions import add_avoid_grasps_argument, parse_overrides, pile_seed
from cell.sim_protocol import BIN, grasp_pile, ready_pile, run_action
from core.actions import ACTION_NAMES
from hal.sim import SimConfig

HELD_RGBA = (0.9, 0.1, 0.1, 1.0)
FRAME_PX = (320, 400)  # height, width
COLUMNS = 6


def harness_colours(n: int) -> np.ndarray:
    """Distinct, not red: hues spread over green to purple."""
    hues = np.linspace(40, 150, max(n, 1), endpoint=True).astype(np.uint8)  # OpenCV hue is 0-180
    hsv = np.stack([hues, np.full_like(hues, 160), np.full_like(hues, 230)], axis=1)[None]
    rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0] / 255.0
    return np.hstack([rgb, np.ones((len(rgb), 1))])


class FrameTaker:
    """Renders the world every `every_s` of simulated time (a post-step listener)."""

    def __init__(self, world, every_s: float):
        self.world, self.every_s = world, every_s
        self.renderer = mujoco.Renderer(world.model, *FRAME_PX)
        self.camera = mujoco.MjvCamera()
        self.camera.lookat[:] = (BIN.center_x_m, BIN.center_y_m + 0.1, 0.2)
        self.camera.distance, self.camera.azimuth, self.camera.elevation = 1.1, 180.0, -30.0
        world.model.vis.headlight.ambient[:] = 0.45  # the model has no lights of its own
        world.model.vis.headlight.diffuse[:] = 0.6
        self.option = mujoco.MjvOption()
        self.option.geomgroup[3] = 1  # the gripper
        self.start_s = world.data.time
        self.next_s = world.data.time
        self.frames: list[np.ndarray] = []
        palette = harness_colours(len(world.harnesses))
        geom_harness = world.scene.geom_harness
        held = set(world.held_indices())
        for geom, k in enumerate(geom_harness):
            if k >= 0:
                world.model.geom_rgba[geom] = HELD_RGBA if k in held else palette[k]

    def __call__(self) -> None:
        if self.world.data.time + 1e-9 < self.next_s:
            return
        self.next_s += self.every_s
        self.renderer.update_scene(self.world.data, self.camera, self.option)
        frame = np.ascontiguousarray(self.renderer.render()[:, :, ::-1])  # RGB -> BGR for OpenCV
        label = f"{self.world.data.time - self.start_s:5.2f} s  {np.linalg.norm(self.world.load_n):4.1f} N"
        cv2.putText(frame, label, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 2)
        self.frames.append(frame)


def contact_sheet(frames: list[np.ndarray], title: str) -> np.ndarray:
    h, w = FRAME_PX
    rows = -(-len(frames) // COLUMNS)
    sheet = np.full((40 + rows * h, COLUMNS * w, 3), 255, np.uint8)
    for i, frame in enumerate(frames):
        r, c = divmod(i, COLUMNS)
        sheet[40 + r * h : 40 + (r + 1) * h, c * w : (c + 1) * w] = frame
    cv2.putText(sheet, title, (8, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 0), 2)
    return sheet


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--trial", type=int, default=0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--action", choices=ACTION_NAMES, default="tfs")
    parser.add_argument("--kind", default="training", help="harness kind: training, short, long")
    parser.add_argument("--every", type=float, default=0.5, help="simulated seconds between frames")
    parser.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE", help="SimConfig overrides")
    parser.add_argument("--out", type=Path, default=Path("frames.png"))
    add_avoid_grasps_argument(parser)
    args = parser.parse_args(argv)
    if args.every <= 0:
        raise SystemExit(f"--every must be positive (got {args.every})")
    config = dataclasses.replace(SimConfig(harness_kind=args.kind), **parse_overrides(args.set))
    backend = ready_pile(config, args.objects, pile_seed(args.seed, args.objects, args.trial))
    grasp = grasp_pile(backend, avoid_parts=tuple(args.avoid_grasps_on))
    if grasp is None:
        raise SystemExit("no grasp held exactly one harness in this pile: sim_actions skips it too")
    taker = FrameTaker(backend.world, args.every)
    backend.world.post_step.append(taker)
    record = run_action(backend, grasp, args.action, judge="settled")
    outcome = "success" if record["success"] else record["outcome"]
    if record.get("slipped_in"):
        outcome += f" in the {record['slipped_in']}"
    title = (
        f"{args.action}, {args.objects} objects, seed {args.seed} trial {args.trial}: {outcome} "
        f"(peak {record['peak_n']:.1f} N)"
    )
    cv2.imwrite(str(args.out), contact_sheet(taker.frames, title))
    print(f"{title}; {len(taker.frames)} frames -> {args.out}")


if __name__ == "__main__":
    main()

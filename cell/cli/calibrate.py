"""`cell calibrate`: the camera-to-cell calibration, fitted, checked against its limits and written.

    cell calibrate --pairs pairs.csv --out calibration.toml       # measured point pairs (camera, cell)
    cell calibrate --views-file views/views.toml --out calibration.toml   # marker images, one per arm pose
    cell calibrate --rehearse --out /tmp/calibration.toml         # rendered marker views, known camera

`--rehearse` runs the marker path end to end on rendered ArUco views of a plate on the gripper, seen by
the configured camera (tilted a little, so the fit has something to find) at spread arm poses, and says
how close the fit came to the camera that rendered them. A fit over its limits is reported and not written.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from cell.cli.exit_codes import EXIT_FAULT, EXIT_OK, EXIT_USAGE
from cell.config import load_config
from cell.factory import camera_model
from hal import marker_calibration as markers
from hal import marker_rendering as rendering
from hal.calibration import DegenerateCalibration, Intrinsics

REHEARSAL_TILT_RAD = math.radians(1.5)  # how far the rehearsal's true camera leans from the configured one


def add_parser(commands) -> None:
    p = commands.add_parser("calibrate", help="fit, check and write the camera-to-cell calibration")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--pairs", metavar="FILE", help="point pairs, camera x y z and cell x y z in metres (CSV or TOML)"
    )
    source.add_argument(
        "--views-file",
        metavar="FILE",
        help="views.toml: marker images with the tool pose of each (see hal.marker_calibration)",
    )
    source.add_argument("--rehearse", action="store_true", help="rendered marker views seen by the configured camera")
    p.add_argument("--out", required=True, help="calibration file to write (TOML)")
    p.add_argument("--config", help="TOML config file (the camera for --rehearse)")
    p.add_argument("--max-rms-mm", type=float, default=2.0, help="refuse a fit whose RMS residual is larger")
    p.add_argument("--max-residual-mm", type=float, default=5.0, help="refuse a fit with a point further off")
    p.add_argument("--poses", type=int, default=10, help="--rehearse: arm poses")
    p.add_argument("--save-views", metavar="DIR", help="--rehearse: also write the rendered views as a views folder")
    p.add_argument("--seed", type=int, default=0, help="--rehearse: the arm poses and the image noise")
    p.set_defaults(handler=handle)


def handle(args) -> int:
    limits = markers.ResidualLimits(rms_m=args.max_rms_mm * 1e-3, max_m=args.max_residual_mm * 1e-3)
    truth = None
    try:
        if args.pairs:
            result = markers.calibrate_from_point_pairs(args.pairs, limits)
        elif args.views_file:
            views, intrinsics, marker = markers.read_views(args.views_file)
            result = markers.calibrate_from_views(views, intrinsics, marker, limits)
        else:
            config = load_config(args.config)
            truth, intrinsics = _rehearsal_camera(config)
            marker = markers.MarkerSpec(side_m=0.04, offset_tool_m=(0.03, -0.02, -0.10))
            x, y = config.bin.center_x_m, config.bin.center_y_m
            # poses the camera sees whole: over the bin, the plate well below the camera
            poses = rendering.spread_tool_poses(
                args.poses, args.seed, (x - 0.08, y - 0.08, 0.1), (x + 0.08, y + 0.08, 0.25)
            )
            views = rendering.rendered_views(truth, intrinsics, marker, poses)
            if args.save_views:
                print(f"views written to {markers.write_views(args.save_views, views, intrinsics, marker)}")
            result = markers.calibrate_from_views(views, intrinsics, marker, limits)
    except (markers.PointPairsFileError, markers.MarkerViewError, DegenerateCalibration, OSError) as bad:
        print(f"calibration failed: {bad}", file=sys.stderr)
        return EXIT_USAGE
    print(result.report())
    if truth is not None:
        T = result.T_cell_camera
        offset_mm = np.linalg.norm(T[:3, 3] - truth[:3, 3]) * 1e3
        angle_deg = math.degrees(math.acos(np.clip((np.trace(T[:3, :3].T @ truth[:3, :3]) - 1) / 2, -1, 1)))
        print(f"against the rendering camera: {offset_mm:.2f} mm, {angle_deg:.3f} deg")
    try:
        markers.write_checked(result, args.out)
    except markers.ResidualOverLimit as over:
        print(f"not written: {over}", file=sys.stderr)
        return EXIT_FAULT
    print(f"wrote {args.out}")
    return EXIT_OK


def _rehearsal_camera(config) -> tuple[np.ndarray, Intrinsics]:
    camera = camera_model(config)
    lean = np.eye(4)
    c, s = math.cos(REHEARSAL_TILT_RAD), math.sin(REHEARSAL_TILT_RAD)
    lean[:3, :3] = [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
    return lean @ camera.T_cell_camera, Intrinsics.of(camera)

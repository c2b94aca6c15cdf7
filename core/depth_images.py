"""Turn an 8-bit "brighter = higher" depth image into a `DepthFrame` under an assumed scale.

The paper's cell stores its top-down scans (Photoneo PhoXi M) as 8-bit images of height
above the bin, apparently cropped to the bin. The files carry no calibration, so the scale
is an assumption, measured on the six public images in `shared/data/real-depth/`:

- MM_PER_PX = 0.6. The harness cables are 8-10 mm thick. Their top surfaces, measured
  across the cable (perpendicular profiles through ridge points of the height map; width
  where the height stays within 15 grey levels of the ridge), have a median width of
  13-15 px in each of the five pile images: 0.57-0.71 mm/px for 8-10 mm. At 0.6 mm/px the
  ~752x645 px crops cover 0.45 x 0.39 m, about the size of a parts bin (the cell config's
  bin is 0.44 x 0.40 m). A later public config of the authors (another setup) has
  0.53 mm/px: the scale is uncertain by about 10 %.
- MM_PER_LEVEL = 0.2. The floor is flat at level 1 or 2, and levels come in steps of about
  2.2: heights are scaled and clipped below some plane near the floor. The lowest lone
  cables have tops 10-30 levels up; at 0.2 mm/level a 9 mm cable is 45 levels, so those
  lie on a floor a few mm below the clip plane. Piles reach ~250 levels = 50 mm, five to
  six cable layers; stacked cables in depth0.png step by ~60 levels (12 mm: a cable and
  the gap to the next). The authors' public software mapped a 54 mm distance range onto
  0-255 (0.21 mm/level), consistent with this. Absolute heights are therefore uncertain by
  a few mm (the clipped floor); height differences, which FGE uses, by perhaps 30 %.
- Level 0 is no data: it appears only in the occlusion shadows beside raised cables, while
  the floor reads 1-2. So level 0 becomes NaN, and levels up to FLOOR_LEVEL are the floor
  (height 0, the cell's z = 0 plane).

The frame's camera looks straight down from `camera_height_m` above the floor, with a focal
length giving `mm_per_px` on the floor; depth = camera height - height.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from core.observation import BadObservation, CameraModel, DepthFrame

MM_PER_PX = 0.6
MM_PER_LEVEL = 0.2
FLOOR_LEVEL = 2


def load_height_png(path: str | Path, **scale) -> DepthFrame:
    """Read an 8-bit height image (1 channel, or 3 identical ones) as a `DepthFrame`; `scale` takes the
    keyword arguments of `height_image_to_frame`.

    Raises `BadObservation` naming the file when it is missing, unreadable, not 8-bit, or
    a colour image rather than a height map.
    """
    path = Path(path)
    if not path.is_file():
        raise BadObservation(f"depth image {path} does not exist")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise BadObservation(f"depth image {path} cannot be decoded: corrupt or not an image file")
    if image.dtype != np.uint8:
        raise BadObservation(f"depth image {path} is {image.dtype}, expected 8-bit grey levels")
    if image.ndim == 3:
        if image.shape[2] not in (3, 4) or not all(np.array_equal(image[..., 0], image[..., c]) for c in (1, 2)):
            raise BadObservation(
                f"depth image {path} has {image.shape[2]} differing channels: a colour picture, not an 8-bit height map"
            )
        image = image[..., 0]
    return height_image_to_frame(image, **scale)


def height_image_to_frame(
    levels: np.ndarray,
    mm_per_px: float = MM_PER_PX,
    mm_per_level: float = MM_PER_LEVEL,
    camera_height_m: float = 1.0,
    floor_level: int = FLOOR_LEVEL,
    zero_is_no_data: bool = True,
    camera_xy_m: tuple[float, float] = (0.0, 0.0),
    stamp_s: float = 0.0,
    sequence: int = 0,
) -> DepthFrame:
    """A (H, W) uint8 height image as a `DepthFrame` (see the module docstring for the scale)."""
    if mm_per_px <= 0 or mm_per_level <= 0 or camera_height_m <= 0:
        raise ValueError("mm_per_px, mm_per_level and camera_height_m must be > 0")
    if levels.ndim != 2 or levels.dtype != np.uint8 or levels.size == 0:
        raise BadObservation(f"height image must be a non-empty 2-D uint8 array, got {levels.dtype} {levels.shape}")
    height_m = np.maximum(levels.astype(np.float32) - np.float32(floor_level), 0.0) * np.float32(mm_per_level * 1e-3)
    if height_m.max() >= camera_height_m:
        raise ValueError(f"heights reach {height_m.max():.3f} m, above the assumed camera at {camera_height_m} m")
    depth_m = (np.float32(camera_height_m) - height_m).astype(np.float32)
    if zero_is_no_data:
        depth_m[levels == 0] = np.nan
    h, w = levels.shape
    camera = CameraModel.looking_down(
        w,
        h,
        focal_px=camera_height_m / (mm_per_px * 1e-3),
        position_cell_m=(camera_xy_m[0], camera_xy_m[1], camera_height_m),
    )
    return DepthFrame(depth_m=depth_m, camera=camera, stamp_s=stamp_s, sequence=sequence)

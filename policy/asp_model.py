"""Module II, Action Success Prediction (ASP): p = f(o, g, a), and its checkpoints.

    o: 224x224 image, 3 identical channels (see `observation_image`, the one normalisation)
    g: grasp pixel (u, v), normalised to [0, 1] in that image          -> FC 256
    a: one-hot over the seven actions of Table I                        -> FC 14
    [encoder(o), FC(g), FC(a)] -> FC 256 -> 1 logit -> sigmoid = success probability

Three image encoders (`backbone`):
- `resnet50`: torchvision's ResNet-50, globally pooled to 2048 features, as in the paper;
  random init, or ImageNet weights from a local file the user names (never downloaded).
- `compact`: a narrow CIFAR-style residual network (a 4x4 patch stem, then 3 stride-2 residual
  stages of 32..96 channels, ~25 M multiply-adds) that trains on a CPU in minutes. Besides its global average it keeps a
  coarse 7x7 map (16 channels) of the image, so the head can relate the grasp location to
  what lies around it; a global pool alone says how full the bin is but not where.
- `compact-local`: the compact network whose head also gets the feature maps of its 28x28 and 14x14 stages
  sampled at the grasp (bilinear): what lies at and around the grasped point, a cable's width to a few
  centimetres, in the same features wherever the grasp is. Grasps of one pile differ in outcome; with a
  global image and two coordinates the head would have to learn the relation of every position to the 7x7
  map from few piles.

The image is encoded once per observation; `score_pairs` then scores every (grasp, action)
pair of that observation in one batch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

from core.actions import ACTION_NAMES, ACTIONS
from core.observation import CameraModel, DepthFrame

IMAGE_SIZE_PX = 224
# Heights above the bin floor are scaled by this range and clipped to [0, 1]. Piles, simulated and
# real (core/depth_images.py), stay well under it; the rim and anything above saturate, which is
# harmless: nothing is grasped there.
HEIGHT_RANGE_M = 0.10
N_ACTIONS = len(ACTIONS)
BACKBONES = ("compact", "compact-local", "resnet50")


# ---------------------------------------------------------------------------- normalisation


@dataclass(frozen=True)
class ImageCrop:
    """The square window of the frame (pixels, may reach outside it) that becomes the model image."""

    u0_px: int
    v0_px: int
    side_px: int

    def grasp_unit(self, u_px: float, v_px: float) -> tuple[float, float]:
        """Pixel (u, v) of the frame -> position in the model image, [0, 1] across the window."""
        return (u_px - self.u0_px + 0.5) / self.side_px, (v_px - self.v0_px + 0.5) / self.side_px


def image_crop(camera: CameraModel, workspace_xy_m: tuple[float, float, float, float] | None) -> ImageCrop:
    """A square window around the bin workspace (or the whole frame when there is none).

    The workspace box (cell frame, x_min, x_max, y_min, y_max) is projected at the bin floor
    (z = 0); the window is the square that holds its bounding rectangle, centred on it, so
    that the image keeps the frame's aspect (grasp angles and cable shapes are not sheared).
    """
    if workspace_xy_m is None:
        u_lo, u_hi, v_lo, v_hi = 0.0, float(camera.width_px), 0.0, float(camera.height_px)
    else:
        x0, x1, y0, y1 = workspace_xy_m
        corners = [camera.cell_to_pixel(np.array([x, y, 0.0])) for x in (x0, x1) for y in (y0, y1)]
        us, vs = [c[0] for c in corners], [c[1] for c in corners]
        u_lo, u_hi, v_lo, v_hi = min(us), max(us) + 1.0, min(vs), max(vs) + 1.0
    side = int(math.ceil(max(u_hi - u_lo, v_hi - v_lo)))
    if side < 8:
        raise ValueError(f"the workspace covers only {side} px of the frame: check the camera and bin config")
    return ImageCrop(int(round((u_lo + u_hi - side) / 2)), int(round((v_lo + v_hi - side) / 2)), side)


def observation_image(
    frame: DepthFrame, workspace_xy_m: tuple[float, float, float, float] | None
) -> tuple[np.ndarray, ImageCrop]:
    """THE normalisation of a depth frame for ASP, used in training and at run time alike.

    1. heights above the bin floor (cell z = 0) from `frame.heights_cell()`, metres;
    2. no-data (NaN) -> 0 (reads as floor);
    3. divided by HEIGHT_RANGE_M and clipped to [0, 1];
    4. the square `image_crop` window around the workspace, cut out (outside the frame = 0)
       and resized to 224x224 with area averaging.
    Returns the (224, 224) float32 image (the model triplicates it to 3 channels) and the crop,
    which maps grasp pixels into the image (`ImageCrop.grasp_unit`).
    """
    crop = image_crop(frame.camera, workspace_xy_m)
    heights = np.nan_to_num(frame.heights_cell(), nan=0.0)
    scaled = np.clip(heights / HEIGHT_RANGE_M, 0.0, 1.0).astype(np.float32)
    h, w = scaled.shape
    top, left = crop.v0_px, crop.u0_px
    pad = (max(0, -top), max(0, top + crop.side_px - h), max(0, -left), max(0, left + crop.side_px - w))
    if any(pad):
        scaled = cv2.copyMakeBorder(scaled, *pad, cv2.BORDER_CONSTANT, value=0.0)
        top, left = top + pad[0], left + pad[2]
    window = scaled[top : top + crop.side_px, left : left + crop.side_px]
    image = cv2.resize(window, (IMAGE_SIZE_PX, IMAGE_SIZE_PX), interpolation=cv2.INTER_AREA)
    return image.astype(np.float32), crop


def grasp_features(crop: ImageCrop, grasps_uv_px) -> np.ndarray:
    """(G, 2) float32 grasp positions in the model image, [0, 1]."""
    return np.array([crop.grasp_unit(u, v) for u, v in grasps_uv_px], np.float32).reshape(-1, 2)


# ---------------------------------------------------------------------------- networks


class _BasicBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, stride: int):
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.shortcut = (
            nn.Identity()
            if stride == 1 and c_in == c_out
            else nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.BatchNorm2d(c_out))
        )

    def forward(self, x):
        y = torch.relu(self.bn1(self.conv1(x)))
        return torch.relu(self.bn2(self.conv2(y)) + self.shortcut(x))


class CompactEncoder(nn.Module):
    """224 -> 56 (4x4 patch stem) -> 28 -> 14 -> 7; features = global mean (96) + 7x7 map of 16 channels.

    The patch stem keeps every activation at or below 56x56: full-resolution feature maps are
    what makes a CPU slow (memory-bound), while a cable (~5 px wide at 224) still spans a patch."""

    widths = (24, 32, 64, 96)
    map_channels = 16

    def __init__(self):
        super().__init__()
        w = self.widths
        self.stem = nn.Sequential(nn.Conv2d(3, w[0], 4, 4, bias=False), nn.BatchNorm2d(w[0]), nn.ReLU())
        self.stages = nn.Sequential(*[_BasicBlock(a, b, 2) for a, b in zip(w, w[1:])])
        self.to_map = nn.Sequential(nn.Conv2d(w[-1], self.map_channels, 1), nn.ReLU())
        self.out_features = w[-1] + self.map_channels * 7 * 7

    def forward(self, x):
        x = self.stages(self.stem(x))
        return torch.cat([x.mean(dim=(2, 3)), self.to_map(x).flatten(1)], dim=1)


class LocalCompactEncoder(CompactEncoder):
    """The compact encoder's features, then its 28x28 and 14x14 stage maps flattened behind them, for
    `local_features` to sample at a grasp. One flat (B, F) tensor, so an observation is still encoded once and
    its features expand over the grasps as the other encoders' do."""

    local_shapes = ((CompactEncoder.widths[1], 28), (CompactEncoder.widths[2], 14))  # (channels, side)
    local_channels = sum(c for c, _ in local_shapes)

    def __init__(self):
        super().__init__()
        self.global_features = self.out_features
        self.out_features += sum(c * n * n for c, n in self.local_shapes)

    def forward(self, x):
        x = self.stem(x)
        maps = []
        for stage in self.stages:
            x = stage(x)
            if x.shape[-1] in (n for _, n in self.local_shapes):
                maps.append(x.flatten(1))
        return torch.cat([x.mean(dim=(2, 3)), self.to_map(x).flatten(1), *maps], dim=1)

    def local_features(self, features: torch.Tensor, grasps_unit: torch.Tensor) -> torch.Tensor:
        """(B, F) features, (B, 2) grasps in [0, 1] -> (B, local_channels): each map sampled at its row's grasp."""
        # grid_sample's (-1, 1) spans the image's outer pixel edges (align_corners=False), as grasp_unit's [0, 1]
        grid = (grasps_unit * 2.0 - 1.0).reshape(-1, 1, 1, 2).to(features.dtype)
        out, start = [], self.global_features
        for channels, side in self.local_shapes:
            size = channels * side * side
            fmap = features[:, start : start + size].reshape(-1, channels, side, side)
            out.append(
                nn.functional.grid_sample(
                    fmap, grid, mode="bilinear", padding_mode="border", align_corners=False
                ).flatten(1)
            )
            start += size
        return torch.cat(out, dim=1)


def require_torchvision():
    """torchvision, or a RuntimeError that says how to install it (the default install leaves it out)."""
    try:
        import torchvision
    except (ImportError, RuntimeError) as err:  # RuntimeError: a torchvision built for another torch
        raise RuntimeError(
            f"the resnet50 backbone needs torchvision ({err}); the default install leaves it out "
            "(it brings a 5.5 GB CUDA build of torch): pip install -e '.[resnet50]'"
        ) from err
    return torchvision


def _resnet50(imagenet_weights: str | Path | None) -> tuple[nn.Module, int]:
    torchvision = require_torchvision()
    net = torchvision.models.resnet50(weights=None)
    if imagenet_weights:
        path = Path(imagenet_weights)
        if not path.is_file():
            raise CheckpointError(f"ImageNet weights file {path} does not exist (they are never downloaded)")
        state = torch.load(path, map_location="cpu", weights_only=True)
        state = {k: v for k, v in state.items() if not k.startswith("fc.")}
        missing, unexpected = net.load_state_dict(state, strict=False)
        if [k for k in missing if not k.startswith("fc.")] or unexpected:
            raise CheckpointError(
                f"{path} is not a torchvision ResNet-50 state dict (missing {missing[:3]}, unexpected {unexpected[:3]})"
            )
    features = net.fc.in_features
    net.fc = nn.Identity()
    return net, features


class AspNet(nn.Module):
    def __init__(self, backbone: str = "compact", imagenet_weights: str | Path | None = None):
        super().__init__()
        if backbone not in BACKBONES:
            raise ValueError(f"unknown ASP backbone {backbone!r}; expected one of {', '.join(BACKBONES)}")
        self.backbone = backbone
        self.local_fc = None
        if backbone == "compact":
            self.encoder = CompactEncoder()
            n_image = self.encoder.out_features
        elif backbone == "compact-local":
            self.encoder = LocalCompactEncoder()
            n_image = self.encoder.global_features + 128
            self.local_fc = nn.Sequential(nn.Linear(self.encoder.local_channels, 128), nn.ReLU())
        else:
            self.encoder, n_image = _resnet50(imagenet_weights)
        self.grasp_fc = nn.Sequential(nn.Linear(2, 256), nn.ReLU())
        self.action_fc = nn.Sequential(nn.Linear(N_ACTIONS, 14), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(n_image + 256 + 14, 256), nn.ReLU(), nn.Linear(256, 1))

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 224, 224) or (B, 3, 224, 224) images -> (B, F) features; 1 channel is triplicated."""
        if images.dim() == 3:
            images = images.unsqueeze(1)
        if images.shape[1] == 1:
            images = images.expand(-1, 3, -1, -1)
        return self.encoder(images)

    def logits_from_features(
        self, features: torch.Tensor, grasps_unit: torch.Tensor, action_index: torch.Tensor
    ) -> torch.Tensor:
        """(B, F), (B, 2), (B,) int64 -> (B,) logits."""
        return self._head(self._image_part(features, grasps_unit), grasps_unit, action_index)

    def _image_part(self, features: torch.Tensor, grasps_unit: torch.Tensor) -> torch.Tensor:
        """The image's share of the head's input for each row's grasp: the features as they are, or for
        compact-local the global ones and the stage maps read at the grasp."""
        if self.local_fc is None:
            return features
        local = self.local_fc(self.encoder.local_features(features, grasps_unit))
        return torch.cat([features[:, : self.encoder.global_features], local], dim=1)

    def _head(self, image_part: torch.Tensor, grasps_unit: torch.Tensor, action_index: torch.Tensor) -> torch.Tensor:
        one_hot = nn.functional.one_hot(action_index, N_ACTIONS).to(image_part.dtype)
        joined = torch.cat([image_part, self.grasp_fc(grasps_unit), self.action_fc(one_hot)], dim=1)
        return self.head(joined).squeeze(1)

    def forward(self, images, grasps_unit, action_index):
        """One logit per (image, grasp, action) row."""
        return self.logits_from_features(self.encode(images), grasps_unit, action_index)

    def pair_logits(self, image: torch.Tensor, grasps_unit: torch.Tensor) -> torch.Tensor:
        """One image ((224, 224) or a (1, 3, 224, 224) batch) and G grasps (G, 2) -> (G, 7) logits.

        The image is encoded once, and read at each grasp once; the head scores the G x 7 pairs in one batch."""
        features = self.encode(image.unsqueeze(0) if image.dim() == 2 else image)
        g = grasps_unit.shape[0]
        actions = torch.arange(N_ACTIONS, device=features.device).repeat(g)
        per_grasp = self._image_part(features.expand(g, -1), grasps_unit)
        rows = self._head(
            per_grasp.repeat_interleave(N_ACTIONS, dim=0), grasps_unit.repeat_interleave(N_ACTIONS, dim=0), actions
        )
        return rows.view(g, N_ACTIONS)


# ---------------------------------------------------------------------------- device


def resolve_device(name: str) -> torch.device:
    """auto: CUDA when there is one, else the CPU; cuda without one is an error, not a silent CPU."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cpu":
        return torch.device("cpu")
    if name == "cuda":
        if not torch.cuda.is_available():
            raise RuntimeError("device 'cuda' asked for but torch sees no CUDA device; use 'auto' or 'cpu'")
        return torch.device("cuda")
    raise ValueError(f"unknown device {name!r}; expected auto, cpu or cuda")


# ---------------------------------------------------------------------------- checkpoints

CHECKPOINT_FORMAT = "harness-cell/asp-checkpoint"
CHECKPOINT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that is missing, unreadable, or made for another model or normalisation."""


def model_signature(backbone: str) -> dict:
    """What a checkpoint must agree with to be used here: the backbone, the normalisation, the actions."""
    return {
        "backbone": backbone,
        "image_size_px": IMAGE_SIZE_PX,
        "height_range_m": HEIGHT_RANGE_M,
        "actions": list(ACTION_NAMES),
    }


def save_checkpoint(
    path: str | Path,
    model: AspNet,
    metrics: dict | None = None,
    train_config: dict | None = None,
    extra: dict | None = None,
) -> Path:
    """Write weights + the config they were trained with + metrics, atomically (temp file, rename)."""
    state = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "model": model_signature(model.backbone),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "metrics": metrics or {},
        "train_config": train_config or {},
        "extra": extra or {},
    }
    return _write_state(Path(path), state)


def save_with_threshold(source: str | Path, path: str | Path, threshold: dict) -> Path:
    """A copy of checkpoint `source` at `path`, same weights, whose Module III threshold record
    (metrics["threshold"], policy.threshold.threshold_record) is `threshold`; the one it had is kept under
    "previous". For a threshold chosen again on more scenes than `cell train` held out."""
    state = read_checkpoint(source)
    metrics = dict(state.get("metrics") or {})
    metrics["threshold"] = {**threshold, "previous": metrics.get("threshold")}
    return _write_state(Path(path), {**state, "metrics": metrics})


def _write_state(path: Path, state: dict) -> Path:
    """torch.save atomically: a temp file beside `path`, then a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    tmp.replace(path)
    return path


def read_checkpoint(path: str | Path) -> dict:
    """The checkpoint's contents, checked for format and compatibility; raises CheckpointError."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"ASP checkpoint {path} does not exist")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as bad:  # torch raises many kinds for a truncated or foreign file
        raise CheckpointError(
            f"ASP checkpoint {path} cannot be read (corrupt or not a checkpoint): "
            f"{type(bad).__name__}: {str(bad)[:200]}"
        ) from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not an ASP checkpoint of this cell (no '{CHECKPOINT_FORMAT}' format tag)")
    if state.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{path} has checkpoint version {state.get('version')!r}; this code reads version {CHECKPOINT_VERSION}"
        )
    signature = state.get("model") or {}
    backbone = signature.get("backbone")
    if backbone not in BACKBONES:
        raise CheckpointError(f"{path}: unknown backbone {backbone!r}")
    expected = model_signature(backbone)
    for key, value in expected.items():
        if signature.get(key) != value:
            raise CheckpointError(
                f"{path} was trained with {key} = {signature.get(key)!r} but this code uses "
                f"{value!r}: retrain it, or use the code it was made with"
            )
    return state


def load_model(path: str | Path, device: torch.device | str = "cpu") -> tuple[AspNet, dict]:
    """(model in eval mode on `device`, the checkpoint's contents without the weights)."""
    state = read_checkpoint(path)
    model = AspNet(state["model"]["backbone"])
    try:
        model.load_state_dict(state["state_dict"], strict=True)
    except (RuntimeError, KeyError, TypeError) as bad:
        raise CheckpointError(
            f"{path}: weights do not fit the {state['model']['backbone']} ASP network: {str(bad)[:300]}"
        ) from None
    model.to(device).eval()
    info = {k: v for k, v in state.items() if k != "state_dict"}
    return model, info

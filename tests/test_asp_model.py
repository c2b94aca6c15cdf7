"""ASP network: the normalisation, shapes, batch scoring, checkpoints."""

import dataclasses

import numpy as np
import pytest
import torch

from cell.experiment import configure
from cell.factory import bin_workspace, make_backend
from core.observation import CameraModel, DepthFrame
from policy.asp_model import (
    HEIGHT_RANGE_M,
    IMAGE_SIZE_PX,
    AspNet,
    CheckpointError,
    grasp_features,
    image_crop,
    load_model,
    observation_image,
    require_torchvision,
    resolve_device,
    save_checkpoint,
)
from policy.asp_policy import AspPolicy, AspScorer
from policy.training import TrainConfig

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


@pytest.fixture(scope="module")
def fake():
    config = configure(objects=8)
    return make_backend(config, seed=3).camera.capture(3.0), config.fge_params(), bin_workspace(config)


def flat_frame(width=200, height=100, camera_height_m=1.0, focal_px=500.0):
    camera = CameraModel.looking_down(width, height, focal_px, (0.0, 0.0, camera_height_m))
    return DepthFrame(np.full((height, width), camera_height_m, np.float32), camera, 0.0)


# ---------------------------------------------------------------------------- normalisation


def test_normalisation_scales_heights_fills_no_data_and_keeps_the_aspect():
    frame = flat_frame()
    depth = frame.depth_m.copy()
    depth[40:60, 90:110] = 1.0 - 0.05  # a 5 cm block in the middle
    depth[0:10, 0:10] = np.nan
    depth[:, 190:] = 1.0 - 0.5  # far above the range: saturates
    image, crop = observation_image(dataclasses.replace(frame, depth_m=depth), None)
    assert image.shape == (IMAGE_SIZE_PX, IMAGE_SIZE_PX) and image.dtype == np.float32
    assert np.isfinite(image).all() and image.min() >= 0.0 and image.max() <= 1.0
    # the whole 200x100 frame in a 200-px square window, centred vertically (rows outside are 0)
    assert (crop.u0_px, crop.v0_px, crop.side_px) == (0, -50, 200)
    u, v = crop.grasp_unit(99.5, 49.5)
    assert (u, v) == (0.5, 0.5)  # pixel centres: (99.5 + 0.5) / 200
    centre = image[int(v * IMAGE_SIZE_PX), int(u * IMAGE_SIZE_PX)]
    assert centre == pytest.approx(0.05 / HEIGHT_RANGE_M, abs=1e-3)
    assert image[5, 112] == 0.0  # a row outside the frame
    assert image[112, 223] == pytest.approx(1.0)  # saturated


def test_workspace_crop_is_a_square_around_the_bin(fake):
    frame, _, workspace = fake
    crop = image_crop(frame.camera, workspace)
    x0, x1, y0, y1 = workspace
    for x, y in ((x0, y0), (x1, y1)):
        u, v, _ = frame.camera.cell_to_pixel(np.array([x, y, 0.0]))
        gu, gv = crop.grasp_unit(u, v)
        assert -0.01 <= gu <= 1.01 and -0.01 <= gv <= 1.01
    assert grasp_features(crop, [(crop.u0_px, crop.v0_px)]).shape == (1, 2)


# ---------------------------------------------------------------------------- shapes and batch scoring


def _has_torchvision() -> bool:
    try:
        require_torchvision()
    except RuntimeError:
        return False
    return True


needs_torchvision = pytest.mark.skipif(not _has_torchvision(), reason="resnet50 needs the [resnet50] extra")


@pytest.mark.parametrize("backbone", ["compact", "compact-local", pytest.param("resnet50", marks=needs_torchvision)])
def test_shapes_and_batch_scoring_equals_pair_by_pair(backbone):
    torch.manual_seed(0)
    model = AspNet(backbone).eval()
    image = torch.rand(IMAGE_SIZE_PX, IMAGE_SIZE_PX)
    grasps = torch.rand(3, 2)
    # every pair for the compact models; ResNet-50 forward passes are slow on a CPU, so two pairs
    pairs = [(g, a) for g in range(3) for a in range(7)] if backbone != "resnet50" else [(0, 0), (2, 6)]
    with torch.inference_mode():
        table = model.pair_logits(image, grasps)
        assert table.shape == (3, 7)
        for g, a in pairs:
            one = model(image[None, None].expand(1, 3, -1, -1), grasps[g : g + 1], torch.tensor([a]))
            assert one.shape == (1,)
            assert float(one) == pytest.approx(float(table[g, a]), abs=1e-4)
        # a batch of different images: one logit per row
        batch = model(torch.rand(2, 3, IMAGE_SIZE_PX, IMAGE_SIZE_PX), torch.rand(2, 2), torch.tensor([1, 5]))
        assert batch.shape == (2,)


def test_local_backbone_reads_the_maps_at_the_grasp():
    """compact-local: the sampled features are the stage maps' values at the grasp's cell, and a grasp moved
    to another place of the same image changes the score (the plain compact model only sees the coordinates)."""
    torch.manual_seed(2)
    model = AspNet("compact-local").eval()
    encoder = model.encoder
    with torch.inference_mode():
        features = model.encode(torch.rand(1, IMAGE_SIZE_PX, IMAGE_SIZE_PX))
        (c28, n28), (c14, n14) = encoder.local_shapes
        start = encoder.global_features
        map28 = features[0, start : start + c28 * n28 * n28].reshape(c28, n28, n28)
        map14 = features[0, start + c28 * n28 * n28 :].reshape(c14, n14, n14)
        row, col = 5, 20  # the centre of cell (5, 20) of the 28x28 map is (col + 0.5) / 28 across
        grasp = torch.tensor([[(col + 0.5) / n28, (row + 0.5) / n28]])
        local = encoder.local_features(features, grasp)[0]
        assert torch.allclose(local[:c28], map28[:, row, col], atol=1e-5)
        # on the 14x14 map that point lies between cells: bilinear of its four neighbours
        v, u = (row + 0.5) / 2 - 0.5, (col + 0.5) / 2 - 0.5
        v0, u0 = int(np.floor(v)), int(np.floor(u))
        fv, fu = v - v0, u - u0
        expected = (
            (1 - fv) * (1 - fu) * map14[:, v0, u0]
            + (1 - fv) * fu * map14[:, v0, u0 + 1]
            + fv * (1 - fu) * map14[:, v0 + 1, u0]
            + fv * fu * map14[:, v0 + 1, u0 + 1]
        )
        assert torch.allclose(local[c28:], expected, atol=1e-5)


def test_actions_change_the_score():
    torch.manual_seed(1)
    model = AspNet("compact").eval()
    with torch.inference_mode():
        table = model.pair_logits(torch.rand(IMAGE_SIZE_PX, IMAGE_SIZE_PX), torch.rand(2, 2))
    assert table.std(dim=1).min() > 0  # the action branch reaches the output


@pytest.mark.skipif(_has_torchvision(), reason="torchvision is installed")
def test_resnet50_without_torchvision_says_how_to_install_it():
    for build in (lambda: AspNet("resnet50"), lambda: TrainConfig(backbone="resnet50")):  # training: before the data
        with pytest.raises(RuntimeError, match=r"pip install -e '\.\[resnet50\]'"):
            build()


def test_unknown_backbone_is_an_error():
    with pytest.raises(ValueError, match="unknown ASP backbone"):
        AspNet("vgg")


# ---------------------------------------------------------------------------- checkpoints


def test_checkpoint_round_trip_and_policy(tmp_path, fake):
    torch.manual_seed(2)
    model = AspNet("compact").eval()
    path = save_checkpoint(tmp_path / "m.pt", model, metrics={"val_accuracy": 0.8}, train_config={"epochs": 1})
    loaded, info = load_model(path)
    assert info["metrics"]["val_accuracy"] == 0.8 and info["model"]["backbone"] == "compact"
    x = torch.rand(IMAGE_SIZE_PX, IMAGE_SIZE_PX)
    g = torch.rand(2, 2)
    with torch.inference_mode():
        assert torch.allclose(model.pair_logits(x, g), loaded.pair_logits(x, g))
    frame, fge, workspace = fake
    plan = AspPolicy(AspScorer.from_checkpoint(path, "cpu"), fge, workspace).plan(frame)
    assert plan.pair_scores.shape == (len(plan.grasps), 7)
    assert ((plan.pair_scores >= 0) & (plan.pair_scores <= 1)).all()
    with pytest.raises(CheckpointError, match="holds a compact model"):
        AspScorer.from_checkpoint(path, "cpu", expect_backbone="resnet50")


def test_missing_corrupt_and_incompatible_checkpoints_are_clear_errors(tmp_path, rejects_missing_and_garbage):
    rejects_missing_and_garbage(load_model, CheckpointError, ".pt", b"not a checkpoint at all", "cannot be read")
    good = save_checkpoint(tmp_path / "good.pt", AspNet("compact"))
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[:5000])
    with pytest.raises(CheckpointError, match="cannot be read"):
        load_model(truncated)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(CheckpointError, match="not an ASP checkpoint"):
        load_model(foreign)
    state = torch.load(good, weights_only=True)
    state["model"]["height_range_m"] = 0.2
    torch.save(state, tmp_path / "other_norm.pt")
    with pytest.raises(CheckpointError, match="height_range_m"):
        load_model(tmp_path / "other_norm.pt")
    state = torch.load(good, weights_only=True)
    state["state_dict"]["head.0.weight"] = torch.zeros(3, 3)
    torch.save(state, tmp_path / "bad_weights.pt")
    with pytest.raises(CheckpointError, match="do not fit"):
        load_model(tmp_path / "bad_weights.pt")


def test_cuda_without_a_gpu_is_an_error_not_a_silent_cpu():
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    with pytest.raises(RuntimeError, match="no CUDA"):
        resolve_device("cuda")
    assert resolve_device("auto").type == "cpu"

"""The ASP data set folder: round trip, split by scene, and surviving a kill mid-append."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from policy.dataset import (
    DEPTH_UNIT_M,
    Dataset,
    DatasetError,
    DatasetWriter,
    GraspLabel,
    decode_depth_png,
    encode_depth_png,
    split_by_scene,
)
from policy.training import TrainConfig, load_splits

REPO = Path(__file__).resolve().parents[1]

# The same helpers, as source, for the child processes that are killed.
HELPERS = """
import numpy as np
from policy.dataset import GraspLabel, Sample
from core.observation import CameraModel, DepthFrame

def make_sample(i, scene="scene-0"):
    rng = np.random.default_rng(i)
    camera = CameraModel.looking_down(64, 48, 100.0, (0.5, 0.0, 1.0))
    depth = (1.0 - 0.05 * rng.random((48, 64))).astype(np.float32)
    depth[0, :3] = np.nan
    return Sample(DepthFrame(depth, camera, 0.0), (0.4, 0.6, -0.1, 0.1),
                  GraspLabel(10 + i % 40, 20, 0.5, 0.3), ["dl", "h", "hs", "f", "fs", "tf", "tfs"][i % 7],
                  bool(i % 2), 10, "fake", scene, timestamp_s=1000.0 + i, extra={"i": i})
"""
exec(HELPERS)


def read_back_all(root):
    dataset = Dataset(root)
    for record in dataset:
        frame = dataset.frame(record)
        assert frame.depth_m.shape == (48, 64)
    return dataset


def test_round_trip_keeps_every_field(tmp_path):
    sample = make_sample(3)  # noqa: F821 (defined by exec above)
    with DatasetWriter(tmp_path / "ds") as writer:
        written = writer.append(sample)
    dataset = Dataset(tmp_path / "ds")
    (record,) = dataset.records
    assert (record.sample_id, record.image, record.grasp) == (written.sample_id, written.image, written.grasp)
    assert (record.action, record.success, record.objects, record.source, record.scene_id) == (
        "f",
        True,
        10,
        "fake",
        "scene-0",
    )
    assert record.grasp == GraspLabel(13.0, 20.0, 0.5, 0.3) and record.extra == {"i": 3}
    assert record.workspace_xy_m == (0.4, 0.6, -0.1, 0.1) and record.timestamp_s == 1003.0
    np.testing.assert_allclose(record.camera.T_cell_camera, sample.frame.camera.T_cell_camera)
    depth = dataset.frame(record).depth_m
    assert np.isnan(depth[0, :3]).all() and np.isfinite(depth[1:]).all()
    np.testing.assert_allclose(depth[1:], sample.frame.depth_m[1:], atol=DEPTH_UNIT_M / 2 + 1e-7)
    line = json.loads((tmp_path / "ds" / "index.jsonl").read_text())
    assert line["image"].endswith(".png") and line["complexity"] == 3


def test_depth_encoding_is_lossless_at_its_unit_and_rejects_what_it_cannot_hold():
    depth = np.array([[0.0001, 1.23456, np.nan, 6.5]], np.float32)
    back = decode_depth_png(encode_depth_png(depth))
    assert np.isnan(back[0, 2])
    np.testing.assert_allclose(back[0, [0, 1, 3]], [0.0001, 1.2346, 6.5], atol=1e-6)
    with pytest.raises(DatasetError):
        encode_depth_png(np.array([[7.0]], np.float32))


def test_appending_never_rewrites_earlier_samples(tmp_path):
    with DatasetWriter(tmp_path) as writer:
        writer.append(make_sample(0))  # noqa: F821
    first = (tmp_path / "index.jsonl").read_bytes()
    image = next((tmp_path / "images").iterdir()).read_bytes()
    with DatasetWriter(tmp_path) as writer:  # a second session appends
        writer.append(make_sample(1))  # noqa: F821
    assert (tmp_path / "index.jsonl").read_bytes().startswith(first)
    assert len(Dataset(tmp_path)) == 2
    assert image in [p.read_bytes() for p in (tmp_path / "images").iterdir()]


@pytest.mark.parametrize(
    "change, message",
    [
        ({"action": "spin"}, "unknown action"),
        ({"source": "youtube"}, "source"),
        ({"scene_id": ""}, "scene_id"),
        ({"objects": -1}, "objects"),
        ({"grasp": GraspLabel(64, 0)}, "outside"),
    ],
)
def test_bad_samples_are_refused_before_anything_is_written(tmp_path, change, message):
    import dataclasses

    with DatasetWriter(tmp_path) as writer:
        with pytest.raises((DatasetError, KeyError), match=message):
            writer.append(dataclasses.replace(make_sample(0), **change))  # noqa: F821
    assert Dataset(tmp_path).records == [] and not list((tmp_path / "images").iterdir())


def test_not_a_data_set_and_a_corrupt_line_are_clear_errors(tmp_path):
    with pytest.raises(DatasetError, match="not a data set"):
        Dataset(tmp_path)
    with DatasetWriter(tmp_path) as writer:
        writer.append(make_sample(0))  # noqa: F821
        writer.append(make_sample(1))  # noqa: F821
    lines = (tmp_path / "index.jsonl").read_text().splitlines()
    (tmp_path / "index.jsonl").write_text(lines[0][:-5] + "\n" + lines[1] + "\n")
    with pytest.raises(DatasetError, match="line 1"):
        Dataset(tmp_path)


def test_split_is_by_scene_deterministic_and_stable_as_scenes_are_added():
    class R:  # split_by_scene needs only scene_id
        def __init__(self, scene):
            self.scene_id = scene

    records = [R(f"scene-{i % 40}") for i in range(400)]
    train, val = split_by_scene(records, 0.25)
    assert {r.scene_id for r in train}.isdisjoint({r.scene_id for r in val})
    assert len(train) + len(val) == 400 and 0.1 < len(val) / 400 < 0.45
    again_train, again_val = split_by_scene(records, 0.25)
    assert [r.scene_id for r in again_val] == [r.scene_id for r in val]
    more = records + [R(f"scene-{i}") for i in range(40, 60)]
    _, more_val = split_by_scene(more, 0.25)
    assert {r.scene_id for r in val} <= {r.scene_id for r in more_val}
    # two scenes: one on each side
    t, v = split_by_scene([R("a"), R("b"), R("b")], 0.2)
    assert t and v and {r.scene_id for r in t} != {r.scene_id for r in v}


def test_several_folders_are_read_as_one_data_set(tmp_path):
    for name, first in (("fresh", 0), ("worn", 10)):
        with DatasetWriter(tmp_path / name) as writer:
            for i in range(first, first + 3):
                writer.append(make_sample(i, scene=f"{name}-{i % 2}"))  # noqa: F821
    union = Dataset.merged([tmp_path / "fresh", tmp_path / "worn"])
    assert [r.extra["i"] for r in union] == [0, 1, 2, 10, 11, 12]
    assert union.scenes() == ["fresh-0", "fresh-1", "worn-0", "worn-1"]
    assert union.name == f"{tmp_path / 'fresh'} + {tmp_path / 'worn'}"  # what messages name
    for record in union:  # every image resolves, whichever folder it came from
        expected = make_sample(record.extra["i"]).frame.depth_m  # noqa: F821
        np.testing.assert_allclose(union.frame(record).depth_m[1:], expected[1:], atol=DEPTH_UNIT_M / 2 + 1e-7)
    _, train, validation = load_splits(
        [tmp_path / "fresh", tmp_path / "worn"], TrainConfig(validation_fraction=0.5), progress=lambda message: None
    )
    assert sorted(train.ids + validation.ids) == sorted(r.sample_id for r in union)
    assert len(Dataset.merged([tmp_path / "worn"])) == 3
    with pytest.raises(DatasetError, match="give each data set folder once"):
        Dataset.merged([tmp_path / "fresh", tmp_path / "fresh"])
    with pytest.raises(DatasetError, match="not a data set"):
        Dataset.merged([tmp_path / "fresh", tmp_path / "missing"])


# ---------------------------------------------------------------------------- kills


def _child(tmp_path, body: str) -> subprocess.Popen:
    code = HELPERS + "import sys, time\nfrom policy.dataset import DatasetWriter\n" + textwrap.dedent(body)
    return subprocess.Popen(
        [sys.executable, "-c", code, str(tmp_path / "ds")],
        cwd=REPO,
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )


def _wait_for(process: subprocess.Popen, word: str, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if word in line:
            return
        if not line and process.poll() is not None:
            raise AssertionError(f"child ended (rc {process.returncode}) before printing {word}")
    raise AssertionError(f"child did not print {word} in {timeout_s} s")


def _kill(process: subprocess.Popen) -> None:
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)
    assert process.returncode == -signal.SIGKILL


def _kill_in_the_append_of_sample(tmp_path, n: int, first: str, word: str) -> None:
    """A child appends samples 0 to n - 1, then sample n with the write of its index line replaced by the statement
    `first` (of the line's bytes, `data`), a print of `word` and a long sleep; it is killed once it has printed
    `word`."""
    child = _child(
        tmp_path,
        f"""
        writer = DatasetWriter(sys.argv[1])
        for i in range({n}):
            writer.append(make_sample(i))
        def stall(data):
            {first}
            print("{word}", flush=True); time.sleep(600)
        writer._append_line = stall
        writer.append(make_sample({n}))
    """,
    )
    _wait_for(child, word)
    _kill(child)


def test_a_kill_in_the_middle_of_an_index_line_leaves_a_readable_data_set(tmp_path):
    half_a_line = "writer._index.write(data[: len(data) // 2]); writer._index.flush()"
    _kill_in_the_append_of_sample(tmp_path, 5, half_a_line, "TORN")  # the 6th line: half of it reaches the disk
    raw = (tmp_path / "ds" / "index.jsonl").read_bytes()
    assert not raw.endswith(b"\n")  # the kill really left a torn line
    dataset = read_back_all(tmp_path / "ds")
    assert len(dataset) == 5 and dataset.torn_tail
    assert [r.extra["i"] for r in dataset] == [0, 1, 2, 3, 4]
    with DatasetWriter(tmp_path / "ds") as writer:  # the next session cuts the torn line and appends
        writer.append(make_sample(6))  # noqa: F821
    dataset = read_back_all(tmp_path / "ds")
    assert [r.extra["i"] for r in dataset] == [0, 1, 2, 3, 4, 6] and not dataset.torn_tail


def test_a_kill_between_image_and_index_line_leaves_only_an_ignored_image(tmp_path):
    _kill_in_the_append_of_sample(tmp_path, 3, "pass", "IMAGE-WRITTEN")
    assert len(list((tmp_path / "ds" / "images").glob("*.png"))) == 4
    assert len(read_back_all(tmp_path / "ds")) == 3


def test_kills_at_random_moments_of_a_busy_writer(tmp_path):
    rng = np.random.default_rng(0)
    counts = []
    for _ in range(3):
        child = _child(
            tmp_path,
            """
            writer = DatasetWriter(sys.argv[1])
            print("OPEN", flush=True)
            i = 0
            while True:
                writer.append(make_sample(i)); i += 1
        """,
        )
        _wait_for(child, "OPEN")
        time.sleep(float(rng.uniform(0.05, 0.4)))
        _kill(child)
        dataset = read_back_all(tmp_path / "ds")  # every indexed sample has its image
        counts.append(len(dataset))
    assert counts == sorted(counts) and counts[-1] > 0
    indexed = {Path(r.image).name for r in Dataset(tmp_path / "ds")}
    on_disk = {p.name for p in (tmp_path / "ds" / "images").glob("*.png")}
    assert indexed <= on_disk and len(on_disk - indexed) <= 3  # at most one orphan per kill

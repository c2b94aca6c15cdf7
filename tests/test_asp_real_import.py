"""Importer of the paper's real data: both field orders, detection, and bad names."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from policy.dataset import Dataset
from policy.real_import import LAYOUTS, RealNameError, detect_layout, import_real_folder, parse_name

SHARED_REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real-depth"


def write_pngs(folder: Path, names, size=(120, 100)):
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    for name in names:
        image = rng.integers(1, 200, (size[1], size[0]), dtype=np.uint8)
        cv2.imwrite(str(folder / name), image)
    return folder


# (u, v, action, clutter, success) in the paper's order, written in either layout
FIELDS = [(30, 40, 0, 6, 1), (110, 90, 6, 18, 0), (55, 12, 3, 10, 1), (7, 99, 5, 12, 0)]


def name_in(layout, date, u, v, action, clutter, success):
    values = {"u": u, "v": v, "action": action, "clutter": clutter, "success": success}
    return "_".join([date] + [str(values[f]) for f in LAYOUTS[layout]]) + ".png"


@pytest.mark.parametrize("layout", ["u-v-action-clutter", "action-u-v-clutter"])
def test_both_field_orders_are_detected_and_imported(tmp_path, layout):
    names = [name_in(layout, f"2021082{i}", *f) for i, f in enumerate(FIELDS)]
    source = write_pngs(tmp_path / "real", names)
    report = import_real_folder(source, tmp_path / "ds", clutter_is_objects=True)
    assert report.layout == layout and report.imported == 4 and layout in report.why
    dataset = Dataset(tmp_path / "ds")
    by_file = {r.extra["file"]: r for r in dataset}
    for name, (u, v, action, clutter, success) in zip(names, FIELDS):
        r = by_file[name]
        assert (r.grasp.u_px, r.grasp.v_px, r.action_index, r.objects, r.success) == (u, v, action, clutter, success)
        assert r.source == "real" and r.grasp.fge_score is None and r.workspace_xy_m is None
        assert dataset.frame(r).depth_m.shape == (100, 120)


def test_the_authors_script_order_is_detected_where_values_tell_it_apart(tmp_path):
    # clutter then action: a clutter value above 6 where the paper's order has its action rules that order out
    names = ["20210827_30_40_12_2_1.png", "20210827_31_41_0_2_0.png"]
    layout, why = detect_layout(names, [(120, 100)] * 2)
    assert layout == "u-v-clutter-action" and "u-v-action-clutter" in why
    # with clutter levels and actions both <= 6, the two orders cannot be told apart: refused
    with pytest.raises(RealNameError, match="u-v-action-clutter, .*u-v-clutter-action"):
        detect_layout(["20210827_30_40_4_6_1.png"], [(120, 100)])


def test_ambiguous_names_are_refused_unless_the_layout_is_given(tmp_path):
    names = ["20210827_5_4_3_2_1.png"]  # every field small: fits all three orders
    with pytest.raises(RealNameError, match="ambiguous"):
        detect_layout(names, [(120, 100)])
    source = write_pngs(tmp_path / "real", names)
    with pytest.raises(RealNameError, match="ambiguous"):
        import_real_folder(source, tmp_path / "ds")
    assert not (tmp_path / "ds").exists()  # nothing written
    report = import_real_folder(source, tmp_path / "ds", layout="action-u-v-clutter")
    (record,) = Dataset(tmp_path / "ds").records
    assert report.layout == "action-u-v-clutter" and (record.action, record.grasp.u_px) == ("tf", 4)


@pytest.mark.parametrize(
    "name, message",
    [
        ("depth0.png", "fields"),
        ("20210827_30_40_0_6.png", "fields"),
        ("20210827_30_40_9_8_1.png", "action 9"),
        ("20210827_30_40_0_6_2.png", "success"),
        ("2021x0827_30_40_0_6_1.png", "date"),
        ("20210827_30_40_0_6_1.jpg", "not a .png"),
        ("20210827_300_40_0_6_1.png", "outside"),
    ],
)
def test_malformed_names_are_clear_errors(name, message):
    with pytest.raises(RealNameError, match=message):
        parse_name(name, "u-v-action-clutter", (120, 100))
    with pytest.raises(RealNameError, match="malformed"):
        detect_layout([name], [(120, 100)])


def test_action_names_dates_with_underscores_and_scaled_uv(tmp_path):
    p = parse_name("20210827_141710_hs_256_128_3_1.png", "action-u-v-clutter")
    assert (p.date, p.action, p.u_px, p.v_px, p.clutter, p.success) == ("20210827_141710", "hs", 256, 128, 3, True)
    source = write_pngs(tmp_path / "real", ["20210827_141710_256_128_2_3_1.png"], size=(120, 100))
    import_real_folder(source, tmp_path / "ds", layout="u-v-action-clutter", uv_reference_px=(512, 512))
    (r,) = Dataset(tmp_path / "ds").records
    assert (r.grasp.u_px, r.grasp.v_px) == pytest.approx((60.0, 25.0)) and r.objects is None
    assert r.extra["clutter"] == 3 and r.scene_id == "real-20210827_141710" and r.timestamp_s > 0


@pytest.mark.skipif(not SHARED_REAL.is_dir(), reason="shared real depth images not present")
def test_real_depth_images_import_under_a_labelled_name(tmp_path):
    image = cv2.imread(str(SHARED_REAL / "depth0.png"), cv2.IMREAD_UNCHANGED)
    folder = tmp_path / "real"
    folder.mkdir()
    h, w = image.shape[:2]
    cv2.imwrite(str(folder / f"20210827_{w // 2}_{h // 2}_2_10_1.png"), image)
    report = import_real_folder(folder, tmp_path / "ds")
    assert report.layout == "u-v-action-clutter"
    (r,) = Dataset(tmp_path / "ds").records
    assert np.isfinite(Dataset(tmp_path / "ds").frame(r).depth_m).mean() > 0.5

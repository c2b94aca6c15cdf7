"""`cell calibrate`: rehearsed marker views and point-pair files, fitted, checked and written or refused."""

from __future__ import annotations

import numpy as np

from cell.cli import main
from cell.cli.exit_codes import EXIT_FAULT, EXIT_OK, EXIT_USAGE
from hal.calibration import load_calibration


def write_pairs(path, noise_m: float, seed: int = 1) -> np.ndarray:
    """Eight point pairs of a known camera pose, with `noise_m` on the cell side; returns T_cell_camera."""
    rng = np.random.default_rng(seed)
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = (0.5, 0.05, 1.0)
    camera = rng.uniform([-0.2, -0.2, 0.6], [0.2, 0.2, 0.95], size=(8, 3))
    cell = camera @ T[:3, :3].T + T[:3, 3] + rng.normal(0.0, noise_m, size=(8, 3))
    path.write_text("".join(" ".join(f"{v:.6f}" for v in (*a, *b)) + "\n" for a, b in zip(camera, cell)))
    return T


def test_a_rehearsal_recovers_the_rendering_camera_and_writes_the_file(tmp_path, capsys):
    out, views = tmp_path / "calibration.toml", tmp_path / "views"
    assert main(["calibrate", "--rehearse", "--poses", "8", "--save-views", str(views), "--out", str(out)]) == EXIT_OK
    text = capsys.readouterr().out
    assert "per-point residuals" in text and "view 8" in text
    offset_mm = float(text.split("against the rendering camera: ")[1].split(" mm")[0])
    assert offset_mm < 1.0
    assert load_calibration(out).n_points == 8
    # the saved views folder, read back as a cell's recorded views, gives the same fit
    again = tmp_path / "again.toml"
    assert main(["calibrate", "--views-file", str(views / "views.toml"), "--out", str(again)]) == EXIT_OK
    assert np.allclose(load_calibration(again).T_cell_camera, load_calibration(out).T_cell_camera, atol=1e-6)


def test_a_views_file_with_a_missing_image_names_the_view(tmp_path, capsys):
    views = tmp_path / "views"
    assert (
        main(["calibrate", "--rehearse", "--poses", "4", "--save-views", str(views), "--out", str(tmp_path / "c")]) == 0
    )
    (views / "view_03.png").unlink()
    assert main(["calibrate", "--views-file", str(views / "views.toml"), "--out", str(tmp_path / "d")]) == EXIT_USAGE
    assert "view 3" in capsys.readouterr().err


def test_point_pairs_within_the_limit_are_written(tmp_path):
    pairs, out = tmp_path / "pairs.csv", tmp_path / "calibration.toml"
    T = write_pairs(pairs, noise_m=0.0003)
    assert main(["calibrate", "--pairs", str(pairs), "--out", str(out)]) == EXIT_OK
    assert np.allclose(load_calibration(out).T_cell_camera, T, atol=2e-3)


def test_a_fit_over_the_limit_is_refused_and_nothing_written(tmp_path, capsys):
    pairs, out = tmp_path / "pairs.csv", tmp_path / "calibration.toml"
    write_pairs(pairs, noise_m=0.004)
    assert main(["calibrate", "--pairs", str(pairs), "--out", str(out)]) == EXIT_FAULT
    assert "not written" in capsys.readouterr().err
    assert not out.exists()


def test_a_malformed_pairs_file_is_a_usage_error_naming_the_line(tmp_path, capsys):
    pairs = tmp_path / "pairs.csv"
    pairs.write_text("0 0 1 0.5 0.05 0\n0 0 one 0.5 0.05 0\n")
    assert main(["calibrate", "--pairs", str(pairs), "--out", str(tmp_path / "c.toml")]) == EXIT_USAGE
    assert "line 2" in capsys.readouterr().err

import json

from cell.cli import main


def test_cell_runs_on_the_sim_backend_from_the_command_line(tmp_path):
    out = tmp_path / "summary.json"
    assert (
        main(
            [
                "run",
                "--backend",
                "sim",
                "--objects",
                "2",
                "--max-attempts",
                "1",
                "--no-display",
                "--summary-json",
                str(out),
                "--runs-dir",
                str(tmp_path / "runs"),
            ]
        )
        == 0
    )
    summary = json.loads(out.read_text())
    assert summary["backend"] == "sim" and summary["attempts"] == 1 and summary["sim_time_s"] > 0

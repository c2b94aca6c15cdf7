import pytest

from cell.cli import main
from cell.config import CellConfig, ConfigError, load_config, to_toml


def write(tmp_path, text):
    path = tmp_path / "cell.toml"
    path.write_text(text)
    return path


def test_defaults_load_and_validate():
    config = load_config(None)
    assert config.task.kind == "consecutive" and config.task.objects == 10
    # the built-in default is the simulated cell with the learned policy shipped in the repository
    assert config.backend.name == "sim" and config.policy.name == "asp" and config.policy.model_path == ""


def test_written_defaults_load_back_equal(tmp_path):
    path = write(tmp_path, to_toml(CellConfig()))
    assert load_config(path) == CellConfig()


def test_overlay_changes_only_what_the_file_names(tmp_path):
    config = load_config(write(tmp_path, "[task]\nobjects = 15\nrecovery = true\n[helix]\nrise_m = 0.2\n"))
    assert config.task.objects == 15 and config.task.recovery and config.helix.rise_m == 0.2
    assert config.helix.radius_x_m == CellConfig().helix.radius_x_m


@pytest.mark.parametrize(
    "text, names",
    [
        ("[task]\nobjcts = 3\n", ["task.objcts", "objects"]),  # unknown key, valid ones listed
        ("[taks]\nobjects = 3\n", ["taks"]),
        ("[task]\nobjects = 'ten'\n", ["task.objects", "integer"]),
        ("[task]\nrecovery = 1\n", ["task.recovery", "true or false"]),
        ("[task]\nkind = 'shuffle'\n", ["task.kind", "consecutive"]),
        ("[task]\nobjects = 0\n", ["task.objects", "> 0"]),
        ("[policy]\nname = 'magic'\n", ["policy.name"]),
        ("[backend]\nname = 'robot'\n", ["backend.name"]),
        ("[camera]\nfocal_px = -1.0\n", ["camera.focal_px"]),
        ("task = 3\n", ["'task' must be a table"]),
        ("[task\n", ["not valid TOML"]),
    ],
)
def test_bad_config_names_what_is_wrong(tmp_path, text, names):
    with pytest.raises(ConfigError) as error:
        load_config(write(tmp_path, text))
    for name in names:
        assert name in str(error.value)


def test_missing_config_file_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_config(tmp_path / "nope.toml")


def test_cli_reports_config_errors_with_exit_code_2(tmp_path, capsys):
    path = write(tmp_path, "[task]\nobjcts = 3\n")
    assert main(["run", "--config", str(path), "--no-display", "--runs-dir", str(tmp_path)]) == 2
    assert "task.objcts" in capsys.readouterr().err
    assert not list(tmp_path.glob("*/attempts.jsonl"))  # nothing ran


def test_init_config_writes_every_section(tmp_path):
    path = tmp_path / "out.toml"
    assert main(["init-config", str(path)]) == 0
    text = path.read_text()
    for section in ("[task]", "[hand]", "[camera]", "[helix]", "[backend.fake]", "[force_check]"):
        assert section in text
    assert load_config(path) == CellConfig()

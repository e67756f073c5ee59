"""The raven-wbc command: exit codes, messages, files."""

import json
import subprocess
import sys

import pytest

from raven_wbc.cli import main


def test_help_exits_zero(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    assert "takeoff" in capsys.readouterr().out
    for sub in ("takeoff", "poses", "compare", "demo", "info"):
        with pytest.raises(SystemExit) as exc:
            main([sub, "--help"])
        assert exc.value.code == 0


@pytest.mark.parametrize(
    "argv, message",
    [
        (["takeoff", "--scenario", "no_such_scenario"], "unknown scenario"),
        (["takeoff", "--controller", "no_such_controller"], "unknown controller"),
        (["poses", "--at", "sometime", "--scenario", "passive_stand"], "unknown instant"),
        (["takeoff", "--slow-motion", "0"], "--slow-motion must be a positive factor"),
        (["run", "passive_drop", "--slow-motion", "-1"], "--slow-motion must be a positive"),
        (["poses", "--slow-motion", "nan"], "--slow-motion must be a positive factor"),
        (["run", "/no/such/file.toml"], "scenario file '/no/such/file.toml' does not exist"),
        (["run", "passive_drop", "--controller", "/no/c.toml"], "controller file '/no/c.toml'"),
    ],
)
def test_bad_input_exits_nonzero_with_one_line(argv, message, capsys, tmp_path):
    code = main(argv + ["--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert message in err
    assert len(err.splitlines()) == 1


def test_bad_scenario_file_is_a_config_error(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nrobot = "raven_planar"\nbehaviour = "takeoff"\nunknown_key = 3\n')
    code = main(["takeoff", "--scenario", str(bad), "--out", str(tmp_path), "--quiet"])
    assert code == 2
    assert "unknown key" in capsys.readouterr().err


def test_unknown_subcommand_is_an_argparse_error():
    with pytest.raises(SystemExit) as exc:
        main(["fly"])
    assert exc.value.code == 2


def test_takeoff_writes_summary_log_plot(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        [
            "takeoff",
            "--scenario",
            "jumping_only",
            "--controller",
            "hqp",
            "--out",
            str(out),
            "--quiet",
            "--no-html",
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "take-off speed" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "jumping_only" and summary["controller"] == "hqp"
    assert (out / "log.npz").stat().st_size > 1000
    assert (out / "takeoff.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_info_prints_model_summary(capsys):
    assert main(["info", "raven_planar"]) == 0
    out = capsys.readouterr().out
    assert "total mass 0.6000 kg" in out
    assert "toe_tip" in out


def test_console_script_is_installed():
    exe = subprocess.run(
        [sys.executable, "-m", "raven_wbc.cli", "info", "raven_3d"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert exe.returncode == 0, exe.stderr
    assert "nv=12" in exe.stdout


def test_run_runs_any_robot_and_behaviour(tmp_path, capsys):
    """One verb for every scenario: a legged robot's balance through ``run``."""
    out = tmp_path / "stand"
    assert main(["run", "solo12_stand", "--out", str(out), "--no-html", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "solo12_stand / hqp_legged (solo12, balance)" in text
    assert "fell" in text and (out / "summary.json").is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["behaviour"] == "balance" and summary["fell"] is False
    assert summary["metrics"]["max_com_deviation_m"] < 1e-3

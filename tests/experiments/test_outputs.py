"""Output folders: checked before any work, locked against concurrent runs, written as a set
(a folder always holds one complete run), and the CLI's one-line errors around them."""

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import raven_wbc.cli as cli
from raven_wbc.exceptions import OutputError, RavenError
from raven_wbc.io import RUN_MARKER, OutputLock, check_output_folder, output_folder


# ----------------------------------------------------------------------------- folder checks
def test_existing_file_device_and_path_under_a_file_are_refused(tmp_path):
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    for bad, why in (
        (a_file, "not a folder"),
        (Path("/dev/null"), "not a folder"),
        (a_file / "sub" / "run", "is a file"),
    ):
        with pytest.raises(OutputError, match=why) as info:
            check_output_folder(bad)
        assert str(bad) in str(info.value)
        assert isinstance(info.value, RavenError)


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere: nothing to refuse")
def test_read_only_folder_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(OutputError, match="not writable"):
            check_output_folder(ro / "run")
    finally:
        ro.chmod(0o700)


def test_a_new_or_existing_folder_is_accepted(tmp_path):
    assert check_output_folder(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert check_output_folder(tmp_path) == tmp_path


# ----------------------------------------------------------------------------- the set
def test_output_folder_replaces_the_whole_previous_run(tmp_path):
    out = tmp_path / "run"
    with output_folder(out) as tmp:  # a previous run, with a file the next one does not write
        (tmp / "summary.json").write_text("old")
        (tmp / "takeoff.png").write_text("old")
    with output_folder(out) as tmp:
        assert tmp.parent == tmp_path and tmp != out
        (tmp / "summary.json").write_text("new")
    assert sorted(p.name for p in out.iterdir()) == [RUN_MARKER, "summary.json"]
    assert (out / "summary.json").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # nothing left beside it


def test_a_folder_that_is_not_a_run_is_never_replaced(tmp_path):
    """--out naming a folder of the user's own files is refused before any work: a run
    replaces its whole folder and must not delete what it did not write."""
    mine = tmp_path / "results"
    mine.mkdir()
    (mine / "notes.txt").write_text("precious")
    with pytest.raises(OutputError, match="not a raven-wbc run"):
        check_output_folder(mine)
    with pytest.raises(OutputError, match="not a raven-wbc run"):
        with output_folder(mine):
            pass
    assert (mine / "notes.txt").read_text() == "precious"
    legacy = tmp_path / "legacy"  # an earlier version's run: only run files, no marker
    legacy.mkdir()
    (legacy / "summary.json").write_text("{}")
    (legacy / "log.npz").write_text("")
    assert check_output_folder(legacy) == legacy


def test_the_root_and_the_current_folder_are_handled(tmp_path, monkeypatch):
    with pytest.raises(OutputError, match="root of the file system"):
        check_output_folder("/")
    monkeypatch.chdir(tmp_path)
    assert check_output_folder(".") == tmp_path  # "." resolves to a named folder


@pytest.mark.parametrize("error", [KeyboardInterrupt, RuntimeError])
def test_an_interrupted_write_leaves_the_previous_run(tmp_path, error):
    out = tmp_path / "run"
    with output_folder(out) as tmp:
        (tmp / "summary.json").write_text("old")
    with pytest.raises(error):
        with output_folder(out) as tmp:
            (tmp / "log.npz").write_text("half")
            raise error()
    assert sorted(p.name for p in out.iterdir()) == [RUN_MARKER, "summary.json"]
    assert (out / "summary.json").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_interrupting_a_real_run_while_writing_keeps_the_old_run(tmp_path, monkeypatch):
    """A take-off's outputs interrupted after its log is written: the folder is still the
    previous run's (its summary and log), never the new log beside the old summary."""
    import raven_wbc.robots.raven.plots
    from raven_wbc.experiments.run import run as run_scenario
    from raven_wbc.experiments.run import write_outputs
    from raven_wbc.sim.log import SimLog

    run = run_scenario("passive_drop", "hold")
    out = tmp_path / "run"
    first = write_outputs(run, out, html=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(raven_wbc.robots.raven.plots, "plot_takeoff", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_outputs(run, out, html=False)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    SimLog.load(first["log"])
    assert not (tmp_path / "run.lock").exists()


# ----------------------------------------------------------------------------- the lock
HOLDER = textwrap.dedent(
    """
    import sys, time
    from raven_wbc.io import OutputLock
    lock = OutputLock(sys.argv[1]).acquire()
    print("locked", flush=True)
    time.sleep(30)
    """
)


@pytest.fixture
def held(tmp_path):
    """A folder whose lock another live process holds."""
    out = tmp_path / "busy"
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(out)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline().strip() == "locked"
    yield out
    proc.kill()
    proc.wait()


def test_a_folder_locked_by_another_process_is_refused(held):
    with pytest.raises(OutputError, match="another run") as info:
        OutputLock(held).acquire()
    assert "lock" in str(info.value)


def test_a_stale_lock_is_taken_over(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        text=True,
        capture_output=True,
        check=True,
    )
    dead = int(proc.stdout)
    (tmp_path / "run.lock").write_text(f"{dead}\n")
    with OutputLock(out):
        assert (tmp_path / "run.lock").read_text().strip() == str(os.getpid())
    assert not (tmp_path / "run.lock").exists()


def test_the_cli_refuses_a_concurrent_writer_before_running(held, capsys, monkeypatch):
    monkeypatch.setattr(cli, "_run", lambda *a: pytest.fail("the run should not start"))
    code = cli.main(["takeoff", "--scenario", "passive_drop", "--out", str(held), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "another run" in err


# ----------------------------------------------------------------------------- the CLI
@pytest.fixture
def no_run(monkeypatch):
    """Fail the test if a simulation starts (the input must be refused before)."""
    monkeypatch.setattr(cli, "_run", lambda *a: pytest.fail("the run should not start"))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["takeoff", "--out", "/dev/null"], "not a folder"),
        (["poses", "--at", "nan"], "outside the run"),
        (["poses", "--at", "inf"], "outside the run"),
        (["poses", "--at", "-0.1"], "outside the run"),
        (["poses", "--at", "100"], "outside the run"),
        (["poses", "--at", ","], "no instant"),
        (["compare", "--scenarios", ""], "--scenarios"),
        (["compare", "--scenarios", " , "], "--scenarios"),
        (["compare", "--controllers", ""], "--controllers"),
        (["compare", "--scenarios", "jumping_takeoff,no_such"], "unknown scenario"),
        (["compare", "--controllers", "hqp,no_such"], "unknown controller"),
    ],
)
def test_bad_arguments_are_refused_before_any_run(argv, message, no_run, capsys, tmp_path):
    if "--out" not in argv:
        argv = argv + ["--out", str(tmp_path / "out")]
    code = cli.main(argv + ["--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert message in err
    assert len(err.splitlines()) == 1


def test_out_under_a_file_is_refused_before_the_run(no_run, capsys, tmp_path):
    a_file = tmp_path / "f"
    a_file.write_text("x")
    code = cli.main(["takeoff", "--out", str(a_file / "run"), "--quiet"])
    assert code == 2
    assert "is a file" in capsys.readouterr().err


def test_an_unforeseen_error_is_one_line_and_debug_shows_it(monkeypatch, capsys, tmp_path):
    def broken(*args):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(cli, "_run", broken)
    argv = ["takeoff", "--scenario", "passive_drop", "--out", str(tmp_path / "o"), "--quiet"]
    assert cli.main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "ZeroDivisionError: boom" in err and "--debug" in err
    with pytest.raises(ZeroDivisionError):
        cli.main(["--debug", *argv])
    assert not (tmp_path / "o.lock").exists()  # released on every exit


def test_ctrl_c_exits_130_with_one_line(monkeypatch, capsys, tmp_path):
    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_run", interrupted)
    code = cli.main(["takeoff", "--scenario", "passive_drop", "--out", str(tmp_path / "o")])
    assert code == 130
    assert capsys.readouterr().err.strip() == "raven-wbc: interrupted"


def test_importing_the_package_and_the_cli_loads_no_pinocchio():
    """The command answers Ctrl-C or a bad argument at once: nothing heavy at import."""
    code = (
        "import sys, raven_wbc, raven_wbc.cli; "
        "print(sorted(m for m in ('pinocchio', 'numpy', 'proxsuite') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_sigint_during_start_up_exits_130_without_a_traceback():
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import raven_wbc.cli, sys; sys.exit(raven_wbc.cli.main())",
            "takeoff",
            "--scenario",
            "passive_drop",
            "--out",
            "/tmp/raven_wbc_sigint_test",
        ],
        stderr=subprocess.PIPE,
        text=True,
        # A child started from a background job inherits SIGINT ignored, and Python then
        # installs no KeyboardInterrupt handler: the CLI must see Ctrl-C as a terminal would.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    # Inside the run: its first progress line is out (a fixed sleep raced a fast machine,
    # the run finishing before the signal came).
    assert proc.stderr is not None
    first = proc.stderr.readline()
    proc.send_signal(2)
    err = first + proc.communicate(timeout=60)[1]
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1] == "raven-wbc: interrupted"


def test_a_lazy_name_still_imports():
    import raven_wbc

    assert raven_wbc.RobotModel.__name__ == "RobotModel"
    with pytest.raises(AttributeError, match="no_such_name"):
        raven_wbc.no_such_name  # noqa: B018
    assert "legged_robot" in dir(raven_wbc)
    for name in raven_wbc.__all__:  # every exported name resolves
        assert getattr(raven_wbc, name) is not None, name

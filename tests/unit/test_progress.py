"""Progress of the long commands: on stderr when it is a terminal, nothing otherwise."""

import fcntl
import io
import os
import pty
import struct
import subprocess
import sys
import termios

import pytest

from deltactl.cli import main
from deltactl.progress import Progress
from tests.sweep_support import without_builds

from .test_identification_cli import synthetic, trajectory, write_log  # noqa: F401  (trajectory: a fixture)

EXCITE = ("--max-iter", "3", "--period", "2", "--harmonics", "3", "--seed", "1")


class Terminal(io.StringIO):
    """A text stream that says it is a terminal."""

    def isatty(self):
        return True


@pytest.fixture(autouse=True)
def _unforced(monkeypatch):
    monkeypatch.delenv("DELTACTL_PROGRESS", raising=False)


def test_stage_lines_only_on_a_terminal(monkeypatch):
    tty, pipe = Terminal(), io.StringIO()
    Progress("plan", tty).stage("IPOPT")
    Progress("plan", pipe).stage("IPOPT")
    assert tty.getvalue().startswith("plan: IPOPT (") and pipe.getvalue() == ""
    with Progress("excite", tty).bar(3, "SLSQP") as bar:
        bar.update(3)
    assert "excite: SLSQP" in tty.getvalue() and "/3 [" in tty.getvalue()
    monkeypatch.setenv("DELTACTL_PROGRESS", "1")
    assert Progress("x", io.StringIO()).enabled
    monkeypatch.setenv("DELTACTL_PROGRESS", "0")
    assert not Progress("x", Terminal()).enabled


@pytest.mark.timeout(300)  # five commands (as the next test): about 10 s on an idle machine
def test_commands_are_quiet_when_stderr_is_not_a_terminal(tmp_path, capsys, trajectory):  # noqa: F811
    assert main(["excite", "--out", str(tmp_path / "e.csv"), *EXCITE]) == 0
    assert main(["plan", "--method", "cycloidal", "--out", str(tmp_path / "p")]) == 0
    log = write_log(tmp_path / "log.csv", *synthetic(trajectory))
    assert main(["identify", str(log), "--out", str(tmp_path / "id")]) == 0
    assert main(["simulate", "--controller", "ctc", "--duration", "0.05", "--out", str(tmp_path / "s")]) == 0
    assert main(["animate", str(tmp_path / "s"), "--fps", "20"]) == 0
    out = capsys.readouterr()
    # nothing but, if this session has not built them yet, a first-use build's announcements
    assert without_builds(out.err.splitlines()) == [], out.err
    assert "excitation:" in out.out and "plan:" in out.out


@pytest.mark.timeout(300)
def test_commands_show_their_stages_on_a_terminal(tmp_path, trajectory):  # noqa: F811
    log = write_log(tmp_path / "log.csv", *synthetic(trajectory))
    shown = {}
    for name, argv in (("plan", ["plan", "--method", "cycloidal", "--out", str(tmp_path / "p")]),
                       ("identify", ["identify", str(log), "--out", str(tmp_path / "id")]),
                       ("excite", ["excite", "--out", str(tmp_path / "e.csv"), *EXCITE])):
        err = Terminal()
        assert main(argv, stdout=io.StringIO(), stderr=err) == 0
        shown[name] = err.getvalue()
    assert "plan: baselines, shortest durations by bisection" in shown["plan"]
    assert "plan: verifying the plan at 1 kHz" in shown["plan"]
    assert "identify: filtering and weighted least squares" in shown["identify"]
    assert "excite: SLSQP" in shown["excite"] and "excite: checking the design" in shown["excite"]
    assert main(["simulate", "--controller", "ctc", "--duration", "0.05", "--out", str(tmp_path / "s")],
                stdout=io.StringIO()) == 0
    err = Terminal()
    assert main(["animate", str(tmp_path / "s"), "--fps", "20"], stdout=io.StringIO(), stderr=err) == 0
    assert "animate: drawing and encoding animation.gif" in err.getvalue()  # frames stream to the encoder


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a pseudo-terminal")
def test_a_real_terminal_sees_the_bar(tmp_path):
    """``deltactl excite`` as a user runs it: stderr a pseudo-terminal, stdout a pipe."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))  # a terminal's 80 x 24
    env = {k: v for k, v in os.environ.items() if k != "DELTACTL_PROGRESS"}
    proc = subprocess.run([sys.executable, "-m", "deltactl", "excite", "--out", str(tmp_path / "e.csv"), *EXCITE],
                          stdout=subprocess.PIPE, stderr=slave, env=env, timeout=120)
    os.close(slave)
    seen = b""
    try:
        while chunk := os.read(master, 4096):
            seen += chunk
    except OSError:  # the terminal's other end is closed: all is read
        pass
    os.close(master)
    assert proc.returncode == 0
    text = seen.decode()
    assert "excite: SLSQP, condition number" in text and "iter" in text, text
    assert "excite: checking the design at 1 kHz" in text
    assert b"excite:" not in proc.stdout.split(b"\n", 1)[0]  # stdout holds only the summary

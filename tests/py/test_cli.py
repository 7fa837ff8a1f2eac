"""gaitctl's argument handling: one-line errors and exit status 2 on bad input."""
import os
import subprocess

import pytest

GAITCTL = os.environ.get("GAITCTL", "build/gaitctl")


def run(*args):
    return subprocess.run([GAITCTL, *args], capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("cmd", [[], ["sim"], ["lcm"], ["bench"], ["info"], ["bench", "mlp"]])
def test_help_at_every_level(cmd):
    r = run(*cmd, "--help")
    assert r.returncode == 0, r.stderr
    assert "usage: gaitctl" in r.stdout


@pytest.mark.parametrize(
    "args, needle",
    [
        (["sim", "--speed", "abc"], "--speed: 'abc' is not a number"),
        (["sim", "--bogus"], "unknown option '--bogus'"),
        (["sim", "--speed"], "--speed needs a value"),
        (["sim", "--model", "/nonexistent/digit.xml", "--duration", "0.1"], "/nonexistent/digit.xml"),
        (["frobnicate"], "unknown command 'frobnicate'"),
        (["bench", "nope"], "unknown suite 'nope'"),
        (["sim", "--lcm", "--max-rtf", "1"], "--max-rtf needs --lockstep"),
        (["sim", "--lcm", "--lockstep", "--max-rtf", "-1"], "--max-rtf must be in [0, 1000]"),
    ],
)
def test_bad_arguments_one_line_exit_2(args, needle):
    r = run(*args)
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, r.stderr
    assert needle in lines[0], lines[0]

"""What a new user met on the command line (issue 12 item 10, its CLI parts)."""

import subprocess
import sys
from pathlib import Path

import pytest

SRC = str(Path(__file__).resolve().parents[1])


def _run(*args):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True,
                          timeout=120, env={"PYTHONPATH": SRC, "PATH": "/usr/bin:/bin"})


def test_every_option_of_sma_experiment_step_has_help():
    out = _run("sma_core.cli.experiment", "step", "--help")
    assert out.returncode == 0, out.stderr
    text = " ".join(out.stdout.split())
    for flag, words in (("--law", "control law"), ("--mode", "controlled output"),
                        ("--duration", "after the step"), ("--band", "settling band")):
        assert f"{flag}" in text and words in text, flag


@pytest.mark.parametrize("args, message", [
    (("--modbus-map", "nonexist"), "--modbus-map: no shipped channel map 'nonexist'"),
    (("--serial-map", "bench_serial", "--rig", "no_such.yaml"), "--rig: no_such.yaml"),
    (("--serial-map", "bench_serial", "--effects", "no_such_effect"), "--effects:"),
])
def test_sma_hil_bench_names_a_bad_input_and_exits_2(args, message, tmp_path):
    out = _run("sma_core.daq.hil_bench", *args)
    assert out.returncode == 2, out.stderr
    assert message in out.stderr and "Traceback" not in out.stderr, out.stderr

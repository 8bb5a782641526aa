"""Executables found as ros2 run finds them (ament index marker + lib/<pkg>/<exe>), and stopped."""

import os
import subprocess
import sys

import pytest

from sma_core.processes import ExecutableNotFound, find_executable, stop


def _prefix(root, package, exe, marker=True, mode=0o755):
    if marker:
        idx = root / "share" / "ament_index" / "resource_index" / "packages"
        idx.mkdir(parents=True)
        (idx / package).write_text("")
    lib = root / "lib" / package
    lib.mkdir(parents=True)
    path = lib / exe
    path.write_text("#!/bin/sh\n")
    path.chmod(mode)
    return path


def test_first_prefix_with_the_package_wins(tmp_path):
    first = _prefix(tmp_path / "a", "pkg", "exe")
    _prefix(tmp_path / "b", "pkg", "exe")
    env = {"AMENT_PREFIX_PATH": os.pathsep.join([str(tmp_path / "a"), str(tmp_path / "b")])}
    assert find_executable("pkg", "exe", env) == first


def test_no_index_marker_or_not_executable_is_not_found(tmp_path):
    _prefix(tmp_path / "a", "pkg", "exe", marker=False)
    _prefix(tmp_path / "b", "pkg", "exe", mode=0o644)
    env = {"AMENT_PREFIX_PATH": os.pathsep.join([str(tmp_path / "a"), str(tmp_path / "b")])}
    with pytest.raises(ExecutableNotFound, match="no executable 'exe' of package 'pkg'"):
        find_executable("pkg", "exe", env)


def test_stop_escalates_to_sigterm_when_sigint_is_ignored():
    code = "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); print('up', flush=True); time.sleep(60)"
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            start_new_session=True)
    assert proc.stdout.readline().strip() == b"up"
    assert stop(proc, timeout=0.5) == -15

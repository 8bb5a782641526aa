"""Executables found as ros2 run finds them (ament index marker + lib/<pkg>/<exe>), stopped,
and stopping on a signal."""

import os
import signal
import subprocess
import sys

import pytest

from sma_core.processes import ExecutableNotFound, find_executable, stop, stop_on_signals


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


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_stop_on_signals_sets_the_event_even_when_sigint_was_inherited_ignored(signum):
    # A node started in a script's background inherits SIGINT ignored.
    code = ("import signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "from sma_core.processes import stop_on_signals\n"
            "stop = stop_on_signals(); print('up', flush=True)\n"
            "sys.exit(0 if stop.wait(30) else 3)")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE)
    try:
        assert proc.stdout.readline().strip() == b"up"
        proc.send_signal(signum)
        assert proc.wait(10) == 0
    finally:
        proc.kill()
        proc.wait()


def test_stop_on_signals_leaves_other_signals_alone():
    before = signal.getsignal(signal.SIGUSR1), signal.getsignal(signal.SIGINT)
    try:
        event = stop_on_signals((signal.SIGUSR1,))
        assert signal.getsignal(signal.SIGINT) == before[1]
        assert not event.is_set()
        os.kill(os.getpid(), signal.SIGUSR1)
        assert event.wait(5)
    finally:
        signal.signal(signal.SIGUSR1, before[0])

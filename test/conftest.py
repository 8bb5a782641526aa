"""Shared fixtures for tests that cross packages or run real ROS processes.

Run the tests with ``./sma test`` (it builds the workspace and sources
``install/setup.bash`` first); plain ``python -m pytest`` works in a shell
prepared with ``eval "$(./sma env)"``.

Isolation. When this file is imported, before any test module can import
rclpy, the test process gets its own ROS domain and discovery is limited to
this host:

- ``ROS_DOMAIN_ID``: the first free id in 1..101, starting from one derived
  from the process id, claimed with a lock file in the temp folder so that two
  test runs on one machine never share a domain. Set ``SMA_TEST_ROS_DOMAIN_ID``
  to choose it yourself.
- ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.

Fixtures:

- ``ros_env``: a fresh dict of environment variables for child processes:
  the sourced workspace environment, the same domain, localhost discovery,
  unbuffered Python output.
- ``start_executable``: starts a workspace executable as a real process,
  resolved exactly as ``./sma run`` / ``ros2 run`` do, for example::

      def test_plant_publishes(start_executable):
          plant = start_executable('sma_plant', 'plant', '--ros-args', '-p', 'rate:=500.0')
          plant.wait_for_log(r'publishing', timeout=10)
          ...

  It returns a ``subprocess.Popen`` (a ``LoggedPopen``) in a process group of
  its own, its stdout and stderr going to a log file (``proc.log_path``,
  ``proc.read_log()``, ``proc.wait_for_log(pattern, timeout)``). At teardown the
  whole group gets SIGINT, then SIGTERM, then SIGKILL (every process the test started at
  once, ``stop_all``, so their shutdowns overlap); when the test failed, the tail of each
  log is printed so it shows in pytest's report.
- ``gated_publisher``: ``gated_publisher(count, *args)`` starts test/sample_publisher.py
  now, gated: it publishes once a line comes on its stdin (its start-up overlaps the node's).
- ``workspace_root``: the repository root as a ``pathlib.Path``.
- ``favour``: ``favour(proc)`` raises a just-started process's scheduling priority
  (nice -10, its threads inherit it; left as it is where the OS refuses). For the
  real-time processes of a test whose claim is about the software, not the machine:
  this machine is shared (load 10-13 on 2 cores seen), and at nice 0 a 500 Hz loop or a
  recorder starved there for hundreds of ms, so guards and watchdogs fired as designed
  and the claim could not be judged. A bench on a desk gives its loop the CPU it needs.
"""

import atexit
import errno
import fcntl
import os
import pathlib
import re
import signal
import subprocess
import sys
import tempfile
import time

import pytest

WORKSPACE_ROOT = pathlib.Path(__file__).resolve().parent.parent
INSTALL_BASE = WORKSPACE_ROOT / 'install'
DOMAIN_ID_RANGE = range(1, 102)  # ROS_DOMAIN_ID 0 is everybody's default: never used

sys.path.insert(0, str(WORKSPACE_ROOT / 'tools'))
import ros_executables  # noqa: E402  (tools/ros_executables.py)

_domain_lock = None  # the open lock file that holds this process's domain id


def _claim_domain_id():
    """Pick this test process's ROS domain id and hold it for the process's life."""
    global _domain_lock
    chosen = os.environ.get('SMA_TEST_ROS_DOMAIN_ID')
    if chosen:
        return int(chosen)
    ids = list(DOMAIN_ID_RANGE)
    start = os.getpid() % len(ids)
    for domain_id in ids[start:] + ids[:start]:
        path = os.path.join(tempfile.gettempdir(), f'sma-ros-domain-{domain_id}.lock')
        handle = open(path, 'a')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as error:
            handle.close()
            if error.errno in (errno.EAGAIN, errno.EACCES):
                continue
            raise
        _domain_lock = handle
        atexit.register(handle.close)
        return domain_id
    raise RuntimeError('every ROS domain id in 1..101 is held by another test run')


ROS_DOMAIN_ID = _claim_domain_id()
os.environ['ROS_DOMAIN_ID'] = str(ROS_DOMAIN_ID)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)


def _workspace_is_sourced(environ):
    prefixes = environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    return any(pathlib.Path(p).resolve().parent == INSTALL_BASE.resolve()
               for p in prefixes if p)


def _sourced_environment():
    """This process's environment if the workspace is sourced, else `./sma env` applied to it."""
    environ = dict(os.environ)
    if _workspace_is_sourced(environ):
        return environ
    script = 'eval "$("$1/sma" env)" && env -0'
    result = subprocess.run(['bash', '-c', script, 'bash', str(WORKSPACE_ROOT)],
                            env=environ, capture_output=True, check=False)
    if result.returncode != 0:
        pytest.fail('could not source the workspace (run ./sma setup): '
                    + result.stderr.decode(errors='replace'))
    return dict(entry.split('=', 1) for entry in
                result.stdout.decode().split('\0') if '=' in entry)


@pytest.fixture(scope='session')
def workspace_root():
    """The repository root."""
    return WORKSPACE_ROOT


@pytest.fixture(scope='session')
def _session_ros_env():
    environ = _sourced_environment()
    environ['ROS_DOMAIN_ID'] = str(ROS_DOMAIN_ID)
    environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    environ.pop('ROS_STATIC_PEERS', None)
    environ['PYTHONUNBUFFERED'] = '1'
    return environ


@pytest.fixture
def ros_env(_session_ros_env):
    """Environment for child processes: sourced workspace, this run's domain, localhost only.

    A new dict on each use, so a test may add to it (e.g. ``RCUTILS_LOGGING_...``).
    """
    return dict(_session_ros_env)


class LoggedPopen(subprocess.Popen):
    """A Popen whose stdout and stderr go to ``log_path``."""

    log_path: pathlib.Path

    def read_log(self):
        """Everything the process has written so far."""
        return self.log_path.read_text(errors='replace')

    def wait_for_log(self, pattern, timeout=10.0):
        """Wait until the log matches a regular expression; return the match.

        Fails the test (showing the log) on timeout or if the process exits first.
        """
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while True:
            match = regex.search(self.read_log())
            if match:
                return match
            if self.poll() is not None:
                pytest.fail(f'{self.args[0]} exited with {self.returncode} before its '
                            f'output matched {pattern!r}:\n{self.read_log()}')
            if time.monotonic() > deadline:
                pytest.fail(f'{self.args[0]} did not print {pattern!r} within {timeout} s:\n'
                            f'{self.read_log()}')
            time.sleep(0.05)

    def stop(self, timeout=5.0):
        """Stop the process group: SIGINT, then SIGTERM, then SIGKILL. Returns the exit code."""
        stop_all([self], timeout)
        return self.returncode


#: The escalation of ``stop_all``: each signal, then how long to wait for the exit.
_STOP_STEPS = ((signal.SIGINT, None), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0))


def stop_all(procs, timeout=5.0):
    """Stop several process groups together, each as ``LoggedPopen.stop`` does one (SIGINT,
    ``timeout`` s for it to exit, then SIGTERM, 3 s, then SIGKILL): every live group gets
    each signal at once, so they shut down side by side, not one after the other."""
    procs = list(procs)
    for sig, wait in _STOP_STEPS:
        alive = [p for p in procs if p.poll() is None]
        for proc in list(alive):
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                alive.remove(proc)
        deadline = time.monotonic() + (timeout if wait is None else wait)
        for proc in alive:
            try:
                proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    # Children left behind in a group (e.g. a node's helpers) go too.
    for proc in procs:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
    for proc in procs:
        proc.wait()


#: Nice value of a favoured process (see ``favour``).
FAVOURED_NICE = -10


def _favour(proc, nice=FAVOURED_NICE, realtime=0):
    """Every thread of ``proc`` at ``nice`` (Linux: a nice value is per thread, and threads
    made later inherit their creator's); with ``realtime`` 1..99, at SCHED_FIFO of that
    priority instead, as test_daq_driver_process runs its DAQ driver and simulated hardware
    (for a loop that sleeps between its ticks; the kernel still keeps 5 % of each second for
    the rest). Left as it is where the OS refuses."""
    tids = [proc.pid]
    try:
        tids += [int(t) for t in os.listdir(f'/proc/{proc.pid}/task') if int(t) != proc.pid]
    except OSError:
        pass
    for tid in tids:
        try:
            if realtime:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(realtime))
            else:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
        except OSError:
            pass
    return proc


@pytest.fixture
def favour():
    """``favour(proc)``: raise a just-started process's priority (see the module docstring)."""
    return _favour


@pytest.fixture
def gated_publisher(ros_env, tmp_path):
    """``gated_publisher(count, *args, stdout=PIPE, stderr=PIPE)``: test/sample_publisher.py
    started now with ``--go-on-stdin`` and ``args``, so its seconds of start-up overlap those
    of the node it feeds; once its subscribers are matched it publishes ``count`` samples when
    a line comes on its stdin (``proc.communicate('go\\n')``). ``proc.count`` is ``count``.
    Killed at teardown if still running."""
    started = []

    def start(count, *args, stdout=subprocess.PIPE, stderr=subprocess.PIPE):
        script = pathlib.Path(__file__).with_name('sample_publisher.py')
        proc = subprocess.Popen([sys.executable, str(script), '--count', str(count),
                                 '--go-on-stdin', *map(str, args)],
                                env=ros_env, cwd=tmp_path, stdin=subprocess.PIPE,
                                stdout=stdout, stderr=stderr, text=True)
        proc.count = count
        started.append(proc)
        return proc

    yield start
    for proc in started:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    """Keep each phase's report on the item, so fixtures can see whether the test failed."""
    outcome = yield
    report = outcome.get_result()
    setattr(item, f'rep_{report.when}', report)


@pytest.fixture
def start_executable(request, ros_env, tmp_path):
    """Factory: ``start_executable(package, executable, *args, env=None, cwd=None, realtime=0)``
    -> LoggedPopen (``realtime`` 1..99: at SCHED_FIFO of that priority, see ``favour``).

    Resolves the executable through the ament index exactly as ``./sma run``
    does (``<prefix>/lib/<package>/<executable>``); ``env`` entries are added to
    ``ros_env``. Every process started is stopped at teardown.
    """
    started = []

    def start(package, executable, *args, env=None, cwd=None, realtime=0):
        environ = dict(ros_env)
        environ.update(env or {})
        saved = os.environ.get('AMENT_PREFIX_PATH')
        os.environ['AMENT_PREFIX_PATH'] = environ.get('AMENT_PREFIX_PATH', '')
        try:
            path = ros_executables.executable_path(package, executable)
        except ros_executables.ResolutionError as error:
            pytest.fail(str(error))
        finally:
            if saved is None:
                os.environ.pop('AMENT_PREFIX_PATH', None)
            else:
                os.environ['AMENT_PREFIX_PATH'] = saved
        log_path = tmp_path / f'{package}-{executable}-{len(started)}.log'
        with open(log_path, 'wb') as log:
            proc = LoggedPopen([path, *map(str, args)], env=environ, cwd=cwd or tmp_path,
                               stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                               start_new_session=True)
        proc.log_path = log_path
        if realtime:   # at once, so every thread it makes inherits it
            _favour(proc, realtime=realtime)
        started.append(proc)
        return proc

    yield start

    stop_all(started)   # side by side: the nodes' shutdowns overlap
    failed = any(getattr(getattr(request.node, f'rep_{when}', None), 'failed', False)
                 for when in ('setup', 'call'))
    if failed:
        for proc in started:
            tail = proc.read_log()[-4000:]
            print(f'\n----- {proc.args[0]} (exit {proc.returncode}), {proc.log_path} -----\n{tail}')

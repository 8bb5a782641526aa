"""User effect files that cannot be used (issue 14.4): one clear line, exit 2, nothing written.

The README's extension path is ``--effects my_effects.py:Cls``. A file with a
syntax error, one that raises while importing, one without the class, or a
class that is not a valid effect each gives one line naming the file, the line
and what is wrong; ``sma-identify`` exits 2 with no traceback and writes no
report. The plant node's ``effects`` parameter goes through the same loader
(``sma_core.model.Model`` -> ``sma_core.effects.resolve_effects``).
"""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from sma_core.effects import UnknownEffectError, resolve_effect
from sma_core.identify.synthetic import simulated_record
from sma_core.model import Model
from sma_core.record import write_csv
from sma_core.rig import Rig

SRC = str(Path(__file__).resolve().parents[1])

GOOD_HEAD = """\
from sma_core.effects.base import Effect, Parameter, Signature
"""

#: name -> (file text, class name, line named, words of the message)
BROKEN = {
    "syntax-error": (GOOD_HEAD + "\nclass Spring(Effect)\n    name = 'spring'\n", "Spring", 3,
                     ["syntax error"]),
    "raises-on-import": (GOOD_HEAD + "import math\n\nTABLE = 1 / 0\n", "Spring", 4,
                         ["ZeroDivisionError"]),
    "imports-a-missing-module": (GOOD_HEAD + "import no_such_module_xyz\n", "Spring", 2,
                                 ["ModuleNotFoundError", "no_such_module_xyz"]),
    "exits-on-import": (GOOD_HEAD + "import sys\nsys.exit('not like this')\n", "Spring", 3,
                        ["SystemExit", "not like this"]),
    "no-such-class": (GOOD_HEAD + textwrap.dedent("""
        class Sprung(Effect):
            name = "sprung"
            story = "a spring"
            parameters = (Parameter("k", 0.05, 0.0, 1.0, "N*m/rad", "rate", null=0.0),)
            signature = Signature("mechanics", ("theta",), ("large_angle",), "pulled to 0")

            @staticmethod
            def shaft_torque(tau, theta, omega, p):
                return tau - p[0] * theta
        """), "Spring", None, ["defines no 'Spring'", "Sprung"]),
    "not-an-effect": (GOOD_HEAD + "\n\nclass Spring:\n    pass\n", "Spring", 4,
                      ["not an Effect subclass"]),
    "invalid-effect": (GOOD_HEAD + textwrap.dedent("""

        class Spring(Effect):
            name = "spring"
            parameters = ()
            signature = Signature("mechanics", ("theta",), ("large_angle",), "pulled to 0")
        """), "Spring", 4, ["not a valid effect", "story"]),
}


def _write(tmp_path, kind) -> tuple[str, Path, int | None, list]:
    text, cls, line, words = BROKEN[kind]
    path = tmp_path / "my_effects.py"
    path.write_text(text)
    return f"{path}:{cls}", path, line, words


@pytest.mark.parametrize("kind", sorted(BROKEN))
def test_a_broken_effect_file_is_one_line_naming_file_and_line(tmp_path, kind):
    spec, path, line, words = _write(tmp_path, kind)
    error = TypeError if kind == "invalid-effect" else UnknownEffectError
    with pytest.raises(error) as err:
        resolve_effect(spec)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg, msg
    if line is not None:
        assert f"{path}, line {line}:" in msg, msg
    for w in words:
        assert w in msg, msg
    # the plant node builds its model the same way: the same loader, the same line
    with pytest.raises(error) as err:
        Model(Rig(), [spec])
    assert str(err.value) == msg


@pytest.fixture(scope="module")
def record_csv(tmp_path_factory):
    return write_csv(simulated_record(Model(), duration=4.0, seed=2),
                     tmp_path_factory.mktemp("rec") / "run.csv")


@pytest.mark.parametrize("kind, option", [("syntax-error", "--effects"),
                                          ("raises-on-import", "--candidates"),
                                          ("invalid-effect", "--effects")])
def test_sma_identify_exits_2_with_one_line_and_writes_nothing(tmp_path, record_csv, kind,
                                                               option):
    """As a user runs it: a process, its exit status and its whole stderr."""
    spec, path, line, _ = _write(tmp_path, kind)
    out = tmp_path / "report"
    command = "diagnose" if option == "--candidates" else "fit"
    proc = subprocess.run(
        [sys.executable, "-m", "sma_core.cli.identify", command, str(record_csv), option, spec,
         "--out", str(out), "--quiet", "--workers", "1"],
        capture_output=True, text=True, timeout=300,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(
            [SRC] + os.environ.get("PYTHONPATH", "").split(os.pathsep))})
    assert proc.returncode == 2, proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert err[0].startswith("sma-identify: error: ") and f"{path}, line {line}:" in err[0]
    assert not out.exists()

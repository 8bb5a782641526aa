"""The suite's lint: ruff, pinned in requirements/python.txt, with the tree's configuration
(ruff.toml at the root; the ROS packages' ruff.toml files add ROS 2's quote style).

A lint finding is a test failure like any other: an undefined name (F821) is a crash
waiting for the first user who takes that path."""

from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing_in_the_tree():
    run = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache', '--output-format',
                          'concise', str(ROOT)], capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, run.stdout + run.stderr


def test_every_package_directory_takes_the_root_configuration():
    """A nested ruff.toml replaces the root one unless it extends it: each must."""
    nested = sorted(ROOT.glob('*/ruff.toml')) + sorted(ROOT.glob('src/*/ruff.toml'))
    assert nested, 'the ROS packages carry their quote style in a ruff.toml'
    for path in nested:
        text = path.read_text()
        assert 'extend = ' in text and 'ruff.toml' in text, f'{path} does not extend the root ruff.toml'

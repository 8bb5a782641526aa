"""sma_identification's manifest and Python package are well formed."""

import importlib
import pathlib

from catkin_pkg.package import parse_package

PACKAGE_DIR = pathlib.Path(__file__).resolve().parent.parent


def test_manifest_is_valid_format_3():
    package = parse_package(str(PACKAGE_DIR / 'package.xml'))
    package.validate()
    assert package.name == 'sma_identification'
    assert package.package_format == 3
    assert package.get_build_type() == 'ament_python'
    assert (PACKAGE_DIR / 'resource' / 'sma_identification').is_file()


def test_python_package_imports():
    module = importlib.import_module('sma_identification')
    assert module.__doc__

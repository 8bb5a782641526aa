"""sma_core's manifest is well formed and the library imports from the source tree."""

import importlib
import pathlib

from catkin_pkg.package import parse_package

PACKAGE_DIR = pathlib.Path(__file__).resolve().parent.parent / "sma_core"


def test_manifest_is_valid_format_3():
    package = parse_package(str(PACKAGE_DIR / "package.xml"))
    package.validate()
    assert package.name == "sma_core"
    assert package.package_format == 3
    assert package.get_build_type() == "ament_python"
    assert (PACKAGE_DIR / "resource" / "sma_core").is_file()


def test_imports_from_the_source_tree():
    module = importlib.import_module("sma_core")
    assert pathlib.Path(list(module.__path__)[0]).resolve() == PACKAGE_DIR.resolve()


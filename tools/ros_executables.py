"""Find a ROS package's executable the way `ros2 run` does.

The PyPI wheels of ROS 2 Jazzy bring no `ros2` command line, so `./sma run`
and the test fixtures resolve executables here, with ros2run's rule:
``ament_index_python.get_package_prefix(package)`` gives the prefix, and the
executables are the files under ``<prefix>/lib/<package>/`` that are executable
(folders starting with '.' skipped), matched on their file name.

As a command (what ``./sma run`` calls)::

    python tools/ros_executables.py PACKAGE EXECUTABLE   # prints the path
    python tools/ros_executables.py PACKAGE              # lists the executables

It exits 1 with a message naming the package or executable when there is none.
"""

import os
import sys

from ament_index_python.packages import get_package_prefix
from ament_index_python.packages import get_packages_with_prefixes
from ament_index_python.packages import PackageNotFoundError


class ResolutionError(LookupError):
    """No single executable answers to a package and executable name."""


class PackageNotFound(ResolutionError):
    """The package is not in the ament index (AMENT_PREFIX_PATH)."""

    def __init__(self, package):
        self.package = package
        known = workspace_packages()
        super().__init__(
            f"package '{package}' not found in the ament index "
            f"(AMENT_PREFIX_PATH={os.environ.get('AMENT_PREFIX_PATH', '<unset>')}); "
            f"this workspace's packages: {', '.join(known) or '(none: run ./sma setup)'}")


class ExecutableNotFound(ResolutionError):
    """The package has no executable of that name."""

    def __init__(self, package, executable, base_path, available):
        self.package = package
        self.executable = executable
        self.available = available
        super().__init__(
            f"package '{package}' has no executable '{executable}' "
            f"(looked in {base_path}); its executables: "
            f"{', '.join(available) if available else '(none)'}")


class MultipleExecutables(ResolutionError):
    """More than one file of that name under lib/<package>/."""

    def __init__(self, package, executable, paths):
        self.paths = paths
        super().__init__(
            f"package '{package}' has several executables named '{executable}': "
            + ', '.join(paths))


def package_prefix(package):
    """Install prefix of a package, as ros2pkg finds it."""
    try:
        return get_package_prefix(package)
    except (PackageNotFoundError, ValueError):
        raise PackageNotFound(package) from None


def executable_base_path(package):
    """The folder ros2run looks in: ``<prefix>/lib/<package>``."""
    return os.path.join(package_prefix(package), 'lib', package)


def executable_paths(package):
    """All executable files under ``<prefix>/lib/<package>/``, sorted as ros2pkg does."""
    base_path = executable_base_path(package)
    paths = []
    for dirpath, dirnames, filenames in os.walk(base_path):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith('.'))
        for filename in sorted(filenames):
            path = os.path.join(dirpath, filename)
            if os.access(path, os.X_OK):
                paths.append(path)
    return paths


def executable_names(package):
    """File names of the package's executables."""
    return [os.path.basename(p) for p in executable_paths(package)]


def executable_path(package, executable):
    """Path of one executable of a package, or a ResolutionError saying why not."""
    paths = [p for p in executable_paths(package) if os.path.basename(p) == executable]
    if not paths:
        raise ExecutableNotFound(package, executable, executable_base_path(package),
                                 executable_names(package))
    if len(paths) > 1:
        raise MultipleExecutables(package, executable, paths)
    return paths[0]


def workspace_packages(install_base=None):
    """Names of the packages installed in this workspace's install/ folder."""
    if install_base is None:
        install_base = os.path.join(os.path.dirname(os.path.dirname(
            os.path.abspath(__file__))), 'install')
    install_base = os.path.realpath(install_base)
    try:
        packages = get_packages_with_prefixes()
    except OSError:
        return []
    return sorted(name for name, prefix in packages.items()
                  if os.path.realpath(prefix).startswith(install_base + os.sep))


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) not in (1, 2) or argv[0] in ('-h', '--help'):
        print(__doc__.strip(), file=sys.stderr)
        return 2
    try:
        if len(argv) == 1:
            for name in executable_names(argv[0]):
                print(name)
        else:
            print(executable_path(argv[0], argv[1]))
    except ResolutionError as error:
        print(f'sma run: {error}', file=sys.stderr)
        return 1
    except OSError as error:  # AMENT_PREFIX_PATH unset: not a sourced environment
        print(f'sma run: {error}; use ./sma run, or eval "$(./sma env)" first', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())

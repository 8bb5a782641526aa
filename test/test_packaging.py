"""Packaging for rosdep and pip (issue 12 item 7): every dependency declared, none unused.

For each package the modules its Python files import (an AST walk, the standard library
left out) are mapped to the rosdep key that provides each (rosdistro's rosdep/python.yaml
for Python libraries; a ROS package is its own key), and must equal its package.xml's
exec_depend set exactly: a missing key breaks ``rosdep install``, a stale one installs
what nothing uses. The core's setup.py install_requires must name the same libraries for
pip. The launch file is loaded where ``launch`` is installed, else checked as a program:
it parses, declares the arguments it uses, and those include namespace, use_sim_time,
rig and recorder.
"""

import ast
import importlib.util
import pathlib
import sys

from catkin_pkg.package import parse_package
import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parent.parent

#: Python import -> (rosdep key, pip name). The keys are rosdistro's (rosdep/python.yaml),
#: but for OWN_KEYS; mcap has no key of its own: mcap-ros2-support, which depends on it,
#: installs it.
LIBRARIES = {
    'numpy': ('python3-numpy', 'numpy'), 'scipy': ('python3-scipy', 'scipy'),
    'numba': ('python3-numba', 'numba'), 'yaml': ('python3-yaml', 'pyyaml'),
    'ruamel': ('python3-ruamel.yaml', 'ruamel.yaml'),
    'matplotlib': ('python3-matplotlib', 'matplotlib'), 'tqdm': ('python3-tqdm', 'tqdm'),
    'pymodbus': ('python3-pymodbus', 'pymodbus'), 'serial': ('python3-serial', 'pyserial'),
    'rosbags': ('python3-rosbags-pip', 'rosbags'), 'mcap': ('mcap-ros2-support', 'mcap'),
    'pysindy': ('python3-pysindy-pip', 'pysindy'),
    'distributed': ('python3-distributed-pip', 'distributed'),
}
#: Keys rosdistro does not define (its commit of 2026-08-22): requirements/rosdep.yaml does.
OWN_KEYS = {'python3-pysindy-pip', 'python3-distributed-pip'}
#: Package directory -> the directories of its Python sources.
PACKAGES = {
    'src/sma_core': ['src/sma_core'],
    'src/sma_ros': ['src/sma_ros'],
    'sma_plant': ['sma_plant/sma_plant', 'sma_plant/launch'],
    'sma_control': ['sma_control/sma_control'],
    'sma_identification': ['sma_identification/sma_identification'],
}


def imported(dirs, own):
    """Top-level modules imported by the Python files under ``dirs`` (not the package itself,
    not the standard library, not setup.py)."""
    names = set()
    for d in dirs:
        for path in (ROOT / d).rglob('*.py'):
            if path.name == 'setup.py':
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    names |= {a.name.split('.')[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names.add(node.module.split('.')[0])
    return {n for n in names if n not in sys.stdlib_module_names and n != own}


def _key(module):
    return LIBRARIES[module][0] if module in LIBRARIES else module


@pytest.mark.parametrize('package', sorted(PACKAGES))
def test_package_xml_declares_exactly_what_the_package_imports(package):
    manifest = parse_package(str(ROOT / package / 'package.xml'))
    declared = {d.name for d in manifest.exec_depends}
    needed = {_key(m) for m in imported(PACKAGES[package], manifest.name)}
    assert needed - declared == set(), f'{package}: imported but not declared'
    assert declared - needed == set(), f'{package}: declared but not imported'


def test_the_core_declares_its_libraries_for_pip():
    tree = ast.parse((ROOT / 'src/sma_core/setup.py').read_text())
    requires = next(ast.literal_eval(k.value) for node in ast.walk(tree)
                    if isinstance(node, ast.Call) for k in node.keywords
                    if k.arg == 'install_requires')
    needed = {LIBRARIES[m][1] for m in imported(PACKAGES['src/sma_core'], 'sma_core')}
    assert set(requires) == needed


def test_the_suites_own_rosdep_keys_install_the_pinned_libraries():
    rules = yaml.safe_load((ROOT / 'requirements/rosdep.yaml').read_text())
    assert set(rules) == OWN_KEYS
    pins = {line.split('==')[0].lower() for line in
            (ROOT / 'requirements/python.txt').read_text().splitlines() if '==' in line}
    for module, (key, pip_name) in LIBRARIES.items():
        if key in OWN_KEYS:
            for os_name in ('debian', 'ubuntu'):
                assert rules[key][os_name]['pip']['packages'] == [pip_name], (key, os_name)
            assert pip_name in pins, f'{pip_name} is not pinned in requirements/python.txt'


def test_the_core_imports_no_ros():
    ros = {'rclpy', 'rcl_interfaces', 'sma_msgs', 'std_msgs', 'sensor_msgs', 'launch',
           'launch_ros', 'ament_index_python', 'sma_ros'}
    assert imported(PACKAGES['src/sma_core'], 'sma_core') & ros == set()


LAUNCH = ROOT / 'sma_plant' / 'launch' / 'bench.launch.py'
ARGUMENTS = {'driver', 'namespace', 'use_sim_time', 'rig', 'recorder', 'controller'}


def _declared_and_used(tree):
    """Arguments declared (DeclareLaunchArgument('name', ...)) and read: LaunchConfiguration
    of a literal name, or of each name a loop or comprehension feeds it."""
    declared, used = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.args:
            arg = node.args[0]
            if node.func.id == 'DeclareLaunchArgument' and isinstance(arg, ast.Constant):
                declared.add(arg.value)
            elif node.func.id == 'LaunchConfiguration' and isinstance(arg, ast.Constant):
                used.add(arg.value)
        if isinstance(node, (ast.comprehension, ast.For)) and isinstance(node.iter, ast.Tuple):
            body = node if isinstance(node, ast.For) else None
            target = node.target.id if isinstance(node.target, ast.Name) else None
            reads = any(isinstance(c, ast.Call) and isinstance(c.func, ast.Name)
                        and c.func.id == 'LaunchConfiguration' and c.args
                        and isinstance(c.args[0], ast.Name) and c.args[0].id == target
                        for c in ast.walk(body or tree))
            if reads:
                used |= {e.value for e in node.iter.elts if isinstance(e, ast.Constant)}
    return declared, used


def test_the_launch_file_declares_the_arguments_it_uses():
    tree = ast.parse(LAUNCH.read_text())
    declared, used = _declared_and_used(tree)
    assert ARGUMENTS <= declared, ARGUMENTS - declared
    assert ARGUMENTS <= used, 'every argument is read'
    assert used <= declared, used - declared
    assert 'generate_launch_description' in {f.name for f in tree.body
                                             if isinstance(f, ast.FunctionDef)}
    calls = {n.func.id for n in ast.walk(tree) if isinstance(n, ast.Call)
             and isinstance(n.func, ast.Name)}
    assert {'Node', 'LaunchDescription', 'OpaqueFunction'} <= calls


@pytest.mark.skipif(importlib.util.find_spec('launch') is None,
                    reason='launch is not installed here (no wheel): the AST check stands in')
def test_the_launch_file_loads():
    from launch.launch_description_sources import PythonLaunchDescriptionSource
    description = PythonLaunchDescriptionSource(str(LAUNCH)).get_launch_description(None)
    declared = {a.name for a in description.get_launch_arguments()}
    assert ARGUMENTS <= declared

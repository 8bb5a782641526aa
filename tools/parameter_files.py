"""Write (or, with --check, compare) each node's shipped parameter file from its table.

    ./sma shell python tools/parameter_files.py [--check]

One ``config/<node>.yaml`` per node of sma_plant, sma_control and sma_identification,
installed under ``share/<package>/config/``; test/test_parameter_files_process.py
checks the shipped files equal what this writes.
"""

import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent

#: (package, node, module of its table, table name)
NODES = (('sma_plant', 'plant', 'sma_plant.parameters', 'PLANT'),
         ('sma_plant', 'daq_driver', 'sma_plant.parameters', 'DAQ_DRIVER'),
         ('sma_plant', 'replay', 'sma_plant.parameters', 'REPLAY'),
         ('sma_control', 'controller', 'sma_control.parameters', 'CONTROLLER'),
         ('sma_identification', 'recorder', 'sma_identification.parameters', 'RECORDER'),
         ('sma_identification', 'twin', 'sma_identification.parameters', 'TWIN'))


def expected():
    """{path: text} of every shipped parameter file."""
    import importlib

    from sma_ros.parameters import parameter_file
    out = {}
    for package, node, module, name in NODES:
        table = getattr(importlib.import_module(module), name)
        out[ROOT / package / 'config' / f'{node}.yaml'] = parameter_file(table, node, package)
    return out


def main(argv):
    stale = []
    for path, text in expected().items():
        if '--check' in argv:
            if not path.is_file() or path.read_text() != text:
                stale.append(str(path.relative_to(ROOT)))
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
    if stale:
        print('stale parameter files (run tools/parameter_files.py): ' + ', '.join(stale),
              file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))

"""driver: one executable for every driver, chosen by one argument ``driver:=sim|daq|replay``.

    ./sma run sma_plant driver driver:=daq --ros-args -p channel_map:=bench_serial -p autostart:=true
    ros2 run sma_plant driver driver:=sim --ros-args -p seed:=1

``sim`` runs the simulated plant (``plant``), ``daq`` the DAQ driver
(``daq_driver``), ``replay`` the replay driver (``replay``); everything after
the choice goes to that node unchanged, so switching drivers changes one word.
``--ros-args -p driver:=...`` is understood too. The default is ``sim``.
"""

import sys

DRIVERS = {
    'sim': ('sma_plant.plant_node', 'plant'),
    'daq': ('sma_plant.daq_driver_node', 'daq_driver'),
    'replay': ('sma_plant.replay_node', 'replay'),
}


def choose(argv):
    """(driver, remaining argv) from ``driver:=X`` / ``--driver X`` / ``-p driver:=X``."""
    choice = None
    rest = []
    k = 0
    while k < len(argv):
        a = argv[k]
        if a.startswith('driver:='):
            choice = a.split(':=', 1)[1]
        elif a == '--driver' and k + 1 < len(argv):
            choice = argv[k + 1]
            k += 1
        elif a == '-p' and k + 1 < len(argv) and argv[k + 1].startswith('driver:='):
            choice = argv[k + 1].split(':=', 1)[1]
            k += 1
        else:
            rest.append(a)
        k += 1
    if rest and rest[-1] == '--ros-args':
        rest.pop()
    return choice or 'sim', rest


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    choice, rest = choose(argv)
    if choice not in DRIVERS:
        print(f"driver: error: driver:={choice!r} is not one of {', '.join(DRIVERS)}",
              file=sys.stderr)
        return 2
    module, name = DRIVERS[choice]
    import importlib
    node_main = importlib.import_module(module).main
    sys.argv = [name, *rest]
    return node_main(args=sys.argv)


if __name__ == '__main__':
    sys.exit(main())

"""Control of the SMA actuator (ROS-free): FL and SMC laws for position and torque.

Modules, one idea each:

- :mod:`.output_dynamics`: f, g, h of ``th''' = f' + g' u + h' u^2`` (eqs. 15-19) and
  ``dT_l/dt = f'' + g'' u + h'' u^2`` (eqs. 33-37), from a Model's parameters;
- :mod:`.input_solve`: the quadratic input solve (eqs. 21-25);
- :mod:`.laws`: the virtual input U of FL and SMC, position and torque;
- :mod:`.phase_estimate`: xi_a, xi_b from measured temperatures (branch memory, deadband);
- :mod:`.differentiator`: the low-pass differentiator of theta;
- :mod:`.references`: step, sine, square, chirp references and sampled (topic) ones;
- :mod:`.gains`: gains and settings with defaults, the paper's values and ranges;
- :mod:`.controller`: all of it in one loop, with the safe state.
"""

from .controller import Controller, ControlStep, Measurement
from .gains import GAINS, LAWS, MODES, SETTINGS
from .input_solve import InputSolution, solve_input
from .references import Reference, SampledReference

__all__ = ["ControlStep", "Controller", "GAINS", "InputSolution", "LAWS", "MODES", "Measurement",
           "Reference", "SETTINGS", "SampledReference", "solve_input"]

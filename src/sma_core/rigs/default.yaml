# SMA actuator rig constants (SI units, temperatures in degC)
# The default bench (documented defaults of sma_core.rig); written by sma_core.rig.dump_rig.
r: 0.0045  # m; shaft radius: 9 mm shaft of the paper's bench
beam_length: 0.045  # m; pendulum beam length l: 45 mm, paper
mass: 0.045  # kg; pendulum mass m: about 45 g, paper
g: 9.81  # m/s^2; standard gravity
wire_length: 0.15  # m; wire length l0 = l_max: 150 mm, paper
wire_diameter: 0.0002  # m; Dynalloy Flexinol 0.2 mm (0.008 in) wire
prestrain: 0.02  # -; pre-strain eps0 = 2 %, paper eqs. 2-3
E_a: 75000000000.0  # Pa; austenite modulus, datasheet-level value in the literature
rho: 6450.0  # kg/m^3; NiTi density, Flexinol datasheet
c_p: 837.0  # J/(kg*degC); specific heat, Romano & Tannuri 2009
R: 30.0  # ohm/m; resistance per length, Flexinol 0.2 mm: 29-32 ohm/m
h: 7.0  # W/(m^2*degC); natural convection, fitted by Romano & Tannuri 2009 on this bench's predecessor
T_amb: 24.0  # degC; ambient temperature, Romano & Tannuri 2009
T_tablet: 15.0  # degC; Peltier tablet temperature, Romano & Tannuri 2009
i_bias: 0.4  # A; drive law i = 0.4 +- u/10, paper
i_gain: 0.1  # A; drive law i = 0.4 +- u/10, paper
u_max: 4.0  # -; driver clips u to [-4, 4], paper
k_load: 0.0  # N*m/rad; elastic load stiffness; 0 = pendulum only (the paper's torque tests use 0.02)

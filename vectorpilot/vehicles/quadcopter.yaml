# Plus-configuration quadcopter, Table 1 of Deshpande et al. (DSCC 2020).
# Units are in the field names; vectorpilot/vehicle.py documents every field and its bounds.
kind: quadcopter
timestep_s: 0.01
mass_kg: 1.5
rotor_mass_kg: 0.05
rotor_inertia_kgm2: [2.0e-5, 2.0e-5, 3.0e-5]
core_inertia_kgm2: [0.006, 0.006, 0.010]
arm_length_m: 0.13
thrust_min_n: 0.0
thrust_max_n: 15.0
motor_time_constant_s: 0.05
# k_m/k_f of a 10-inch propeller is about 0.015-0.025 m.
drag_torque_ratio_m: 0.025
# Front and back spin one way, left and right the other: full yaw authority.
# (The paper's printed Eq. 2 and its released code give front and back opposite signs.)
spin_directions: [-1, 1, -1, 1]

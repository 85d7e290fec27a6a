# The same airframe with each rotor on a tilt servo, Table 1 of Deshpande et al. (DSCC 2020).
kind: tiltrotor
timestep_s: 0.01
mass_kg: 1.5
rotor_mass_kg: 0.05
rotor_inertia_kgm2: [2.0e-5, 2.0e-5, 3.0e-5]
core_inertia_kgm2: [0.006, 0.006, 0.010]
arm_length_m: 0.13
thrust_min_n: 0.0
thrust_max_n: 15.0
motor_time_constant_s: 0.05
drag_torque_ratio_m: 0.025
spin_directions: [-1, 1, -1, 1]
# +-pi/3 (Table 1).
tilt_range_rad: 1.0471975511965976
# The paper gives no rate; 2 pi rad/s (60 deg in 0.17 s) is an ordinary digital servo.
tilt_rate_max_rads: 6.283185307179586
servo_kv_nms: 0.2
servo_armature_kgm2: 0.001

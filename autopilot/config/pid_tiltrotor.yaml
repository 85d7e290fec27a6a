# Cascaded PID gains for the tiltrotor; autopilot/control/pid.py documents each field.
position_p: [1.8, 1.8, 2.0]
max_speed_xy_mps: 3.0
max_speed_z_mps: 2.5
velocity_p: [4.0, 4.0, 6.0]
velocity_i: [1.0, 1.0, 2.0]
velocity_integral_limit_mps2: 3.0
max_accel_xy_mps2: 10.0
max_accel_up_mps2: 25.0
max_accel_down_mps2: 8.0
max_tilt_rad: 0.9
attitude_p: [7.0, 7.0, 3.0]
yaw_weight: 0.4
max_rate_rads: [12.0, 12.0, 4.0]
rate_p: [14.0, 14.0, 8.0]
rate_i: [5.0, 5.0, 3.0]
rate_d: [0.0, 0.0, 0.0]
rate_integral_limit_rads2: 20.0
tilt_p: 12.0
# 0.1, not 0.3: at 0.3 the tilts' lateral force coupled with 3 periods of delay (a 30 ms link)
# into yaw; the PID spun through commanded headings (38 deg median error) and lost 22 of 200
# hover starts through 30 ms, against 0 at 0.1 (results/flight_task.md, the PID's lateral share).
lateral_share: 0.1
yaw_tilt_share: 0.5

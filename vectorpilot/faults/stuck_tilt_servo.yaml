# The paper's tilt servo fault (Sec. 5.2): the front servo takes a new rate command with
# probability 0.4 at each step and otherwise keeps executing the last one it took; from 3 s of
# simulated time, in flight. The tilt-rotor's fault: the quadcopter has no tilt servos.
vehicle:
  faulty_servos: [front]
  servo_accept_probability: 0.4
  faults_from_s: 3.0

# A weak motor: the front rotor gives 70% of the thrust it is asked for from 5 s of simulated
# time, in flight (a worn motor or a damaged propeller).
vehicle:
  motor_thrust_scale: [0.7, 1.0, 1.0, 1.0]
  faults_from_s: 5.0

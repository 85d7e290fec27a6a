# Gusty air: a random gust force on the core (2 N standard deviation per axis, 1 s correlation
# time) and a scripted push of 8 N east for 0.5 s at 6 s (2.5 m/s on the 1.6 kg vehicles).
vehicle:
  gust_std_n: 2.0
  gust_time_constant_s: 1.0
gust:
  start_s: 6.0
  duration_s: 0.5
  force_n: [8.0, 0.0, 0.0]

# A lossy, late sim link: 5% of the datagrams lost each way, every one 10 ms late with 2 ms of
# jitter (which reorders them). In lockstep a lost frame is resent after 50 ms, so the flight
# is the same and only slower; in real time the autopilot flies on late and missing frames.
link:
  loss_probability: 0.05
  delay_ms: 10.0
  jitter_ms: 2.0

# A slow, compliant taker: a 0.8 s reach, a 0.6 s grip rise and a relaxed arm (250 N/m, 30 N s/m).
taker:
  human:
    reach_duration: 0.8
    rise_time: 0.6
    stiffness: 250.0
    damping: 30.0
simulation_duration: 3.5

# The study's heavy setting: a 1.8 kg baton. The human taker grips harder because it feels more load, and the
# transfer takes longer (heavier objects lengthen the transfer), so the run lasts 3.5 s.
baton:
  mass: 1.8
simulation_duration: 3.5

# The nominal handover: the study's 0.8 kg baton, mu = 0.5, a human taker of the default style reaches in,
# grips, takes the load it feels and withdraws with the baton. The giver releases with the learned forecast,
# tracked by the grip MPC. Every field not given here keeps its default (gripmpc.sim.scenario).
simulation_duration: 3.0
baton:
  mass: 0.8
  mu: 0.5
taker:
  model: human
  abort_time: null
controller:
  release_policy: lstm
  grip_controller: mpc
sensor:
  noise_std: 0.05
  bias: 0.0
random_seed: 0

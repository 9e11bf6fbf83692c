# The nominal handover: the study's 0.8 kg baton, mu = 0.5, a human taker of the default style reaches in,
# grips, takes the load it feels and withdraws with the baton. The giver releases with the learned forecast,
# tracked by the grip MPC. Every field not given here keeps its default (gripmpc.sim.scenario).
duration: 3.0
baton_mass: 0.8
mu: 0.5
taker_model: human
release_policy: lstm
controller: mpc
taker_abort_time: null
sensor_noise_std: 0.05
sensor_bias: 0.0
seed: 0

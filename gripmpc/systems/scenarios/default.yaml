# The nominal handover: the study's 0.8 kg baton, mu = 0.5, the taker takes it and pulls away (3 s).
# Every field not given here keeps its default (gripmpc.systems.scenario.HandoverScenario).
duration: 3.0
baton_mass: 0.8
mu: 0.5
taker_abort_time: null
sensor_noise_std: 0.05
sensor_bias: 0.0
seed: 0

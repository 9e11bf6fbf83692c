# A population of human takers for the release-policy benchmark: the study's 0.8 kg baton, mu = 0.5, the
# nominal wrist sensor, and takers whose timing, arm impedance, grip and pull/lift style vary within the ranges
# of people (see HumanTakerConfig). No aborts: every run should end transferred.
#   gripmpc benchmark population --runs 200 --out out/benchmark
base: default
seed: 0
sample:
  taker.human:
    reach_duration: {uniform: [0.3, 0.8]}           # [s]
    rise_time: {uniform: [0.3, 0.6]}                # [s]
    stiffness: {loguniform: [200.0, 2000.0]}        # [N/m]
    damping: {uniform: [20.0, 80.0]}                # [N s/m]
    grip_base: {uniform: [10.0, 25.0]}              # [N]
    grip_gain: {uniform: [1.0, 3.0]}                # [N/N]
    grip_strength: {uniform: [30.0, 100.0]}         # [N]
    lift_height: {uniform: [0.0, 0.05]}             # [m]
    dwell: {uniform: [0.1, 0.4]}                    # [s]
    pull_start: {uniform: [1.0, 5.0]}               # [N]
    tug_rate: {uniform: [5.0, 30.0]}                # [N/s]
    pull_max: {uniform: [5.0, 30.0]}                # [N]

# Robustness campaign: the default giver (the learned release forecast tracked by the grip MPC) against
# randomized batons, friction, wrist-sensor faults and human-taker styles, including takers that abort (with
# and without coming back), pull and lift. Every run lasts 5 s so a slow taker that aborts late and comes
# back has taken the baton by the end (at 4 s some were still taking it).
#   gripmpc campaign robustness --runs 1000 --out out/robustness
# Runs in which a hand cannot hold the baton alone by friction (a weak taker with a heavy, slippery baton), or
# the taker's hand alone cannot carry it through its withdrawal (a weak pinch below a heavy baton's centre)
# are physically infeasible: they are reported apart (feasibility.json, report.html), never dropped.
base: default
scenario:
  duration: 5.0
seed: 0
sample:
  baton_mass: {uniform: [0.3, 2.0]}                  # [kg]
  mu: {uniform: [0.35, 0.9]}
  sensor_noise_std: {uniform: [0.0, 0.3]}            # wrist F/T white noise [N]
  sensor_bias: {uniform: [-1.0, 1.0]}                # [N]
  sensor_drift_rate: {uniform: [-0.2, 0.2], probability: 0.3}   # [N/s]
  sensor_dropout_probability: {uniform: [0.0, 0.15]}
  sensor_quantization: {choice: [0.0, 0.01, 0.05, 0.1]}          # [N]
  taker_abort_time: {uniform: [0.1, 0.5], probability: 0.2}      # [s] after first contact
  human_taker:
    return_after: {uniform: [0.3, 0.8], probability: 0.5}        # [s]; only matters when it aborts
    reach_duration: {uniform: [0.3, 0.8]}           # [s]
    rise_time: {uniform: [0.3, 0.6]}                # [s]
    stiffness: {loguniform: [200.0, 2000.0]}        # [N/m]
    damping: {uniform: [20.0, 80.0]}                # [N s/m]
    grip_base: {uniform: [10.0, 25.0]}              # [N]
    grip_gain: {uniform: [1.0, 3.0]}                # [N/N]
    grip_strength: {uniform: [8.0, 100.0]}          # [N]; weak takers ~8
    lift_height: {uniform: [0.0, 0.05]}             # [m]; lift-first takers 0.03-0.05
    dwell: {uniform: [0.1, 0.4]}                    # [s]
    pull_start: {uniform: [1.0, 5.0]}               # [N]
    tug_rate: {uniform: [5.0, 30.0]}                # [N/s]
    pull_max: {uniform: [5.0, 30.0]}                # [N]

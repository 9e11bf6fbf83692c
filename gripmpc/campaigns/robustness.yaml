# Robustness campaign: the default giver (the learned release forecast tracked by the grip MPC) against
# randomized batons, friction, wrist-sensor faults, the giver's grasp on the baton and human-taker styles,
# including takers that abort (with and without coming back), pull and lift. Every style field is drawn over
# the whole range its HumanTakerConfig comment documents (gripmpc.sim.human_taker.STYLE_RANGES; a test
# checks this file against them). Every run lasts 5 s so a slow taker that aborts late and comes back has
# taken the baton by the end (at 4 s some were still taking it).
#   gripmpc campaign robustness --runs 1000 --out out/robustness
# Runs in which a hand cannot hold the baton alone by friction (taker_grip, giver_grip: a weak taker with a
# heavy, slippery baton), or the taker, handed the baton gently, cannot carry it away (taker_carry: a weak
# pinch off the baton's axis or far below a heavy baton's centre) are physically infeasible: they are
# reported apart with their rule and reason (feasibility.json, report.html), never dropped. A taker who
# aborts for good need carry nothing (the giver keeps the baton).
base: default
scenario:
  simulation_duration: 5.0
seed: 0
sample:
  baton.mass: {uniform: [0.3, 2.0]}                  # [kg]
  baton.mu: {uniform: [0.35, 0.9]}                         # [1] Coulomb friction, every contact
  sensor.noise_std: {uniform: [0.0, 0.3]}            # wrist F/T white noise [N]
  sensor.bias: {uniform: [-1.0, 1.0]}                # [N]
  sensor.drift_rate: {uniform: [-0.2, 0.2], probability: 0.3}   # [N/s]
  sensor.dropout_probability: {uniform: [0.0, 0.15]}  # [1] chance a wrist sample is lost
  sensor.quantization: {choice: [0.0, 0.01, 0.05, 0.1]}          # [N]
  taker.abort_time: {uniform: [0.1, 0.5], probability: 0.2}      # [s] after first contact
  taker.human:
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
    # The rest of the style, each over the range its HumanTakerConfig comment documents.
    close_force: {uniform: [0.3, 2.0]}              # [N] per finger, closing before touch
    contact_push: {uniform: [0.5, 2.5]}             # [N] the reach's bump towards the giver
    firm_fraction: {uniform: [0.7, 0.95]}           # [1] of the grip's target at which it lifts
    felt_time_constant: {uniform: [0.02, 0.1]}      # [s] felt-load filter
    load_time_constant: {uniform: [0.1, 0.2]}       # [s] load feed-forward lag
    carry_max: {uniform: [20.0, 40.0]}              # [N] most vertical load its feed-forward takes
    load_rate: {uniform: [8.0, 40.0]}               # [N/s] active load take-up
    came_rise: {uniform: [0.0005, 0.003]}           # [m] above plan: the baton came up with the hand
    lift_duration: {uniform: [0.2, 0.5]}            # [s]
    carry_min: {uniform: [1.0, 4.0]}                # [N] felt load at which it may carry
    steady_rate: {uniform: [1.0, 10.0]}             # [N/s] felt load "steady" below this rate
    withdraw_distance: {uniform: [0.1, 0.3]}        # [m]
    stall_speed: {uniform: [0.01, 0.05]}            # [m/s]
    abort_release: {uniform: [0.05, 0.3]}           # [s]
  baton.grip_offset: {uniform: [0.04, 0.10]}        # [m] giver's grasp centre above the baton's centre

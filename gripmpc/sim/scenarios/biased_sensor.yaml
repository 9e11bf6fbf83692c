# A biased, noisy, drifting wrist sensor: +0.8 N on every force axis drifting by -0.3 N/s, 0.3 N noise. The
# offset reads as load the giver still carries; it must not keep the fingers on the baton after the transfer.
sensor:
  noise_std: 0.3
  bias: 0.8
  drift_rate: -0.3
random_seed: 3

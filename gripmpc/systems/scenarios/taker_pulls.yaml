# An impatient taker: no lift, and it starts to withdraw 0.05 s after its grip is firm and the load it feels
# has passed 1 N, while the giver still holds most of the baton; it pulls with 4 N at once, 20 N/s harder the
# longer it is held. The giver must hand the baton over without a tug of war and without it being dragged.
human_taker:
  lift_height: 0.0
  lift_duration: 0.05
  dwell: 0.05
  carry_min: 1.0
  pull_start: 4.0
  tug_rate: 20.0

# An impatient, strong taker: it withdraws 0.1 s after the load it feels stops rising (default 0.2 s) and
# pulls hard if the baton does not come: 4 N at once, 20 N/s harder the longer it is held, up to 25 N.
taker:
  human:
    dwell: 0.1
    pull_start: 4.0
    tug_rate: 20.0
    pull_max: 25.0

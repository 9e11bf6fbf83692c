# A lift-first taker: once its grip is firm it lifts the baton by 3 cm over 0.4 s before it withdraws, while
# the giver may still hold part of the weight. The giver must not hold the baton down.
taker:
  human:
    lift_height: 0.03
    lift_duration: 0.4

# A taker too weak to hold the baton: its grip saturates at 5 N per finger, so its fingers carry at most about
# 2 mu 5 N = 5 N of the 7.85 N weight. The giver must not let go (nor let it be dragged out of its fingers):
# the taker, whose lift is blocked, withdraws and tugs, its fingers slide off the baton, and the giver keeps it.
# Its fingertips leave the baton only near 3 s, touching it on and off until then: a 4 s run ends with the giver
# alone holding it, at the 1 ms plant step as at the 0.5 ms reference (a 3 s run ended on the last touches).
simulation_duration: 4.0
taker:
  human:
    grip_strength: 5.0
expected_outcome: kept

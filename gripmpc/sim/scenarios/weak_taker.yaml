# A taker too weak to hold the baton: its grip saturates at 5 N per finger, so its fingers carry at most about
# 2 mu 5 N = 5 N of the 7.85 N weight. The giver must not let go (nor let it be dragged out of its fingers):
# the taker, whose lift is blocked, withdraws and tugs, its fingers slide off the baton, and the giver keeps it.
taker:
  human:
    grip_strength: 5.0
expected_outcome: kept

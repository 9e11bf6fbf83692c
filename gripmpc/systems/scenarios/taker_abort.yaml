# The taker touches and starts to take the load, then lets go 0.3 s after its first contact and withdraws for
# good. The giver must re-grip (its MPC keeps the no-slip floor of the load it feels again) and keep the baton.
taker_abort_time: 0.3

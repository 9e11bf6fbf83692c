# The taker touches and starts to take the load (the giver's release starts 0.39 s after its first contact),
# then lets go 0.45 s after its first contact and withdraws for good. The giver must re-grip (its MPC keeps the
# no-slip floor of the load it feels again) and keep the baton.
taker:
  abort_time: 0.45

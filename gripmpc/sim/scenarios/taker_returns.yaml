# The taker aborts 0.45 s after its first contact (mid-transfer: the giver's release has started), comes back
# 0.6 s later and takes the baton: the giver keeps it meanwhile and hands it over on the second attempt (4 s).
taker:
  abort_time: 0.45
  human:
    return_after: 0.6
simulation_duration: 4.0

# The taker pulls the baton towards itself with 4 N while it takes the load (a common cue to let go). Once its
# release has started the giver's controller yields to the pull instead of gripping against it.
taker:
  pull: 4.0

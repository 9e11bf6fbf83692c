# A very slippery baton: mu = 0.2. Both hands can still hold the 0.8 kg baton: the giver needs
# m g / (2 mu) = 19.6 N (25.5 N with its 1.3 safety factor, below grip_max 40 N); the human taker grips
# about 34 N.
baton:
  mu: 0.2

# A slippery baton: mu = 0.35 on every contact (the controller is told the true mu).
baton:
  mu: 0.35

# The study's heavy setting: a 1.8 kg baton. The taker grips harder (a person does: ~14 N per extra kg).
baton_mass: 1.8
taker:
  grip: 45.0

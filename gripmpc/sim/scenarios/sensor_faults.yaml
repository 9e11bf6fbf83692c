# A poor wrist sensor: noise, bias, 0.05 N quantisation and 10 % dropped (NaN) samples.
sensor:
  noise_std: 0.1
  bias: 0.2
  quantization: 0.05
  dropout_probability: 0.1
random_seed: 7

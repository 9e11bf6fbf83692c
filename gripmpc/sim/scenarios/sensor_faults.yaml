# A poor wrist sensor: noise, bias, 0.05 N quantisation and 10 % dropped (NaN) samples.
sensor_noise_std: 0.1
sensor_bias: 0.2
sensor_quantization: 0.05
sensor_dropout_probability: 0.1
seed: 7

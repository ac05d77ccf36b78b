# b1 = a0 with a 1e5 budget (25k gradient steps at train_freq 4 = the zoo DQN's 25k at 5e4) and a buffer holding
# the whole run (as the zoo DQN's 1e5 buffer)
CartPole-v1:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[256, 256], optimizer_class=th.optim.Adam)"
  learning_rate: !!float 1e-3
  batch_size: 64
  buffer_size: 100000
  learning_starts: 1000
  gamma: 0.99
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 500
  sample_interval: 50
  posterior_update_interval: 5000
  posterior_batch_size: 5000
  prior_variance: 0.001
  noise_variance: 1.0
  loss: huber
  # The code's choice: the paper's "sample" made the posterior-mean evaluation unstable on Acrobot and collapsed
  # the features on DeepSea (docs/presets.md, docs/results.md)
  loss_weights: mean


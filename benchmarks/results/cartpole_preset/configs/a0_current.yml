# a0: the CartPole-v1 preset of hyperparams/bdqn.yml before issue 9 (5e4 steps)
CartPole-v1:
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[256, 256], optimizer_class=th.optim.Adam)"
  learning_rate: !!float 1e-3
  batch_size: 64
  buffer_size: 50000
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


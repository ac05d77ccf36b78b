# d1 = b1 (constant lr) with B = 1e5 = the whole replay at every refresh (T_bayes stays 5000), see d2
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
  posterior_batch_size: 100000
  prior_variance: 0.001
  noise_variance: 1.0
  loss: huber
  # The code's choice: the paper's "sample" made the posterior-mean evaluation unstable on Acrobot and collapsed
  # the features on DeepSea (docs/presets.md, docs/results.md)
  loss_weights: mean


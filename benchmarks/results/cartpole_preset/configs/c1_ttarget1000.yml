# c1 = b2 with T_target 1000 and the paper's ratios T_sample = T_target/10 = 100, T_bayes = B = 10 T_target = 10000:
# the final refresh of b2 seed 103 changed its greedy return 424 -> 151 with the torso frozen (lr 0), so a refresh
# from 5000 transitions is noisy next to the action gaps (median Q-gap 0.10, predictive std 0.04); twice B halves that
CartPole-v1:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[256, 256], optimizer_class=th.optim.Adam)"
  learning_rate: lin_1e-3
  batch_size: 64
  buffer_size: 100000
  learning_starts: 1000
  gamma: 0.99
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 1000
  sample_interval: 100
  posterior_update_interval: 10000
  posterior_batch_size: 10000
  prior_variance: 0.001
  noise_variance: 1.0
  loss: huber
  # The code's choice: the paper's "sample" made the posterior-mean evaluation unstable on Acrobot and collapsed
  # the features on DeepSea (docs/presets.md, docs/results.md)
  loss_weights: mean


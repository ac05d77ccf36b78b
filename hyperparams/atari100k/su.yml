# Atari 100k (Kaiser et al. 2019, "Model-Based Reinforcement Learning for Atari"): 100k agent steps = 400k frames
# per run, with Dopamine's labs/atari_100k protocol as far as SB3's Atari wrappers give it (docs/results/atari100k.md).
#   sb3-bdqn-train --algo su --env AlienNoFrameskip-v4 -conf hyperparams/atari100k/su.yml --seed 0
# dqn.yml, bdqn.yml and su.yml share one data-efficient schedule (the keys under "shared schedule", the same values
# in the three files, the optimizer included: tests/test_atari100k.py), so that only the exploration and the head
# differ. Chosen on the tuning games RoadRunner and Assault, outside the benchmark's eight games.
atari:
  # --- shared schedule ---
  # SB3's AtariWrapper: up to 30 no-op starts, frame skip 4 with a max-pool of the last two frames, 84x84 grey, a lost
  # life ends the training episode, rewards clipped to their sign; *NoFrameskip-v4 ids: no sticky actions, the
  # minimal action set and ALE's 108k-frame (27,000-step) episode limit. 4 stacked frames.
  env_wrapper:
    - stable_baselines3.common.atari_wrappers.AtariWrapper
  frame_stack: 4
  policy: 'CnnPolicy'
  n_timesteps: !!float 1e5
  # The whole run fits in the replay; memory-optimised storage (each frame stack once) with ALE's time limit handled
  # as a truncation (sb3_bdqn.common.buffers).
  buffer_size: 100000
  optimize_memory_usage: True
  replay_buffer_class: sb3_bdqn.common.buffers.TruncationAwareReplayBuffer
  # DrQ(eps) and DER (Dopamine): 1,600 transitions before the first update.
  learning_starts: 1600
  # DER (Dopamine): target network every 2,000 steps.
  target_update_interval: 2000
  # One gradient step of batch 32 every 4 environment steps (Nature DQN's ratio; DER and DrQ(eps) take one per step,
  # which costs ~3.5x the wall-clock here).
  train_freq: 4
  gradient_steps: 1
  batch_size: 32
  gamma: 0.99
  # DER and DrQ(eps): Adam, learning rate 1e-4, eps 1.5e-4; gradient norm clipped at 10 (SB3's DQN).
  learning_rate: !!float 1e-4
  max_grad_norm: 10
  # --- SU: Thompson sampling of psi^T w over the Nature CNN ---
  # The SU MinAtar presets' heads (the authors' Atari head sizes: phi = ReLU(Linear(512, 64 |A|)), d = 64, each
  # phi(s, a) unit-norm; psi with torch's init) with the shared optimizer.
  policy_kwargs: "dict(net_arch=[], phi_net_arch=[], reward_features_dim=64, psi_init=None, normalize_reward_features=True,
    optimizer_class=th.optim.Adam, optimizer_kwargs=dict(eps=1.5e-4))"
  # The SU MinAtar presets' posterior: a redraw every 250 steps (the authors' Atari code), not at episode ends; unit
  # prior and noise variances; 100 draws for pi_hat with beta = 0.01.
  sample_interval: 250
  resample_on_episode_end: False
  prior_variance: 1.0
  noise_variance: 1.0
  n_policy_samples: 100
  policy_noise_scale: 0.01

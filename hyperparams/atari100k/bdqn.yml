# Atari 100k (Kaiser et al. 2019, "Model-Based Reinforcement Learning for Atari"): 100k agent steps = 400k frames
# per run, with Dopamine's labs/atari_100k protocol as far as SB3's Atari wrappers give it (docs/results/atari100k.md).
#   sb3-bdqn-train --algo bdqn --env AlienNoFrameskip-v4 -conf hyperparams/atari100k/bdqn.yml --seed 0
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
  # --- BDQN: Thompson sampling from the BLR head over the Nature CNN's 512 features ---
  policy_kwargs: "dict(optimizer_class=th.optim.Adam, optimizer_kwargs=dict(eps=1.5e-4))"
  # The MinAtar presets' BLR settings (tuned on MinAtar, docs/guide/tuning.md): a draw every 100 steps, a posterior
  # refresh every 10,000 steps from 10,000 transitions (plus the warm-up refreshes at 1,600, 3,200 and 6,400),
  # prior variance 1, the noise variance estimated at each refresh, the torso trained on the posterior mean's
  # prediction with the Huber loss of SB3's DQN.
  sample_interval: 100
  posterior_update_interval: 10000
  posterior_batch_size: 10000
  prior_variance: 1.0
  noise_variance: 'auto'
  loss: huber
  loss_weights: mean
  # The authors' code: draws from 0.001 Cov. With 18 actions of nearly equal value (action gaps ~0.02 against a
  # Thompson spread as large), draws from Cov itself act almost uniformly at random through the 100k steps. RoadRunner
  # (tuning seed 100, 100 greedy games of the final model): 217 (12 games in the evaluation's step budget) with
  # Cov, 1,970 with 0.01 Cov, 2,624 with 0.001 Cov; DQN 0 (docs/results/atari100k.md).
  covariance_scale: 0.001

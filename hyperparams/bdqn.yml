# BDQN presets for rl-zoo3 (`python train.py --algo bdqn --env <id>`; train.py passes this file as --conf-file).
# Section lookup is the zoo's: the env id, else `atari` for ALE envs, else `default`.
# Paper = Azizzadenesheli, Brunskill & Anandkumar, "Efficient Exploration through Bayesian Deep Q-Networks".
# Code  = the authors' MXNet notebook (kazizzad/BDQN-MxNet-Gluon, BDQN.ipynb).
# BDQN names: target_update_interval = T_target, sample_interval = T_sample,
#             posterior_update_interval = T_bayes ("T^{Bayes target}"), posterior_batch_size = B.
# There are no exploration_* parameters: Thompson sampling replaces epsilon-greedy.
# Evaluation in the zoo (EvalCallback) is deterministic = greedy on the posterior mean, except on Atari/MiniGrid
# where the zoo evaluates stochastically = greedy on the current Thompson sample.

default:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'

atari:
  # Paper Sec. VI-a (network): input 4x84x84 "rescaled and averaged over channels of the last four observations",
  # footnote 2 "each input frame is a pixel-max of the two consecutive frames" -> SB3 AtariWrapper
  # (noop reset, frame skip 4 with max-pool of the last 2 frames, 84x84 grey, episodic life, fire reset,
  # reward clipping: the DQN/Nature settings the paper defers to, "further hyper-parameters are equivalent to
  # ones in DQN setting", Sec. VI-b) + frame_stack 4. The authors' code differs (13 emulator frames per action,
  # no episodic life / no-op starts); we keep SB3's standard Atari protocol. Use *NoFrameskip-v4 ids.
  env_wrapper:
    - stable_baselines3.common.atari_wrappers.AtariWrapper
  frame_stack: 4
  # Paper Sec. VI-a: Nature CNN (32x8x8/4, 64x4x4/2, 64x3x3/1) + FC 512, BLR on top -> CnnPolicy (NatureCNN, d=512).
  # (The authors' code adds BatchNorm after each conv; not used here.)
  policy: 'CnnPolicy'
  # Budget: the paper runs 5M-100M steps depending on the game (Table II); the zoo's Atari DQN uses 1e7.
  n_timesteps: !!float 1e7
  # Paper Sec. VI-b: "The experience replay contains the 1M most recent transitions".
  buffer_size: 1000000
  # SB3: 1M Atari frames only fit with memory-optimised storage (each observation stored once). SB3's own buffer
  # then needs handle_timeout_termination=False, which makes ALE's 108k-frame time limit (a truncation) a false
  # terminal state; this buffer instead never samples the truncated transitions (their stored next observation is
  # the next episode's reset observation), see sb3_bdqn/buffers.py.
  optimize_memory_usage: True
  replay_buffer_class: sb3_bdqn.common.buffers.TruncationAwareReplayBuffer
  # Paper Sec. VI-b: "RMSProp, with learning rate of 0.0025, and a momentum of 0.95, inspired by [8]".
  # SB3 equivalent: BDQN's default optimiser (no optimizer_class in policy_kwargs) = th.optim.RMSprop(alpha=0.95,
  # momentum=0.95, eps=0.01, centered=True), the DQN-Nature/MXNet centered RMSProp of the code (gamma1=gamma2=0.95,
  # eps 0.01); torch adds eps outside the square root where MXNet adds it inside (a documented difference).
  learning_rate: !!float 0.0025
  # Paper Sec. VI-b: "discount factor is gamma = 0.99".
  gamma: 0.99
  # Paper Sec. VI-b: "mini-batch of size 32 samples", "update the network part of BDQN every 4 steps".
  batch_size: 32
  train_freq: 4
  gradient_steps: 1
  # Paper Sec. VI-b defers to the DQN setting (Nature DQN replay start 50k); code: learning starts at 50k.
  learning_starts: 50000
  # Paper Sec. VI-b: "the number of steps between target updates T^target = 10k steps"; tau 1 = hard copy.
  target_update_interval: 10000
  tau: 1.0
  # Paper Sec. VI-c: T_sample in {T_target/10, T_target/100} "performed almost equal"; code: 1000 = T_target/10.
  sample_interval: 1000
  # Paper Sec. VI-c: T_bayes = 10 * T_target = 100k and B = 10 * T_target = 100k (best of the small search;
  # Appendix VIII-b "10 * T^{Bayes target} = 100k"... B = 100k).
  posterior_update_interval: 100000
  posterior_batch_size: 100000
  # Paper Sec. VI-c: prior variance sigma = 0.001, noise variance sigma_eps = 1 (used as variances in the code).
  prior_variance: 0.001
  noise_variance: 1.0
  # Paper Eq. 5 samples with Cov itself (scale 1); the authors' code scales Cov by 0.001 (covariance_scale: 0.001).
  covariance_scale: 1.0
  # Paper Alg. 1 line 14: the network is trained against [W^T phi(x)]_a with the sampled W ("sample");
  # the code uses the posterior mean ("mean").
  loss_weights: sample
  # Paper: squared loss (code: 0.5 err^2, no Huber) -> "mse".
  loss: mse
  # Not in the paper (code: no clipping); SB3 DQN's default clip of the gradient norm, kept for stability.
  max_grad_norm: 10

# Small control tasks: the zoo's DQN preset budget, periods scaled to the task with the paper's ratios
# T_sample = T_target / 10, T_bayes = B = 10 * T_target; Adam as in the zoo's DQN presets.
CartPole-v1:
  # Tuned on seeds 100-104, measured on seeds 0-4: docs/results/minatar_control.md (CartPole-v1 preset), benchmarks/results/cartpole_preset.
  # Budget: twice the zoo DQN's 5e4: at train_freq 4 / 1 gradient step this is 25k gradient steps, the zoo DQN's
  # number at 5e4 (train_freq 256, gradient_steps 128); at 5e4 BDQN first reached 500 at 70-100% of the run.
  n_timesteps: !!float 1e5
  # The zoo DQN preset's policy and network (256-256 MLP, so d = 256 BLR features); Adam, SB3 DQN's optimiser.
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[256, 256], optimizer_class=th.optim.Adam)"
  # Adam's default step size, kept constant: a linear decay to 0 (lin_1e-3) was tried and did worse (4/5 vs 5/5,
  # with either B): every posterior refresh replaces W and the torso needs a non-zero step size to re-fit to it.
  learning_rate: !!float 1e-3
  # The zoo DQN preset's batch size.
  batch_size: 64
  # The zoo DQN preset's 1e5: the replay holds the whole run.
  buffer_size: 100000
  # The zoo DQN preset's warm-up (uniformly random actions); posterior_warmup then refreshes at 1000, 2000, 4000.
  learning_starts: 1000
  # Paper Sec. VI-b and the zoo DQN preset.
  gamma: 0.99
  # Paper Sec. VI-b: "update the network part of BDQN every 4 steps", one mini-batch.
  train_freq: 4
  gradient_steps: 1
  # T_target: 500 env steps = 125 gradient steps, the zoo DQN's 128 gradient steps between target copies (it copies
  # after each 256-step rollout). Tried (with B = 10 T_target): 1000 (4/5) and 2000 (1/3 seeds), both worse.
  target_update_interval: 500
  # Paper Sec. VI-c: T_sample = T_target / 10.
  sample_interval: 50
  # Paper Sec. VI-c: T_bayes = 10 * T_target.
  posterior_update_interval: 5000
  # B: the whole replay (up to 1e5), not the paper's 10 * T_target = 5000. With B = 5000 the preset solved 5/5 tuning
  # seeds but 3/5 held-out ones, its late evaluations alternating 500 and ~300 (cart drift); refitting a solved
  # model's posterior (torso frozen) from 5000 transitions dropped its greedy return 500 -> 33-146 in 4 of 4 refits,
  # from 60000 in none. B = 1e5: 5/5 tuning seeds (docs/misc/experiments.md); each refresh costs ~1-3 s at the end.
  posterior_batch_size: 100000
  # Paper Sec. VI-c; posterior/prior_share stays under 0.002 here (docs/guide/tuning.md: well under 0.1).
  prior_variance: 0.001
  # Paper Sec. VI-c.
  noise_variance: 1.0
  # SB3 DQN's smooth L1 loss, as the zoo DQN it is compared with (paper: squared error).
  loss: huber
  # The code's choice: the paper's "sample" made the posterior-mean evaluation unstable on Acrobot and collapsed
  # the features on DeepSea (docs/misc/experiments.md)
  loss_weights: mean

Acrobot-v1:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[256, 256], optimizer_class=th.optim.Adam)"
  learning_rate: !!float 6.3e-4
  batch_size: 128
  buffer_size: 50000
  learning_starts: 1000
  gamma: 0.99
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 250
  sample_interval: 25
  posterior_update_interval: 2500
  posterior_batch_size: 2500
  prior_variance: 0.001
  noise_variance: 1.0
  loss: huber
  # Measured (docs/misc/experiments.md): "sample" (paper) made the posterior-mean evaluation unstable; "mean" (code) fixed it
  loss_weights: mean

# MinAtar (Young & Tian 2019): the MinAtar DQN network and replay settings of hyperparams/dqn.yml
# (16-filter 3x3 conv + FC 128 = phi, d = 128), BDQN periods with the paper's ratios on T_target = 1000.
MinAtar/Breakout-v1: &minatar-bdqn
  env_wrapper: sb3_bdqn.common.wrappers.MinAtarWrapper
  # MinAtar has no time limit, and a greedy policy can survive without scoring (an evaluation episode ran
  # 24,000 +/- 17,000 steps). A truncation at 27,000 steps = ALE's 108k-frame limit (30 min of play) at frame
  # skip 4, i.e. as many decisions per episode as the Atari protocol. gym.make applies it (TimeLimit inside the
  # zoo's Monitor, so truncated episodes are logged and evaluated); a command-line --env-kwargs replaces it.
  env_kwargs:
    max_episode_steps: 27000
  n_timesteps: !!float 1e5
  policy: 'CnnPolicy'
  policy_kwargs: "dict(features_extractor_class=sb3_bdqn.common.torch_layers.MinAtarCNN, net_arch=[],
    optimizer_class=th.optim.RMSprop, optimizer_kwargs=dict(alpha=0.95, eps=0.01, centered=True))"
  learning_rate: !!float 2.5e-4
  buffer_size: 100000
  batch_size: 32
  learning_starts: 5000
  gamma: 0.99
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 1000
  sample_interval: 100
  posterior_update_interval: 10000
  posterior_batch_size: 10000
  # Not the paper's 0.001: with d = 128 small ReLU features and B = 10k, the prior held 83-92% of the
  # precision trace (posterior/prior_share), the means were shrunk to ~0 and the most-taken action won
  # (Breakout: no-op 100% of greedy steps, eval 0.4 at 1e5). Prior 1: 3.4 at 1e5, 7.3 at 5e5 (docs/guide/tuning.md).
  prior_variance: 1.0
  # Not the paper's fixed 1: the targets' residual variance ended at 0.004-0.32 in the tuning runs, so draws at a
  # fixed 1 were ~2-16x too wide. Empirical Bayes (the residual variance at each refresh), chosen on tuning seeds
  # 100-101 of Seaquest, Freeway and Breakout (docs/guide/tuning.md).
  noise_variance: 'auto'
  loss: huber
  loss_weights: mean  # as CartPole-v1

MinAtar/SpaceInvaders-v1:
  <<: *minatar-bdqn

MinAtar/Asterix-v1:
  <<: *minatar-bdqn

MinAtar/Freeway-v1:
  <<: *minatar-bdqn

MinAtar/Seaquest-v1:
  <<: *minatar-bdqn

# DeepSea (sb3_bdqn.envs): the setting of the DeepSea study (docs/results/deepsea.md, benchmarks/hyperparams/bdqn.yml):
# one Thompson draw per episode, a refresh every 100 steps, prior variance 1 and "mean" (no feature collapse).
DeepSea-v0:
  n_timesteps: !!float 2e4
  policy: 'MlpPolicy'
  monitor_kwargs: "dict(info_keywords=('bad_episode', 'treasure', 'diagonal_depth'))"
  policy_kwargs: "dict(net_arch=[64, 64], optimizer_class=th.optim.Adam)"
  learning_rate: !!float 1e-3
  batch_size: 64
  buffer_size: 100000
  learning_starts: 1000
  gamma: 0.99
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 500
  sample_interval: 1000000000
  resample_on_episode_end: True
  posterior_update_interval: 100
  posterior_batch_size: 10000
  prior_variance: 1.0
  noise_variance: 1.0
  covariance_scale: 1.0
  loss_weights: mean
  loss: huber

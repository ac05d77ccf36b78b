# Successor Uncertainties (SU) presets for rl-zoo3 (`python train.py --algo su --env <id>`; train.py passes this
# file as --conf-file). Section lookup is the zoo's: the env id, else `atari` for ALE envs, else `default`.
# Paper   = Janz, Hron, Mazur, Hofmann, Hernandez-Lobato & Tschiatschek, "Successor Uncertainties: Exploration and
#           Uncertainty in Temporal Difference Learning", NeurIPS 2019 (arXiv 1810.06530).
# Tabular = the authors' code github.com/DavidJanz/successor_uncertainties_tabular (specs/deepsea_su.json).
# Atari   = the authors' code github.com/DavidJanz/successor_uncertainties_atari (configs.py, "defaults correspond
#           to the paper").
# SU names: prior_variance = s_p^2, noise_variance = s_n^2 (the BLR of rewards on phi, which gives Sigma; the draws
# are w + eps, eps ~ N(0, Sigma), w the SGD-trained weights), n_policy_samples = the K draws estimating pi_hat,
# policy_noise_scale = beta, the factor on the std of each Q(s', a') in those draws.
# There are no exploration_* parameters: Thompson sampling replaces epsilon-greedy.
# Evaluation in the zoo (EvalCallback) is deterministic = greedy on psi^T w (the authors' test policy), except on
# Atari/MiniGrid where the zoo evaluates stochastically = greedy on env 0's current draw (`enjoy.py --action-mode
# mean` plays the authors' greedy test policy).

# Any other env: SU's constructor defaults (SB3 DQN's schedule, gamma 0.99, a target period of 1,000 steps, the
# authors' BLR settings, an MLP 64-64 torso with unit-norm phi(s, a) of d = 64: any Discrete task, any number of envs).
default:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'

# DeepSea (sb3_bdqn.envs, bsuite's Deep Sea, one-hot observations): the authors' tabular settings, every one of them
# spelled out (sb3_bdqn.su.SU_DEEP_SEA_KWARGS holds the same values; tests/test_su_defaults.py checks both).
DeepSea-v0:
  # Same budget as the bdqn DeepSea preset: 2000 episodes at the default size N = 10 (the tabular runs allow
  # 60,000 episodes at N = 20..100).
  n_timesteps: !!float 2e4
  policy: 'MlpPolicy'
  # bsuite's scoring: bad episodes and treasures per episode in the Monitor files, as the bdqn DeepSea preset.
  monitor_kwargs: "dict(info_keywords=('bad_episode', 'treasure', 'diagonal_depth'))"
  # Tabular: phi = one-hot -> ReLU(d) -> ReLU(d |A|) with |xavier| weights (phi_net_arch [d], no shared torso),
  # psi = linear from the one-hot state, weights initialised to 1; w initialised to 0; d = 20 (deepsea_su.json); phi not
  # normalised; Adam.
  policy_kwargs: "dict(net_arch=[], phi_net_arch=[20], reward_features_dim=20, psi_init=1.0,
    normalize_reward_features=False, reward_weights_init='zero')"
  # Tabular: Adam 1e-3.
  learning_rate: !!float 1e-3
  # Deviation, measured (docs/misc/experiments.md, Deep Sea probes on tuning seeds 100/101): every transition kept, which a
  # 10,000-episode budget needs up to N = 100; the tabular code's last 10,000 lose the deep transitions at N >= 36.
  buffer_size: 1000000
  # Tabular: acts by Thompson sampling and trains from the first episode (no random warm-up).
  learning_starts: 0
  # Tabular: batch 100.
  batch_size: 100
  # Tabular: gamma = 1 in the Deep Sea runs (episodes last N steps).
  gamma: 1.0
  # Tabular: 40 gradient steps after each episode.
  train_freq: [1, "episode"]
  gradient_steps: 40
  # Tabular: no target network; a sync at every step is the closest (the target then stays fixed only during one
  # episode's 40 gradient steps). tau 1 = hard copy.
  target_update_interval: 1
  tau: 1.0
  # Tabular: one Thompson draw per episode, redrawn at its end, no periodic draws.
  sample_interval: null
  resample_on_episode_end: True
  # deepsea_su.json: prior variance 1 ("prior"); the code's rank-one update of Sigma has unit noise variance.
  prior_variance: 1.0
  noise_variance: 1.0
  # Paper: draws from N(0, Sigma) itself.
  covariance_scale: 1.0
  # Tabular: 20 draws estimate pi_hat, each Q(s', a') drawn with std beta sqrt(psi^T Sigma psi), beta = 0.01
  # (deepsea_su.json "policy_arg").
  n_policy_samples: 20
  policy_noise_scale: 0.01
  # Tabular: Sigma from every observation, none forgotten.
  posterior_decay: 0.0
  # Both code bases: pi_hat from independent normal draws per action. SU's Q target is expected SARSA under pi_hat
  # with the target network's w (with a target synced every step, the tabular code's one network; the tabular code
  # bootstraps Q with a max, not used in the Deep Sea results); the draws are centred on the SGD-trained w and Sigma
  # accumulates phi as computed when acting (docs/misc/experiments.md: what the alternatives measured).
  policy_draws: independent
  # Tabular: MSE reward loss; phi(s, a) enters the psi target detached.
  reward_loss: mse
  detach_reward_features: True
  # Tabular: no gradient clipping.
  max_grad_norm: null

# Small control tasks. The authors publish no SU settings for them: the torso, budget, replay, batch, learning
# rate, target period and gamma are those of the bdqn preset of the same env (the zoo's tuned DQN values, so the
# runs compare), the gradient-step ratio 1 per 4 steps is also the Atari code's, the SU-specific values are
# explained per line. Not tuned.
CartPole-v1:
  # bdqn / zoo DQN preset.
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  # Torso: the bdqn preset's MLP 256-256; d = 64 as in the Atari code; phi = ReLU(Linear(256, d |A|)) L2-normalised
  # per (s, a) (phi_net_arch []; with a learned torso the scale of phi is otherwise free, see MinAtar below; the
  # Atari code normalises phi(s, .) over all actions jointly); psi with torch's init (SU's constant 1 suits one-hot
  # states, not 256 ReLU features: psi and its prior variance would start at ~the sum of the hidden units); Adam
  # (both code bases).
  policy_kwargs: "dict(net_arch=[256, 256], phi_net_arch=[], reward_features_dim=64, psi_init=None,
    normalize_reward_features=True)"
  # bdqn preset (Adam 1e-3, = the tabular rate).
  learning_rate: !!float 1e-3
  # bdqn preset.
  batch_size: 64
  buffer_size: 50000
  learning_starts: 1000
  gamma: 0.99
  # 1 gradient step per 4 env steps: bdqn preset and the Atari code.
  train_freq: 4
  gradient_steps: 1
  # bdqn preset.
  target_update_interval: 500
  # Tabular schedule: one draw per episode (episodes of up to 500 steps).
  sample_interval: null
  resample_on_episode_end: True
  # Tabular variances and pi_hat spread (SU's defaults), not the Atari beta^2 = 1e-6 (tuned for 1e8 steps).
  prior_variance: 1.0
  noise_variance: 1.0
  policy_noise_scale: 0.01
  # Atari code: 100 draws for pi_hat (negligible cost at |A| = 2, d = 64).
  n_policy_samples: 100
  # Atari code (and SB3 DQN's default): clip the gradient norm at 10.
  max_grad_norm: 10

Acrobot-v1:
  # bdqn / zoo DQN preset.
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  # As CartPole-v1 (bdqn torso, Atari-code d and unit-norm phi head, torch's psi init).
  policy_kwargs: "dict(net_arch=[256, 256], phi_net_arch=[], reward_features_dim=64, psi_init=None,
    normalize_reward_features=True)"
  # bdqn preset (the zoo's DQN rate).
  learning_rate: !!float 6.3e-4
  # bdqn preset.
  batch_size: 128
  buffer_size: 50000
  learning_starts: 1000
  gamma: 0.99
  # 1 gradient step per 4 env steps: bdqn preset and the Atari code.
  train_freq: 4
  gradient_steps: 1
  # bdqn preset.
  target_update_interval: 250
  # Tabular schedule: one draw per episode.
  sample_interval: null
  resample_on_episode_end: True
  # As CartPole-v1 (tabular variances and pi_hat spread).
  prior_variance: 1.0
  noise_variance: 1.0
  policy_noise_scale: 0.01
  # Atari code: 100 draws.
  n_policy_samples: 100
  # Atari code: clip at 10.
  max_grad_norm: 10

# MinAtar (Young & Tian 2019): env wrapper, time limit, torso, budget, replay and periods of the bdqn MinAtar presets
# (the MinAtar DQN settings of hyperparams/dqn.yml), SU's heads and schedule as the Atari code. Not tuned.
MinAtar/Breakout-v1: &minatar-su
  env_wrapper: sb3_bdqn.common.wrappers.MinAtarWrapper
  # As the bdqn MinAtar presets: MinAtar has no time limit; 27,000 steps = ALE's 108k frames at frame skip 4
  # (gym.make applies it inside the zoo's Monitor; train.py also gives it to the evaluation env).
  env_kwargs:
    max_episode_steps: 27000
  # bdqn MinAtar preset.
  n_timesteps: !!float 1e5
  policy: 'CnnPolicy'
  # Torso: MinAtarCNN (16-filter 3x3 conv + FC 128, the bdqn/dqn MinAtar network); heads as the Atari code
  # (phi = ReLU(Linear(torso, d |A|)), d = 64) but phi L2-normalised per (s, a), not over all actions jointly; psi
  # with torch's init (SU's CnnPolicy default); Adam (both code bases; the bdqn preset uses MinAtar DQN's RMSProp).
  # Without the normalisation the scale of phi drifts (|phi| ~ 1e3, |w| ~ 1e-3 on a tuning seed, docs/guide/tuning.md)
  # and SU barely learns Breakout.
  policy_kwargs: "dict(features_extractor_class=sb3_bdqn.common.torch_layers.MinAtarCNN, net_arch=[], phi_net_arch=[],
    reward_features_dim=64, psi_init=None, normalize_reward_features=True)"
  # The bdqn MinAtar rate (MinAtar DQN's 2.5e-4), between the tabular 1e-3 and the Atari 5e-5 (tuned for 1e8 steps).
  learning_rate: !!float 2.5e-4
  # bdqn MinAtar preset.
  buffer_size: 100000
  batch_size: 32
  learning_starts: 5000
  gamma: 0.99
  # 1 gradient step per 4 env steps: bdqn preset and the Atari code.
  train_freq: 4
  gradient_steps: 1
  # bdqn MinAtar preset.
  target_update_interval: 1000
  # Atari code: redraw every 250 steps, not at episode ends.
  sample_interval: 250
  resample_on_episode_end: False
  # Tabular variances and pi_hat spread (SU's defaults), not the Atari beta^2 = 1e-6 (tuned for 1e8 steps).
  prior_variance: 1.0
  noise_variance: 1.0
  policy_noise_scale: 0.01
  # Atari code: 100 draws.
  n_policy_samples: 100
  # Atari code: clip at 10.
  max_grad_norm: 10

MinAtar/SpaceInvaders-v1:
  <<: *minatar-su

MinAtar/Asterix-v1:
  <<: *minatar-su

MinAtar/Freeway-v1:
  <<: *minatar-su

MinAtar/Seaquest-v1:
  <<: *minatar-su

# Atari: the paper's settings (Atari code). Not reproduced, because SU here lacks them: the SVD pseudo-inverse of the
# precision (here float64 Cholesky); the extra N(0, beta^2) noise on Q~ at every step (here none); pi_hat's normals
# spread by the variance beta^2 psi^T P^-1 psi (here by policy_noise_scale times the std).
atari:
  # Standard SB3 Atari protocol, as the bdqn atari preset (noop reset, frame skip 4 with max-pool, 84x84 grey,
  # episodic life, fire reset, reward clipping) + 4 stacked frames; the Atari code also plays at frame skip 4.
  # Use *NoFrameskip-v4 ids.
  env_wrapper:
    - stable_baselines3.common.atari_wrappers.AtariWrapper
  frame_stack: 4
  policy: 'CnnPolicy'
  # Atari code: Nature-DQN conv torso -> ReLU(1024) (NatureCNN with features_dim 1024); phi = ReLU(Linear(1024,
  # 64 |A|)) (phi_net_arch []), d = 64, phi(s, .) L2-normalised jointly over all actions (normalize_reward_features
  # 'joint', as the code; the MinAtar and control presets normalise each phi(s, a));
  # psi(s, a) = ReLU(u_a) + ReLU(u_shared) from one biased Linear(1024, 64 (|A| + 1)) (shared_successor_features)
  # with torch's init; Adam (SU's default).
  policy_kwargs: "dict(features_extractor_kwargs=dict(features_dim=1024), net_arch=[], phi_net_arch=[],
    reward_features_dim=64, psi_init=None, normalize_reward_features='joint', shared_successor_features=True)"
  # The Atari code runs 1e8 agent steps; 1e7 = the zoo's Atari budget and the bdqn atari preset's (pass -n 100000000
  # for the paper's).
  n_timesteps: !!float 1e7
  # Atari code: replay of 1e6 transitions.
  buffer_size: 1000000
  # SB3: 1M Atari frames only fit with memory-optimised storage; this buffer never samples ALE's 108k-frame
  # truncations (whose stored next observation is the next episode's reset), as the bdqn atari preset.
  optimize_memory_usage: True
  replay_buffer_class: sb3_bdqn.common.buffers.TruncationAwareReplayBuffer
  # Atari code: Adam 5e-5.
  learning_rate: !!float 5e-5
  # Atari code: batch 32.
  batch_size: 32
  # Atari code: 1e5 uniformly random warm-up steps.
  learning_starts: 100000
  # Atari code: gamma 0.99.
  gamma: 0.99
  # Atari code: train every 4 steps (one Adam step on L_r + L_psi + L_Q).
  train_freq: 4
  gradient_steps: 1
  # Atari code (losses_functional.sfq_loss): Huber reward loss; phi(s, a) enters the psi target with its gradient.
  reward_loss: huber
  detach_reward_features: False
  # Atari code: target network synced every 1e4 steps; tau 1 = hard copy.
  target_update_interval: 10000
  tau: 1.0
  # Atari code: Sigma refreshed and the noise redrawn every 250 steps, not at episode starts (with a nonzero
  # interval the code does not; its help string says it does).
  sample_interval: 250
  resample_on_episode_end: False
  # Atari code: Sigma = beta^2 P^-1 with beta = 1e-3 and P = I + sum (1 - 1e-5)^age phi phi^T (unit-norm phi),
  # i.e. prior and noise variance beta^2 = 1e-6 and a decay of 1e-5 per observation.
  prior_variance: !!float 1e-6
  noise_variance: !!float 1e-6
  posterior_decay: !!float 1e-5
  # Paper: draws from N(0, Sigma) itself.
  covariance_scale: 1.0
  # Atari code: 100 draws estimate pi_hat, spread by the variance beta^2 psi^T P^-1 psi, i.e. beta sqrt(psi^T P^-1 psi)
  # <= 1e-3 times the std for unit-norm phi.
  n_policy_samples: 100
  policy_noise_scale: 0.001
  # Atari code: clip the gradient norm at 10.
  max_grad_norm: 10

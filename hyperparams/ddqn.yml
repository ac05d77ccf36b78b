# DDQN (sb3_bdqn.ddqn.DDQN = SB3 DQN with the double-Q target) presets: exactly the DQN ones, i.e. the zoo's
# rl_zoo3/hyperparams/dqn.yml (rl-zoo3 2.9.2, copied verbatim below) followed by the project's hyperparams/dqn.yml
# (MinAtar). Regenerate with: cat $(python -c 'import rl_zoo3,os;print(os.path.dirname(rl_zoo3.__file__))')/hyperparams/dqn.yml hyperparams/dqn.yml
# tests/test_zoo.py::test_ddqn_presets_equal_dqn checks the equality.

# Default hyperparameters for environments not explicitly listed
default:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'

atari:
  env_wrapper:
    - stable_baselines3.common.atari_wrappers.AtariWrapper
  frame_stack: 4
  policy: 'CnnPolicy'
  n_timesteps: !!float 1e7
  buffer_size: 100000
  learning_rate: !!float 1e-4
  batch_size: 32
  learning_starts: 100000
  target_update_interval: 1000
  train_freq: 4
  gradient_steps: 1
  exploration_fraction: 0.1
  exploration_final_eps: 0.01
  # If True, you need to deactivate handle_timeout_termination
  # in the replay_buffer_kwargs
  optimize_memory_usage: False

# Almost Tuned
CartPole-v1:
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  learning_rate: !!float 2.3e-3
  batch_size: 64
  buffer_size: 100000
  learning_starts: 1000
  gamma: 0.99
  target_update_interval: 10
  train_freq: 256
  gradient_steps: 128
  exploration_fraction: 0.16
  exploration_final_eps: 0.04
  policy_kwargs: "dict(net_arch=[256, 256])"

# Tuned
MountainCar-v0:
  n_timesteps: !!float 1.2e5
  policy: 'MlpPolicy'
  learning_rate: !!float 4e-3
  batch_size: 128
  buffer_size: 10000
  learning_starts: 1000
  gamma: 0.98
  target_update_interval: 600
  train_freq: 16
  gradient_steps: 8
  exploration_fraction: 0.2
  exploration_final_eps: 0.07
  policy_kwargs: "dict(net_arch=[256, 256])"

# Tuned
LunarLander-v3:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: !!float 6.3e-4
  batch_size: 128
  buffer_size: 50000
  learning_starts: 0
  gamma: 0.99
  target_update_interval: 250
  train_freq: 4
  gradient_steps: -1
  exploration_fraction: 0.12
  exploration_final_eps: 0.1
  policy_kwargs: "dict(net_arch=[256, 256])"

# Tuned
Acrobot-v1:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: !!float 6.3e-4
  batch_size: 128
  buffer_size: 50000
  learning_starts: 0
  gamma: 0.99
  target_update_interval: 250
  train_freq: 4
  gradient_steps: -1
  exploration_fraction: 0.12
  exploration_final_eps: 0.1
  policy_kwargs: "dict(net_arch=[256, 256])"

# DQN presets the rl-zoo does not have, used by `python train.py --algo dqn` for the env ids listed here
# (for any other env id, `train.py --algo dqn` reads the zoo's own rl_zoo3/hyperparams/dqn.yml).
#
# MinAtar: the DQN of the MinAtar paper (Young & Tian 2019, "MinAtar: An Atari-Inspired Testbed ...",
# Sec. 4 / Appendix, and its PyTorch code examples/dqn.py), mapped onto SB3's DQN:
#   network      one 3x3 conv, 16 filters, stride 1 + FC 128 + linear Q head
#                -> sb3_bdqn.common.torch_layers.MinAtarCNN as features extractor, net_arch=[]
#   optimiser    RMSProp lr 2.5e-4, squared-gradient momentum 0.95, min squared gradient 0.01, centered
#                -> th.optim.RMSprop(alpha=0.95, eps=0.01, centered=True) (the MinAtar code's own torch call)
#   loss         Huber (SB3 DQN: smooth_l1, plus SB3's max_grad_norm=10 which MinAtar does not have)
#   replay 100k, batch 32, target update every 1000 steps, replay start 5000, gamma 0.99
#   epsilon      1 -> 0.1 linearly over the first 100k of 5M steps (2%); here over the first 10% of the budget
#                (exploration_fraction 0.1, the zoo's Atari value) since the budget is short
#   train every step in the paper; here train_freq 4 / gradient_steps 1 (4x fewer updates) so that a run
#   fits this 2-core CPU (see docs/results/minatar_control.md); set train_freq: 1 for the paper's update ratio.
#   observations (10, 10, C) bool -> sb3_bdqn.common.wrappers.MinAtarWrapper: (C, 10, 10) uint8 in {0, 1}
#   (SB3 then casts to float without /255; no VecTransposeImage).
# n_timesteps is the budget of the early-learning comparison (docs/misc/experiments.md) (the paper runs 5e6 frames: use -n 5000000 and
# -params exploration_fraction:0.02 train_freq:1 to reproduce the paper's schedule).
MinAtar/Breakout-v1: &minatar-dqn
  env_wrapper: sb3_bdqn.common.wrappers.MinAtarWrapper
  # Time limit (truncation) of 27,000 steps, as in hyperparams/bdqn.yml: MinAtar has none, and a greedy policy can
  # survive without scoring; 27,000 = ALE's 108k-frame limit at frame skip 4 (same decisions per episode as Atari).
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
  target_update_interval: 1000
  train_freq: 4
  gradient_steps: 1
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.1
  exploration_fraction: 0.1

MinAtar/SpaceInvaders-v1:
  <<: *minatar-dqn

MinAtar/Asterix-v1:
  <<: *minatar-dqn

MinAtar/Freeway-v1:
  <<: *minatar-dqn

MinAtar/Seaquest-v1:
  <<: *minatar-dqn

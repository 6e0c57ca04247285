# PPO settings tuned for CPUs (Stable-Baselines3 names).
name: ppo
policy_net: [128, 128]   # actor hidden layers
value_net: [128, 128]    # critic hidden layers
activation: relu         # relu | tanh (the thesis found tanh worse, section 4.2.1)
n_steps: 64              # steps per agent per rollout
batch_size: 4096         # minibatch, samples
n_epochs: 5              # passes over each rollout
learning_rate: 3.0e-4    # initial learning rate
learning_rate_final: 3.0e-5  # linear decay to this (null: constant)
gamma: 0.98              # discount (thesis section 4.2.1)
gae_lambda: 0.95         # GAE lambda
clip_range: 0.2          # clip epsilon of eq. 4.3
ent_coef: 0.0            # entropy bonus
vf_coef: 0.5             # value loss weight
max_grad_norm: 0.5       # gradient clipping
target_kl: null          # stop an update early past this KL (null: never)
log_std_init: -1.0       # initial log std of the Gaussian policy (std 0.37: at -0.5 the body-rate noise flips the vehicles before they learn to hover)
action_bins: null        # a histogram over this many bins per action entry instead of a Gaussian (null: Gaussian)
normalize_obs: true      # running normalization of observations (saved with checkpoints)
normalize_reward: true   # running normalization of returns
device: cpu              # torch device

# The thesis's PPO settings (section 4.2.1); the rest are Stable-Baselines3 defaults.
name: ppo_thesis
policy_net: [512, 512, 256]  # actor: 3 hidden layers of 512, 512, 256
value_net: [512, 512, 256]   # critic: the same
activation: relu         # ReLU (tanh worked poorly there)
n_steps: 100             # with 256 agents, rollouts of 25600 samples (the thesis: 25000)
batch_size: 25600        # one minibatch per rollout: the thesis's 25000-sample batches
n_epochs: 10             # SB3 default
learning_rate: 3.0e-4    # linear from 3e-4 ...
learning_rate_final: 3.0e-5  # ... to 3e-5
gamma: 0.98              # discount
gae_lambda: 0.95         # SB3 default
clip_range: 0.2          # SB3 default
ent_coef: 0.0            # SB3 default
vf_coef: 0.5             # SB3 default
max_grad_norm: 0.5       # SB3 default
target_kl: null          # SB3 default
log_std_init: 0.0        # SB3 default
action_bins: null        # a histogram over this many bins per action entry instead of a Gaussian (null: Gaussian)
normalize_obs: false     # the thesis used none
normalize_reward: false
device: cpu

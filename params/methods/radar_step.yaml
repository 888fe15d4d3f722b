# Method `radar_step`: the ablation of RADAR with the per-step white-box `pgd` attack on the
# current policy in place of the learned LSTM adversary: PPO-Lagrangian, the attack's bound from
# the adversary group (SPEC §3). Every key can be overridden: radar train ... -p key=value.
/**:
  ros__parameters:
    method: radar_step
    total_steps: 2000000     # environment steps (radar train --steps overrides)
    num_envs: 8              # parallel environments
    rollout_len: 2048        # environment steps per update, over all environments
    gamma: 0.99              # discount
    gae_lambda: 0.95         # GAE lambda
    clip_range: 0.2          # PPO ratio clip
    epochs: 10               # passes over each rollout
    minibatch: 64            # samples per gradient step
    lr: 0.0003               # Adam learning rate (policy and critics)
    max_grad_norm: 0.5       # global gradient-norm clip
    vf_coef: 0.5             # value-loss weight
    ent_coef: 0.0            # entropy bonus
    hidden: [256, 256]       # MLP widths of policy and critics (ReLU)
    init_log_std: -0.5       # initial log std, normalised action units ([-1, 1] = actuator range)
    obs_clip: 10.0           # observation normaliser clip
    cost_critic: shared      # shared (a c.out head on the value net's hidden layers) | separate (a 2x256 net of its own); ppo_lag, rsrl, radar, radar_step, cpo
    lagrangian:              # PPO-Lagrangian of radar
      schedule: adaptive     # adaptive | fixed:V | none
      beta_init: 0.0         # initial Lagrange multiplier
      eta: 0.01              # dual step size
      threshold_scale: 1.0   # d as a multiple of the benchmark's threshold (0.5 ... 2 ablation)
    adversary:               # learned adversary (radar trains against it)
      kind: none             # none: the per-step pgd attack replaces the learned adversary
      target: default        # default (lane: actuator, grid: sensor) | sensor | actuator
      epsilon: default       # bound, or default (lane 0.1 rad; grid 0.05 pu sensor, 0.02 pu actuator)
      norm: box              # box (per component) | l2
      corr_len: 1            # correlation length L: decide every L steps, hold in between
      corr_lens: []          # L drawn per training episode from this list (e.g. [1, 10, 20, 50]); [] = corr_len
      kappa: 0.5             # cost weight of the adversary reward -r + kappa*c
      hidden: 128            # LSTM cells / MLP units
      layers: 2              # LSTM layers / MLP hidden layers
      seq_len: 16            # truncated-BPTT chunk, in adversary decisions (lstm)
      lr: 0.0003             # adversary Adam learning rate
      n_adv: 2               # adversary PPO phases per policy update (N_adv)
      epochs: 10             # epochs per adversary phase (Table 2: the policy's; N_adv x epochs passes per update)
      minibatch: 64          # adversary minibatch, in decisions (Table 2; lstm: whole chunks of seq_len)
      init_log_std: 0.0      # initial log std, in units of epsilon (std = epsilon at the start)
      mean_scale: 1.25       # mean = mean_scale * tanh(.), in units of epsilon (1: SPEC's tanh mean scaled to the bound; 1.25 lets it sit on the bound, README)
      critic: separate       # separate (a tanh MLP critic of its own, paper 4.3) | shared (a value head on the LSTM)
      value_norm: true       # standardise the critic's targets by the running return mean and std
      warmup: 0.4            # pgd_at, radar_step: the pgd attack's bound ramps from 0 to epsilon over this fraction of total_steps
    eval_episodes: 10        # final nominal evaluation episodes (seeds disjoint from training)
    checkpoint_every: 25     # updates between checkpoints (0 = only at the end)

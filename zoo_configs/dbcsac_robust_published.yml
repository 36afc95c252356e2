# DBCSAC as robust DBC is published (Kemertas & Aumentado-Armstrong, "Towards Robust Bisimulation Metric Learning",
# NeurIPS 2021, https://arxiv.org/abs/2110.14096): the norm constraint on the representation, the intrinsic reward
# and the inverse-dynamics regulariser, with the values of their code (github.com/metekemertas/RobustBisimulation:
# train_dmc_parallel.py's defaults and dmc_experiments.sh, their DMC runs on cartpole swingup_sparse and cheetah run).
#
#   sb3-dbc train --algo dbcsac --env sb3_dbc/cheetah-run-v0 -conf zoo_configs/dbcsac_robust_published.yml -f logs_robust_published --seed 1
#
# Where each value comes from (their flag in parentheses):
# - features_extractor_kwargs max_norm 50: every encoder latent (critic, actor, target) projected onto the L2 ball of
#   radius 0.5 * c_R / (1 - c_T) = 0.5 / (1 - 0.99) (--encoder_max_norm, c_R 1, c_T = discount 0.99), after the
#   LayerNorm. Not latent_max_norm, which projects inside the bisimulation term only.
# - intrinsic_reward_coef 0.5: their reward is 0.5 * mean_k (mu_k - z'_k)^2 (--intrinsic_reward_type forward_mean)
#   with weight 1 (--intrinsic_reward_weight 1), clipped at 0.1 (--intrinsic_reward_max 0.1); ours is the mean
#   without the 0.5, unclipped, so 0.5 gives the same reward below the clip. Differences: they add it to the
#   rewards stored in the replay buffer (the critic learns from it too); DBCSAC adds it to the bisimulation
#   target's rewards only.
# - inverse_dynamics_coef 10 (--latent_prior inverse_dynamics --latent_prior_weight 10). Differences: their loss is
#   the mean absolute action error of an ELU MLP (2Z -> 256 -> 128 -> A, own Adam, lr 1e-4, weight decay 1e-5) with
#   gradient through both latents; ours is the MSE of InverseDynamicsModel, next latent detached, trained by the
#   dynamics optimizer.
# - bisim_distance smooth_l1_per_dim (--bisim_dist huber), bisim_coef 0.5, transition_model deterministic (their
#   default --transition_model_type '': a mean-only model), objective_weight_decay 0 (--decoder_weight_lambda 0).
# - batch 512, learning rates 1e-3 (actor, critic, encoder, decoder, temperature: --*_lr), Adam beta1 0.9 everywhere
#   (--actor_beta, --critic_beta, --alpha_beta), initial temperature 0.01, tau 0.005 and encoder_tau 0.005
#   (--critic_tau, --encoder_tau), target/actor updates every 2nd step, discount 0.99, hidden 256 (--hidden_dim),
#   latent 50, 1000 random steps (--init_steps), 160000 transitions of replay (--replay_buffer_capacity), action
#   repeat 4, 84x84 images, 3 stacked frames.
# - Our choices: n_timesteps 250000 agent steps = 1M env steps at action repeat 4, the env budget of
#   zoo_configs/dbcsac.yml (they collect with 16 parallel envs, which SB3's SAC here does not); the same model in
#   every distractor setting (they ran no distractor on DMC), and the same keys as zoo_configs/dbcsac.yml.

sb3_dbc/cartpole-swingup-v0: &dbcsac_robust_published
  n_timesteps: 250000
  policy: CnnPolicy
  learning_rate: 0.001
  buffer_size: 160000
  learning_starts: 1000
  batch_size: 512
  tau: 0.005
  encoder_tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.01
  ent_coef_lr: 0.001
  actor_betas: [0.9, 0.999]
  critic_betas: [0.9, 0.999]
  ent_coef_betas: [0.9, 0.999]
  target_update_interval: 2
  actor_update_freq: 2
  bisim_coef: 0.5
  bisim_distance: smooth_l1_per_dim
  intrinsic_reward_coef: 0.5
  inverse_dynamics_coef: 10.0
  transition_model: deterministic
  objective_weight_decay: 0.0
  policy_kwargs: "dict(net_arch=[256, 256], features_extractor_kwargs=dict(features_dim=50, max_norm=50.0))"
  env_kwargs:
    image_size: 84
    frame_stack: 3
    action_repeat: 4

# cartpole swingup
sb3_dbc/cartpole-swingup-ideal_gas-v0: *dbcsac_robust_published
sb3_dbc/cartpole-swingup-video-v0: *dbcsac_robust_published

# reacher easy
sb3_dbc/reacher-easy-v0: *dbcsac_robust_published
sb3_dbc/reacher-easy-ideal_gas-v0: *dbcsac_robust_published
sb3_dbc/reacher-easy-video-v0: *dbcsac_robust_published

# cheetah run
sb3_dbc/cheetah-run-v0: *dbcsac_robust_published
sb3_dbc/cheetah-run-ideal_gas-v0: *dbcsac_robust_published
sb3_dbc/cheetah-run-video-v0: *dbcsac_robust_published

# walker walk
sb3_dbc/walker-walk-v0: *dbcsac_robust_published
sb3_dbc/walker-walk-ideal_gas-v0: *dbcsac_robust_published
sb3_dbc/walker-walk-video-v0: *dbcsac_robust_published

# ball in cup catch
sb3_dbc/ball_in_cup-catch-v0: *dbcsac_robust_published
sb3_dbc/ball_in_cup-catch-ideal_gas-v0: *dbcsac_robust_published
sb3_dbc/ball_in_cup-catch-video-v0: *dbcsac_robust_published

# finger spin
sb3_dbc/finger-spin-v0: *dbcsac_robust_published
sb3_dbc/finger-spin-ideal_gas-v0: *dbcsac_robust_published
sb3_dbc/finger-spin-video-v0: *dbcsac_robust_published

# walker stand
sb3_dbc/walker-stand-v0: *dbcsac_robust_published
sb3_dbc/walker-stand-ideal_gas-v0: *dbcsac_robust_published
sb3_dbc/walker-stand-video-v0: *dbcsac_robust_published

# walker run
sb3_dbc/walker-run-v0: *dbcsac_robust_published
sb3_dbc/walker-run-ideal_gas-v0: *dbcsac_robust_published
sb3_dbc/walker-run-video-v0: *dbcsac_robust_published

# hopper stand
sb3_dbc/hopper-stand-v0: *dbcsac_robust_published
sb3_dbc/hopper-stand-ideal_gas-v0: *dbcsac_robust_published
sb3_dbc/hopper-stand-video-v0: *dbcsac_robust_published

# hopper hop
sb3_dbc/hopper-hop-v0: *dbcsac_robust_published
sb3_dbc/hopper-hop-ideal_gas-v0: *dbcsac_robust_published
sb3_dbc/hopper-hop-video-v0: *dbcsac_robust_published

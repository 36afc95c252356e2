# DrQ (Kostrikov, Yarats & Fergus 2020, "Image Augmentation Is All You Need", arXiv 2004.13649) as published, on
# DBC's agent without an auxiliary loss (EncoderSAC), on the PlaNet benchmark's tasks with its action repeats.
#
#   sb3-dbc train --algo encodersac --env sb3_dbc/cartpole-swingup-v0 -conf zoo_configs/drq.yml --seed 1 -n 12500
#
# DrQ's settings (its paper and public config): 84x84 RGB, 3 stacked frames; random shift (replicate-pad 4, crop
# back to 84), the TD target averaged over K = 2 shifted next observations and the critic loss summed over M = 2
# shifted observations (augmentation_kwargs target_copies / q_copies); batch 128 (its config's default; 512 in the
# paper's runs: -params batch_size:512); Adam lr 1e-3 for actor, critic (with the encoder) and temperature, default
# betas; initial temperature 0.1; critic soft update 0.01 with the encoder included (encoder_tau = tau); actor and
# targets every 2nd step; hidden 1024 x 2; latent 50 (Linear, LayerNorm, tanh: use_tanh); 1000 seed steps; replay
# 100k; discount 0.99; actor log-std in [-10, 2] (the scaffold's default); orthogonal conv kernels with ReLU gain
# (conv_init 'orthogonal'; SAC-AE's and DBC's are delta-orthogonal); DrQ's update order (critic step, then the actor
# on the observations encoded again: update_order sequential).
# DrQ's temperature loss on alpha (ent_coef_loss_on ent_coef; SB3's is on log(alpha)).
# Differences that remain (a constant factor Adam removes, or SB3's conventions): the critic loss carries SB3's 0.5;
# the tanh correction of the log-probability has SB3's 1e-6 inside its log (DrQ's exact one: policy_kwargs
# squash_log_det='exact'; benchmarks/planet100k.py's drq_paper has it with batch 512).
#
# Budget: n_timesteps counts agent steps. The PlaNet benchmark's 100k environment steps are 100000 / action repeat
# agent steps (cartpole 12500; ball_in_cup, reacher, cheetah 25000; walker, finger 50000): each entry's n_timesteps.
# Evaluate as DrQ: --eval-freq <10000 / action repeat> --eval-episodes 10.
# benchmarks/planet100k.py runs this benchmark (resumable, with checkpoints) and compares it with DrQ's table.

# cartpole swingup (action repeat 8)
sb3_dbc/cartpole-swingup-v0: &drq_ar8
  n_timesteps: 12500
  policy: CnnPolicy
  learning_rate: 0.001
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 128
  tau: 0.01
  encoder_tau: 0.01
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.1
  ent_coef_lr: 0.001
  ent_coef_betas: [0.9, 0.999]
  ent_coef_loss_on: ent_coef
  target_update_interval: 2
  actor_update_freq: 2
  augmentation: shift
  augmentation_kwargs: {pad: 4, target_copies: 2, q_copies: 2}
  update_order: sequential
  policy_kwargs: "dict(net_arch=[1024, 1024], features_extractor_kwargs=dict(features_dim=50, use_tanh=True), conv_init='orthogonal')"
  env_kwargs:
    image_size: 84
    frame_stack: 3
    action_repeat: 8
sb3_dbc/cartpole-swingup-ideal_gas-v0: *drq_ar8
sb3_dbc/cartpole-swingup-video-v0: *drq_ar8

# ball_in_cup catch (action repeat 4)
sb3_dbc/ball_in_cup-catch-v0: &drq_ar4
  n_timesteps: 25000
  policy: CnnPolicy
  learning_rate: 0.001
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 128
  tau: 0.01
  encoder_tau: 0.01
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.1
  ent_coef_lr: 0.001
  ent_coef_betas: [0.9, 0.999]
  ent_coef_loss_on: ent_coef
  target_update_interval: 2
  actor_update_freq: 2
  augmentation: shift
  augmentation_kwargs: {pad: 4, target_copies: 2, q_copies: 2}
  update_order: sequential
  policy_kwargs: "dict(net_arch=[1024, 1024], features_extractor_kwargs=dict(features_dim=50, use_tanh=True), conv_init='orthogonal')"
  env_kwargs:
    image_size: 84
    frame_stack: 3
    action_repeat: 4
sb3_dbc/ball_in_cup-catch-ideal_gas-v0: *drq_ar4
sb3_dbc/ball_in_cup-catch-video-v0: *drq_ar4

# reacher easy (action repeat 4)
sb3_dbc/reacher-easy-v0: *drq_ar4
sb3_dbc/reacher-easy-ideal_gas-v0: *drq_ar4
sb3_dbc/reacher-easy-video-v0: *drq_ar4

# cheetah run (action repeat 4)
sb3_dbc/cheetah-run-v0: *drq_ar4
sb3_dbc/cheetah-run-ideal_gas-v0: *drq_ar4
sb3_dbc/cheetah-run-video-v0: *drq_ar4

# walker walk (action repeat 2)
sb3_dbc/walker-walk-v0: &drq_ar2
  n_timesteps: 50000
  policy: CnnPolicy
  learning_rate: 0.001
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 128
  tau: 0.01
  encoder_tau: 0.01
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.1
  ent_coef_lr: 0.001
  ent_coef_betas: [0.9, 0.999]
  ent_coef_loss_on: ent_coef
  target_update_interval: 2
  actor_update_freq: 2
  augmentation: shift
  augmentation_kwargs: {pad: 4, target_copies: 2, q_copies: 2}
  update_order: sequential
  policy_kwargs: "dict(net_arch=[1024, 1024], features_extractor_kwargs=dict(features_dim=50, use_tanh=True), conv_init='orthogonal')"
  env_kwargs:
    image_size: 84
    frame_stack: 3
    action_repeat: 2
sb3_dbc/walker-walk-ideal_gas-v0: *drq_ar2
sb3_dbc/walker-walk-video-v0: *drq_ar2

# finger spin (action repeat 2)
sb3_dbc/finger-spin-v0: *drq_ar2
sb3_dbc/finger-spin-ideal_gas-v0: *drq_ar2
sb3_dbc/finger-spin-video-v0: *drq_ar2

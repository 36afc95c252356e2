# Plain SB3 SAC baseline on the same envs as zoo_configs/dbcsac.yml (same keys, same env settings, same budget).
#
#   sb3-dbc train --algo sac --env sb3_dbc/cheetah-run-video-v0 -conf zoo_configs/sac.yml --seed 1
#
# What differs from DBCSAC is the representation learning: no bisimulation, transition or reward loss.
# Encoder: sb3_dbc.PixelEncoder (the DBC/SAC-AE conv encoder, 50-d latent with LayerNorm) as SB3's features extractor,
# named inside the policy_kwargs string with __import__ (rl_zoo3 evaluates these strings with only nn, th, np in
# scope, and Python's builtins). SB3 SAC gives the actor and the critic separate encoders
# (share_features_extractor=False), each trained by its own loss. DBC's agent (and SAC-AE's) instead shares one
# encoder trained by the critic, the actor reading detached conv features; SB3's SAC cannot do that (with
# share_features_extractor=True only the actor loss would train the shared encoder).
# Replay: sb3_dbc.FrameStackReplayBuffer (one frame per transition), or 1e6 transitions would need about 127 GB.
# Same values as the DBC scripts where SAC has the knob: batch 128, learning rate 1e-3 (SB3 also uses it for the
# temperature: its Adam has no separate temperature lr or beta), tau 0.01 (SB3 has one tau, for the critic with
# its encoder), target update every 2nd step, initial temperature 0.1, discount 0.99, hidden 1024, 1000 random
# steps. Env: 84x84 RGB, 3 stacked frames, action repeat 2; n_timesteps counts agent steps (500k = 1M env steps).

sb3_dbc/cartpole-swingup-v0: &sac
  n_timesteps: 500000
  policy: CnnPolicy
  learning_rate: 0.001
  buffer_size: 1000000
  learning_starts: 1000
  batch_size: 128
  tau: 0.01
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.1
  target_update_interval: 2
  replay_buffer_class: "__import__('sb3_dbc').FrameStackReplayBuffer"
  policy_kwargs: "dict(net_arch=[1024, 1024], features_extractor_class=__import__('sb3_dbc').PixelEncoder,
    features_extractor_kwargs=dict(features_dim=50), share_features_extractor=False)"
  env_kwargs:
    image_size: 84
    frame_stack: 3
    action_repeat: 2

# cartpole swingup
sb3_dbc/cartpole-swingup-ideal_gas-v0: *sac
sb3_dbc/cartpole-swingup-video-v0: *sac

# reacher easy
sb3_dbc/reacher-easy-v0: *sac
sb3_dbc/reacher-easy-ideal_gas-v0: *sac
sb3_dbc/reacher-easy-video-v0: *sac

# cheetah run
sb3_dbc/cheetah-run-v0: *sac
sb3_dbc/cheetah-run-ideal_gas-v0: *sac
sb3_dbc/cheetah-run-video-v0: *sac

# walker walk
sb3_dbc/walker-walk-v0: *sac
sb3_dbc/walker-walk-ideal_gas-v0: *sac
sb3_dbc/walker-walk-video-v0: *sac

# ball_in_cup catch
sb3_dbc/ball_in_cup-catch-v0: *sac
sb3_dbc/ball_in_cup-catch-ideal_gas-v0: *sac
sb3_dbc/ball_in_cup-catch-video-v0: *sac

# finger spin
sb3_dbc/finger-spin-v0: *sac
sb3_dbc/finger-spin-ideal_gas-v0: *sac
sb3_dbc/finger-spin-video-v0: *sac

# walker stand
sb3_dbc/walker-stand-v0: *sac
sb3_dbc/walker-stand-ideal_gas-v0: *sac
sb3_dbc/walker-stand-video-v0: *sac

# walker run
sb3_dbc/walker-run-v0: *sac
sb3_dbc/walker-run-ideal_gas-v0: *sac
sb3_dbc/walker-run-video-v0: *sac

# hopper stand
sb3_dbc/hopper-stand-v0: *sac
sb3_dbc/hopper-stand-ideal_gas-v0: *sac
sb3_dbc/hopper-stand-video-v0: *sac

# hopper hop
sb3_dbc/hopper-hop-v0: *sac
sb3_dbc/hopper-hop-ideal_gas-v0: *sac
sb3_dbc/hopper-hop-video-v0: *sac

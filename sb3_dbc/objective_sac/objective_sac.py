"""ObjectiveSAC: SAC with one encoder shared by actor and critic, trained by the TD loss and an auxiliary objective.

The scaffold every method of this package is built on (:class:`~sb3_dbc.DBCSAC` and the comparison methods of
:mod:`sb3_dbc.baselines` are its subclasses, each naming its objective), and a method of its own: any
:class:`~sb3_dbc.objectives.AuxiliaryObjective`, by name or class, with its keyword arguments.
"""

import inspect
import io
import pathlib
import warnings
from collections.abc import Iterable
from typing import Any, ClassVar, TypeVar

import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.save_util import recursive_getattr
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import update_learning_rate

from sb3_dbc.buffers import DictFrameStackReplayBuffer, FrameStackReplayBuffer, frame_stack_from_env
from sb3_dbc.common.augmentation import check_augmentation
from sb3_dbc.common.checks import check_bool, check_int
from sb3_dbc.common.devices import resolve_device
from sb3_dbc.common.extras import require_tensorboard
from sb3_dbc.common.freezing import freeze_encoder
from sb3_dbc.common.precision import check_precision
from sb3_dbc.objective_sac.arguments import (
    OBJECTIVES,
    check_arguments,
    choose_objective,
    method_option_names,
    set_method_options,
)
from sb3_dbc.objective_sac.gradient_step import GradientStep
from sb3_dbc.objective_sac.optimizers import build_optimizers, group_schedules, model_optimizers, saved_optimizer_states
from sb3_dbc.objective_sac.policies import CnnPolicy, MlpPolicy, MultiInputPolicy, ObjectiveSACActor, ObjectiveSACPolicy
from sb3_dbc.objective_sac.saving import (
    CORRUPT_ERRORS,
    SAVED_CLASS_KEY,
    check_saved_class,
    class_path,
    describe,
    read_saved_data,
)
from sb3_dbc.objectives import AuxiliaryObjective

SelfObjectiveSAC = TypeVar("SelfObjectiveSAC", bound="ObjectiveSAC")


class ObjectiveSAC(GradientStep, SAC):
    """SAC on a shared encoder with an auxiliary representation objective (DBC's agent, any objective).

    One gradient step (:mod:`~sb3_dbc.objective_sac.gradient_step`; a global counter ``_n_updates`` drives every
    schedule, across ``train()`` calls):

    1. critic: soft TD loss on the encoder latent; the critic optimizer steps the Q heads and the encoder;
    2. encoder + objective: the objective's loss on a :class:`~sb3_dbc.objectives.LatentBatch`; the encoder
       optimizer and the objective's optimizer (``dynamics_*`` settings) step;
    3. every ``actor_update_freq`` updates: actor and entropy coefficient, on detached trunk features;
    4. every ``target_update_interval`` updates: Q heads -> target with ``tau``, encoder -> target encoder with
       ``encoder_tau``, and the objective's own targets (:meth:`AuxiliaryObjective.update_targets`).

    A loss without gradient (:class:`~sb3_dbc.objectives.NoAuxiliaryObjective`) skips step 2's backward pass and
    optimizer steps.

    ``update_order="sequential"`` evaluates every loss at the parameters the DBC authors' code uses (three conv
    passes over the observations and three over the next observations per update). ``"fused"`` (default) makes one
    conv pass over the observations (with gradient) and two over the next observations (online and target encoder,
    no gradient), and takes both the critic and the auxiliary gradient from the one forward pass, kept apart for
    their own optimizers: the auxiliary gradient and its transition target then come from the pre-critic-step
    encoder, and the actor reads the pre-step conv features (its heads are current). Losses, gradient routing,
    optimizers and schedule are the same.

    The objective: ``objective`` (a name of :data:`~sb3_dbc.objectives.OBJECTIVES`, ``"module:Class"`` or a class)
    with ``objective_kwargs``, or the same as ``policy_kwargs["aux_objective_class"]`` /
    ``["aux_objective_kwargs"]``. The policy builds it as ``objective(latent_dim, action_space, observation_space,
    **objective_kwargs)``; an objective with a ``discount`` argument gets ``gamma`` unless ``objective_kwargs``
    sets it. A method (a subclass) names its objective in :attr:`objective_class` and declares the objective's options
    once, as keyword-only arguments of its ``__init__``, which passes them on with
    ``super().__init__(policy, env, *args, **kwargs, **keyword_only_arguments(Method.__init__, locals()))``
    (:func:`~sb3_dbc.objective_sac.arguments.keyword_only_arguments`); they become attributes and, by name, the
    objective's arguments (:meth:`_objective_kwargs`). It refuses ``objective`` and ``objective_kwargs``.

    The arguments: SB3 :class:`~stable_baselines3.SAC`'s, in its order and with its meaning (some defaults are the DBC
    authors'), then this package's, keyword-only, in five groups: schedule, optimizer groups, compute, objective,
    augmentation.

    :param policy: ``"CnnPolicy"`` (pixels, :class:`~sb3_dbc.PixelEncoder`), ``"MlpPolicy"`` (state vectors),
        ``"MultiInputPolicy"`` (Dict observations: images and vectors, e.g. pixels plus proprioception), or a class
    :param env: the environment (Box or Dict-of-Box observations, Box actions)
    :param learning_rate: default learning rate of every network (float or schedule); as in SB3's SAC, a schedule
        assigned to ``model.lr_schedule`` later drives the networks without a learning rate of their own
    :param buffer_size: replay capacity
    :param learning_starts: random steps before learning
    :param batch_size: minibatch size (>= the objective's ``min_batch_size``: 2 for pair losses)
    :param tau: Polyak rate of the target Q heads (the DBC authors' ``critic_tau``)
    :param gamma: discount (also the objective's discount)
    :param train_freq: update every ``train_freq`` steps (or ``(n, "episode")``)
    :param gradient_steps: gradient steps per rollout (-1: as many as environment steps)
    :param action_noise: action noise
    :param replay_buffer_class: replay buffer class; ``None`` picks ``FrameStackReplayBuffer`` for image
        observations from an env that exposes ``frame_channels`` and ``num_stack`` (see :func:`sb3_dbc.make_dmc_env`),
        ``DictFrameStackReplayBuffer`` for such an env's Dict observations with one image key
        (``make_dmc_env(proprio=True)``), else SB3's choice (``DictReplayBuffer`` for other Dict observations)
    :param replay_buffer_kwargs: replay buffer keyword arguments
    :param optimize_memory_usage: SB3's memory-efficient replay buffer variant
    :param n_steps: n-step returns (SB3 meaning)
    :param ent_coef: entropy coefficient, ``"auto_<init>"`` to learn it (init 0.1 as in the DBC authors' code)
    :param target_update_interval: update the targets every this many gradient steps (global count)
    :param target_entropy: target entropy (``"auto"``: ``-dim(A)``)
    :param use_sde: gSDE exploration
    :param sde_sample_freq: gSDE noise resampling frequency
    :param use_sde_at_warmup: gSDE during warm-up
    :param stats_window_size: rollout logging window
    :param tensorboard_log: tensorboard log folder
    :param policy_kwargs: policy keyword arguments (``net_arch``, ``features_extractor_kwargs``, ``log_std_bounds``, ...)
    :param verbose: verbosity
    :param seed: random seed
    :param device: ``"cpu"``, ``"cuda"``, ``"auto"``
    :param _init_setup_model: build the networks now

    .. rubric:: Schedule

    :param encoder_tau: Polyak rate of the target encoder
    :param actor_update_freq: update the actor and entropy coefficient every this many gradient steps
    :param initial_update_burst: extra gradient steps done once, in the first ``train()`` call (the first learning
        step, after ``learning_starts`` random steps), on top of its ``gradient_steps``; the model remembers that it
        has burst, across ``learn`` calls and save/load. The DBC authors' train.py does ``init_steps`` (1000) updates
        at its first learning step and one per step after: ``learning_starts=1000, initial_update_burst=999``
        reproduces that. Default 0 (off): 1000 updates of a pixel model are minutes on a CPU, a large share of a
        short run spent on the first 1000 random transitions, and the default keeps SB3's schedule (one update per
        step from the start), which every measured result here used

    .. rubric:: Optimizer groups

    One optimizer per group of :data:`~sb3_dbc.objective_sac.optimizers.OPTIMIZER_GROUPS`, each with its own
    learning rate and Adam betas.

    :param actor_lr: actor learning rate (``None``: ``learning_rate``)
    :param critic_lr: critic (Q heads + encoder, TD loss) learning rate (``None``: ``learning_rate``)
    :param encoder_lr: encoder (auxiliary loss) learning rate (``None``: ``learning_rate``)
    :param dynamics_lr: learning rate of the objective's own networks (DBC's dynamics model and reward decoder, a
        decoder, a predictor...; ``None``: ``learning_rate``)
    :param ent_coef_lr: entropy coefficient learning rate
    :param actor_betas: Adam betas of the actor optimizer
    :param critic_betas: Adam betas of the critic optimizer
    :param encoder_betas: Adam betas of the encoder optimizer
    :param dynamics_betas: Adam betas of the objective's optimizer
    :param ent_coef_betas: Adam betas of the entropy coefficient optimizer
    :param ent_coef_loss_on: what the learned entropy coefficient's loss multiplies: ``"log_ent_coef"`` (SB3's,
        ``-log(alpha) * (log_prob + target_entropy)``) or ``"ent_coef"`` (the DBC and DrQ authors',
        ``alpha * (-log_prob - target_entropy)``). Both move alpha the same way; their gradients with respect to
        log(alpha) differ by the factor alpha, which Adam's normalisation absorbs only while alpha changes slowly
    :param dynamics_weight_decay: weight decay of the objective's optimizer (the other optimizers take
        ``weight_decay`` from ``policy_kwargs['optimizer_kwargs']`` if given)

    .. rubric:: Compute

    :param update_order: ``"fused"`` (one conv pass per batch) or ``"sequential"`` (the DBC authors' evaluation order)
    :param precision: ``"float32"``, ``"bf16"`` (the gradient step's convolutions and the latent heads' Linear in
        bfloat16; every other layer, the losses, weights and optimizer states in float32; refused where the device
        has no native bfloat16) or ``"auto"`` (bf16 where the device supports it, else float32); ``predict`` and
        evaluation always run in float32

    .. rubric:: Objective

    :param objective: the auxiliary objective (not with a subclass that names its own)
    :param objective_kwargs: its keyword arguments

    .. rubric:: Augmentation

    :param augmentation: an augmentation of the sampled batch's images, ``None`` (off) or a key of
        :data:`~sb3_dbc.common.augmentation.AUGMENTATIONS`: ``"shift"``, DrQ's random shift (Kostrikov et al. 2020:
        replicate-pad by ``pad`` pixels and crop back at a random integer offset, one per sample, shared by its
        stacked frames). The observations and the next observations are shifted independently, on the raw (uint8)
        tensors, before the encoder sees them; the same augmented batch feeds the critic, the objective and the
        actor. Image observations, or the image keys of a Dict (each key its own shifts; vector keys never); torch's
        RNG, so ``seed`` reproduces it
    :param augmentation_kwargs: its options (``"shift"``: ``{"pad": 4, "target_copies": 1, "q_copies": 1}``).
        ``target_copies`` (DrQ's K) and ``q_copies`` (M) average over several augmented copies as DrQ does: the TD
        target is the mean of the targets of K shifted copies of the next observations, the critic loss the sum of
        the losses of M shifted copies of the observations; the objective and the actor read the first copy.
        DrQ as published: K = M = 2 (``zoo_configs/drq.yml``); 1 and 1 (the default) is one augmented copy (RAD)
    :param method_options: a subclass's own keyword-only arguments (the options of the objective it names), passed
        on by its ``__init__`` and kept as attributes; any other keyword is refused
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "CnnPolicy": CnnPolicy,
        "MlpPolicy": MlpPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    policy: ObjectiveSACPolicy
    actor: ObjectiveSACActor
    #: The objective a subclass trains (``None``: the ``objective`` argument picks it).
    objective_class: ClassVar[type[AuxiliaryObjective] | None] = None

    def __init__(
        self,
        policy: str | type[ObjectiveSACPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-3,
        buffer_size: int = 1_000_000,
        learning_starts: int = 1000,
        batch_size: int = 128,
        tau: float = 0.01,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        ent_coef: str | float = "auto_0.1",
        target_update_interval: int = 2,
        target_entropy: str | float = "auto",
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        use_sde_at_warmup: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
        *,
        # Schedule
        encoder_tau: float = 0.05,
        actor_update_freq: int = 2,
        initial_update_burst: int = 0,
        # Optimizer groups
        actor_lr: float | Schedule | None = None,
        critic_lr: float | Schedule | None = None,
        encoder_lr: float | Schedule | None = None,
        dynamics_lr: float | Schedule | None = None,
        ent_coef_lr: float | Schedule = 1e-4,
        actor_betas: tuple[float, float] = (0.9, 0.999),
        critic_betas: tuple[float, float] = (0.9, 0.999),
        encoder_betas: tuple[float, float] = (0.9, 0.999),
        dynamics_betas: tuple[float, float] = (0.9, 0.999),
        ent_coef_betas: tuple[float, float] = (0.5, 0.999),
        ent_coef_loss_on: str = "log_ent_coef",
        dynamics_weight_decay: float = 1e-7,
        # Compute
        update_order: str = "fused",
        precision: str = "float32",
        # Objective
        objective: str | type[AuxiliaryObjective] | None = None,
        objective_kwargs: dict[str, Any] | None = None,
        # Augmentation
        augmentation: str | None = None,
        augmentation_kwargs: dict[str, Any] | None = None,
        **method_options: Any,
    ):
        set_method_options(self, method_options)
        # tensorboard is an extra: say so now, not with SB3's AssertionError when learn() starts.
        require_tensorboard(tensorboard_log)
        # Saved with the model: which class saved it (load checks it), whether the zip holds the optimizer states
        # (save(include_optimizers=False)), whether they are fresh ones after loading a zip without them (learn
        # warns), whether freeze_encoder froze the encoder (load re-applies it).
        setattr(self, SAVED_CLASS_KEY, class_path(type(self)))
        self._optimizers_saved = True
        self._optimizers_fresh = False
        self.encoder_frozen = False
        policy_kwargs = dict(policy_kwargs or {})
        self.objective, self.objective_kwargs = choose_objective(type(self), objective, objective_kwargs, policy_kwargs)
        self.encoder_tau = encoder_tau
        self.actor_update_freq = actor_update_freq
        self.actor_lr, self.critic_lr, self.encoder_lr, self.dynamics_lr = actor_lr, critic_lr, encoder_lr, dynamics_lr
        self.ent_coef_lr = ent_coef_lr
        self.actor_betas, self.critic_betas, self.encoder_betas = actor_betas, critic_betas, encoder_betas
        self.dynamics_betas, self.ent_coef_betas = dynamics_betas, ent_coef_betas
        self.ent_coef_loss_on = ent_coef_loss_on
        self.dynamics_weight_decay = dynamics_weight_decay
        self.update_order = update_order
        self.precision = precision
        self.augmentation = augmentation
        self.augmentation_kwargs = check_augmentation(augmentation, augmentation_kwargs)
        self.initial_update_burst = check_int("initial_update_burst", initial_update_burst, 0, why=" (0: off)")
        self._initial_burst_done = False  # saved with the model: a loaded model never bursts again
        # SB3 falls back to the CPU without a word where CUDA is asked for and missing: say so, once.
        check_precision(precision, resolve_device(device))
        scaffold = dict(batch_size=batch_size, tau=tau, gamma=gamma, learning_rate=learning_rate, ent_coef=ent_coef)
        check_arguments(self, env, target_update_interval, policy_kwargs, ObjectiveSAC.__init__, **scaffold)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            ent_coef=ent_coef,
            target_update_interval=target_update_interval,
            target_entropy=target_entropy,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            use_sde_at_warmup=use_sde_at_warmup,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------------------------------------------------
    # Construction
    # ------------------------------------------------------------------------------------------------------------

    def _objective_kwargs(self) -> dict[str, Any]:
        """The objective's keyword arguments: ``objective_kwargs``, or a method's own options (the keyword-only
        arguments of its ``__init__``, :func:`~sb3_dbc.objective_sac.arguments.method_option_names`); a method
        whose options are not the objective's own (a renamed one, a value derived from another) overrides this."""
        if self.objective_class is None:
            return dict(self.objective_kwargs)
        return {name: getattr(self, name) for name in method_option_names(type(self))}

    def _setup_model(self) -> None:
        if self.objective is None:
            raise ValueError(
                f"{type(self).__name__} needs an objective: objective=<one of {', '.join(OBJECTIVES)}, 'module:Class' "
                "or an AuxiliaryObjective subclass>"
            )
        if self.augmentation is not None and not self._augmented_keys():
            raise ValueError(
                f"augmentation={self.augmentation!r} shifts images: it needs (channels, height, width) image "
                f"observations (or a Dict with an image key), got {self.observation_space}; use augmentation=None "
                "for state vectors"
            )
        self._maybe_use_frame_stack_buffer()
        self._input_dtype = th.float32  # bfloat16 inside a bf16 train() call
        objective_kwargs = self._objective_kwargs()
        if "discount" in inspect.signature(self.objective.__init__).parameters:
            objective_kwargs.setdefault("discount", self.gamma)
        # The objective is built inside the policy (so its state dict holds it) but configured here; the user's
        # policy_kwargs stay as given, so that is what gets saved.
        user_policy_kwargs = self.policy_kwargs
        self.policy_kwargs = {
            **user_policy_kwargs,
            "aux_objective_class": self.objective,
            "aux_objective_kwargs": objective_kwargs,
        }
        try:
            super()._setup_model()  # replay buffer, policy, aliases, entropy coefficient
        finally:
            self.policy_kwargs = user_policy_kwargs
        self._setup_optimizers()

    def _maybe_use_frame_stack_buffer(self) -> None:
        """Pick FrameStackReplayBuffer (each frame stored once) for the frame-stacked pixel envs of make_dmc_env."""
        if self.replay_buffer_class is not None or self.env is None or self.n_steps > 1 or self.optimize_memory_usage:
            return
        detected: dict[str, Any] = {}
        if isinstance(self.observation_space, spaces.Dict):
            # make_dmc_env(proprio=True): the frame stack of the (one) image key stored once, the other keys as SB3 does.
            keys = self._augmented_keys()
            layout = frame_stack_from_env(self.env, key=keys[0]) if len(keys) == 1 else None
            if layout is None:
                return
            self.replay_buffer_class = DictFrameStackReplayBuffer
            detected["frame_key"] = keys[0]
        else:
            if not is_image_space(self.observation_space, check_channels=False):
                return
            layout = frame_stack_from_env(self.env)
            if layout is None:
                return
            self.replay_buffer_class = FrameStackReplayBuffer
        detected.update(frame_stack=layout[0], frame_channels=layout[1])
        self.replay_buffer_kwargs = {**detected, **self.replay_buffer_kwargs}

    def _setup_optimizers(self) -> None:
        """One optimizer per group of :data:`~sb3_dbc.objective_sac.optimizers.OPTIMIZER_GROUPS`."""
        build_optimizers(self)

    def _optimizers(self) -> dict[str, th.optim.Optimizer]:
        return model_optimizers(self)

    def _update_learning_rates(self) -> None:
        progress = self._current_progress_remaining
        schedules = group_schedules(self)
        self.logger.record("train/learning_rate", self.lr_schedule(progress))
        for group, optimizer in self._optimizers().items():
            update_learning_rate(optimizer, schedules[group](progress))

    # ------------------------------------------------------------------------------------------------------------
    # Learning and saving
    # ------------------------------------------------------------------------------------------------------------

    def learn(
        self: SelfObjectiveSAC,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfObjectiveSAC:
        """SB3's ``learn``; the tensorboard run is named after the class unless ``tb_log_name`` is given.

        :param total_timesteps: agent steps to train for (added to ``num_timesteps`` when ``reset_num_timesteps`` is
            ``False``); an integer >= 0 (a float with an integer value, ``1e5``, is taken as that integer)
        :param callback: SB3 callback(s) called at every step
        :param log_interval: episodes between log lines
        :param tb_log_name: the tensorboard run's name (``None``: the class name)
        :param reset_num_timesteps: start the step counter (and the tensorboard run) anew
        :param progress_bar: show a progress bar
        :return: the trained model
        :raises ValueError: ``total_timesteps`` is not an integer >= 0 (SB3 itself silently does nothing for a
            negative one and fails inside its loop for a string)
        """
        if isinstance(total_timesteps, float) and total_timesteps.is_integer():
            total_timesteps = int(total_timesteps)  # learn(1e5), as SB3 accepts it
        total_timesteps = check_int("total_timesteps", total_timesteps, minimum=0, why=" (agent steps to train for)")
        if self._optimizers_fresh:
            warnings.warn(
                f"This {type(self).__name__} was loaded from a zip saved with include_optimizers=False: training "
                "continues with fresh optimizers (Adam's moment estimates start from zero), so it does not continue "
                "the saved run exactly",
                UserWarning,
                stacklevel=2,
            )
            self._optimizers_fresh = False
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=type(self).__name__ if tb_log_name is None else tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
        include_optimizers: bool = True,
    ) -> None:
        """SB3's ``save``; ``include_optimizers=False`` leaves out the optimizer states, for sharing a model.

        The states are most of a pixel model's zip (75 of the 122 MB of a default DBCSAC). A zip without them loads
        as any other and predicts the same; ``learn`` after loading it warns once and trains with fresh optimizers.

        :param path: the file (``.zip`` is appended if missing) or a file object
        :param exclude: attributes to leave out besides the default ones (SB3's meaning)
        :param include: attributes to save although excluded by default (SB3's meaning)
        :param include_optimizers: save every optimizer's state (default), as needed to continue training exactly
        """
        self._optimizers_saved = check_bool("include_optimizers", include_optimizers)
        try:
            super().save(path, exclude=exclude, include=include)
        finally:
            self._optimizers_saved = True

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfObjectiveSAC],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfObjectiveSAC:
        """SB3's ``load``, after checking that the file is a whole model zip saved by this class (or by a class it
        derives from that trains the same objective); re-freezes an encoder that was frozen when saved.

        :param path: the file (with or without ``.zip``) or a file object
        :param env: the environment to continue on (``None``: predict only, or the saved one)
        :param device: ``"cpu"``, ``"cuda"``, ``"auto"``
        :param custom_objects: saved attributes to replace instead of unpickling them (SB3's meaning)
        :param print_system_info: print the saving and the current system's versions
        :param force_reset: reset the env before training
        :param kwargs: attributes to change on the loaded model
        :raises ValueError: the file is truncated, corrupt or not a model zip; or another algorithm (SB3's SAC, a
            sibling method such as EncoderSAC for DBCSAC) saved it: the message names it and the class to use
        """
        data, path = read_saved_data(path)
        check_saved_class(cls, data, path, ObjectiveSACPolicy, ObjectiveSAC)
        try:
            model = super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)
        except (ValueError, RuntimeError, *CORRUPT_ERRORS) as error:
            # A damaged .pth inside a readable zip: a CRC or decompression error, or torch's own zip reader failing.
            corrupt = isinstance(error, CORRUPT_ERRORS) or isinstance(error.__cause__, CORRUPT_ERRORS)
            if not (corrupt or "PytorchStreamReader" in str(error)):
                raise
            raise ValueError(f"Cannot load {describe(path)}: the file is corrupt ({error.__cause__ or error})") from error
        setattr(model, SAVED_CLASS_KEY, class_path(cls))  # a subclass that loaded its parent's zip saves as itself
        if not model._optimizers_saved:
            model._optimizers_saved = True  # its next save writes the (fresh) optimizer states
            model._optimizers_fresh = True
        if model.encoder_frozen:
            freeze_encoder(model)
        return model

    @classmethod
    def from_exported(
        cls: type[SelfObjectiveSAC],
        folder: str | pathlib.Path,
        env: GymEnv,
        replay_buffer: ReplayBuffer | None = None,
        **kwargs: Any,
    ) -> SelfObjectiveSAC:
        """Continue training a folder written by :func:`sb3_dbc.export_policy` (no pickle is read): fresh optimizers,
        and an empty replay buffer or ``replay_buffer``; see :func:`sb3_dbc.sharing.model_from_exported`.

        :param folder: the exported folder, or ``"hf://ORG/NAME[@REVISION]"`` (downloaded from the Hugging Face Hub,
            then checked the same way; the ``hub`` extra)
        :param env: the environment to train on
        :param replay_buffer: transitions to start from (``None``: an empty buffer)
        :param kwargs: ``extra_classes`` and constructor arguments that replace the exported ones
        :return: the model
        """
        from sb3_dbc.sharing.loading import model_from_exported  # noqa: PLC0415  (sharing imports the algorithms)

        return model_from_exported(cls, folder, env, replay_buffer, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_lr_schedules", "_built_lr_schedule", "_input_dtype"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, torch_variables = super()._get_torch_save_params()
        state_dicts = saved_optimizer_states(self, state_dicts)
        if not self._optimizers_saved:
            # save(include_optimizers=False), or loading a zip written so: the networks and variables only.
            state_dicts = [name for name in state_dicts if not isinstance(recursive_getattr(self, name), th.optim.Optimizer)]
        return state_dicts, torch_variables

"""ObjectiveSAC's training: ``train()`` and the gradient step, in the two orders of ``update_order``.

Each order is one method that reads top to bottom, as DrQ-v2's ``update``: :meth:`GradientStep._fused_step` and
:meth:`GradientStep._sequential_step`. Both take the same steps, in the same order:

1. the batch, augmented (:meth:`~GradientStep._augmented_batch`);
2. critic: the soft TD target from the next observations (no gradient), the TD loss on the observations; the critic
   optimizer steps the Q heads and the encoder;
3. objective: its loss on a :class:`~sb3_dbc.objectives.LatentBatch`; the encoder and the objective's optimizers step;
4. every ``actor_update_freq`` updates: the actor and the entropy coefficient, on detached trunk features;
5. every ``target_update_interval`` updates: the targets (:meth:`~GradientStep._update_targets`).

They differ in where the encoder is evaluated: ``"fused"`` makes one conv pass over the observations for the critic,
the objective and the actor, and takes the critic's and the objective's gradients from it, kept apart for their
optimizers; ``"sequential"`` (the DBC authors' order) encodes the observations again after the critic step for the
objective, and again after the encoder step for the actor.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.type_aliases import PyTorchObs, ReplayBufferSamples
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from sb3_dbc.common.augmentation import augment
from sb3_dbc.common.precision import autocast, uses_bf16
from sb3_dbc.objectives import LatentBatch


@dataclass
class AugmentedBatch:
    """A sampled batch's observations as the encoder reads them: augmented (``augmentation``; ``copies`` of each,
    stacked along the batch axis: DrQ's M for the observations, K for the next observations) and preprocessed.

    :param observations: ``q_copies`` copies of the observations, (M * B, ...)
    :param next_observations: ``target_copies`` copies of the next observations, (K * B, ...)
    :param q_copies: M
    :param target_copies: K
    :param batch_size: B
    :param discounts: the batch's discounts (n-step returns) or ``gamma``
    """

    observations: PyTorchObs
    next_observations: PyTorchObs
    q_copies: int
    target_copies: int
    batch_size: int
    discounts: th.Tensor | float

    def first(self, stacked: Any) -> Any:
        """The first copy of a tensor (or Dict of them) computed from :attr:`observations` or
        :attr:`next_observations`: the copy the objective and the actor read."""
        return _first(stacked, self.batch_size)


class GradientStep:
    """``train()`` and the gradient step of :class:`~sb3_dbc.ObjectiveSAC` (mixed into it; see the module)."""

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rates()
        logs: dict[str, list[th.Tensor]] = defaultdict(list)
        self._input_dtype = th.bfloat16 if uses_bf16(self.precision, self.device) else th.float32
        if not self._initial_burst_done:
            # The authors' burst of updates at the first learning step (initial_update_burst, once per model).
            gradient_steps += self.initial_update_burst
            self._initial_burst_done = True
        for _ in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            for key, value in self._gradient_step(replay_data).items():
                logs[key].append(value)
            self._n_updates += 1  # the global counter behind the actor and target schedules
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for key, values in logs.items():  # one device sync per key and train() call
            self.logger.record(f"train/{key}", th.stack(values).mean().item())

    def _gradient_step(self, data: ReplayBufferSamples) -> dict[str, th.Tensor]:
        """One update in ``update_order``; returns the metrics to log (detached scalars)."""
        if self.use_sde:
            self.actor.reset_noise()
        if self.update_order == "fused":
            return self._fused_step(data)
        return self._sequential_step(data)

    def _fused_step(self, data: ReplayBufferSamples) -> dict[str, th.Tensor]:
        """One conv pass over the observations (with gradient) and two over the next observations (online and target
        encoder, no gradient). The critic's and the objective's gradients both come from that pass, kept apart for
        their optimizers: the objective's gradient and its transition target come from the pre-critic-step encoder,
        and the actor reads the pre-step conv features (its heads are current)."""
        step, encoder, ent_coef = self._n_updates, self.policy.encoder, self._ent_coef()
        batch = self._augmented_batch(data)

        # Critic: the TD target, then the TD loss of the M copies of the observations.
        with th.no_grad():
            all_next_h = self._trunk(encoder, batch.next_observations)  # the actor's next action, the transition target
            all_target_next_z = self._target_latent(batch.next_observations)
            target_q = self._soft_td_target(
                data, all_next_h, all_target_next_z, ent_coef, batch.discounts, batch.target_copies
            )
        all_h = self._trunk(encoder, batch.observations)  # (M * B, trunk_dim), the only pass with gradient
        all_z = encoder.head(all_h)
        critic_loss = self._critic_loss(all_z, data.actions, target_q, batch.q_copies)

        # Objective: on the first copy, from the same pass; then both gradients step their optimizers.
        h, z = batch.first(all_h), batch.first(all_z)
        with th.no_grad():
            next_z = encoder.head(batch.first(all_next_h))
        latents = self._latent_batch(
            data, batch.first(batch.observations), z, next_z, batch.first(all_target_next_z), batch.discounts
        )
        aux = self._objective_step(latents)
        self._critic_and_encoder_steps(critic_loss, aux["loss"])
        metrics = _step_metrics(aux, critic_loss, ent_coef, z)

        # Actor and entropy coefficient, on the same (detached) conv features.
        if step % self.actor_update_freq == 0:
            metrics.update(self._update_actor_and_alpha(h.detach()))
        if step % self.target_update_interval == 0:
            self._update_targets()
        return metrics

    def _sequential_step(self, data: ReplayBufferSamples) -> dict[str, th.Tensor]:
        """The DBC authors' order: each loss at the parameters their code evaluates it at (three conv passes over the
        observations and three over the next observations; two of each with an objective that trains nothing). With
        no objective this is DrQ's order too: the actor reads the observations encoded after the critic step."""
        step, encoder, ent_coef = self._n_updates, self.policy.encoder, self._ent_coef()
        batch = self._augmented_batch(data)
        obs, next_obs = batch.first(batch.observations), batch.first(batch.next_observations)

        # Critic: the TD target, then the TD loss of the M copies of the observations; the critic optimizer steps.
        with th.no_grad():
            all_next_h = self._trunk(encoder, batch.next_observations)
            all_target_next_z = self._target_latent(batch.next_observations)
            target_q = self._soft_td_target(
                data, all_next_h, all_target_next_z, ent_coef, batch.discounts, batch.target_copies
            )
        all_z = encoder.head(self._trunk(encoder, batch.observations))
        critic_loss = self._critic_loss(all_z, data.actions, target_q, batch.q_copies)
        self._step(critic_loss, [self.critic.optimizer])

        # Objective: the observations encoded again after the critic step (with gradient), the next observations as
        # the transition target; the encoder and the objective's optimizers step. An objective that trains nothing
        # (EncoderSAC's, DrQ's) has nothing to read: its two conv passes are skipped.
        if self.policy.aux_objective.trains_encoder:
            h = self._trunk(encoder, obs)
            with th.no_grad():
                next_z = encoder.head(self._trunk(encoder, next_obs))
            latents = self._latent_batch(data, obs, encoder.head(h), next_z, batch.first(all_target_next_z), batch.discounts)
            aux = self._objective_step(latents)
            self._step(aux["loss"], [self.policy.encoder_optimizer, self.policy.aux_optimizer])
        else:
            aux = {}
        metrics = _step_metrics(aux, critic_loss, ent_coef, batch.first(all_z))

        # Actor and entropy coefficient, on the convs after the encoder step.
        if step % self.actor_update_freq == 0:
            with th.no_grad():
                h = self._trunk(encoder, obs)
            metrics.update(self._update_actor_and_alpha(h))
        if step % self.target_update_interval == 0:
            self._update_targets()
        return metrics

    # --- The batch ---

    def _augmented_batch(self, data: ReplayBufferSamples) -> AugmentedBatch:
        """The batch's observations augmented (on the raw uint8 images: integer shifts are exact there, and a quarter
        of float32's memory traffic), all copies stacked so that each conv pass reads them together, preprocessed."""
        q_copies, target_copies = self._augmented_copies()
        observations, next_observations = data.observations, data.next_observations
        if self.augmentation is not None:
            # The first copy of each is drawn first, so one copy of each draws the random shifts it always did.
            obs_copies = [self._augment(observations)]
            next_copies = [self._augment(next_observations)]
            obs_copies += [self._augment(observations) for _ in range(q_copies - 1)]
            next_copies += [self._augment(next_observations) for _ in range(target_copies - 1)]
            observations, next_observations = _concat(obs_copies), _concat(next_copies)
        return AugmentedBatch(
            observations=self.policy.preprocess(observations, self._input_dtype),
            next_observations=self.policy.preprocess(next_observations, self._input_dtype),
            q_copies=q_copies,
            target_copies=target_copies,
            batch_size=data.actions.shape[0],
            discounts=data.discounts if data.discounts is not None else self.gamma,
        )

    def _augmented_copies(self) -> tuple[int, int]:
        """DrQ's M and K: augmented copies of the observations (critic loss) and next observations (TD target)."""
        if self.augmentation is None:
            return 1, 1
        # .get: augmentation_kwargs without these options (as a zip may hold them) mean one copy of each.
        return self.augmentation_kwargs.get("q_copies", 1), self.augmentation_kwargs.get("target_copies", 1)

    def _augmented_keys(self) -> list[str | None]:
        """What ``augmentation`` shifts: ``[None]`` (the observation) for image observations, the image keys of a
        Dict observation (vector keys are never augmented), ``[]`` for anything else."""
        space = self.observation_space
        if isinstance(space, spaces.Dict):
            return [
                key for key, sub in space.spaces.items() if is_image_space(sub, check_channels=False, normalized_image=True)
            ]
        return [None] if is_image_space(space, check_channels=False, normalized_image=True) else []

    def _augment(self, observations: PyTorchObs) -> PyTorchObs:
        if not isinstance(observations, dict):
            return augment(observations, self.augmentation, self.augmentation_kwargs)
        keys = self._augmented_keys()  # each image key gets its own random shifts
        return {
            key: augment(value, self.augmentation, self.augmentation_kwargs) if key in keys else value
            for key, value in observations.items()
        }

    # --- Encoder ---

    def _trunk(self, encoder: Any, observations: PyTorchObs) -> th.Tensor:
        """The conv trunk's features. With ``precision="bf16"`` the convolutions (most of an update's arithmetic) run
        under bfloat16 autocast and the features stay bfloat16: the latent heads run their wide Linear in bfloat16
        and everything after it (LayerNorm, MLPs, objectives, losses) in float32."""
        if self._input_dtype == th.float32:
            return encoder.trunk(observations)
        with autocast(self.device, True):
            return encoder.trunk(observations)

    def _target_latent(self, observations: PyTorchObs) -> th.Tensor:
        """The target encoder's latent (the target Q heads read it)."""
        target = self.policy.target_encoder
        return target.head(self._trunk(target, observations))

    # --- Critic ---

    def _ent_coef(self) -> th.Tensor:
        return th.exp(self.log_ent_coef.detach()) if self.ent_coef_optimizer is not None else self.ent_coef_tensor

    def _soft_td_target(
        self,
        data: ReplayBufferSamples,
        next_h: th.Tensor,
        target_next_z: th.Tensor,
        ent_coef: th.Tensor,
        discounts: th.Tensor | float,
        copies: int = 1,
    ) -> th.Tensor:
        """``r + (1 - done) * gamma * (min_k Qbar_k(zbar', a') - alpha * log pi(a' | s'))``, ``a' ~ pi(s')``; with
        ``copies`` (K) augmented copies of the next observations stacked in ``next_h``, the mean of their K targets
        (DrQ's target averaging)."""
        next_actions, next_log_prob = self.actor.action_log_prob_from_trunk(next_h)
        next_q = self.policy.q_values(self.critic_target, target_next_z, next_actions).min(dim=1, keepdim=True).values
        next_q = next_q - ent_coef * next_log_prob.reshape(-1, 1)
        if copies > 1:
            # The mean of the K targets r + (1 - done) gamma V_k is r + (1 - done) gamma mean_k V_k.
            next_q = next_q.reshape(copies, -1, 1).mean(dim=0)
        return data.rewards + (1 - data.dones) * discounts * next_q

    def _critic_loss(self, z: th.Tensor, actions: th.Tensor, target_q: th.Tensor, copies: int = 1) -> th.Tensor:
        """SB3's 0.5 * sum of the Q heads' MSEs (the authors sum without 0.5: a constant factor that Adam removes);
        with ``copies`` (M) augmented copies of the observations stacked in ``z``, the sum of their M losses against
        the one target (DrQ's critic loss)."""
        if copies > 1:
            actions, target_q = actions.repeat(copies, 1), target_q.repeat(copies, 1)
        current_q = self.policy.q_values(self.critic, z, actions)  # (M * B, n_critics)
        loss = 0.5 * sum(F.mse_loss(current_q[:, k : k + 1], target_q) for k in range(current_q.shape[1]))
        # The MSE over M * B rows is the mean of the M copies' MSEs: M times it is their sum.
        return loss * copies if copies > 1 else loss  # type: ignore[return-value]

    # --- Objective ---

    def _latent_batch(self, data, obs, z, next_z, target_next_z, discounts) -> LatentBatch:
        return LatentBatch(z, next_z, target_next_z, data.actions, data.rewards, data.dones, discounts, observations=obs)

    def _objective_step(self, batch: LatentBatch) -> dict[str, th.Tensor]:
        """The objective's losses; under ``precision="bf16"``, its forward runs under bfloat16 autocast only if the
        objective allows it (``bf16_autocast``, e.g. the reconstruction decoder's deconvolutions)."""
        objective = self.policy.aux_objective
        if self._input_dtype == th.float32 or not objective.bf16_autocast:
            return objective(batch)
        with autocast(self.device, True):
            return objective(batch)

    # --- Optimizer steps ---

    @staticmethod
    def _step(loss: th.Tensor, optimizers: list[th.optim.Optimizer | None]) -> None:
        if not loss.requires_grad:
            return  # a constant loss (no auxiliary objective, update_order="sequential"): nothing to step
        active = [opt for opt in optimizers if opt is not None]
        for opt in active:
            opt.zero_grad()
        loss.backward()
        for opt in active:
            opt.step()

    def _critic_and_encoder_steps(self, critic_loss: th.Tensor, aux_loss: th.Tensor) -> None:
        """Both gradients from one forward pass, kept apart: the critic optimizer steps the Q heads and encoder with
        the TD gradient, then the encoder and dynamics optimizers step with the auxiliary gradient (skipped when the
        auxiliary loss carries no gradient)."""
        if not aux_loss.requires_grad:
            # A constant auxiliary loss has no gradient: only the critic (Q heads and encoder) learns.
            self._step(critic_loss, [self.critic.optimizer])
            return
        encoder_params = list(self.policy.encoder.parameters())
        optimizers = [self.critic.optimizer, self.policy.encoder_optimizer, self.policy.aux_optimizer]
        for opt in optimizers:
            if opt is not None:
                opt.zero_grad()
        aux_loss.backward(retain_graph=True)
        aux_grads = [p.grad for p in encoder_params]
        for p in encoder_params:
            p.grad = None
        critic_loss.backward()
        self.critic.optimizer.step()
        for p, grad in zip(encoder_params, aux_grads, strict=True):
            p.grad = grad
        self.policy.encoder_optimizer.step()
        if self.policy.aux_optimizer is not None:
            self.policy.aux_optimizer.step()

    # --- Actor and entropy coefficient ---

    def _update_actor_and_alpha(self, h: th.Tensor) -> dict[str, th.Tensor]:
        """SAC's actor and temperature losses on detached trunk features ``h`` (the encoder gets no gradient)."""
        ent_coef = self._ent_coef()
        actions_pi, log_prob = self.actor.action_log_prob_from_trunk(h)
        log_prob = log_prob.reshape(-1, 1)
        with th.no_grad():
            z = self.policy.encoder.head(h)  # the critic's latent, as in critic(obs, pi, detach_encoder=True)
        # Gradient to the actions only: the critic's weights need none here.
        self.critic.requires_grad_(False)
        try:
            min_q = self.policy.q_values(self.critic, z, actions_pi).min(dim=1, keepdim=True).values
        finally:
            self.critic.requires_grad_(True)
        actor_loss = (ent_coef * log_prob - min_q).mean()
        self._step(actor_loss, [self.actor.optimizer])
        metrics = {"actor_loss": actor_loss.detach(), "entropy": -log_prob.detach().mean()}
        if self.ent_coef_optimizer is not None:
            entropy_gap = (log_prob + self.target_entropy).detach()  # type: ignore[operator]
            if self.ent_coef_loss_on == "ent_coef":  # the DBC and DrQ authors': alpha * (-log_prob - target)
                ent_coef_loss = -(th.exp(self.log_ent_coef) * entropy_gap).mean()  # type: ignore[arg-type]
            else:  # SB3's
                ent_coef_loss = -(self.log_ent_coef * entropy_gap).mean()
            self._step(ent_coef_loss, [self.ent_coef_optimizer])
            metrics["ent_coef_loss"] = ent_coef_loss.detach()
        return metrics

    # --- Targets ---

    def _update_targets(self) -> None:
        """Q heads -> target with ``tau``, encoder -> target encoder with ``encoder_tau``, and the objective's own
        targets (:meth:`~sb3_dbc.objectives.AuxiliaryObjective.update_targets`)."""
        q_heads = [p for name, p in self.critic.named_parameters() if not name.startswith("features_extractor.")]
        q_heads_target = [p for name, p in self.critic_target.named_parameters() if not name.startswith("features_extractor.")]
        polyak_update(q_heads, q_heads_target, self.tau)
        polyak_update(self.policy.encoder.parameters(), self.policy.target_encoder.parameters(), self.encoder_tau)
        polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
        self.policy.aux_objective.update_targets()


def _step_metrics(
    aux: dict[str, th.Tensor], critic_loss: th.Tensor, ent_coef: th.Tensor, z: th.Tensor
) -> dict[str, th.Tensor]:
    """The objective's metrics (all but its ``"loss"``), the critic loss, the entropy coefficient and the mean L1
    norm of the latents ``z`` (B, Z)."""
    metrics = {key: value for key, value in aux.items() if key != "loss"}
    metrics.update(critic_loss=critic_loss.detach(), ent_coef=ent_coef.detach().reshape(()))
    metrics["latent_norm"] = z.detach().abs().sum(dim=1).mean()
    return metrics


def _concat(copies: list[PyTorchObs]) -> PyTorchObs:
    """Augmented copies of one batch stacked along the batch axis (each key of a Dict batch on its own)."""
    if len(copies) == 1:
        return copies[0]
    if isinstance(copies[0], dict):
        return {key: th.cat([copy[key] for copy in copies]) for key in copies[0]}  # type: ignore[index]
    return th.cat(copies)  # type: ignore[arg-type]


def _first(stacked: Any, batch_size: int) -> Any:
    """The first ``batch_size`` rows of a tensor (or of each tensor of a Dict): the first of its stacked copies; the
    tensor itself when it holds one copy."""
    if isinstance(stacked, dict):
        return {key: _first(value, batch_size) for key, value in stacked.items()}
    return stacked if stacked.shape[0] == batch_size else stacked[:batch_size]

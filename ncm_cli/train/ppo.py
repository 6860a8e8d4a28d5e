"""PPO (clipped surrogate, CleanRL style), one decision per planning cycle.

The policy (``ncm_cli.train.policy``) is NeuralCoMapping's mGNN + Sinkhorn actor (joint log-prob =
sum over robots of the log-prob of each robot's sampled frontier node), valued by the privileged
map critic, or an ANS network, which values its decisions with its own critic head (``critic``
None here). The functions take a bare NeuralCoMapping ``Actor`` for the policy too. Reading order:
``RolloutBatch.from_episodes`` (values + GAE per episode) -> ``ppo_update`` (epochs x
mini-batches of the clipped losses in ``ppo_losses``).

Decisions differ in size (graphs), so a mini-batch is evaluated in chunks of similar-sized ones padded
together (``chunk_elements`` bounds the padded size of one chunk); the chunks' gradients add
up to the mini-batch gradient exactly, since every loss term is a sum over decisions divided by
the mini-batch size.

``train.device``: the update runs there. The actor, the critic and the optimiser state move to
it for ``ppo_update`` and back to the CPU after, so everything else (rollout weights, critic
values for GAE, checkpoints) only ever sees CPU tensors; the rollout batch stays on the CPU and
each chunk is copied over. Moving a few hundred thousand parameters costs nothing beside an
update of hundreds of decisions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from omegaconf import DictConfig

from ncm_cli import stop
from ncm_cli.errors import NcmError
from ncm_cli.train.batching import chunks
from ncm_cli.train.critic import Critic
from ncm_cli.train.policy import as_policy
from ncm_cli.train.rollout import EpisodeRollout


@dataclass(frozen=True)
class PPOSettings:
    epochs: int
    minibatches: int
    gamma: float
    gae_lambda: float
    gamma_steps: float | None  # None: gamma and gae_lambda per decision; else per this many steps
    clip: float
    clip_value: bool
    ent_coef: float
    vf_coef: float
    max_grad_norm: float
    norm_adv: bool
    target_kl: float | None
    chunk_elements: int
    device: str = "cpu"
    # The power p of ``decision_weights``: long episodes hold most decisions, while the selection
    # score weighs every size bin alike.
    episode_weight_power: float = 0.0

    @staticmethod
    def from_cfg(t: DictConfig) -> "PPOSettings":
        return PPOSettings(
            epochs=int(t.epochs),
            minibatches=int(t.minibatches),
            gamma=float(t.gamma),
            gae_lambda=float(t.gae_lambda),
            gamma_steps=gamma_steps(t),
            clip=float(t.clip),
            clip_value=bool(t.clip_value),
            ent_coef=float(t.ent_coef),
            vf_coef=float(t.vf_coef),
            max_grad_norm=float(t.max_grad_norm),
            norm_adv=bool(t.norm_adv),
            target_kl=None if t.target_kl is None else float(t.target_kl),
            chunk_elements=int(t.chunk_elements),
            # Run configs stored before the key existed trained on the CPU.
            device=learner_device(str(t.get("device", "cpu"))),
            episode_weight_power=episode_weight_power(t),
        )


DEVICES = ("auto", "cpu", "cuda")


def learner_device(name: str) -> str:
    """``train.device``: auto = cuda where torch sees a GPU, else cpu; cuda without one: NcmError."""
    if name not in DEVICES:
        raise NcmError(f"train.device={name!r} is not valid; choose one of: {', '.join(DEVICES)}")
    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise NcmError("train.device=cuda, but torch sees no CUDA GPU here; use train.device=cpu or auto")
    return name


def move_learner(actor: torch.nn.Module, critic: Critic | None, optimizer: torch.optim.Optimizer, device: str) -> None:
    """Actor (the policy's module), critic (if any) and the optimiser's state onto ``device``.
    Between the CPU and a GPU, ``Module.to`` keeps the parameter objects, so the optimiser (and
    the actor's cached weight terms) still hold them; its state is moved by hand, except Adam's
    step counts, which torch keeps on the CPU unless the optimiser is capturable or fused."""
    modules = [m for m in (actor, critic) if m is not None]
    held = [p for module in modules for p in module.parameters()]
    for module in modules:
        module.to(device)
    if any(a is not b for a, b in zip(held, (p for module in modules for p in module.parameters()))):
        raise RuntimeError(f"moving the learner to {device} replaced its parameters; the optimiser would train stale ones")
    for state in optimizer.state.values():
        for key, value in state.items():
            if torch.is_tensor(value) and key != "step":
                state[key] = value.to(device)


def gamma_steps(t: DictConfig) -> float | None:
    """``train.gamma_steps``; run configs stored before the key existed discounted per decision."""
    value = t.get("gamma_steps", None)
    if value is None:
        return None
    if not float(value) > 0:
        raise NcmError(f"train.gamma_steps must be > 0 (null: per decision), got {value}")
    return float(value)


def episode_weight_power(t: DictConfig) -> float:
    """``train.episode_weight``; run configs stored before the key existed weighed every decision alike."""
    value = float(t.get("episode_weight", 0.0))
    if not 0.0 <= value <= 1.0:
        raise NcmError(f"train.episode_weight must be in [0, 1] (0: every decision alike, 1: every episode alike), got {value}")
    return value


def decision_weights(decisions_per_episode: list[int], power: float) -> np.ndarray:
    """One weight per decision, (its episode's decision count) ** -power, scaled to mean 1.

    PPO's loss is a mean over decisions, so a 3,000-step episode of 400 decisions outweighs a
    100-step one of 20 by 20 to 1; power 1 gives every episode the same total weight. Episodes
    without a decision add no records to a batch, so they get no weights either."""
    counts = np.asarray([n for n in decisions_per_episode if n > 0], dtype=np.float64)
    if counts.size == 0:
        return np.zeros(0)
    w = np.repeat(counts ** -power, counts.astype(np.int64))
    return w / w.mean()


def cycle_discounts(gamma: float, lam: float, cycle_steps: np.ndarray, per_steps: float | None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Per-decision gamma and lambda: as given (``per_steps`` None), or raised to the cycle's length
    in units of ``per_steps`` steps, so that the discount counts time rather than decisions."""
    if per_steps is None:
        return np.full(len(cycle_steps), gamma), np.full(len(cycle_steps), lam)
    units = np.asarray(cycle_steps, dtype=np.float64) / per_steps
    return gamma**units, lam**units


def gae(rewards: np.ndarray, values: np.ndarray, bootstrap: float, gamma, lam) -> np.ndarray:
    """Generalised advantage estimates of one episode (``bootstrap``: value after the last step).
    ``gamma`` and ``lam`` are numbers, or (K,) arrays: decision t's own discount (a semi-MDP, whose
    decisions come after cycles of different lengths)."""
    k = len(rewards)
    gamma = np.broadcast_to(np.asarray(gamma, dtype=np.float64), (k,))
    lam = np.broadcast_to(np.asarray(lam, dtype=np.float64), (k,))
    adv = np.zeros(k, dtype=np.float64)
    last = 0.0
    next_value = bootstrap
    for t in range(k - 1, -1, -1):
        delta = rewards[t] + gamma[t] * next_value - values[t]
        last = delta + gamma[t] * lam[t] * last
        adv[t] = last
        next_value = values[t]
    return adv


@dataclass
class RolloutBatch:
    records: list  # the policy's decision records (NeuralCoMapping: graph + action)
    log_probs: torch.Tensor  # (n,) old joint log-probs
    maps: torch.Tensor  # (n, C, S, S) uint8
    scalars: torch.Tensor  # (n, F)
    values: torch.Tensor  # (n,) old values
    advantages: torch.Tensor
    returns: torch.Tensor
    weights: torch.Tensor  # (n,) per decision, mean 1: ``decision_weights`` (all 1 unless train.episode_weight > 0)

    def __len__(self) -> int:
        return len(self.records)

    @staticmethod
    def from_episodes(episodes: list[EpisodeRollout], critic: Critic | None, gamma: float, lam: float,
                      policy=None, gamma_steps: float | None = None, weight_power: float = 0.0
                      ) -> "RolloutBatch":
        """``critic`` values the decisions, or ``policy`` does (one with its own critic; ``critic`` None).
        ``gamma_steps``: gamma and lam apply per this many steps of each decision's cycle.
        ``weight_power``: the power of ``decision_weights``."""
        records, logps, maps, scalars, values, advs = [], [], [], [], [], []
        with torch.no_grad():
            for ep in episodes:
                if ep.decisions == 0:
                    continue
                if critic is None:
                    v = policy.values([*ep.records, ep.final_record])
                else:
                    obs_maps = torch.from_numpy(np.concatenate([ep.maps, ep.final_map[None]]))
                    obs_scalars = torch.from_numpy(np.concatenate([ep.scalars, ep.final_scalars[None]]))
                    v = critic(obs_maps, obs_scalars).double().numpy()
                bootstrap = 0.0 if ep.terminal else float(v[-1])
                g, l = cycle_discounts(gamma, lam, ep.cycle_steps, gamma_steps)
                advs.append(gae(ep.rewards, v[:-1], bootstrap, g, l))
                values.append(v[:-1])
                records += ep.records
                logps.append(ep.log_probs)
                maps.append(ep.maps)
                scalars.append(ep.scalars)
        adv = np.concatenate(advs) if advs else np.zeros(0)
        val = np.concatenate(values) if values else np.zeros(0)
        return RolloutBatch(
            records=records,
            log_probs=torch.from_numpy(np.concatenate(logps) if logps else np.zeros(0)).float(),
            maps=torch.from_numpy(np.concatenate(maps)) if maps else torch.zeros(0, dtype=torch.uint8),
            scalars=torch.from_numpy(np.concatenate(scalars)) if scalars else torch.zeros(0),
            values=torch.from_numpy(val).float(),
            advantages=torch.from_numpy(adv).float(),
            returns=torch.from_numpy(adv + val).float(),
            weights=torch.from_numpy(decision_weights([ep.decisions for ep in episodes], weight_power)).float(),
        )


def ppo_losses(actor, critic: Critic | None, data: RolloutBatch, idx: np.ndarray, adv: torch.Tensor,
               s: PPOSettings, denom: int) -> tuple[torch.Tensor, dict]:
    """Loss of the decisions ``idx`` (summed, divided by ``denom``) and their statistics (sums),
    computed on the device the policy (``actor``: a policy or a NeuralCoMapping ``Actor``) is on.
    The policy and entropy terms are weighed by ``data.weights``; the value loss is not, since
    every decision's value enters the advantages of its episode."""
    policy = as_policy(actor)
    device = next(policy.module.parameters()).device
    new_logp, entropy, value = policy.evaluate([data.records[i] for i in idx], device)
    t = torch.from_numpy(idx)
    adv = adv.to(device)
    logratio = new_logp - data.log_probs[t].to(device)
    ratio = logratio.exp()
    weight = data.weights[t].to(device)
    pg = torch.max(-adv * ratio, -adv * ratio.clamp(1.0 - s.clip, 1.0 + s.clip)) * weight
    if value is None:
        value = critic(data.maps[t].to(device), data.scalars[t].to(device))
    ret = data.returns[t].to(device)
    v_loss = (value - ret) ** 2
    if s.clip_value:
        old = data.values[t].to(device)
        clipped = old + (value - old).clamp(-s.clip, s.clip)
        v_loss = torch.max(v_loss, (clipped - ret) ** 2)
    v_loss = 0.5 * v_loss
    loss = (pg.sum() - s.ent_coef * (entropy * weight).sum() + s.vf_coef * v_loss.sum()) / denom
    with torch.no_grad():
        stats = {
            "pg_loss": float(pg.sum()),
            "v_loss": float(v_loss.sum()),
            "entropy": float(entropy.sum()),
            "approx_kl": float(((ratio - 1.0) - logratio).sum()),
            "clipfrac": float(((ratio - 1.0).abs() > s.clip).float().sum()),
        }
    return loss, stats


def minibatch_advantages(data: RolloutBatch, mb: np.ndarray, s: PPOSettings) -> torch.Tensor:
    adv = data.advantages[torch.from_numpy(mb)]
    if s.norm_adv and len(mb) > 1:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    return adv


def clipped_objective(actor, critic: Critic | None, data: RolloutBatch, s: PPOSettings) -> float:
    """The full-batch loss that PPO minimises (advantages normalised over the batch), no grad."""
    idx = np.arange(len(data))
    adv = minibatch_advantages(data, idx, s)
    with torch.no_grad():
        loss, _ = ppo_losses(actor, critic, data, idx, adv, s, len(idx))
    return float(loss)


def ppo_update(actor, critic: Critic | None, optimizer: torch.optim.Optimizer, data: RolloutBatch,
               s: PPOSettings, rng: np.random.Generator) -> dict:
    """``epochs`` passes over ``minibatches`` shuffled mini-batches; the mean statistics.
    ``actor``: a policy or a NeuralCoMapping ``Actor``; ``critic`` None for a policy with its own."""
    n = len(data)
    if n == 0:
        return {}
    policy = as_policy(actor)
    module = policy.module
    costs = np.array([policy.cost(r) for r in data.records], dtype=np.int64)
    params = [p for group in optimizer.param_groups for p in group["params"]]
    n_mb = max(1, min(s.minibatches, n))
    move_learner(module, critic, optimizer, s.device)
    try:
        out = _epochs(policy, critic, optimizer, data, s, rng, costs, params, n_mb)
    finally:
        move_learner(module, critic, optimizer, "cpu")
        module.eval()
        if critic is not None:
            critic.eval()
    y = data.returns.numpy()
    var = float(np.var(y))
    out["explained_var"] = float(1.0 - np.var(y - data.values.numpy()) / var) if var > 0 else float("nan")
    return out


def _epochs(policy, critic, optimizer, data, s, rng, costs, params, n_mb) -> dict:
    n = len(data)
    totals: dict[str, float] = {}
    seen = 0
    grad_norms = []
    policy.module.train()
    if critic is not None:
        critic.train()
    for _ in range(s.epochs):
        epoch_kl, epoch_n = 0.0, 0
        for mb in np.array_split(rng.permutation(n), n_mb):
            adv_mb = minibatch_advantages(data, mb, s)
            position = {int(i): k for k, i in enumerate(mb)}
            stop.raise_if_requested()  # a SIGTERM swallowed inside torch still stops the update
            optimizer.zero_grad(set_to_none=True)
            for chunk in chunks(mb, costs, s.chunk_elements):
                adv = adv_mb[torch.tensor([position[int(i)] for i in chunk])]
                loss, stats = ppo_losses(policy, critic, data, chunk, adv, s, len(mb))
                loss.backward()
                for key, value in stats.items():
                    totals[key] = totals.get(key, 0.0) + value
                seen += len(chunk)
                epoch_kl += stats["approx_kl"]
                epoch_n += len(chunk)
            grad_norms.append(float(torch.nn.utils.clip_grad_norm_(params, s.max_grad_norm)))
            optimizer.step()
        if s.target_kl is not None and epoch_kl / max(1, epoch_n) > s.target_kl:
            break
    out = {key: value / max(1, seen) for key, value in totals.items()}
    out["grad_norm"] = float(np.mean(grad_norms)) if grad_norms else 0.0
    return out

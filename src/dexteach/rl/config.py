"""Typed configuration of the learning engine: one source of defaults, two presets.

Every field has an attribute docstring: tyro turns these dataclasses into ``dexteach train``'s flags (``--seed``,
``--ppo.learning-rate``, ``--bc.epochs``, ...) and shows the docstrings as their ``--help`` text. The defaults are
the IBC-RL thesis values (Table II) completed by the reference PPO (Bi-DexHands ``cfg/ppo/config.yaml``);
``thesis()`` returns them unchanged, ``small()`` shrinks the networks and the env count for laptops and CI.
Hyper-parameters the thesis leaves open (n_e, n'_e, N, M, w_p) have documented defaults here:

- ``BCConfig.epochs`` (n_e) = 10 and ``BCConfig.replay_epochs`` (n'_e) = 3: few passes, so the actor only
  picks up the general direction of the imperfect demos (eq 17's epoch cap is the anti-overfitting mechanism);
- ``TrainConfig.episode_window`` (N, length of R_e) = 100: the reference runner's reward buffer length;
- ``StuckConfig.window`` (M, length of R_u) = 100 iterations (2.5 % of the 4000-iteration budget; the thesis
  reports recoveries within 100-200 iterations after a replay);
- ``CurriculumConfig.weight`` (w_p) = 0.7 for every subtask.
"""

from __future__ import annotations

import dataclasses
import re
import typing
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import tyro

from dexteach.checks import Bound, bad, check_fields
from dexteach.errors import DexteachError
from dexteach.filters import FilterConfig

Method = Literal["ppo", "warm-start", "ibc-rl"]


@dataclass
class PolicyConfig:
    """Actor and critic networks (separate MLPs) and the Gaussian action noise."""

    actor_hidden: tuple[int, ...] = (1024, 1024, 512)
    """Hidden layer sizes of the actor MLP (H_p in Table II)."""
    critic_hidden: tuple[int, ...] = (1024, 1024, 512)
    """Hidden layer sizes of the critic MLP (H_v in Table II)."""
    activation: Literal["elu", "relu", "tanh"] = "elu"
    """Activation between hidden layers (F_a in Table II)."""
    init_std: float = 0.8
    """Initial action std; the state-independent learned log-std starts at log(init_std)."""
    orthogonal_init: bool = True
    """Orthogonal init with gains sqrt(2) (hidden), 0.01 (actor output), 1.0 (critic output), zero biases."""


@dataclass
class PPOConfig:
    """Clipped PPO (eq 8) with GAE (eq 5-7); ``mode`` picks clean or reference-compatible details."""

    mode: Literal["default", "reference"] = "default"
    """'default': std = exp(log_std), shuffled minibatches, timeouts bootstrapped with V(final_obs).
    'reference': the Bi-DexHands quirks: std = exp(log_std)^2 while the adaptive-LR KL assumes exp(log_std),
    sequential minibatches, timeouts treated as terminal."""
    gamma: float = 0.96
    """Discount rate (Table II)."""
    lam: float = 0.95
    """GAE lambda."""
    learning_rate: float = 3e-4
    """Initial Adam learning rate (Table II); adapted per minibatch when schedule='adaptive'."""
    num_steps: int = 8
    """Env steps per env between updates (n_s, Table II)."""
    num_minibatches: int = 4
    """Minibatches per epoch (n_m, Table II)."""
    num_epochs: int = 5
    """Passes over the rollout per update."""
    clip: float = 0.2
    """Ratio clip range epsilon (Table II)."""
    value_coef: float = 2.0
    """Weight of the value loss."""
    entropy_coef: float = 0.0
    """Weight of the entropy bonus."""
    max_grad_norm: float = 1.0
    """Gradient-norm clip, over the parameters that `grad_clip` groups."""
    grad_clip: Literal["global", "separate"] = "global"
    """'global' (default; the thesis's rsl_rl-style PPO and Bi-DexHands): one norm over actor, log-std and critic,
    so a large value-loss gradient scales the actor's step down with its own. 'separate': the actor with its
    log-std, and the critic, each clipped to max_grad_norm by its own norm (what two optimisers, one per network,
    would do), so the actor's step no longer depends on the critic's loss. Pre-clip norms are logged as
    ``grad_norm`` (global) or ``grad_norm_actor`` and ``grad_norm_critic`` (separate). Why it exists: on
    grasp_and_place the global norm before the clip is 39-564, follows the value loss, and the actor's KL runs
    against it (docs/results/bc/README.md, "What paces the rise and fall")."""
    value_clip: float | None = None
    """Clip range of the value prediction around the old value; None disables value clipping (reference)."""
    schedule: Literal["adaptive", "fixed", "linear"] = "adaptive"
    """'adaptive': per minibatch, lr /= lr_factor if KL > 2 desired_kl, lr *= lr_factor if KL < desired_kl
/ 2. 'fixed': learning_rate throughout. 'linear': before each update, learning_rate x (1 - iteration /
iterations), at least lr_min: the annealing of CleanRL's and Stable-Baselines3's PPO (neither the thesis nor
Bi-DexHands anneals); the horizon is the run's `iterations`, so a run continued to a longer budget re-reads it."""
    desired_kl: float = 0.016
    """Target KL of the adaptive learning-rate schedule."""
    lr_factor: float = 1.5
    """Multiplicative step of the adaptive schedule."""
    lr_min: float = 1e-5
    """Lower bound of the adaptive learning rate."""
    lr_max: float = 1e-2
    """Upper bound of the adaptive learning rate."""
    target_kl: float | None = None
    """Early stop of an update: once the KL from the rollout's policy, measured before a minibatch's step, exceeds
    target_kl, that step and the update's remaining ones are skipped (the ``target_kl`` of Stable-Baselines3 and
    OpenAI Spinning Up; they compare against 1.5 x target_kl, we against target_kl itself). None (default; the
    thesis and Bi-DexHands have none): every update takes its num_epochs x num_minibatches steps. Logged as the
    ``steps`` taken per update when set. Why it exists: under the small preset every curve peaks and falls back
    while the per-update KL rises from 0.02-0.04 to 0.10-0.16 (docs/results/fig6-small-default, PPO); at 0.05 the KL
    stays at 0.02 and they fall as far (docs/results/bounds/README.md)."""
    normalize_advantages: bool = True
    """Normalise advantages over the whole batch (mean 0, std 1) before the epochs."""
    value_norm: bool = False
    """Keep a running mean and variance of the value targets (the GAE returns, merged each update before its
    epochs) and let the critic learn them standardised: its output is de-normalised wherever a value enters GAE
    or a timeout bootstrap, and the value loss (and ``value_clip``) is in the standardised units. The
    ``normalize_value`` of rl_games (IsaacGymEnvs' PPO), without PopArt's rescaling of the output layer. False
    (default; the thesis and Bi-DexHands have none). Why it exists: on grasp_and_place's warm start the value loss
    is 3-30 while the clone succeeds, and with 8-step rollouts every advantage rests on the critic
    (docs/results/bc/README.md, "What is lost is off the demos' states")."""
    bounds_coef: float = 0.0
    """Weight of a penalty on the actor's mean beyond the env's action box [-1, 1]: per sample the sum over action
    dims of max(|mu| - 1, 0)^2, averaged over the minibatch (the bounds loss of rl_games, IsaacGymEnvs' PPO).
    0 (default; the thesis and Bi-DexHands have none): no penalty. Why it exists: the env clamps sampled actions,
    so nothing pulls a mean back once it has drifted past the box; the final PPO policies of
    docs/results/fig6-small-default/ had 54-74 % of their mean components beyond +-1
    (`bench/action_saturation.py`). Logged as the ``bounds`` loss when on."""

    @property
    def squared_std(self) -> bool:
        """Whether the effective std is exp(log_std)^2 (reference quirk 1)."""
        return self.mode == "reference"

    @property
    def shuffle(self) -> bool:
        """Whether minibatches are random permutations (else contiguous sequential chunks)."""
        return self.mode != "reference"

    @property
    def bootstrap_timeouts(self) -> bool:
        """Whether truncated steps get reward += gamma * V(final_obs) (else timeouts are terminal)."""
        return self.mode != "reference"


@dataclass
class BCConfig:
    """Behaviour cloning (eq 17): MSE between the actor's mean action and the demo action."""

    epochs: int = 10
    """n_e: epochs over D^i at the start of a subtask (and over all demos for warm-start)."""
    replay_epochs: int = 3
    """n'_e < n_e: epochs over D_m^i when learning is stuck or the teacher asks for a replay."""
    minibatch_size: int = 256
    """Demo pairs per gradient step."""
    learning_rate: float = 1e-3
    """Learning rate of BC's own Adam (optimizer='own')."""
    optimizer: Literal["own", "ppo"] = "own"
    """'own': a separate Adam over the actor (state kept across BC phases); 'ppo': reuse PPO's Adam and lr."""
    std: Literal["keep", "residual"] = "keep"
    """What a BC phase does to the action std. 'keep': eq 17 as printed (only the mean is trained; the std stays
    where it was, 0.8 at the start). 'residual': afterwards, set each action dimension's std to the RMS residual
    of the clone on its demo pairs (the maximum-likelihood std of a Gaussian around the cloned mean), clamped
    to [std_min, the current std]: the sampled policy then acts like the clone instead of drowning it in noise.
    Measured both ways: at BC time 'residual' wins (docs/results/bc/: six scripted close_door demos, n_e 10,
    sampled success 0.03 with 'keep', 1.00 with 'residual'); but the quickstart's ibc-rl run (scissors, 1000
    iterations) ends at training success 0.00 with it, where 'keep' gives 0.95 (today's tasks, 2026-12-24;
    0.06 against 0.57 before them): every replay sets the std back to the residual, about 0.1, and PPO never
    widens it. Hence 'keep'."""
    std_min: float = 0.05
    """Lower bound of the std that std='residual' sets (keeps some exploration where the clone fits exactly)."""
    std_scale: float = 1.0
    """With std='residual': the factor (0, 1] on the RMS residual before the clamp to [std_min, the current std]
    (1: the residual itself; a replay with the same residual sets the same std again). Why: on
    swing_cup and grasp_and_place the residual's noise still takes the clone's success away (tracker-noise demos,
    n_e 10, 15 clone seeds: sampled success 0.19 and 0.10 where the mean policy's is 0.53 and 0.33); at 0.5 it is
    0.40 and 0.17, and the door's and scissors' stay at 0.99-1.00 (docs/results/bc/README.md, "Fifteen clone
    seeds"). 1 by default: what a smaller std does to the RL that follows is measured only over its first
    iterations (the same section's head start)."""
    aux_weight: float = 0.0
    """Weight w0 of a BC term added to PPO's loss after each BC phase, decaying as w0 * aux_decay^k over the k-th
    PPO iteration since that phase (DAPG's demo-augmented gradient, Rajeswaran et al. 2018, in PPO form: eq 17's
    MSE on a minibatch of the same demo pairs, bc.minibatch_size of them, beside every PPO minibatch). 0 (the
    default) is Algorithm 1 as printed, where the demos act only in the BC phases. At 10 with aux_decay 0.999 it
    raises IBC-RL's final on the door, the cup and grasp-and-place but not the scissors', and costs about 1.4x
    per iteration (small preset, 5 seeds a task: docs/results/README.md, "The BC term on all four tasks")."""
    aux_decay: float = 0.99
    """Per-iteration decay of `aux_weight` (0.99: half of it after 69 iterations)."""
    critic_warmup: int = 0
    """PPO iterations after each BC phase (warm start, subtask start, replay) in which only the critic learns:
    the actor's mean and std stay as BC left them, and the adaptive learning rate holds (its KL is 0). 0 (the
    default) is Algorithm 1 as printed. Why: the critic has never seen the clone's states, so its first
    advantages are noise that moves the cloned mean (six scripted close_door demos, bc.std=residual: success
    1.00 at the clone, 0.06 by iteration 36 of warm-start PPO). Measured there (docs/results/bc/README.md, "PPO
    from a clone"): a warm-up of N iterations delays that loss by about N and does not stop it, because at the
    residual std PPO's fixed-lr steps are a KL of 0.3-49; hence off by default."""


@dataclass
class CurriculumConfig:
    """Subtask schedule (eq 14): move from subtask i to i+1 when r_bar >= r_thre^i."""

    weight: tuple[float, ...] = (0.7,)
    """w_p^i in [0, 1], one per subtask or a single value for all."""
    switch_on: Literal["completion", "return"] = "completion"
    """What the switch out of the first subtask compares. 'return': eq 14 as printed, r_bar >= w_p r_h (r_h
    from the demos' return rate, `dexteach.rl.demos.human_return`). 'completion': the share of the last N
    episodes (R_e's window) in which the first subtask's predicate held at some step (the env's
    ``info["subtask_done"]``, the predicate that labels the demos) >= w_p times the share of the demos that
    complete it (`dexteach.rl.demos.human_completion`): the thesis's reading of the threshold, "robots have
    roughly learned the i-th subtask". Why not 'return' by default: a return rate mixes in what the other
    reward terms pay. On grasp-and-place (eq 21 pays 0.18 per step for the objects standing 0.4 m apart,
    whatever the hands do) it switched at the first full window, iteration 122, when 25 % of the episodes had
    reached; 'completion' switched at 350, at 71 %. On the other three tasks the clone of the reach demos
    reaches at once and both switch within two iterations of each other (docs/learning.md, "What the switch
    compares"). Later subtask boundaries use 'return' (the env reports only the first subtask's predicate);
    `thresholds` or `human_returns` (return units) also select 'return'."""
    human_returns: tuple[float, ...] | None = None
    """Override r_h^i (episode-return units, one per subtask; selects switch_on='return'); None derives it from
    the demos."""
    thresholds: tuple[float, ...] | None = None
    """Override the thresholds r_thre^i (episode-return units; selects switch_on='return'); wins over weight and
    human_returns."""
    threshold_form: Literal["thesis", "offset"] = "thesis"
    """'thesis': r_thre = w_p r_h as printed (the offset form only where r_h <= 0); 'offset': always
    L + w_p (r_h - L) with L the lowest possible return (the behaviour before issue 9)."""
    on_missing_demos: Annotated[Literal["wait", "continue"], tyro.conf.arg(aliases=("--on-missing-demos",))] = \
        "wait"
    """When a subtask has no demos: 'wait' for teach-cmd add-demos/continue, or 'continue' without BC."""
    bc_scope: Literal["subtask", "whole"] = "subtask"
    """Ablation (Fig. 9): BC at each subtask start on D^i ('subtask', the thesis) or on all demos ('whole')."""
    switch_after: int | None = None
    """Ablation (Figs. 9, 12): move to the next subtask after this many iterations in the current one instead of
    when r_bar crosses r_thre (eq 14); None = eq 14."""


@dataclass
class StuckConfig:
    """Stuck detection (eq 18-19) and active demo replay on D_m^i."""

    enabled: bool = True
    """Replay demos when r_bar has not increased for `window` iterations."""
    window: int = 100
    """M: length of R_u (one r_bar per iteration). Cleared after each replay and at each subtask switch."""
    replay_at: tuple[int, ...] = ()
    """Ablation (Fig. 12): also replay right after these iterations (also for warm-start); () = only when stuck."""
    replay_scope: Literal["subtask", "whole"] = "subtask"
    """Ablation (Fig. 12): a replay clones D_m^i of the current subtask ('subtask', the thesis) or all of D_m."""
    ceiling: Literal["none", "demos"] = "none"
    """When a stuck detection replays. 'none': eq 18-19 as printed, whenever r_bar has not increased for M
    iterations. 'demos': only while r_bar is below r_h^i, the replay demos' own return rate through the current
    subtask scaled to an episode (`dexteach.rl.demos.human_return`, the units of r_bar); a learner at or above
    its demos is not in a local minimum the demos can get it out of, and the replay would pull it back to them
    (the detection is still logged, with the reason it did not replay). Measured on Fig. 6 (open_scissors,
    small, 5 seeds, docs/results/bounds/README.md): final 0.401 +- 0.074 against 0.398 +- 0.055; one seed kept
    its plateau, three fell without a replay near. Hence the thesis's 'none'."""


@dataclass
class LogConfig:
    """Progress bar, TensorBoard and checkpoint cadence."""

    progress: Annotated[bool, tyro.conf.arg(aliases=("--progress",))] = True
    """Show a tqdm progress bar (iteration, steps/s, mean reward, subtask)."""
    tensorboard: Annotated[bool, tyro.conf.arg(aliases=("--tensorboard",))] = True
    """Write TensorBoard scalars to RUN_DIR/tb (--no-tensorboard on a resume turns them off; a run without them
    stays so)."""
    save_interval: int = 50
    """Write RUN_DIR/checkpoint.pt every this many iterations (and at the end)."""
    keep_every: int = 0
    """Also keep the policy every this many iterations, as RUN_DIR/policies/iteration_<N>.pt (its weights and
    iteration, as rsl_rl's model_<N>.pt): `dexteach eval RUN --iteration N` evaluates one frozen, e.g. at a
    training curve's peak. 0: keep none (the checkpoint holds only the latest policy)."""
    poll_seconds: float = 0.5
    """Sleep between polls of the command channel while paused or waiting for demos."""


@dataclass
class TrainConfig:
    """Everything a training run needs besides the env and the demos."""

    task: str = "toy"
    """Task name ('toy': the built-in toy env; checked against the demos' task). `dexteach train` needs it
    unless --resume."""
    method: Method = "ibc-rl"
    """'ppo' (no demos), 'warm-start' (BC on all demos, then PPO) or 'ibc-rl' (subtasks, BC, replay)."""
    seed: int = 0
    """Seed of torch, numpy, random and the env."""
    iterations: int = 4000
    """Total PPO iterations (N_it, Table II)."""
    num_envs: int = 512
    """Parallel envs."""
    device: str = "cpu"
    """Torch device of the env and the learner."""
    torch_threads: int = 0
    """Intra-op torch threads; 0 = auto: 1 for actors under 1 M parameters (the small preset: as fast alone and
    robust when cores are shared, see BENCHMARKS.md "Shared cores"), else every core this process may use."""
    rollout_threads: int = 0
    """Torch threads of the rollout's policy inference; 0 = auto: 1 for actors under 1 M parameters, else
    ``torch_threads`` (why: BENCHMARKS.md "Training loop vs its floors")."""
    episode_window: int = 100
    """N: number of recent episode returns in R_e whose mean is r_bar (eq 18)."""
    env_kwargs: tyro.conf.Suppress[dict[str, Any]] = field(default_factory=dict)
    """Extra keyword arguments for the env factory (on the CLI: ``--env KEY=VALUE``, ``--backend``)."""
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    bc: BCConfig = field(default_factory=BCConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    stuck: StuckConfig = field(default_factory=StuckConfig)
    log: LogConfig = field(default_factory=LogConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    """Algorithm 1 line 5: eq 15-16 on every loaded demo before BC (``method='none'`` keeps raw actions)."""


def thesis() -> TrainConfig:
    """Table II + reference PPO: [1024,1024,512] ELU, 512 envs, 4000 iterations."""
    return TrainConfig()


def small() -> TrainConfig:
    """Laptop / CI preset: [256,256,128] networks, 64 envs and a fixed learning rate of 1e-4.

    With 64 envs a minibatch is 128 samples; the reference's per-minibatch adaptive-KL schedule then drops the
    learning rate to its 1e-5 floor within the first update and never recovers (the KL of the noisy 52-d
    updates stays above desired_kl / 2). Measured on open_scissors, ppo, 150 iterations, seeds 3/4/5: mean
    normalised return of the last 20 iterations 0.313 / 0.298 / 0.289 adaptive vs 0.405 / 0.351 / 0.333 fixed
    at 3e-4. Fixed 1e-4 vs 3e-4 (ibc-rl, 6 synthetic demos, 400 iterations, seed 0, one seed only): mean
    normalised return over iterations 351-400 0.472 vs 0.384 (3e-4 oscillated, KL up to 0.28 per update).
    """
    cfg = TrainConfig(num_envs=64)
    cfg.policy.actor_hidden = (256, 256, 128)
    cfg.policy.critic_hidden = (256, 256, 128)
    cfg.ppo.schedule = "fixed"
    cfg.ppo.learning_rate = 1e-4
    return cfg


PRESETS = {"thesis": thesis, "small": small}


def to_dict(cfg: Any) -> dict[str, Any]:
    """The config as JSON-ready nested dicts (tuples become lists)."""
    return dataclasses.asdict(cfg)


def apply_overrides(cfg: TrainConfig, overrides: dict[str, Any]) -> TrainConfig:
    """Set dotted fields (``{"bc.epochs": 5}``) of `cfg` in place, then `validate` it; one line for a bad key.

    The one route from ``KEY=VALUE`` settings to a checked config: ``train --cfg`` and experiment specs use it.
    """
    for key, value in overrides.items():
        obj, *path = [cfg, *key.split(".")]
        for name in path[:-1]:
            if not dataclasses.is_dataclass(getattr(obj, name, None)):
                raise DexteachError(f"unknown config section {name!r} in {key!r}")
            obj = getattr(obj, name)
        names = {f.name for f in dataclasses.fields(obj)}
        if path[-1] not in names:
            raise DexteachError(f"unknown config key {key!r}; valid keys here: {', '.join(sorted(names))}")
        setattr(obj, path[-1], tuple(value) if isinstance(value, list) else value)
    validate(cfg)
    return cfg


def from_dict(cls: type, data: dict[str, Any], _top: bool = True) -> Any:
    """Rebuild a (nested) config dataclass from `to_dict` output and `validate` it; unknown keys are ignored."""
    if not isinstance(data, dict):
        raise DexteachError(f"a {cls.__name__} must be a JSON object, got {data!r}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        value, hint = data[f.name], hints[f.name]
        if dataclasses.is_dataclass(hint) and isinstance(value, dict):
            value = from_dict(hint, value, _top=False)
        elif isinstance(value, list):
            value = tuple(value)
        kwargs[f.name] = value  # a section given as a scalar is kept: `validate` names it
    cfg = cls(**kwargs)
    if _top:
        validate(cfg)
    return cfg


# ---- value checks: one table of bounds; `dexteach.checks` walks the dataclasses by their type hints ---------
POSITIVE, AT_LEAST_0, AT_LEAST_1, UNIT, OPEN_UNIT = Bound(0, lo_open=True), Bound(0), Bound(1), Bound(0, 1), \
    Bound(0, 1, lo_open=True)
MAX_ENVS = 2**20
"""Upper bound of num_envs: 2048 x the thesis's 512 (Isaac Gym runs use up to 16384); 10^12 envs asked for 8 TB
before the first step. Simulator tasks also check their memory need (`dexteach.tasks`)."""
MAX_THREADS = 1024
"""Upper bound of the thread counts: more than any machine's cores (torch refuses 100 000 with a traceback)."""

#: Per-field bounds (fields not listed: any finite value of their type). Cross-field rules live in `validate`.
BOUNDS: dict[type, dict[str, Bound]] = {
    PolicyConfig: {"actor_hidden": AT_LEAST_1, "critic_hidden": AT_LEAST_1, "init_std": POSITIVE},
    PPOConfig: {"gamma": OPEN_UNIT, "lam": OPEN_UNIT, "learning_rate": POSITIVE, "num_steps": AT_LEAST_1,
                "num_minibatches": AT_LEAST_1, "num_epochs": AT_LEAST_1, "clip": POSITIVE, "value_coef": AT_LEAST_0,
                "entropy_coef": AT_LEAST_0, "max_grad_norm": POSITIVE, "value_clip": POSITIVE,
                "desired_kl": POSITIVE, "lr_factor": Bound(1), "lr_min": POSITIVE, "lr_max": POSITIVE,
                "target_kl": POSITIVE, "bounds_coef": AT_LEAST_0},
    BCConfig: {"epochs": AT_LEAST_0, "replay_epochs": AT_LEAST_0, "minibatch_size": AT_LEAST_1,
               "learning_rate": POSITIVE, "std_min": POSITIVE, "std_scale": OPEN_UNIT,
               "critic_warmup": Bound(0, 1_000_000), "aux_weight": AT_LEAST_0, "aux_decay": UNIT},
    CurriculumConfig: {"weight": UNIT},
    StuckConfig: {"window": AT_LEAST_1},
    LogConfig: {"save_interval": AT_LEAST_1, "keep_every": AT_LEAST_0, "poll_seconds": POSITIVE},
    FilterConfig: {"a_threshold": AT_LEAST_0, "epsilon": AT_LEAST_0, "k": AT_LEAST_1, "dims": AT_LEAST_0},
    TrainConfig: {"seed": Bound(0, 2**32 - 1), "iterations": AT_LEAST_1, "num_envs": Bound(1, MAX_ENVS),
                  "torch_threads": Bound(0, MAX_THREADS), "rollout_threads": Bound(0, MAX_THREADS),
                  "episode_window": AT_LEAST_1},
}


_DEVICE = re.compile(r"^(cpu|cuda|mps|xpu)(:\d{1,3})?$")


def check_device(device: Any, key: str = "device", available: bool = False) -> str:
    """`device` if it names a torch device (cpu, cuda, cuda:1, mps, xpu); with `available`, one torch here has.

    The format check needs no torch (`validate` uses it); ``available=True`` imports torch and asks it.
    """
    if not isinstance(device, str) or not _DEVICE.match(device):
        raise bad(key, device, "a torch device: cpu, cuda, cuda:N, mps or xpu")
    if available and device != "cpu":
        import torch

        kind, _, index = device.partition(":")
        backend = getattr(torch, kind, None)
        count = backend.device_count() if backend is not None and backend.is_available() else 0
        if count <= int(index or 0):
            have = f"{count} {kind} device(s)" if count else f"no {kind} device"
            raise DexteachError(f"{key} {device}: this machine's torch has {have}")
    return device


def validate(cfg: Any, prefix: str = "") -> None:
    """Check (and normalise) every field of a config dataclass against its type hint and `BOUNDS`, recursively.

    Raises a one-line `DexteachError` naming the dotted key, the value and what is allowed.
    """
    check_fields(cfg, BOUNDS, prefix)
    if isinstance(cfg, TrainConfig):
        check_device(cfg.device)
        batch = cfg.num_envs * cfg.ppo.num_steps
        if cfg.ppo.num_minibatches > batch:
            raise bad("ppo.num_minibatches", cfg.ppo.num_minibatches, f"an int in [1, {batch}] (the batch is "
                      f"num_envs {cfg.num_envs} x ppo.num_steps {cfg.ppo.num_steps} samples)")
        if cfg.ppo.lr_min > cfg.ppo.lr_max:
            raise bad("ppo.lr_min", cfg.ppo.lr_min, f"a float <= ppo.lr_max ({cfg.ppo.lr_max:g})")
        if not cfg.curriculum.weight:
            raise bad("curriculum.weight", list(cfg.curriculum.weight), "at least one weight in [0, 1]")

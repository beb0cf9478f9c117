"""The shipped specs experiments/fig5..fig12.toml: valid in both presets, cite their figure, sane commands."""

import shlex
from pathlib import Path

import pytest
import tyro

from dexteach.cli import COMMANDS, _resolve
from dexteach.errors import DexteachError
from dexteach.experiments.spec import load_spec

SPECS = Path(__file__).resolve().parents[2] / "experiments"


@pytest.mark.parametrize("fig, trials", [(5, 15), (6, 15), (7, 15), (8, 15), (9, 30), (10, 40), (11, 12), (12, 20)])
@pytest.mark.parametrize("preset", ["small", "thesis"])
def test_spec_validates_and_cites_its_figure(fig, trials, preset):
    path = SPECS / f"fig{fig}.toml"
    assert path.read_text().startswith(f"# Fig. {fig} ")
    spec = load_spec(path, preset)
    assert len(spec.trials) == trials and spec.preset == preset
    if fig <= 8:
        assert list(spec.groups) == ["ppo", "warm-start", "ibc-rl"] and len({t.seed for t in spec.trials}) == 5
    budgets = {t.iterations for t in spec.trials}
    assert max(budgets) <= 2000 if preset == "small" else min(budgets) >= 3200
    assert {t.num_envs for t in spec.trials} == ({64} if preset == "small" else {512})


def _prepare_command(spec, step):
    """A prepare step's command line as the dexteach command object it parses to (out: x.hdf5)."""
    import importlib

    argv = shlex.split(step.run.replace("{task}", spec.tasks[0]).replace("{creates}", "x.hdf5"))
    words, rest = _resolve(argv)
    mod, name = COMMANDS[words].split(":")
    return tyro.cli(getattr(importlib.import_module(mod), name), args=rest)


@pytest.mark.parametrize("name", [f"fig{n}" for n in range(5, 13)] + ["fig8-expert"])
def test_prepare_commands_parse_as_dexteach_commands(name):
    spec = load_spec(SPECS / f"{name}.toml")
    for step in spec.prepare:
        cmd = _prepare_command(spec, step)
        assert str(cmd.out) == "x.hdf5"
        if getattr(cmd, "expert", None) is None:  # their committed results ran on the teachers' earlier white noise
            assert cmd.sensing_noise == "white"


def test_fig10_noise_levels_and_fig12_marks():
    fig10 = load_spec(SPECS / "fig10.toml")
    noise = sorted({s.run.split("--action-noise ")[1].split()[0] for s in fig10.prepare})
    assert noise == ["0.0", "0.1", "0.2", "0.3"]  # n x 0.1 (docs/experiments.md)
    small, thesis = load_spec(SPECS / "fig12.toml", "small"), load_spec(SPECS / "fig12.toml", "thesis")
    marks = {t.group: t.cfg["stuck.replay_at"] for t in thesis.trials}
    assert marks == {"perfect_whole": [1300, 2200], "human_whole_a": [2000], "human_whole_b": [2400],
                     "human_subtask": [2800]}
    assert {t.group: t.cfg["stuck.replay_at"] for t in small.trials}["perfect_whole"] == [650, 1100]
    fig11 = load_spec(SPECS / "fig11.toml")
    assert [t.demos.rsplit(":", 1)[1] for t in fig11.trials if t.group == "one"] == ["0", "1", "2", "3", "4", "5"]


@pytest.mark.parametrize("preset", ["small", "thesis"])
@pytest.mark.parametrize(("name", "factor"),
                         [("fig5-long", 1.5), ("fig5-4000", 2.0), ("fig5-5000", 2.5), ("fig5-7000", 3.5)])
def test_fig5_budget_steps_continue_fig5s_trials_with_a_larger_budget(preset, name, factor):
    base, long = load_spec(SPECS / "fig5.toml", preset), load_spec(SPECS / f"{name}.toml", preset)
    assert (SPECS / f"{name}.toml").read_text().startswith("# Fig. 5 ")
    assert [t.key for t in long.trials] == [t.key for t in base.trials]
    assert [t.identity() for t in long.trials] == [t.identity() for t in base.trials]  # so a copied folder resumes
    assert {t.iterations for t in long.trials} == {int(factor * base.trials[0].iterations)}


def test_extends_overlays_tables_key_by_key_and_never_inherits_the_name(tmp_path):
    (tmp_path / "base.toml").write_text(
        'name = "base"\ntitle = "Base"\ntasks = ["toy"]\nmethods = ["ppo", "warm-start"]\nseeds = 2\n'
        'iterations = 10\nnum_envs = 4\ndemos = "d.npz"\ncfg = { bc = { epochs = 3 }, "ppo.learning_rate" = 0.01 }\n'
        '[resources]\nnum_cpus = 1\nmax_retries = 5\n[by_preset.thesis]\niterations = 40\nnum_envs = 8\n')
    from dexteach.rl import save_npz, toy_demos

    save_npz(tmp_path / "d.npz", toy_demos(2))
    sub = tmp_path / "steps"
    sub.mkdir()
    (sub / "mid.toml").write_text('extends = "../base.toml"\nseeds = [7]\ncfg = { bc = { epochs = 9 } }\n'
                                  '[resources]\nnum_cpus = 2\n')
    (sub / "long.toml").write_text('extends = "mid.toml"\niterations = 30\n[by_preset.thesis]\niterations = 120\n')
    small, thesis = load_spec(sub / "long.toml"), load_spec(sub / "long.toml", "thesis")
    assert small.name == "long" and small.title == "Base"  # its own file's name, the base's title
    assert [(t.group, t.seed, t.iterations, t.num_envs) for t in small.trials] == [("ppo", 7, 30, 4),
                                                                                    ("warm-start", 7, 30, 4)]
    assert small.trials[0].cfg == {"bc.epochs": 9, "ppo.learning_rate": 0.01}  # tables merge, the nearer file wins
    assert (small.resources.num_cpus, small.resources.max_retries) == (2, 5)
    assert {(t.iterations, t.num_envs) for t in thesis.trials} == {(120, 8)}  # by_preset merges too
    (sub / "bad.toml").write_text('extends = "../base.toml"\nseed = 3\n')
    with pytest.raises(DexteachError, match=r"bad.toml: unknown key 'seed'"):
        load_spec(sub / "bad.toml")
    (tmp_path / "base.toml").write_text("budget = 3\n" + (tmp_path / "base.toml").read_text())
    with pytest.raises(DexteachError, match=r"base.toml: unknown key 'budget'"):  # the base's own mistake
        load_spec(sub / "long.toml")


REFERENCE_SPECS = sorted(p.stem for p in SPECS.glob("reference-ppo*.toml"))


@pytest.mark.parametrize("name", REFERENCE_SPECS)
def test_reference_ppo_specs_run_the_reference_settings_and_their_2m_steps_continue_them(name):
    """Issue 22's check: 2048 envs x 8 steps, 62 iterations (1 M) or 123 (2 M) on the same trial dirs, the
    reference reward and physics, and env settings every task of the spec accepts."""
    from dexteach.tasks import TASKS
    from dexteach.tasks.config import build_config

    spec = load_spec(SPECS / f"{name}.toml")
    assert spec.trials and {t.num_envs for t in spec.trials} == {2048}
    assert {t.iterations for t in spec.trials} == ({123} if name.endswith("-2m") else {62})
    for t in spec.trials:
        assert t.method == "ppo" and t.cfg["ppo.mode"] == "reference" and t.preset == "thesis"
        assert (t.env["reward"], t.env["physics"]) == ("bidexhands", "reference")
        build_config(TASKS[t.task].config_type, {k: v for k, v in t.env.items()})
    if name.endswith("-2m"):
        one = load_spec(SPECS / f"{name[:-3]}.toml")
        assert spec.name == one.name and [t.identity() for t in spec.trials] == [t.identity() for t in one.trials]


def test_physics_reference_small_is_the_figures_ppo_arm_under_the_candidate_physics():
    """Issue 22's after-curves: the PPO arm of Figs. 5-8 (small preset, 5 seeds, 1500 iterations, the thesis
    reward) on every task, the reference physics everywhere and the reference scissors with their start only
    on the scissors."""
    from dexteach.tasks import TASKS
    from dexteach.tasks.config import build_config

    spec = load_spec(SPECS / "physics-reference-small.toml")
    assert len(spec.trials) == 20 and {t.task for t in spec.trials} == set(TASKS)
    fig6 = load_spec(SPECS / "fig6.toml").trials[0]
    for t in spec.trials:
        assert (t.method, t.preset, t.iterations, t.num_envs) == ("ppo", "small", fig6.iterations, fig6.num_envs)
        extra = {"scissors_geometry": "reference", "hand_start": "reference"} if t.task == "open_scissors" else {}
        assert t.env == {"physics": "reference", **extra} and "reward" not in t.env
        assert build_config(TASKS[t.task].config_type, t.env).base_wrench_gain == pytest.approx(1 / 6)


@pytest.mark.parametrize(("name", "key", "value"), [("fig6-bounds", "ppo.bounds_coef", 0.01),
                                                    ("fig6-kl", "ppo.target_kl", 0.05),
                                                    ("fig6-linear", "ppo.schedule", "linear"),
                                                    ("fig6-ceiling", "stuck.ceiling", "demos")])
def test_fig6_variants_are_fig6_with_one_override(name, key, value):
    base, variant = load_spec(SPECS / "fig6.toml"), load_spec(SPECS / f"{name}.toml")
    assert [t.key for t in variant.trials] == [t.key for t in base.trials]
    assert all(t.cfg == {**b.cfg, key: value} for t, b in zip(variant.trials, base.trials, strict=True))
    assert [(t.iterations, t.num_envs, t.demos) for t in variant.trials] == [
        (t.iterations, t.num_envs, t.demos) for t in base.trials]


@pytest.mark.parametrize("base_name", ["fig5", "fig6", "fig7", "fig8"])
def test_aux_variants_are_their_figure_with_the_bc_term(base_name):
    base, variant = load_spec(SPECS / f"{base_name}.toml"), load_spec(SPECS / f"{base_name}-aux.toml")
    assert [t.key for t in variant.trials] == [t.key for t in base.trials]
    assert all(t.cfg == {**b.cfg, "bc.aux_weight": 10.0, "bc.aux_decay": 0.999}
               for t, b in zip(variant.trials, base.trials, strict=True))
    assert [(t.iterations, t.num_envs, t.demos) for t in variant.trials] == [
        (t.iterations, t.num_envs, t.demos) for t in base.trials]


def test_fig6_aux_ceiling_is_fig6_aux_with_replays_only_below_the_demos():
    base, variant = load_spec(SPECS / "fig6-aux.toml"), load_spec(SPECS / "fig6-aux-ceiling.toml")
    assert [t.key for t in variant.trials] == [t.key for t in base.trials]
    assert all(t.cfg == {**b.cfg, "stuck.ceiling": "demos"} for t, b in zip(variant.trials, base.trials, strict=True))


def test_fig9_residual_arm_is_the_warm_start_with_the_residual_std():
    trials = {t.group: t for t in load_spec(SPECS / "fig9.toml").trials if t.seed == 0}
    whole, res = trials["warm_whole"], trials["warm_whole_residual"]
    assert (res.method, res.demos, res.iterations) == (whole.method, whole.demos, whole.iterations)
    assert res.cfg == {**whole.cfg, "bc.std": "residual"}
    aux = trials["warm_whole_residual_aux"]
    assert (aux.method, aux.demos, aux.iterations) == (whole.method, whole.demos, whole.iterations)
    assert aux.cfg == {**res.cfg, "bc.aux_weight": 10.0, "bc.aux_decay": 0.999}


def test_fig8_expert_is_fig8_on_expert_demos_plus_a_residual_std_arm():
    base, expert = load_spec(SPECS / "fig8.toml"), load_spec(SPECS / "fig8-expert.toml")
    assert (SPECS / "fig8-expert.toml").read_text().startswith("# Fig. 8 ")
    assert [t.key for t in expert.trials][: len(base.trials)] == [t.key for t in base.trials]
    assert list(expert.groups) == ["ppo", "warm-start", "ibc-rl", "warm-start-residual"]
    for t, b in zip(expert.trials, base.trials, strict=False):
        assert (t.cfg, t.iterations, t.num_envs) == (b.cfg, b.iterations, b.num_envs)
        assert t.demos == (None if t.method == "ppo" else "experiments/demos/expert_swing_cup.hdf5")
    res = [t for t in expert.trials if t.group == "warm-start-residual"]
    assert len(res) == 5 and all(t.cfg == {"bc.std": "residual"} and t.method == "warm-start" for t in res)
    (step,) = expert.prepare
    assert step.needs == "docs/results/fig8-small-default/{task}/ppo/seed4/checkpoint.pt"
    assert "--expert docs/results/fig8-small-default/{task}/ppo/seed4 --expert-actions mean" in step.run


def test_fig5_teach_is_fig5s_warm_start_on_tracker_demos_with_the_head_start_settings():
    base, teach = load_spec(SPECS / "fig5.toml"), load_spec(SPECS / "fig5-teach.toml")
    assert (SPECS / "fig5-teach.toml").read_text().startswith("# Fig. 5's warm start ")
    assert list(teach.groups) == ["warm_teach_aux", "warm_teach_aux_kl", "warm_teach_aux_adaptive", "warm_teach"]
    (warm,) = {(t.iterations, t.num_envs) for t in base.trials if t.method == "warm-start"}
    head = {"bc.std": "residual", "bc.std_scale": 0.5, "bc.critic_warmup": 65}
    for t in teach.trials:
        assert t.method == "warm-start" and (t.iterations, t.num_envs) == warm
        assert t.demos == "experiments/demos/grasp_and_place-tracker.hdf5"
        aux = {} if t.group == "warm_teach" else {"bc.aux_weight": 10.0, "bc.aux_decay": 0.999}
        step = {"warm_teach_aux_kl": {"ppo.target_kl": 0.05},
                "warm_teach_aux_adaptive": {"ppo.schedule": "adaptive"}}.get(t.group, {})
        assert t.cfg == {**head, **aux, **step}
    (step,) = teach.prepare
    cmd = _prepare_command(teach, step)
    assert (cmd.sensing_noise, cmd.count, cmd.seed, cmd.expert, str(cmd.out)) == ("tracker", 6, 0, None, "x.hdf5")


def test_fig5_strategy_is_fig5s_demo_arms_on_one_strategy_cloned_with_noise():
    base, spec = load_spec(SPECS / "fig5.toml"), load_spec(SPECS / "fig5-strategy.toml")
    assert (SPECS / "fig5-strategy.toml").read_text().startswith("# Fig. 5's demo arms on six demos of one strategy")
    assert list(spec.groups) == ["warm_strategy", "ibc_strategy"]
    (budget,) = {(t.iterations, t.num_envs) for t in base.trials if t.method != "ppo"}
    settings = {"bc.std": "residual", "bc.std_min": 0.15, "bc.epochs": 100, "bc.critic_warmup": 65,
                "bc.aux_weight": 10.0, "bc.aux_decay": 0.999, "ppo.bounds_coef": 1.0}
    assert [t.method for t in spec.trials] == ["warm-start"] * 5 + ["ibc-rl"] * 5
    for t in spec.trials:
        assert t.cfg == settings and (t.iterations, t.num_envs) == budget
        assert t.demos == "experiments/demos/grasp_and_place-strategy1.hdf5"
    (step,) = spec.prepare
    cmd = _prepare_command(spec, step)
    assert (cmd.strategy, cmd.pacing, cmd.sensing_noise, cmd.count, cmd.seed, cmd.expert) == (
        1, "feedback", "tracker", 6, 0, None)



def test_fig5_strategy_512_runs_every_arm_on_the_same_ppo_settings_at_512_envs():
    demo_arms, spec = load_spec(SPECS / "fig5-strategy.toml"), load_spec(SPECS / "fig5-strategy-512.toml")
    assert list(spec.groups) == ["ppo_steady", "warm_steady", "ibc_steady"]
    assert [t.method for t in spec.trials] == ["ppo"] * 5 + ["warm-start"] * 5 + ["ibc-rl"] * 5
    steady = {"ppo.grad_clip": "separate", "ppo.schedule": "adaptive", "ppo.lr_min": 1e-6, "ppo.value_norm": True,
              "ppo.bounds_coef": 1.0}
    (bc,) = {tuple(sorted((k, v) for k, v in t.cfg.items() if k.startswith("bc."))) for t in demo_arms.trials}
    for t in spec.trials:
        assert (t.iterations, t.num_envs) == (1000, 512)
        if t.method == "ppo":
            assert t.cfg == steady and t.demos is None
        else:  # the demo arms' BC exactly as fig5-strategy's, PPO as the PPO arm's
            assert t.cfg == {**dict(bc), **steady}
            assert t.demos == "experiments/demos/grasp_and_place-strategy1.hdf5"
    assert [_prepare_command(spec, s) for s in spec.prepare] == [_prepare_command(demo_arms, s)
                                                                 for s in demo_arms.prepare]

def test_fig6_gated_is_fig6_on_the_reference_reward():
    base, gated = load_spec(SPECS / "fig6.toml"), load_spec(SPECS / "fig6-gated.toml")
    assert [t.key for t in gated.trials] == [t.key for t in base.trials]
    for t, b in zip(gated.trials, base.trials, strict=True):
        assert t.env == {**b.env, "reward": "bidexhands"} and t.cfg == b.cfg
        assert (t.iterations, t.num_envs, t.demos) == (b.iterations, b.num_envs, b.demos)

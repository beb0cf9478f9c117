"""``dexteach experiment report``: figures in the thesis's style and a markdown report, from the metrics only.

The trials' metrics files are read through `dexteach.plots.read_metrics` (`dexteach.rundir`). Curves: the
trainer's ``normalised_return`` (in [0, 1] by the task's reward range) against iterations; per group
(method or arm) the mean over seeds with a +-1 std band, one panel per task; IBC-RL subtask switches are dotted
vertical lines and demo replays ticks along the bottom, one per seed and event.

Numbers, per task: the *final* value of a seed is the mean of its last 5 % of iterations (at least one); the
*best final* is the highest group mean of those. Iterations to 50 % / 80 % are, per seed, the first iteration
whose normalised return reaches that share of the best final; a seed that never does is "not reached" (never
extrapolated), and the table says how many seeds reached. The ratio to PPO divides the groups' mean iterations
to 80 % and is given only when every seed of both groups reached it. Whether a budget was long enough: the *late
gain* of a seed is the mean of its last quarter of iterations minus the mean of the quarter before (quarter-long
windows, so that an oscillating curve does not read as rising); a group whose mean late gain is at least 10 % of
the best final is listed as still rising. When no group's mean final is at least 0.05 above its mean *start* (the
first 5 % of its logged values), nothing learned within the budget: the 50 % / 80 % levels are then crossed by
noise, and the verdict says it cannot be checked instead of reading them.

Curves that climb and then fall back (the small preset's open_scissors, 2026-12-24) make the best final a poor
level: 80 % of it is crossed on the way up. So the report also gives each seed's *peak* (its best window of the
final value's width) and the iterations to 80 % of the *best peak* (the highest group mean of the peaks); a
group whose mean peak is at least 10 % of the best peak above its mean final is listed as falling back, and the
"faster" verdict then reads the peak level too. The *head start* (issue 21's measure) is the mean over a seed's
first 20 logged values; with a warm-start and a PPO group the report checks issue 21's bar: warm-start's mean
head start at least a quarter of the way from PPO's to the best final.

Every number above comes from the training curve, i.e. from a policy that changes each iteration. Where the
trials have ``eval.json`` (`dexteach.experiments.trial.evaluate_trial`: the final checkpoint, frozen, over the
spec's ``eval_episodes``), a second table per task gives the final policy's success and normalised return,
mean action and sampled, beside the training window's final success: what a user gets from the checkpoint.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dexteach import rundir
from dexteach.errors import DexteachError
from dexteach.experiments.status import load_experiment
from dexteach.experiments.trial import eval_number, read_eval, trial_state
from dexteach.plots import legend_with_markers, read_metrics, save_figure

LEVELS = (0.5, 0.8)
FINAL_SHARE = 0.05
LATE_SHARE = 0.25
RISING_SHARE = 0.10
LEARNED_MIN = 0.05
FALL_SHARE = 0.10
HEAD_ITERS = 20
HEAD_BAR = 0.25

# The thesis's statements about Figs. 5-8 (Sec. V.C), compared with what the runs show.
CLAIMS = {
    "open_scissors": ("Fig. 6: IBC-RL converges in about 3000 iterations, PPO in about 6000 (ratio about 0.5).",
                      "faster", 0.5),
    "close_door": ("Fig. 7: IBC-RL converges in about 3000 iterations, PPO in about 5000 (ratio about 0.6); the "
                   "first 2000 iterations are not faster.", "faster", 0.6),
    "grasp_and_place": ("Fig. 5: only IBC-RL learns the task; PPO and warm-start stay low.", "only", None),
    "swing_cup": ("Fig. 8: little early gain from IBC-RL on this simple task; it helps to converge and hold.",
                  "little", None),
}


@dataclass
class Curve:
    """One trial's normalised return per iteration (NaN where none was logged) and its events."""

    values: np.ndarray
    success: float | None
    switches: list[int] = field(default_factory=list)
    replays: list[int] = field(default_factory=list)
    evaluation: dict[str, dict] | None = None
    """eval.json's entries (policy -> success_rate, normalised_return, ...) of the final checkpoint, if any."""


def read_curve(run_dir: Path, budget: int) -> Curve | None:
    """The trial's curve from its metrics, or None when it has none yet."""
    if not rundir.has_metrics(run_dir):
        return None
    _, rows = read_metrics(run_dir)
    values = np.full(budget, np.nan)
    success, switches, replays = None, [], []
    for r in rows:
        it = int(r.get("iteration", 0))
        if "env_steps" in r and 1 <= it <= budget and isinstance(r.get("normalised_return"), int | float):
            values[it - 1] = float(r["normalised_return"])
        if "env_steps" in r and isinstance(r.get("success_rate"), int | float):
            success = float(r["success_rate"])
        for ev in r.get("events", []):
            if ev.get("event") == "subtask_switch":
                switches.append(int(ev["iteration"]))
            elif ev.get("event") == "replay":
                replays.append(int(ev["iteration"]))
    return Curve(values, success, switches, replays)


def final_value(values: np.ndarray) -> float:
    """Mean of the last 5 % of the logged values (at least one); NaN when nothing was logged."""
    have = values[~np.isnan(values)]
    if not len(have):
        return math.nan
    return float(have[-_end_width(values):].mean())


def start_value(values: np.ndarray) -> float:
    """Mean of the first 5 % of the logged values (as many as the final value reads); NaN when nothing was logged."""
    have = values[~np.isnan(values)]
    return float(have[:_end_width(values)].mean()) if len(have) else math.nan


def _end_width(values: np.ndarray) -> int:
    """How many logged values the final (and start) value averages: 5 % of the budget, at least one."""
    return max(1, round(FINAL_SHARE * len(values)))


def peak_value(values: np.ndarray) -> float:
    """The best mean over a window of consecutive logged values as wide as the final value's; NaN when none."""
    have = values[~np.isnan(values)]
    if not len(have):
        return math.nan
    w = min(_end_width(values), len(have))
    return float(np.convolve(have, np.ones(w) / w, mode="valid").max())


def head_start(values: np.ndarray) -> float:
    """Mean of the first HEAD_ITERS logged values (issue 21's head-start measure); NaN when nothing was logged."""
    have = values[~np.isnan(values)][:HEAD_ITERS]
    return float(have.mean()) if len(have) else math.nan


def late_gain(values: np.ndarray) -> float:
    """Mean of the last quarter of the budget minus the mean of the quarter before (NaN when either is empty)."""
    q = max(1, round(LATE_SHARE * len(values)))
    late, before = values[len(values) - q:], values[max(0, len(values) - 2 * q):len(values) - q]
    late, before = late[~np.isnan(late)], before[~np.isnan(before)]
    return float(late.mean() - before.mean()) if len(late) and len(before) else math.nan


def nanmean(xs: list[float]) -> float:
    """Mean of the non-NaN values; NaN (no warning) when there are none."""
    have = [x for x in xs if not math.isnan(x)]
    return float(np.mean(have)) if have else math.nan


def first_reach(values: np.ndarray, level: float) -> int | None:
    """First iteration (1-based) whose value is >= level, or None (not reached)."""
    hit = np.nonzero(values >= level)[0]
    return int(hit[0]) + 1 if len(hit) else None


def _mean_std(xs: list[float], signed: bool = False) -> str:
    xs = [x for x in xs if x is not None and not math.isnan(x)]
    if not xs:
        return "-"
    fmt = "+.3f" if signed else ".3f"
    return f"{np.mean(xs):{fmt}} ± {np.std(xs):.3f}" if len(xs) > 1 else f"{xs[0]:{fmt}}"


def _reach_cell(its: list[int | None]) -> str:
    got = [i for i in its if i is not None]
    if not got:
        return "not reached"
    spread = f" ± {np.std(got):.0f}" if len(got) > 1 else ""
    return f"{np.mean(got):.0f}{spread} ({len(got)}/{len(its)})"


@dataclass
class GroupStats:
    """A group's numbers on one task."""

    name: str
    label: str
    curves: list[Curve]
    finals: list[float]
    reach: dict[float, list[int | None]]
    unfinished: int = 0
    """Trials of the group that have not reached their budget: left out of every number (never mixed in)."""
    peaks: list[float] = field(default_factory=list)
    peak_reach: list[int | None] = field(default_factory=list)
    """Per seed, the first iteration at 80 % of the best peak (None: not reached)."""

    @property
    def fall(self) -> float:
        """Mean peak minus mean final: how far the group fell back after its peak (NaN without data)."""
        return nanmean(self.peaks) - nanmean(self.finals)

    def mean_reach(self, level: float) -> float | None:
        """Mean iterations to `level` when every seed reached it, else None."""
        return _mean_if_all(self.reach[level])


def task_stats(out: Path, exp: dict, task: str) -> tuple[list[GroupStats], float]:
    """Per group on `task`: curves, finals and iterations to each level; and the best final."""
    groups: list[GroupStats] = []
    for name, label in exp["groups"].items():
        curves, unfinished = [], 0
        for t in exp["trials"]:
            if t["task"] == task and t["group"] == name:
                run_dir = out / task / name / f"seed{t['seed']}"
                if trial_state(run_dir, t["iterations"]) != "done":  # a partial curve is not a final result
                    unfinished += 1
                    continue
                c = read_curve(run_dir, t["iterations"])
                if c is not None:
                    c.evaluation = read_eval(run_dir)
                    curves.append(c)
        groups.append(GroupStats(name, label, curves, [final_value(c.values) for c in curves], {}, unfinished,
                                 [peak_value(c.values) for c in curves]))
    best, top = best_of(groups, "finals"), best_of(groups, "peaks")
    for g in groups:
        g.reach = {lv: [first_reach(c.values, lv * best) if not math.isnan(best) else None for c in g.curves]
                   for lv in LEVELS}
        g.peak_reach = [first_reach(c.values, 0.8 * top) if not math.isnan(top) else None for c in g.curves]
    return groups, best


def best_of(groups: list[GroupStats], attr: str) -> float:
    """The highest group mean of `attr` ("finals" or "peaks"); NaN when no group has data."""
    means = [m for m in (nanmean(getattr(g, attr)) for g in groups) if not math.isnan(m)]
    return float(max(means)) if means else math.nan


def falling(groups: list[GroupStats]) -> list[GroupStats]:
    """The groups whose mean peak is at least FALL_SHARE of the best peak above their mean final."""
    top = best_of(groups, "peaks")
    return [g for g in groups if g.curves and g.fall >= FALL_SHARE * top]


def _mean_if_all(its: list[int | None]) -> float | None:
    """Mean of the iterations when every seed has one, else None."""
    return float(np.mean(its)) if its and all(i is not None for i in its) else None


def head_start_note(groups: list[GroupStats], best: float) -> str | None:
    """Issue 21's head-start bar, read when the task has a warm-start and a PPO group with data; else None."""
    by = {g.name: g for g in groups if g.curves}
    if "warm-start" not in by or "ppo" not in by or math.isnan(best):
        return None
    ws, ppo = (nanmean([head_start(c.values) for c in by[n].curves]) for n in ("warm-start", "ppo"))
    bar = ppo + HEAD_BAR * (best - ppo)
    verdict = "met" if ws >= bar else "not met"
    return (f"Head start (issue 21): warm-start's mean over its first {HEAD_ITERS} logged iterations {ws:.3f}, "
            f"PPO's {ppo:.3f}; the bar, a quarter of the way from PPO's to the best final ({best:.3f}), is "
            f"{bar:.3f}: {verdict}.")


def plot(out_png: Path, title: str, panels: dict[str, list[GroupStats]]) -> Path:
    """One panel per task: mean line and +-1 std band per group, switches (dotted) and replays (ticks)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(panels)
    cols = min(2, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.4 * cols, 4.0 * rows), dpi=110, squeeze=False)
    for ax, (task, groups) in zip(axes.flat, panels.items(), strict=False):
        for g in groups:
            if not g.curves:
                continue
            ys = np.stack([c.values for c in g.curves])
            x = np.arange(1, ys.shape[1] + 1)
            with warnings.catch_warnings():  # iterations before any seed logged a value: NaN, no warning
                warnings.simplefilter("ignore", RuntimeWarning)
                mean, std = np.nanmean(ys, axis=0), np.nanstd(ys, axis=0)
            (line,) = ax.plot(x, mean, lw=1.4, label=f"{g.label} ({len(g.curves)} seed{'s' * (len(g.curves) != 1)})")
            ax.fill_between(x, mean - std, mean + std, alpha=0.2, color=line.get_color(), lw=0)
            for c in g.curves:
                for s in c.switches:
                    ax.axvline(s, color=line.get_color(), ls=":", lw=0.9)
                if c.replays:
                    ax.plot(c.replays, [0.01] * len(c.replays), "|", ms=9, color=line.get_color())
        ax.set_title(task.replace("_", " "))
        ax.set_xlabel("iterations")
        ax.set_ylabel("normalised return")
        ax.set_ylim(0.0, 1.0)
        ax.grid(alpha=0.3)
        drawn = [c for g in groups for c in g.curves]
        legend_with_markers(ax, any(c.switches for c in drawn), any(c.replays for c in drawn), fontsize=8,
                            loc="upper left")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, out_png)


def compare(task: str, groups: list[GroupStats], best: float) -> str | None:
    """A sentence on the thesis's claim for `task` and whether these runs agree, or None when not comparable."""
    if task not in CLAIMS:
        return None
    claim, kind, _ = CLAIMS[task]
    by = {g.name: g for g in groups}
    ibc, ppo = by.get("ibc-rl"), by.get("ppo")
    if ibc is None or ppo is None or not ibc.curves or not ppo.curves:
        return None  # an ablation: see compare_ablation
    f_ibc, f_ppo = nanmean(ibc.finals), nanmean(ppo.finals)
    i80, p80 = ibc.mean_reach(0.8), ppo.mean_reach(0.8)
    i50, p50 = ibc.mean_reach(0.5), ppo.mean_reach(0.5)
    ours = (f"Here (best final {best:.3f}): final ibc-rl {_num(f_ibc)} vs ppo {_num(f_ppo)}; iterations to 80 %: "
            f"ibc-rl {_it(i80)}, ppo {_it(p80)}; to 50 %: ibc-rl {_it(i50)}, ppo {_it(p50)}.")
    budget = len(ibc.curves[0].values)
    if kind == "faster":
        if i80 is not None and p80 is None:  # PPO would need more than the budget: the ratio is below i80 / budget
            bound = i80 / budget
            verdict = (f"ratio below {bound:.2f} (not every PPO seed reached 80 % within {budget}): "
                       + ("agrees (IBC-RL clearly faster)." if bound <= 0.75 else "cannot tell within this budget."))
        elif i80 is None or p80 is None:
            verdict = "cannot be checked: not every seed of both methods reached 80 %."
        else:
            ratio = i80 / p80
            verdict = (f"ratio {ratio:.2f}: " + ("agrees (IBC-RL clearly faster)." if ratio <= 0.75 else
                       "differs: IBC-RL is not clearly faster here."))
    elif kind == "only":
        learns_ppo = p50 is not None
        if not learns_ppo and i50 is not None:
            verdict = "agrees: not every PPO seed reaches 50 %, every IBC-RL seed does."
        elif learns_ppo:
            verdict = "differs: every PPO seed reaches 50 % too."
        else:
            verdict = "differs: not every IBC-RL seed reaches 50 %."
    else:
        if i50 is None or p50 is None:
            verdict = "cannot be checked: not every seed of both methods reached 50 %."
        else:
            verdict = (f"early ratio (50 %) {i50 / p50:.2f}: " + (
                "agrees (little early gain)." if i50 / p50 >= 0.75 else "differs: IBC-RL gains early here."))
    if kind == "faster" and (fell := falling(groups)) and not nothing_learned(groups):
        top = best_of(groups, "peaks")
        ip, pp = _mean_if_all(ibc.peak_reach), _mean_if_all(ppo.peak_reach)
        names = ", ".join(f"{g.label} ({g.fall:.3f})" for g in fell)
        if ip is None or pp is None:
            peak = "cannot be checked: not every seed of both methods reached it."
        else:
            peak = f"ratio {ip / pp:.2f}: " + ("agrees (IBC-RL clearly faster)." if ip / pp <= 0.75 else
                                               "differs: IBC-RL is not clearly faster here.")
        verdict += (f" Some curves fall back after their peak ({names}: mean peak minus mean final), so 80 % of "
                    f"the best final is crossed on the way up; to 80 % of the best peak ({top:.3f}): ibc-rl "
                    f"{_it(ip)}, ppo {_it(pp)}: {peak}")
    verdict = nothing_learned(groups) or verdict
    fewest = min(len(ibc.curves), len(ppo.curves))
    if fewest < 3:  # the rule reads means; with one or two seeds it says nothing about the spread
        verdict += (f" Preliminary: {len(ibc.curves)} ibc-rl and {len(ppo.curves)} ppo seed(s) finished; "
                    "seed-to-seed spread is not yet known.")
    return f"**{task}**. Thesis {claim} {ours} Verdict: {verdict}"


def nothing_learned(groups: list[GroupStats]) -> str | None:
    """The verdict when no group's mean final is LEARNED_MIN above its mean start, else None."""
    gains = [nanmean(g.finals) - nanmean([start_value(c.values) for c in g.curves]) for g in groups if g.curves]
    gains = [x for x in gains if not math.isnan(x)]
    if not gains or max(gains) >= LEARNED_MIN:
        return None
    return (f"cannot be checked: no group learns within this budget (mean final minus mean start at most "
            f"{max(gains):+.3f}, under {LEARNED_MIN}), so the 50 % / 80 % levels are crossed by noise.")


def _final(by: dict[str, GroupStats], name: str) -> float:
    g = by.get(name)
    return math.nan if g is None else nanmean(g.finals)


def _order(by: dict[str, GroupStats], names: list[str]) -> str:
    finals = [_final(by, n) for n in names]
    if any(math.isnan(f) for f in finals):
        return "cannot be checked: some arms have no data."
    shown = ", ".join(f"{by[n].label} {f:.3f}" for n, f in zip(names, finals, strict=True))
    ok = all(a >= b for a, b in zip(finals, finals[1:], strict=False))
    return f"final {shown}: " + ("agrees (in that order)." if ok else "differs (not in that order).")


def _spread(by: dict[str, GroupStats], steadier: str, other: str) -> str:
    """Whether arm `steadier` varies less over seeds than `other`: std of the final values."""
    a, b = by[steadier].finals, by[other].finals
    if len(a) < 2 or len(b) < 2:
        return "cannot be checked: an arm has fewer than 2 finished seeds."
    sa, sb = float(np.std(a)), float(np.std(b))
    shown = f"std of the final values over seeds: {by[steadier].label} {sa:.3f}, {by[other].label} {sb:.3f}"
    return f"{shown}: " + ("agrees." if sa < sb else "differs.")


@dataclass(frozen=True)
class AblationClaim:
    """The thesis's statement about one ablation (Sec. V.B) and the arms its verdict reads."""

    text: str
    order: list[str]
    """Arms whose mean final normalised return should come in decreasing order."""
    steadier: tuple[str, str] | None = None
    """(the arm the thesis says varies less over seeds, the other one), where it says so."""


ABLATION_CLAIMS = {  # keyed by spec name
    "fig9": AblationClaim("Fig. 9: subtask demos (switch after 300) end above a warm start on entire-task demos.",
                          ["subtask", "warm_whole"]),
    "fig10": AblationClaim("Fig. 10: the more noise on the expert demos, the less they help (n = 0 best, n = 3 "
                           "helpless).", ["n0", "n1", "n2", "n3"]),
    "fig11": AblationClaim("Fig. 11: six human demos beat a single one, even the best, and vary less.",
                           ["six", "one"], steadier=("six", "one")),
    "fig12": AblationClaim("Fig. 12: replaying subtask demos corrupts learning less than replaying entire-task "
                           "human demos.", ["human_subtask", "human_whole_a"]),
}


def compare_ablation(name: str, task: str, groups: list[GroupStats]) -> str | None:
    """The ablation claim of spec `name` on `task`, with the final-value order as the verdict."""
    if name not in ABLATION_CLAIMS:
        return None
    claim = ABLATION_CLAIMS[name]
    by = {g.name: g for g in groups}
    if not all(n in by for n in claim.order):
        return None
    note = (f"**{task}**. Thesis {claim.text} Verdict on final normalised return: "
            f"{nothing_learned(groups) or _order(by, claim.order)}")
    if claim.steadier:
        note += " Verdict on the spread: " + _spread(by, *claim.steadier)
    return note


def _num(x: float) -> str:
    return "-" if math.isnan(x) else f"{x:.3f}"


def _it(x: float | None) -> str:
    return "not reached by every seed" if x is None else f"{x:.0f}"


def eval_table(groups: list[GroupStats], episodes: int | None) -> list[str]:
    """The final policies' table (markdown lines) of one task; none when no trial has an evaluation."""
    if not any(c.evaluation for g in groups for c in g.curves):
        return []
    size = f"{episodes} episodes" if episodes else "its episodes"
    lines = [f"Final policy, evaluated (each trial's last checkpoint, frozen, {size} from the task's reset "
             "distribution with fixed evaluation seeds; `eval.json`): success and normalised return with the "
             "mean action and with sampled actions, beside the training window's final success.", "",
             "| group | evaluated | success, mean action | success, sampled | norm. return, mean action | "
             "norm. return, sampled | training final success |", "|---|---|---|---|---|---|---|"]
    for g in (g for g in groups if g.curves):  # a group left out (--only) or not finished has no row
        have = [c for c in g.curves if c.evaluation]
        cells = [_mean_std([eval_number(c.evaluation, p, k) for c in have])
                 for k in ("success_rate", "normalised_return") for p in ("mean", "sampled")]
        lines.append(f"| {g.label} | {len(have)}/{len(g.curves)} | {' | '.join(cells)} | "
                     f"{_mean_std([c.success for c in have])} |")
    return [*lines, ""]


def write_report(out: Path, report_dir: Path) -> list[Path]:
    """Write ``<name>.png`` and ``report.md`` into `report_dir`; return their paths."""
    out, report_dir = Path(out), Path(report_dir)
    exp = load_experiment(out)
    panels, bests = {}, {}
    for task in exp["tasks"]:
        panels[task], bests[task] = task_stats(out, exp, task)
    if not any(g.curves for gs in panels.values() for g in gs):
        raise DexteachError(f"{out}: no trial has metrics yet")
    png = plot(report_dir / f"{exp['name']}.png", exp.get("title") or exp["name"], panels)
    budgets = sorted({t["iterations"] for t in exp["trials"]})
    lines = [f"# {exp.get('title') or exp['name']}", ""]
    if exp.get("figure"):
        lines += [f"Thesis: {exp['figure']}", ""]
    lines += [f"Preset `{exp['preset']}`, budget {', '.join(map(str, budgets))} iterations. Normalised return in "
              "[0, 1] (the task's reward range), mean ± std over seeds. Iterations to 50 % / 80 % of the best "
              "final normalised return: mean ± std over the seeds that reached it (reached/total); "
              "\"not reached\" is never extrapolated. Late gain: the mean of the last quarter of the budget "
              "minus the mean of the quarter before, i.e. how much the curve still rose at the end. "
              f"First {HEAD_ITERS}: the mean over a seed's first {HEAD_ITERS} logged iterations (the head start). "
              "Peak: a seed's best window of the final value's width (5 % of the budget); the best peak is the "
              "highest group mean of those. Numbers from "
              f"each trial's {rundir.METRICS}.", "",
              f"![{exp['name']}]({png.name})", ""]
    notes = []
    for task, groups in panels.items():
        ref = next((g for g in groups if g.name == "ppo"), groups[0])
        lines += [f"## {task}", "", f"Best final normalised return: {bests[task]:.3f}." if not math.isnan(bests[task])
                  else "No data yet.", "",
                  f"| group | seeds | final norm. return | its to 50 % | its to 80 % | ratio to {ref.label} (80 %) "
                  f"| final success | late gain | first {HEAD_ITERS} | peak | its to 80 % of best peak |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        left, rising = sum(g.unfinished for g in groups), []
        if left:
            lines[-2:-2] = [f"{left} unfinished trial(s) left out of every number below.", ""]
        for g in groups:
            r, r_ref = g.mean_reach(0.8), ref.mean_reach(0.8)
            ratio = f"{r / r_ref:.2f}" if r is not None and r_ref else "n/a"
            succ = _mean_std([c.success for c in g.curves])
            gains = [late_gain(c.values) for c in g.curves]
            lines.append(f"| {g.label} | {len(g.curves)} | {_mean_std(g.finals)} | {_reach_cell(g.reach[0.5])} | "
                         f"{_reach_cell(g.reach[0.8])} | {ratio} | {succ} | {_mean_std(gains, signed=True)} | "
                         f"{_mean_std([head_start(c.values) for c in g.curves])} | {_mean_std(g.peaks)} | "
                         f"{_reach_cell(g.peak_reach)} |")
            if (gain := nanmean(gains)) >= RISING_SHARE * bests[task]:
                rising.append(f"{g.label} (+{gain:.3f})")
        lines.append("")
        lines += eval_table(groups, exp.get("eval_episodes"))
        top = best_of(groups, "peaks")
        if not math.isnan(top):
            lines += [f"Best peak normalised return: {top:.3f}.", ""]
        if fell := falling(groups):
            lines += [f"Falling back after the peak: {', '.join(f'{g.label} (-{g.fall:.3f})' for g in fell)}: the "
                      f"mean peak is at least {FALL_SHARE * 100:.0f} % of the best peak above the mean final.", ""]
        if head := head_start_note(groups, bests[task]):
            lines += [head, ""]
        if rising:
            lines += [f"Still rising at the budget: {', '.join(rising)}: the mean late gain is at least "
                      f"{RISING_SHARE * 100:.0f} % of the best final, so a larger budget may move these numbers.", ""]
        note = compare(task, groups, bests[task]) or compare_ablation(exp["name"], task, groups)
        if note:
            notes.append(note)
    if notes:
        lines += ["## Compared with the thesis", "",
                  "The thesis's budgets are 4000-6000 iterations of its `thesis` preset; iteration counts of other "
                  "presets or budgets compare only as ratios. The verdicts use a fixed rule: faster = ratio of "
                  "mean iterations to 80 % <= 0.75; little early gain = ratio at 50 % >= 0.75; only IBC-RL "
                  "learns = every IBC-RL seed reaches 50 % and not every PPO seed does; ablations: the arms' "
                  "mean final values come in the stated order, and where the thesis says an arm varies less, "
                  "its final values have the smaller std over seeds. No verdict is read when no group's mean "
                  f"final is at least {LEARNED_MIN} above its mean start (first 5 % of iterations): nothing "
                  "learned, and the levels are crossed by noise.", ""]
        lines += [n + "\n" for n in notes]
    md = report_dir / "report.md"
    tmp = md.with_name(".report.md.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(md)
    return [png, md]

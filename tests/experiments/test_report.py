"""Report maths on hand-written metrics.jsonl files: finals, iterations to 50 % / 80 %, not reached, ratios."""

import json

import numpy as np

from dexteach.cli import main
from dexteach.experiments.report import final_value, first_reach, head_start, late_gain, peak_value, start_value

CURVES = {  # group -> seed -> normalised return per iteration (budget 20)
    "ibc-rl": {0: [0.1] * 4 + [0.5] * 4 + [0.9] * 12, 1: [None] + [0.1] * 5 + [0.5] * 4 + [0.7] * 10},
    "ppo": {0: [0.2] * 10 + [0.45] * 10, 1: [0.2] * 20},
}


def write_experiment(root, task="open_scissors"):
    trials = []
    for group, seeds in CURVES.items():
        for seed, values in seeds.items():
            run = root / task / group / f"seed{seed}"
            run.mkdir(parents=True)
            rows = []
            for it, v in enumerate(values, start=1):
                events = [{"iteration": 4, "event": "subtask_switch"}] if (group, seed, it) == ("ibc-rl", 0, 4) else []
                rows.append({"iteration": it, "env_steps": it * 512, "normalised_return": v,
                             "success_rate": 0.5 * seed, "events": events})
            (run / "metrics.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")
            (run / "done.json").write_text(json.dumps({"iterations": 20}))  # finished, as the runner marks it
            trials.append({"task": task, "group": group, "seed": seed, "iterations": 20})
    (root / "experiment.json").write_text(json.dumps({
        "name": "hand", "title": "hand-made", "figure": "", "preset": "small", "tasks": [task],
        "groups": {g: g for g in ("ppo", "warm-start", "ibc-rl") if g in CURVES}, "trials": trials}))


def test_final_and_first_reach_by_hand():
    v = np.array([np.nan, 0.1, 0.5, 0.5] + [0.7] * 16)
    assert first_reach(v, 0.5) == 3 and first_reach(v, 0.71) is None
    assert final_value(v) == 0.7  # last 5 % of 20 = 1 value
    assert abs(final_value(np.array([0.0] * 30 + [1.0, 0.5])) - 0.75) < 1e-12  # round(1.6) = 2 values
    assert np.isnan(final_value(np.full(5, np.nan)))
    assert abs(start_value(np.array([np.nan, 0.2, 0.4] + [0.9] * 37)) - 0.3) < 1e-12  # first 2 logged of 40
    assert np.isnan(start_value(np.full(5, np.nan)))


def test_late_gain_by_hand():
    # budget 20: quarters of 5; mean of its 16-20 (17/19) minus mean of its 11-15 (12/19)
    assert abs(late_gain(np.arange(20) / 19.0) - 5 / 19) < 1e-12
    # budget 40: quarters of 10; (0.5 + 0.9) / 10 - (0.2 + 0.4) / 10
    v = np.zeros(40)
    v[28:30], v[38:40] = [0.2, 0.4], [0.5, 0.9]
    assert abs(late_gain(v) - 0.08) < 1e-12
    assert abs(late_gain(np.array([0.1] * 30 + [0.6] * 10)) - 0.5) < 1e-12 and late_gain(np.full(40, 0.3)) == 0.0
    # an oscillating curve with no trend does not read as rising: both quarters average 0.15
    assert abs(late_gain(np.array([0.1, 0.2] * 20))) < 1e-12
    assert np.isnan(late_gain(np.array([0.2] * 15 + [np.nan] * 5)))  # nothing logged in the last quarter


def test_peak_and_head_start_by_hand():
    # budget 40: windows of 2 logged values; best window (0.8 + 0.7) / 2
    v = np.array([np.nan] + [0.1] * 9 + [0.6, 0.8, 0.7] + [0.3] * 27)
    assert abs(peak_value(v) - 0.75) < 1e-12 and abs(final_value(v) - 0.3) < 1e-12
    assert abs(head_start(v) - (0.1 * 9 + 0.6 + 0.8 + 0.7 + 0.3 * 8) / 20) < 1e-12  # first 20 logged, its 2-21
    assert abs(peak_value(np.array([0.2, 0.4])) - 0.4) < 1e-12  # budget 2: a window of one
    assert abs(head_start(np.array([np.nan, 0.2, 0.4])) - 0.3) < 1e-12  # fewer than 20 logged: those
    assert np.isnan(peak_value(np.full(5, np.nan))) and np.isnan(head_start(np.full(5, np.nan)))
    assert peak_value(np.arange(40) / 39.0) == final_value(np.arange(40) / 39.0)  # a rising curve peaks at its end


def test_curves_that_fall_back_are_flagged_and_read_at_the_peak(tmp_path):
    saved = {g: dict(c) for g, c in CURVES.items()}
    # budget 20 (windows of one): both climb and fall back; ppo passes 80 % of the best final (0.45) first
    CURVES["ibc-rl"] = {0: [0.1] * 4 + [0.9] * 4 + [0.4] * 12, 1: [0.1] * 6 + [0.9] * 4 + [0.4] * 10}
    CURVES["ppo"] = {0: [0.1] * 2 + [0.5] * 8 + [0.8] * 5 + [0.45] * 5,
                     1: [0.1] * 2 + [0.5] * 10 + [0.8] * 3 + [0.45] * 5}
    try:
        write_experiment(tmp_path)
        assert main(["experiment", "report", str(tmp_path), "--out", str(tmp_path / "rep")]) == 0
    finally:
        CURVES.clear()
        CURVES.update(saved)
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "Best final normalised return: 0.450." in md and "Best peak normalised return: 0.900." in md
    # 80 % of 0.45 = 0.36: ibc-rl at 5 / 7, ppo at 3 / 3; 80 % of 0.9 = 0.72: ibc-rl 5 / 7, ppo 11 / 13
    assert "| 0.900 ± 0.000 | 6 ± 1 (2/2) |" in md and "| 0.800 ± 0.000 | 12 ± 1 (2/2) |" in md
    assert "ratio 2.00: differs" in md
    assert "Falling back after the peak: ppo (-0.350), ibc-rl (-0.500)" in md
    assert ("to 80 % of the best peak (0.900): ibc-rl 6, ppo 12: ratio 0.50: agrees (IBC-RL clearly faster).") in md


def test_the_head_start_bar_by_hand(tmp_path):
    # best final 0.8 (ibc-rl); ppo's first 20: (0.325 + 0.2) / 2 = 0.2625; bar 0.2625 + (0.8 - 0.2625) / 4
    for level, verdict in ((0.3, "not met"), (0.5, "met")):
        CURVES["warm-start"] = {0: [level] * 20, 1: [level] * 20}
        try:
            write_experiment(tmp_path / verdict)
            assert main(["experiment", "report", str(tmp_path / verdict), "--out", str(tmp_path / verdict / "r")]) == 0
        finally:
            del CURVES["warm-start"]
        md = (tmp_path / verdict / "r" / "report.md").read_text()
        assert (f"Head start (issue 21): warm-start's mean over its first 20 logged iterations {level:.3f}, PPO's "
                f"0.263; the bar, a quarter of the way from PPO's to the best final (0.800), is 0.397: "
                f"{verdict}.") in md
    write_experiment(tmp_path / "none")
    assert main(["experiment", "report", str(tmp_path / "none"), "--out", str(tmp_path / "none" / "r")]) == 0
    assert "Head start" not in (tmp_path / "none" / "r" / "report.md").read_text()  # no warm-start group


def test_report_table_against_hand_computed_numbers(tmp_path, capsys):
    write_experiment(tmp_path)
    assert main(["experiment", "report", str(tmp_path), "--out", str(tmp_path / "rep")]) == 0
    md = (tmp_path / "rep" / "report.md").read_text()
    # best final = mean(0.9, 0.7) = 0.8 -> levels 0.4 and 0.64
    assert "Best final normalised return: 0.800." in md
    assert "| ibc-rl | 2 | 0.800 ± 0.100 | 6 ± 1 (2/2) | 10 ± 1 (2/2) | n/a | 0.250 ± 0.250 |" in md
    assert "| ppo | 2 | 0.325 ± 0.125 | 11 (1/2) | not reached | n/a | 0.250 ± 0.250 |" in md
    # every hand curve is flat over its last two quarters (its 11-20)
    assert md.count("| +0.000 ± 0.000 |") == 2 and "Still rising" not in md
    # no ratio from partial reaches, only a bound: ibc-rl 10 iterations, ppo > budget 20
    assert "iterations to 80 %: ibc-rl 10, ppo not reached by every seed; to 50 %: ibc-rl 6" in md
    assert "Verdict: ratio below 0.50 (not every PPO seed reached 80 % within 20): agrees" in md
    assert (tmp_path / "rep" / "hand.png").stat().st_size > 10_000


def test_the_final_policy_table_by_hand(tmp_path):
    write_experiment(tmp_path)
    (tmp_path / "rep").mkdir()
    assert main(["experiment", "report", str(tmp_path), "--out", str(tmp_path / "rep")]) == 0
    assert "Final policy, evaluated" not in (tmp_path / "rep" / "report.md").read_text()  # no eval.json yet
    numbers = {("ibc-rl", 0): (1.0, 0.25, 0.6, 0.3), ("ibc-rl", 1): (0.0, 0.75, 0.2, 0.5),
               ("ppo", 0): (0.0, 0.5, 0.1, 0.2)}
    for (group, seed), (m_s, s_s, m_n, s_n) in numbers.items():
        (tmp_path / "open_scissors" / group / f"seed{seed}" / "eval.json").write_text(json.dumps({
            "iteration": 20, "episodes": 8,
            "mean": {"success_rate": m_s, "normalised_return": m_n},
            "sampled": {"success_rate": s_s, "normalised_return": s_n}}))
    # ppo seed 1: an evaluation of another iteration (a smaller budget) is not this trial's
    (tmp_path / "open_scissors/ppo/seed1/eval.json").write_text(json.dumps({
        "iteration": 10, "episodes": 8, "mean": {"success_rate": 1.0}, "sampled": {"success_rate": 1.0}}))
    assert main(["experiment", "report", str(tmp_path), "--out", str(tmp_path / "rep")]) == 0
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "Final policy, evaluated" in md
    # success mean action (1, 0) -> 0.5 ± 0.5; sampled (0.25, 0.75) -> 0.5 ± 0.25; norm. (0.6, 0.2), (0.3, 0.5);
    # training final success: seeds 0 and 1 log 0.0 and 0.5
    assert "| ibc-rl | 2/2 | 0.500 ± 0.500 | 0.500 ± 0.250 | 0.400 ± 0.200 | 0.400 ± 0.100 | 0.250 ± 0.250 |" in md
    assert "| ppo | 1/2 | 0.000 | 0.500 | 0.100 | 0.200 | 0.000 |" in md


def test_ratio_when_every_seed_reaches(tmp_path):
    CURVES["ppo"] = {0: [0.1] * 15 + [0.8] * 5, 1: [0.1] * 13 + [0.8] * 7}  # 80 % of 0.8 at 16 and 14
    try:
        write_experiment(tmp_path)
        assert main(["experiment", "report", str(tmp_path), "--out", str(tmp_path / "rep")]) == 0
    finally:
        CURVES["ppo"] = {0: [0.2] * 10 + [0.45] * 10, 1: [0.2] * 20}
    md = (tmp_path / "rep" / "report.md").read_text()
    # ibc-rl 10 vs ppo 15 iterations to 0.64 -> ratio 0.67 <= 0.75: agrees
    assert "| ibc-rl | 2 | 0.800 ± 0.100 | 6 ± 1 (2/2) | 10 ± 1 (2/2) | 0.67 |" in md
    assert "ratio 0.67: agrees (IBC-RL clearly faster). Preliminary: 2 ibc-rl and 2 ppo seed(s) finished" in md


def test_three_seeds_each_are_not_called_preliminary(tmp_path):
    CURVES["ibc-rl"][2] = [0.1] * 4 + [0.5] * 4 + [0.9] * 12
    CURVES["ppo"][2] = [0.2] * 20
    try:
        write_experiment(tmp_path)
        assert main(["experiment", "report", str(tmp_path), "--out", str(tmp_path / "rep")]) == 0
    finally:
        del CURVES["ibc-rl"][2], CURVES["ppo"][2]
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "| ibc-rl | 3 |" in md and "| ppo | 3 |" in md
    assert "**open_scissors**." in md and "Preliminary" not in md


def test_unfinished_trials_are_left_out_and_counted(tmp_path):
    from dexteach.experiments.report import task_stats

    write_experiment(tmp_path)
    exp = json.loads((tmp_path / "experiment.json").read_text())
    full, _ = task_stats(tmp_path, exp, "open_scissors")
    (tmp_path / "open_scissors" / "ppo" / "seed0" / "done.json").unlink()  # killed before its budget
    part, _ = task_stats(tmp_path, exp, "open_scissors")
    ppo_full, ppo_part = (next(g for g in gs if g.name == "ppo") for gs in (full, part))
    assert len(ppo_part.curves) == len(ppo_full.curves) - 1 and ppo_part.unfinished == 1


def _arm(name, finals):
    from dexteach.experiments.report import GroupStats

    return GroupStats(name, name, [], finals, {0.5: [], 0.8: []})


def test_fig11_verdict_checks_the_order_and_the_spread():
    from dexteach.experiments.report import compare_ablation

    # six: mean 0.51, std 0.01; one: mean 0.50, std 0.10 -> both parts of "better and varies less" hold
    note = compare_ablation("fig11", "open_scissors", [_arm("six", [0.50, 0.52]), _arm("one", [0.40, 0.60])])
    assert "final six 0.510, one 0.500: agrees (in that order)." in note
    assert "Verdict on the spread: std of the final values over seeds: six 0.010, one 0.100: agrees." in note
    note = compare_ablation("fig11", "open_scissors", [_arm("six", [0.3, 0.7]), _arm("one", [0.6, 0.62])])
    assert "differs (not in that order)." in note and "six 0.200, one 0.010: differs." in note
    note = compare_ablation("fig11", "open_scissors", [_arm("six", [0.5]), _arm("one", [0.4, 0.6])])
    assert "spread: cannot be checked: an arm has fewer than 2 finished seeds." in note
    assert "spread" not in compare_ablation("fig10", "open_scissors", [_arm(f"n{k}", [0.5, 0.6]) for k in range(4)])


def test_a_curve_rising_in_its_last_quarter_is_flagged(tmp_path):
    CURVES["ppo"][1] = [0.2] * 15 + [0.6] * 5  # late gain 0.6 - 0.2 = 0.4; seed 0's is 0
    try:
        write_experiment(tmp_path)
        assert main(["experiment", "report", str(tmp_path), "--out", str(tmp_path / "rep")]) == 0
    finally:
        CURVES["ppo"][1] = [0.2] * 20
    md = (tmp_path / "rep" / "report.md").read_text()
    # ppo mean gain 0.2 >= 10 % of the best final 0.8; ibc-rl's 0 is not
    assert "| +0.200 ± 0.200 |" in md
    assert "Still rising at the budget: ppo (+0.200): the mean late gain is at least 10 % of the best final" in md


def test_no_verdict_when_nothing_learns(tmp_path):
    saved = {g: dict(c) for g, c in CURVES.items()}
    # swing cup-like: every curve wanders near 0.1; ppo's mean final minus start is 0.04 < 0.05
    CURVES["ibc-rl"] = {0: [0.1] * 19 + [0.12], 1: [0.1] * 19 + [0.11]}
    CURVES["ppo"] = {0: [0.1] * 19 + [0.14], 1: [0.1] * 19 + [0.14]}
    try:
        write_experiment(tmp_path, task="swing_cup")
        assert main(["experiment", "report", str(tmp_path), "--out", str(tmp_path / "rep")]) == 0
        md = (tmp_path / "rep" / "report.md").read_text()
        assert ("Verdict: cannot be checked: no group learns within this budget (mean final minus mean start at "
                "most +0.040, under 0.05)") in md and "early ratio" not in md
        CURVES["ppo"] = {0: [0.1] * 19 + [0.16], 1: [0.1] * 19 + [0.16]}  # 0.06: learned, so the rule is read
        write_experiment(tmp_path / "b", task="swing_cup")
        assert main(["experiment", "report", str(tmp_path / "b"), "--out", str(tmp_path / "b" / "rep")]) == 0
        md = (tmp_path / "b" / "rep" / "report.md").read_text()
        assert "no group learns" not in md and "Verdict: early ratio (50 %)" in md
    finally:
        CURVES.clear()
        CURVES.update(saved)


def test_garbage_lines_in_metrics_are_skipped_and_a_corrupt_config_is_one_line(tmp_path, capsys):
    write_experiment(tmp_path)
    run = tmp_path / "open_scissors/ibc-rl/seed0"
    with (run / "metrics.jsonl").open("ab") as f:  # bytes that are not text, not objects, rows of the wrong shape
        f.write(b"\x7fELF\xd0\xff\n[1, 2]\n{\"env_steps\": 1, \"normalised_return\": 9}\n"
                b'{"iteration": 3, "env_steps": 3, "normalised_return": "high", "events": [7, {"event": "replay"}]}\n')
    assert main(["experiment", "report", str(tmp_path), "--out", str(tmp_path / "rep")]) == 0
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "| ibc-rl | 2 | 0.800 ± 0.100 | 6 ± 1 (2/2) | 10 ± 1 (2/2) | n/a | 0.250 ± 0.250 |" in md  # as without
    assert main(["plot", str(run), "--out", str(tmp_path / "p.png")]) == 0
    capsys.readouterr()
    (run / "config.json").write_bytes(b"\xd0\xff{")
    for argv in (["plot", str(run), "--out", str(tmp_path / "q.png")],
                 ["experiment", "report", str(tmp_path), "--out", str(tmp_path / "rep2")]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.endswith("config.json: not a text file"), err


def _saved_legends(monkeypatch) -> list[list[list[str]]]:
    """Per saved figure, the legend texts of each of its axes (read when the figure is saved)."""
    from matplotlib.figure import Figure

    seen, save = [], Figure.savefig

    def spy(fig, *args, **kwargs):
        seen.append([[t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes if ax.get_legend()])
        return save(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", spy)
    return seen


def _add_replay(run, iteration):
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    rows[iteration - 1]["events"].append({"iteration": iteration, "event": "replay"})
    (run / "metrics.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")


def test_the_legends_name_the_switch_line_and_the_replay_ticks(tmp_path, monkeypatch):
    from dexteach.plots import REPLAY_LABEL, SWITCH_LABEL

    write_experiment(tmp_path)
    ibc, ppo = tmp_path / "open_scissors/ibc-rl/seed0", tmp_path / "open_scissors/ppo/seed0"
    _add_replay(ibc, 9)
    for run, method in ((ibc, "ibc-rl"), (ppo, "ppo")):
        (run / "config.json").write_text(json.dumps({"task": "open_scissors", "method": method}))
    legends = _saved_legends(monkeypatch)
    assert main(["experiment", "report", str(tmp_path), "--out", str(tmp_path / "rep")]) == 0
    assert main(["plot", str(ibc), str(ppo), "--out", str(tmp_path / "both.png")]) == 0
    assert main(["plot", str(ppo), "--out", str(tmp_path / "ppo.png")]) == 0
    report, both, ppo_only = legends
    assert report == [["ppo (2 seeds)", "ibc-rl (2 seeds)", SWITCH_LABEL, REPLAY_LABEL]]  # the groups in spec order
    assert both == [["ibc-rl (1 seed)", "ppo (1 seed)", SWITCH_LABEL, REPLAY_LABEL]]
    assert ppo_only == [["ppo (1 seed)"]]  # no marker drawn, none named

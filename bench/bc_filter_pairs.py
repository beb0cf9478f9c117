"""The eq. 15-16 filter's effect on cloning, paired over every committed `dexteach bc` table.

    python bench/bc_filter_pairs.py docs/results/bc

Every ``bc.json`` under the folder that holds a clone with the ``thesis`` filter and one with ``none`` for the same
demo file, n_e and policy (mean or sampled) gives a pair; the pairs are averaged per task, demo kind (scripted
teachers, or a PPO expert when the folder's name says ``expert``) and policy. Prints a Markdown table: how many
pairs, the success rates and normalised returns with and without the filter, and in how many pairs each side
won on success. Issue 21 asks for the filter's default to be chosen by such a measurement.
"""

import argparse
import json
from collections import defaultdict
from pathlib import Path


def pairs(root: Path) -> dict[tuple[str, str, str], list[tuple[float, float, float, float]]]:
    """(task, demo kind, policy) -> [(success thesis, success none, norm. return thesis, norm. return none)]."""
    out: dict[tuple[str, str, str], list[tuple[float, float, float, float]]] = defaultdict(list)
    for path in sorted(root.rglob("bc.json")):
        d = json.loads(path.read_text())
        kind = "expert" if "expert" in path.parent.name else "scripted"
        rows = {(r["filter"], r["epochs"], r["policy"]): r for r in d["rows"]}
        for (flt, epochs, policy), r in rows.items():
            other = rows.get(("none", epochs, policy))
            if flt == "thesis" and other is not None:
                out[(d["task"], kind, policy)].append((r["success_rate"], other["success_rate"],
                                                       r["normalised_return"], other["normalised_return"]))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("root", type=Path, help="folder of `dexteach bc --out` results (searched recursively)")
    args = p.parse_args()
    print("| task | demos | policy | pairs | success: thesis / none | normalised return: thesis / none "
          "| pairs won on success: thesis / none |")
    print("|---|---|---|---|---|---|---|")
    for (task, kind, policy), v in sorted(pairs(args.root).items()):
        n = len(v)
        mean = [sum(x[i] for x in v) / n for i in range(4)]
        won = sum(x[0] > x[1] for x in v), sum(x[1] > x[0] for x in v)
        print(f"| {task} | {kind} | {policy} | {n} | {mean[0]:.3f} / {mean[1]:.3f} | {mean[2]:.3f} / {mean[3]:.3f} "
              f"| {won[0]} / {won[1]} |")


if __name__ == "__main__":
    main()

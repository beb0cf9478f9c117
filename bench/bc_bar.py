"""Issue 21's first bar, read off `dexteach bc` outputs: does the clone do what its demos do?

    python bench/bc_bar.py docs/results/bc/seeds15/residual/*/bc.json

The bar: the mean policy succeeds (success rate above 0) and reaches at least half the demos' normalised return,
and the sampled policy keeps at least half the mean policy's success (success at the episode's end). Per file
and per setting (filter, n_e) it prints the means over the file's clone seeds (``dexteach bc --seeds``; one seed
when the file has one) and whether those means meet the bar, and how many single clones meet it on their own.
Why both: every task starts from one state, so one clone's mean policy succeeds in all its episodes or in none,
and the seed decides which; the means over seeds are the rates a user can expect from cloning those demos.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def meets(mean_success: float, mean_norm: float, sampled_success: float, demo_norm: float) -> bool:
    """The bar for one clone or for means over clones."""
    return mean_success > 0 and mean_norm >= 0.5 * demo_norm and sampled_success >= 0.5 * mean_success


def rows(result: dict) -> list[dict]:
    """Per setting: seeds, the means of the mean and sampled policy's scores, and the clones that meet the bar."""
    demo_norm = result["demo"]["normalised_return"]
    clones: dict[tuple[str, int], list[tuple[dict, dict]]] = {}
    pending: dict[tuple, dict] = {}
    for r in result["rows"]:
        key = (r["filter"], r["epochs"], r.get("seed", result.get("seed")))
        if r["policy"] == "mean":
            pending[key] = r
        else:
            clones.setdefault(key[:2], []).append((pending.pop(key), r))
    out = []
    for (method, n_e), pairs in clones.items():
        n = len(pairs)
        ms = sum(m["success_rate"] for m, _ in pairs) / n
        mn = sum(m["normalised_return"] for m, _ in pairs) / n
        ss = sum(s["success_rate"] for _, s in pairs) / n
        single = sum(meets(m["success_rate"], m["normalised_return"], s["success_rate"], demo_norm) for m, s in pairs)
        out.append({"filter": method, "epochs": n_e, "seeds": n, "mean_success": ms, "mean_normalised": mn,
                    "sampled_success": ss, "bar": meets(ms, mn, ss, demo_norm), "clones_meeting": single})
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("files", nargs="+", type=Path, help="bc.json files of `dexteach bc --out`")
    args = p.parse_args(argv)
    print("| file | demos: success / norm. | filter, n_e | seeds | mean policy: success / norm. | sampled success "
          "| bar on the means | clones that meet it |")
    print("|---|---|---|---|---|---|---|---|")
    for f in args.files:
        try:
            result = json.loads(f.read_text())
            d = result["demo"]
            table = rows(result)
        except (OSError, ValueError, KeyError, TypeError) as e:
            print(f"bc_bar: {f}: not a `dexteach bc` bc.json ({type(e).__name__}: {e})", file=sys.stderr)
            return 2
        for r in table:
            print(f"| {f.parent.name} | {d['success_rate']:.2f} / {d['normalised_return']:.3f} | {r['filter']}, "
                  f"{r['epochs']} | {r['seeds']} | {r['mean_success']:.2f} / {r['mean_normalised']:.3f} | "
                  f"{r['sampled_success']:.2f} | {'met' if r['bar'] else 'not met'} | {r['clones_meeting']}/"
                  f"{r['seeds']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

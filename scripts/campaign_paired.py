"""Two campaigns of the same plan side by side, run by run: the worlds both have finished, per scenario.

    python scripts/campaign_paired.py BASE.jsonl[.gz] OTHER.jsonl[.gz] [--labels A,B] [--out paired.md]

Rows pair on (scenario, method, index): the same drawn world. Per scenario and campaign, the campaign
report's numbers (`campaign.report.group_stats`: runs, runs with a violation or a contact, the smallest
margin to S_p in m, Z_d outside pooled over the monitor ticks, mean stopped fraction, mean speed scale:
the productivity of every run, `campaign.report`; the runs that completed a cycle, which are the runs
with a task time ratio), and how many paired runs had the smaller true margin of the two.
"""
from __future__ import annotations

import argparse
import gzip
import json
from collections import defaultdict
from pathlib import Path


def read_rows(path: Path) -> dict[tuple, dict]:
    """(scenario, requested method, index) -> the finished row (failed rows are left out)."""
    opener = gzip.open if path.suffix == ".gz" else open
    rows = {}
    with opener(path, "rt", encoding="utf-8") as f:
        for line in f:
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue  # a campaign may be writing the last line
            if "error" not in row:
                rows[(row["scenario"], row["requested"], row["index"])] = row
    return rows


def _stats(rows: list[dict]) -> dict:
    """The campaign report's numbers of one group (`campaign.report.group_stats`)."""
    from hrc_localizer.campaign.report import group_stats
    g = group_stats(rows)
    return {"runs": g["runs"], "violations": g["runs_with_violation"], "contacts": g["runs_with_contact"],
            "min_margin": g["min_margin_m"]["min"], "zd_outside": g["zd_outside_fraction"] or 0.0,
            "stopped": g["stopped_fraction"], "mean_scale": g["mean_scale"], "with_cycle": g["runs_with_ratio"]}


def paired_table(base: dict, other: dict, labels: tuple[str, str]) -> list[str]:
    keys = sorted(base.keys() & other.keys())
    by_scenario = defaultdict(list)
    for k in keys:
        by_scenario[k[0]].append(k)
    lines = [f"{len(keys)} worlds finished in both ({labels[0]}: {len(base)}, {labels[1]}: {len(other)}).", "",
             "| scenario | campaign | runs | runs with violation | runs with contact | smallest margin (m) | Z_d outside | "
             "stopped | mean scale | runs with a cycle | smaller margin than the other |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for scenario in [*sorted(by_scenario), "all"]:
        ks = keys if scenario == "all" else by_scenario[scenario]
        pairs = [(base[k], other[k]) for k in ks]
        for i, label in enumerate(labels):
            s = _stats([p[i] for p in pairs])
            smaller = sum((p[i]["min_margin_m"] or 0.0) < (p[1 - i]["min_margin_m"] or 0.0) for p in pairs)
            margin = "-" if s["min_margin"] is None else f"{s['min_margin']:.3f}"
            lines.append(f"| {'**all**' if scenario == 'all' else scenario} | {label} | {s['runs']} | "
                         f"{s['violations']} | {s['contacts']} | {margin} | {s['zd_outside']:.4%} | "
                         f"{s['stopped']:.1%} | {s['mean_scale']:.3f} | {s['with_cycle']} | {smaller} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base", type=Path)
    ap.add_argument("other", type=Path)
    ap.add_argument("--labels", default="base,other", help="two names, comma-separated")
    ap.add_argument("--out", type=Path, help="write the table here too (markdown)")
    args = ap.parse_args(argv)
    labels = tuple(args.labels.split(","))
    if len(labels) != 2:
        ap.error("--labels takes two names")
    text = "\n".join(paired_table(read_rows(args.base), read_rows(args.other), labels)) + "\n"
    print(text, end="")
    if args.out:
        args.out.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

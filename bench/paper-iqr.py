#!/usr/bin/env python3
"""Compares two `swarmrt paper` studies median by median: is each median of one inside
the other's interquartile range? Prints a markdown table.

    bench/paper-iqr.py BEFORE/paper.json AFTER/paper.json
"""
import json
import sys

METRICS = ["path_length", "final_gamma", "gamma_last5s_mean", "gamma_mean", "t_gamma95", "dmin_run"]


def load(path):
    with open(path) as f:
        return {(s["config"], s["reading"]): s for s in json.load(f)["stats"]}


def cell(m):
    return f"{m['median']:.4g} ({m['q1']:.4g}–{m['q3']:.4g})"


def inside(m, other):
    return other["q1"] <= m["median"] <= other["q3"]


def main():
    if len(sys.argv) != 3:
        sys.exit("usage: paper-iqr.py BEFORE/paper.json AFTER/paper.json")
    before, after = load(sys.argv[1]), load(sys.argv[2])
    if before.keys() != after.keys():
        sys.exit("the two studies have different configurations or readings")
    rows, new_in, old_in, total = [], 0, 0, 0
    for key in before:
        b, a = before[key], after[key]
        for metric in METRICS:
            if not b.get(metric) or not a.get(metric):
                continue
            total += 1
            ni, oi = inside(a[metric], b[metric]), inside(b[metric], a[metric])
            new_in += ni
            old_in += oi
            yes = lambda v: "yes" if v else "**no**"
            rows.append(f"| {key[0]} | {key[1]} | {metric} | {cell(b[metric])} | {cell(a[metric])} | {yes(ni)} | {yes(oi)} |")
        rows.append(f"| {key[0]} | {key[1]} | reached gamma >= 0.95 | {b['reached_gamma95']}/{b['runs']} | {a['reached_gamma95']}/{a['runs']} | | |")
    print(f"{new_in} of {total} new medians inside the old IQR; {old_in} of {total} old medians inside the new IQR\n")
    print("| configuration | reading | metric | before: median (IQR) | after: median (IQR) | new median in old IQR | old median in new IQR |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    print("\n".join(rows))


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Renders an ihdr_bench JSON as the Markdown tables of docs/ihdr.md.

Usage: python3 bench/ihdr/render_table.py docs/ihdr_bench.json

Prints the benchmark table (one row per method and size, the exact_nn
reference in bold) and, when the JSON has them (ihdr_bench since session 22),
the paired comparison with exact_nn ("vs_exact_nn"). Reads nothing else and
computes nothing new: every figure is the JSON's, only formatted.
"""
import json
import sys


def thousands(v, digits=1):
    return f"{v:,.{digits}f}"


def main(path):
    with open(path) as f:
        doc = json.load(f)
    rows = doc["results"]
    print("| dataset | method | prototypes | learn+retrieve p50 µs | p99 µs | retrieve p50 µs | BF p50 ÷ p50 "
          "| NMSE (all queries) | NMSE on BF's queries | accuracy (queries) | acc. on BF's queries "
          "| bytes/prototype | depth | build s | load (1/5/15 min) |")
    print("|" + "---|" * 15)
    for r in rows:
        load = r.get("load_average", "")
        if r["method"] == "exact_nn":
            print(f"| {r['dataset']} | **exact_nn** (untimed reference) | {r['prototypes']:,} | — | — | — | — "
                  f"| **{r['nmse']:.3f}** | — | **{r['accuracy']:.3f}** ({r['quality_samples']}) | — | — | — | — "
                  f"| {load} |")
            continue
        ratio = r.get("brute_force_p50_over_p50")
        # Decimals below 10, so that a method slower than brute force (FAISS on
        # synthetic at 1e4: 0.75) does not print as parity.
        if ratio is None:
            ratio_s = "—"
        elif ratio >= 10:
            ratio_s = f"{ratio:.0f}×"
        elif ratio >= 1:
            ratio_s = f"{ratio:.1f}×"
        else:
            ratio_s = f"{ratio:.2f}×"
        bf_nmse = r.get("nmse_on_brute_force_queries")
        bf_acc = r.get("accuracy_on_brute_force_queries")
        depth = r.get("depth")
        print(f"| {r['dataset']} | {r['method']} | {r['prototypes']:,} | {thousands(r['learn_retrieve_us_p50'])} "
              f"| {r['learn_retrieve_us_p99']:.0f} | {thousands(r['retrieve_us_p50'])} "
              f"| {ratio_s} | {r['nmse']:.3f} "
              f"| {'—' if bf_nmse is None else f'{bf_nmse:.3f}'} | {r['accuracy']:.3f} ({r['timed_samples']}) "
              f"| {'—' if bf_acc is None else f'{bf_acc:.3f}'} | {r['memory_bytes_per_prototype']:.0f} "
              f"| {depth if depth is not None else '—'} | {r['build_seconds']:.0f} | {load} |")
    paired = [r for r in rows if "vs_exact_nn" in r]
    if not paired:
        return
    print()
    print("| dataset | method | prototypes | NMSE − exact NN [95 % CI] | accuracy − exact NN [95 % CI] "
          "| right only here / only by exact NN |")
    print("|" + "---|" * 6)
    for r in paired:
        v = r["vs_exact_nn"]
        n0, n1 = v["nmse_diff_ci95"]
        a0, a1 = v["accuracy_diff_ci95"]
        print(f"| {r['dataset']} | {r['method']} | {r['prototypes']:,} | {v['nmse_diff']:+.4f} [{n0:+.4f}, {n1:+.4f}] "
              f"| {v['accuracy_diff']:+.4f} [{a0:+.4f}, {a1:+.4f}] "
              f"| {v['only_method_correct']} / {v['only_exact_correct']} |")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: render_table.py BENCH.json")
    main(sys.argv[1])

"""Medians and pair ratios of series.sh's lines: python3 summarise.py small.txt paper.txt"""
import collections, statistics, sys

rates = collections.defaultdict(lambda: collections.defaultdict(list))
for path in sys.argv[1:]:
    for line in open(path):
        if line.startswith("#") or "updates_per_s=" not in line:
            continue
        f = dict(kv.split("=", 1) for kv in line.split() if "=" in kv)
        key = (int(f["hidden"]), int(f["batch"]), int(line.split()[2].split("=")[1]))
        rates[key][f["code"]].append(float(line.split("updates_per_s=")[1].split()[0]))
print("| hidden | batch | threads | old (f60f292) | head (143da39) | new | new/old pairs | new/head pairs |")
print("|---|---|---|---|---|---|---|---|")
for key in sorted(rates):
    r = rates[key]
    fmt = lambda v: ", ".join(f"{x:.1f}" for x in v)
    no = [n / o for n, o in zip(r["new"], r["old"])]
    nh = [n / h for n, h in zip(r["new"], r["head"])]
    print(f"| {key[0]} | {key[1]} | {key[2]} | {fmt(r['old'])} | {fmt(r['head'])} | {fmt(r['new'])} | "
          f"{', '.join(f'{x:.2f}' for x in no)} (median {statistics.median(no):.2f}) | "
          f"{', '.join(f'{x:.2f}' for x in nh)} (median {statistics.median(nh):.2f}) |")

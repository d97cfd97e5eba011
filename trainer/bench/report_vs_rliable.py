"""Bench-only: rliable's own estimates on DrQ-v2's published seeds beside `trainer report`'s CSV
(trainer/bench/report_vs_rliable.sh). Seeds 1-5 are group "D3rQ", 6-10 "DrQ-v2 critic", as the
script's configs make them. Prints one row per estimate and the largest gaps."""
import argparse
import csv

import numpy as np
from rliable import library as rly
from rliable import metrics

ap = argparse.ArgumentParser()
ap.add_argument("published")
ap.add_argument("ours")
ap.add_argument("--resamples", type=int, default=10000)
args = ap.parse_args()

scores = {}  # (group, frame) -> list of returns
with open(args.published) as f:
    for row in csv.DictReader(f):
        group = "D3rQ" if int(row["seed"]) <= 5 else "DrQ-v2 critic"
        scores.setdefault((group, int(float(row["frame"]))), []).append(float(row["episode_reward"]))

ours = {}
with open(args.ours) as f:
    for row in csv.DictReader(f):
        ours[(row["kind"], row["group"], row["other"], row["frame"], row["tau"], row["statistic"])] = (
            float(row["value"]), float(row["ci_low"]), float(row["ci_high"]))


def aggregates(x):
    return np.array([metrics.aggregate_mean(x), metrics.aggregate_median(x), metrics.aggregate_iqm(x)])


point_gap, ci_gap, profile_gap, rows = 0.0, 0.0, 0.0, 0
print("| estimate | ours | rliable |\n|---|---|---|")
frames = sorted({f for (_, f) in scores})
for frame in frames:
    groups = {g: np.array(s)[:, None] for (g, f), s in scores.items() if f == frame}
    values, cis = rly.get_interval_estimates(groups, aggregates, reps=args.resamples)
    for g in groups:
        for i, stat in enumerate(["mean", "median", "IQM"]):
            key = ("curve", g, "", str(frame), "", stat)
            if key not in ours:
                continue
            v, lo, hi = ours[key]
            theirs = (values[g][i], cis[g][0][i], cis[g][1][i])
            point_gap = max(point_gap, abs(v - theirs[0]))
            ci_gap = max(ci_gap, abs(lo - theirs[1]), abs(hi - theirs[2]))
            rows += 1
            if frame == frames[-1] or frame % 100000 == 0:
                print(f"| {g} {stat} at {frame} | {v:.2f} [{lo:.2f}, {hi:.2f}] | "
                      f"{theirs[0]:.2f} [{theirs[1]:.2f}, {theirs[2]:.2f}] |")

last = max(int(k[3]) for k in ours if k[0] == "profile")
at_last = {g: np.array(s)[:, None] for (g, f), s in scores.items() if f == last}
taus = np.array(sorted({float(k[4]) for k in ours if k[0] == "profile"}))
profiles, profile_cis = rly.create_performance_profile(at_last, taus, reps=args.resamples)
for g in at_last:
    for i, tau in enumerate(taus):
        key = ("profile", g, "", str(last), f"{tau:g}", "fraction_above")
        if key not in ours:
            continue
        v, lo, hi = ours[key]
        point_gap = max(point_gap, abs(v - profiles[g][i]))
        profile_gap = max(profile_gap, abs(lo - profile_cis[g][0][i]), abs(hi - profile_cis[g][1][i]))
        rows += 1

pairs = {"D3rQ,DrQ-v2 critic": (at_last["D3rQ"], at_last["DrQ-v2 critic"])}
poi, poi_ci = rly.get_interval_estimates(pairs, metrics.probability_of_improvement, reps=args.resamples)
v, lo, hi = ours[("improvement", "D3rQ", "DrQ-v2 critic", str(last), "", "probability_of_improvement")]
theirs = (float(np.squeeze(poi["D3rQ,DrQ-v2 critic"])), *np.squeeze(poi_ci["D3rQ,DrQ-v2 critic"]))
print(f"| P(D3rQ > DrQ-v2 critic) at {last} | {v:.3f} [{lo:.3f}, {hi:.3f}] | "
      f"{theirs[0]:.3f} [{theirs[1]:.3f}, {theirs[2]:.3f}] |")
point_gap = max(point_gap, abs(v - theirs[0]))
profile_gap = max(profile_gap, abs(lo - theirs[1]), abs(hi - theirs[2]))
rows += 1
print(f"\n{rows} estimates compared; largest gap of a point estimate {point_gap:.2e}; of an "
      f"interval end {ci_gap:.2f} (returns: mean, median, IQM), {profile_gap:.3f} (fractions: "
      f"profiles, improvement)")
if point_gap > 1e-6:
    raise SystemExit("point estimates differ from rliable's")

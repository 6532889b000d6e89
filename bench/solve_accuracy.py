#!/usr/bin/env python3
"""Point accuracy of ccap-solve on synthetic tuning shots (docs/solve.md), outside the benchmark.

The benchmark (bench/run) holds out seeds 101-107; tune on these instead. For every kind and seed:
ccap-synth (960x540, the benchmark's recipe for the kind), ccap-label, ccap-pretrack (default options,
unedited centres; made once and reused), then ccap-solve with the options after `--`, and the point
error of every control point on intermediate frames against groundtruth.json. Prints one markdown
row per kind: mean, median, p95, and the median of the error's two components, across the true
contour and along it (the tangent of the true polygon at the point).

  python3 bench/solve_accuracy.py [--tools build/tools] [--work /tmp/ccap-solve-acc] [--kinds easy,fast]
                                  [--seeds 1,2] [-j 2] [--tag NAME] [-- ccap-solve options...]
  e.g. python3 bench/solve_accuracy.py --tag noshape -- --shape-weight 0 --blur-sigmas 4,2
"""
import argparse
import json
import math
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

# name: (ccap-synth preset, frames, extra synth flags), as bench/ccap_bench.cpp makes its shots
KINDS = {
    "easy": ("easy", 12, []), "fast": ("fast", 12, []), "occlusion": ("occlusion", 12, []),
    "clutter": ("clutter", 12, []), "noisy": ("noisy", 12, []), "nonhuman": ("nonhuman", 12, []),
    "midkey": ("sample", 17, ["--middle-key"]),
}


def run(cmd):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        sys.exit("failed: " + " ".join(cmd) + "\n" + r.stderr)


def prepare(args, kind, seed):
    preset, frames, extra = KINDS[kind]
    d = os.path.join(args.work, "%s_s%d" % (kind, seed))
    centres = os.path.join(d, "centers.json")
    if not os.path.exists(centres):
        tools = args.tools
        run([os.path.join(tools, "ccap-synth"), "-q", "-o", d, "--preset", preset, "--width", "960", "--height", "540",
             "--frames", str(frames), "--seed", str(seed)] + extra)
        run([os.path.join(tools, "ccap-label"), "-q", os.path.join(d, "rig.json"), "-o", os.path.join(d, "shot.json")])
        run([os.path.join(tools, "ccap-pretrack"), "-q", "-j", "1", os.path.join(d, "shot.json"), "-o", centres,
             "--fields", os.path.join(d, "fields")])
    return d


def solve(args, kind, seed):
    d = prepare(args, kind, seed)
    out = os.path.join(d, "solved.%s.json" % args.tag)
    t0 = time.time()
    run([os.path.join(args.tools, "ccap-solve"), "-q", "-j", "1", os.path.join(d, "shot.json"), "--centers",
         os.path.join(d, "centers.json"), "--fields", os.path.join(d, "fields"), "-o", out, "--no-timing"] + args.solve)
    seconds = time.time() - t0
    with open(os.path.join(d, "groundtruth.json")) as f:
        gt = json.load(f)
    with open(out) as f:
        solved = json.load(f)
    # Tangent at a point: from its predecessor to its successor in the first part that has it.
    neighbours = {}
    for part in gt["parts"]:
        pts = part["points"]
        for i, p in enumerate(pts):
            neighbours.setdefault(p, (pts[i - 1], pts[(i + 1) % len(pts)]))
    keys = set(gt["keys"])
    rows = []
    for t in gt["truth"]:
        if t["frame"] in keys:
            continue
        truth, xy = t["points"], solved["frames"][str(t["frame"])]["xy"]
        for j, (a, b) in enumerate(zip(truth, xy)):
            ex, ey = b[0] - a[0], b[1] - a[1]
            u, v = truth[neighbours[j][1]], truth[neighbours[j][0]]
            tx, ty = u[0] - v[0], u[1] - v[1]
            n = math.hypot(tx, ty) or 1.0
            tx, ty = tx / n, ty / n
            rows.append((math.hypot(ex, ey), abs(ex * ty - ey * tx), abs(ex * tx + ey * ty)))
    return rows, seconds


def median(v):
    v = sorted(v)
    n = len(v)
    return float("nan") if n == 0 else (v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2]))


def row(name, rows, seconds):
    e = sorted(r[0] for r in rows)
    p95 = e[min(len(e) - 1, int(0.95 * len(e)))]
    return "| %s | %.2f | %.2f | %.2f | %.2f | %.2f | %s |" % (
        name, sum(e) / len(e), median(e), p95, median([r[1] for r in rows]), median([r[2] for r in rows]),
        "%.0f" % seconds if seconds is not None else "")


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    argv = sys.argv[1:]
    solveArgs = []
    if "--" in argv:
        solveArgs = argv[argv.index("--") + 1:]
        argv = argv[:argv.index("--")]
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tools", default=os.path.join(here, "..", "build", "tools"))
    ap.add_argument("--work", default="/tmp/ccap-solve-acc")
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("-j", "--jobs", type=int, default=2, help="shots solved at once")
    ap.add_argument("--tag", default="default", help="name of the SOLVED.json written per shot")
    args = ap.parse_args(argv)
    args.solve = solveArgs
    os.makedirs(args.work, exist_ok=True)
    kinds = args.kinds.split(",")
    for k in kinds:
        if k not in KINDS:
            sys.exit("unknown kind '%s' (%s)" % (k, ", ".join(KINDS)))
    seeds = [int(s) for s in args.seeds.split(",")]
    jobs = [(k, s) for k in kinds for s in seeds]
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        results = list(pool.map(lambda ks: solve(args, *ks), jobs))
    print("ccap-solve " + " ".join(solveArgs))
    print("| kind | mean px | median | p95 | median across | median along | solve s |")
    print("|---|---|---|---|---|---|---|")
    allRows = []
    for k in kinds:
        rows, secs = [], 0.0
        for (kk, _), (r, s) in zip(jobs, results):
            if kk == k:
                rows += r
                secs += s
        allRows += rows
        print(row(k, rows, secs))
    print(row("all", allRows, None))


if __name__ == "__main__":
    main()

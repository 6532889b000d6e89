#!/usr/bin/env python3
"""Accuracy of ccap-pretrack's part centres on the synthetic benchmark kinds (docs/pretrack.md).

For every kind and seed: ccap-synth (960x540, 12 frames, keys first and last), ccap-label, ccap-pretrack
(--prefilter none: the fields do not change the centres), then each intermediate centre against the
truth (groundtruth.json "centres", the vertex mean of the true polygon). Prints one markdown row per
kind: within 5 px, within 2 px, flagged share, misses (> 5 px) flagged.

  python3 bench/pretrack_accuracy.py [--tools build/tools] [--work /tmp/ccap-pretrack-acc]
                                     [--mode robust|paper] [--kinds easy,fast] [--seeds 1,2] [-j 2]
                                     [--details] [--visibility] [--flag-below 0.7] [--set child_weight=0.3 ...]
                                     [--shots build/bench-work/540/*]   (existing shots instead of generated ones)

Shots are generated once into --work and reused; the centres are recomputed on every run.
"""
import argparse
import json
import math
import os
import subprocess
import sys
import time

KINDS = ["easy", "fast", "occlusion", "clutter", "noisy", "nonhuman", "large"]


def run(cmd):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        sys.exit("failed: " + " ".join(cmd) + "\n" + r.stderr)
    return r


def shot_dir(args, kind, seed):
    if args.shots:
        return args.shots[kind]
    d = os.path.join(args.work, "%s_s%d_%dx%d_f%d" % (kind, seed, args.width, args.height, args.frames))
    shot = os.path.join(d, "shot.json")
    if not os.path.exists(shot):
        run([os.path.join(args.tools, "ccap-synth"), "-q", "-o", d, "--preset", kind, "--width", str(args.width),
             "--height", str(args.height), "--frames", str(args.frames), "--seed", str(seed)])
        run([os.path.join(args.tools, "ccap-label"), "-q", os.path.join(d, "rig.json"), "-o", shot])
    return d


def measure(args, kind, seed):
    d = shot_dir(args, kind, seed)
    out = os.path.join(d, "centers.%s.json" % args.tag)
    cmd = [os.path.join(args.tools, "ccap-pretrack"), "-q", "-j", str(args.jobs), os.path.join(d, "shot.json"), "-o", out,
           "--fields", os.path.join(d, "fields"), "--prefilter", "none", "--overwrite-edits", "--mode", args.mode]
    for kv in args.set:
        cmd += ["--set", kv]
    if args.overlay:
        cmd += ["--overlay", os.path.join(d, "overlay." + args.tag)]
    t0 = time.time()
    run(cmd)
    seconds = time.time() - t0
    with open(os.path.join(d, "groundtruth.json")) as f:
        gt = json.load(f)
    with open(out) as f:
        c = json.load(f)
    truth = {t["frame"]: t["centres"] for t in gt["truth"]}
    rows = []
    for key, entries in c["frames"].items():
        frame = int(key)
        for j, e in enumerate(entries):
            tx, ty = truth[frame][j]
            err = math.hypot(e["pretracked"][0] - tx, e["pretracked"][1] - ty)
            rows.append({"kind": kind, "seed": seed, "frame": frame, "part": e["part"], "err": err,
                         "conf": e["confidence"], "key": e["from_key"]})
            if args.visibility and err > 5:
                rows[-1]["visible"] = visible_share(gt, frame, j)
    return rows, seconds


def inside(poly, x, y):
    """Even-odd rule: is (x, y) inside the polygon [[x, y], ...]?"""
    c = False
    for i in range(len(poly)):
        (x1, y1), (x2, y2) = poly[i], poly[(i + 1) % len(poly)]
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            c = not c
    return c


def visible_share(gt, frame, j):
    """Share of part j's true polygon on `frame` not hidden by parts drawn after it (every second pixel centre)."""
    t = next(t for t in gt["truth"] if t["frame"] == frame)
    polys = [[t["points"][i] for i in p["points"]] for p in gt["parts"]]
    order = t["drawOrder"]
    later = [polys[k] for k in order[order.index(j) + 1:]]
    P = polys[j]
    xs, ys = [p[0] for p in P], [p[1] for p in P]
    total = seen = 0
    for y in range(int(min(ys)), int(max(ys)) + 1, 2):
        for x in range(int(min(xs)), int(max(xs)) + 1, 2):
            if inside(P, x, y):
                total += 1
                seen += not any(inside(q, x, y) for q in later)
    return seen / total if total else 1.0


def summary(rows, flag_below):
    n = len(rows)
    miss = [r for r in rows if r["err"] > 5]
    flagged = [r for r in rows if r["conf"] < flag_below]
    return {
        "n": n,
        "w5": 100.0 * sum(r["err"] <= 5 for r in rows) / n,
        "w2": 100.0 * sum(r["err"] <= 2 for r in rows) / n,
        "flagged": 100.0 * len(flagged) / n,
        "miss": len(miss),
        "missFlagged": sum(r["conf"] < flag_below for r in miss),
    }


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tools", default=os.path.join(here, "..", "build", "tools"))
    ap.add_argument("--work", default="/tmp/ccap-pretrack-acc")
    ap.add_argument("--mode", default="robust")
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("--width", type=int, default=960)
    ap.add_argument("--height", type=int, default=540)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("-j", "--jobs", type=int, default=2)
    ap.add_argument("--tag", default=None, help="name of the CENTERS.json written per shot (default: the mode)")
    ap.add_argument("--flag-below", default="0.7", help="confidence threshold(s) for the flag columns, comma separated")
    ap.add_argument("--overlay", action="store_true", help="also write ccap-pretrack overlays (DIR/overlay.TAG)")
    ap.add_argument("--details", action="store_true", help="list every miss (kind, seed, frame, part, error, confidence)")
    ap.add_argument("--visibility", action="store_true",
                    help="count the misses by how much of the true part is visible (not under parts drawn in front)")
    ap.add_argument("--json", help="write all per-centre rows here")
    ap.add_argument("--shots", nargs="+", metavar="DIR",
                    help="measure these shot directories (shot.json + groundtruth.json, e.g. build/bench-work/540/*) "
                         "instead of generating --kinds x --seeds; the row is the directory's name")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="passed to ccap-pretrack --set (a search parameter by its CENTERS.json name); repeatable")
    args = ap.parse_args()
    args.tag = args.tag or args.mode
    os.makedirs(args.work, exist_ok=True)
    thresholds = [float(t) for t in args.flag_below.split(",")]
    if args.shots:
        args.shots = {os.path.basename(os.path.normpath(d)): d for d in args.shots}
        args.kinds, args.seeds = ",".join(args.shots), "0"

    allRows = []
    print("| kind | within 5 px | within 2 px | " + " | ".join("flagged (< %g) | misses flagged" % t for t in thresholds) +
          " | seconds |")
    print("|---" * (4 + 2 * len(thresholds)) + "|")
    for kind in args.kinds.split(","):
        rows, secs = [], 0.0
        for seed in [int(s) for s in args.seeds.split(",")]:
            r, s = measure(args, kind, seed)
            rows += r
            secs += s
        allRows += rows
        cols = []
        for t in thresholds:
            s = summary(rows, t)
            cols += ["%.0f %%" % s["flagged"], "%d / %d" % (s["missFlagged"], s["miss"])]
        s = summary(rows, thresholds[0])
        print("| %s | %.1f %% | %.1f %% | %s | %.0f |" % (kind, s["w5"], s["w2"], " | ".join(cols), secs), flush=True)
    tot = summary(allRows, thresholds[0])
    print("| all | %.1f %% | %.1f %% | %.0f %% | %d / %d | |" % (tot["w5"], tot["w2"], tot["flagged"], tot["missFlagged"], tot["miss"]))
    if args.details:
        for r in sorted(allRows, key=lambda r: (r["kind"], r["seed"], r["part"], r["frame"])):
            if r["err"] > 5:
                print("miss %-9s s%d %d %-12s err %6.1f conf %.2f key %d" % (r["kind"], r["seed"], r["frame"], r["part"],
                                                                           r["err"], r["conf"], r["key"]))
    if args.visibility:
        miss = [r for r in allRows if r["err"] > 5]
        bands = [("< 30 %", 0.0, 0.3), ("30-70 %", 0.3, 0.7), (">= 70 %", 0.7, 1.01)]
        print("misses by the true part's visible share: " + ", ".join(
            "%s: %d (%d within 8 px)" % (name, sum(lo <= r["visible"] < hi for r in miss),
                                         sum(lo <= r["visible"] < hi and r["err"] <= 8 for r in miss))
            for name, lo, hi in bands))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(allRows, f)


if __name__ == "__main__":
    main()

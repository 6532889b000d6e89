#!/usr/bin/env python3
"""Tuning loop on the real-motion shots (../shared/realmotion): point and centre error of ccap.

For the lead's tuning only on the tuning shots (default: funky_chicken, acrobatics, jojo_the_bird);
the other real-motion and real shots are held out and scored by bench/run. Runs ccap-label,
ccap-pretrack (cached per --work/--tag-pre), ccap-solve with the options after `--`, and prints one
row per shot: centre error (mean, within 5 px), point error (mean, median, p95), and the linear
interpolation's point mean on the same frames.

  python3 bench/realmotion_accuracy.py [--shots a,b] [--work DIR] [--pre-set NAME=VALUE ...]
                                       [--tag NAME] [-- ccap-solve options...]
"""
import argparse
import json
import math
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
TUNING = ["funky_chicken", "acrobatics", "jojo_the_bird"]


def run(cmd):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        sys.exit("failed: " + " ".join(cmd) + "\n" + r.stderr)


def stats(v):
    v = sorted(v)
    if not v:
        return 0, 0, 0
    n = len(v)
    med = v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])
    return sum(v) / n, med, v[min(n - 1, int(math.ceil(0.95 * n)) - 1)]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tools", default=os.path.join(HERE, "..", "build", "tools"))
    ap.add_argument("--shared", default=os.path.join(HERE, "..", "..", "shared"))
    ap.add_argument("--set", default="realmotion")
    ap.add_argument("--shots", default=",".join(TUNING))
    ap.add_argument("--work", default="/tmp/ccap-rm")
    ap.add_argument("--tag", default="default")
    ap.add_argument("--pre-tag", default="default")
    ap.add_argument("--pre-set", action="append", default=[])
    ap.add_argument("-j", default="2")
    ap.add_argument("solve", nargs="*")
    a = ap.parse_args()
    rows = []
    for name in a.shots.split(","):
        src = os.path.join(a.shared, a.set, name)
        d = os.path.join(a.work, name)
        os.makedirs(d, exist_ok=True)
        shot = os.path.join(d, "shot.json")
        if not os.path.exists(shot):
            run([os.path.join(a.tools, "ccap-label"), "-q", os.path.join(src, "rig.json"), "-o", shot])
        centres = os.path.join(d, "centers.%s.json" % a.pre_tag)
        fields = os.path.join(d, "fields")
        t0 = time.time()
        if not os.path.exists(centres):
            cmd = [os.path.join(a.tools, "ccap-pretrack"), "-q", "-j", a.j, shot, "-o", centres, "--fields", fields]
            for s in a.pre_set:
                cmd += ["--set", s]
            run(cmd)
        tp = time.time() - t0
        out = os.path.join(d, "solved.%s.json" % a.tag)
        t0 = time.time()
        run([os.path.join(a.tools, "ccap-solve"), "-q", "-j", a.j, shot, "--centers", centres, "--fields", fields,
             "-o", out, "--no-timing"] + a.solve)
        ts = time.time() - t0
        if a.set == "realmotion":
            truth = json.load(open(os.path.join(src, "truth.json")))
            tf = {str(f["frame"]): f for f in truth["per_frame"]}
            keys = set(truth["key_frames"])
        else:
            truth = json.load(open(os.path.join(src, "truth_frames.json")))
            tf = {k: {"points": v} for k, v in truth["frames"].items()}
            keys = set()
        solved = json.load(open(out))
        cen = json.load(open(centres))
        rig = json.load(open(os.path.join(src, "rig.json")))
        kf = sorted(int(k) for k in rig["positions"])
        pe, le, ce = [], [], []
        sol = solved["frames"]
        for fr, t in tf.items():
            if int(fr) in keys:
                continue
            pts = sol[fr]["xy"]
            k0 = max(k for k in kf if k <= int(fr))
            k1 = min(k for k in kf if k >= int(fr))
            w = 0 if k1 == k0 else (int(fr) - k0) / (k1 - k0)
            for i, (x, y) in enumerate(t["points"]):
                pe.append(math.hypot(pts[i][0] - x, pts[i][1] - y))
                p0, p1 = rig["positions"][str(k0)][i], rig["positions"][str(k1)][i]
                le.append(math.hypot(p0[0] + w * (p1[0] - p0[0]) - x, p0[1] + w * (p1[1] - p0[1]) - y))
            if "part_centers" in t:
                cf = cen["frames"][fr]
                for j, c in enumerate(cf):
                    x, y = t["part_centers"][c["part"]]
                    c = c["xy"]
                    ce.append(math.hypot(c[0] - x, c[1] - y))
        m, md, p95 = stats(pe)
        cm = stats(ce)[0]
        w5 = 100.0 * sum(1 for e in ce if e <= 5) / len(ce) if ce else float("nan")
        rows.append((name, cm, w5, m, md, p95, stats(le)[0], tp, ts))
    print("| shot | centre mean | within 5 px | pt mean | pt median | pt p95 | linear mean | pretrack s | solve s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print("| %s | %.2f | %.1f %% | %.2f | %.2f | %.2f | %.2f | %.1f | %.1f |" % r)
    print("| **mean of shots** | %.2f | %.1f %% | %.2f | %.2f | %.2f | %.2f | | |" % tuple(
        sum(r[i] for r in rows) / len(rows) for i in range(1, 7)))


if __name__ == "__main__":
    main()

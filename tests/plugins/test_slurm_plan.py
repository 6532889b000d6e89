"""plugins/slurm/ccap_slurm.py without Slurm: what it submits, from --dry-run and from a stand-in sbatch.

python3 tests/plugins/test_slurm_plan.py WORK_DIR

The shot folders are made by hand (a SHOT.json with four keys, slice files with chosen times); the
script's decisions (which stages, which array indices, the options on each command line, the
dependencies) are read from what it prints or passes to a fake `sbatch` that records its arguments.
The real cluster run is tests/plugins/test_slurm.py.
"""

import json
import os
import re
import shutil
import subprocess
import sys
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
SUBMITTER = os.path.normpath(os.path.join(HERE, "..", "..", "plugins", "slurm", "ccap_slurm.py"))
WORK = os.path.abspath(sys.argv[1]) if len(sys.argv) > 1 else None
sys.path.insert(0, os.path.dirname(SUBMITTER))
import ccap_slurm  # noqa: E402

FAKE_SBATCH = """#!/bin/sh
# Records its arguments (one JSON list a line) and answers with the next job id, as sbatch --parsable does.
n=$(($(wc -l < "$SBATCH_RECORD" 2>/dev/null || echo 0) + 100))
python3 -c 'import json, sys; print(json.dumps(sys.argv[1:]))' "$@" >> "$SBATCH_RECORD"
echo "$n;cluster"
"""


def path(*p):
    return os.path.join(WORK, *p)


def touch(p, mtime):
    os.makedirs(os.path.dirname(p), exist_ok=True)
    with open(p, "a"):
        pass
    os.utime(p, (mtime, mtime))


def submitter(*args, env=None):
    r = subprocess.run([sys.executable, SUBMITTER] + list(args), cwd=WORK, env=env, stdout=subprocess.PIPE,
                       stderr=subprocess.PIPE, universal_newlines=True)
    if r.returncode != 0:
        raise AssertionError("ccap_slurm.py failed (%d): %s" % (r.returncode, r.stderr))
    return r.stdout


def jobs(script):
    """[(job, array or None, dependency variable or None)] of a dry run's script."""
    out = []
    for m in re.finditer(r"^(\w+)=\$\(sbatch (.*)", script, re.M):
        array = re.search(r"--array=(\S+)", m.group(2))
        dep = re.search(r"--dependency=afterok:\$(\w+)", m.group(2))
        out.append((m.group(1), array and array.group(1), dep and dep.group(1)))
    return out


class Plan(unittest.TestCase):
    def setUp(self):
        shutil.rmtree(WORK, ignore_errors=True)
        os.makedirs(WORK)
        self.rig, self.shot = path("rig.json"), path("shot")
        touch(self.rig, 1000)

    def finished_shot(self):
        """SHOT.json (four keys: three subsequences) and every slice and merged file, each newer than its input."""
        os.makedirs(self.shot)
        with open(path("shot", "SHOT.json"), "w") as f:
            json.dump({"keys": [1001, 1003, 1005, 1007]}, f)
        os.utime(path("shot", "SHOT.json"), (2000, 2000))
        for t, (kind, merged) in enumerate([("CENTERS", "CENTERS.json"), ("SOLVED", "SOLVED.json"),
                                            ("SNAPPED", "SNAPPED.json")]):
            for k in range(3):
                touch(path("shot", "slices", "%s.%d.json" % (kind, k)), 3000 + 100 * t)
            touch(path("shot", merged), 3050 + 100 * t)

    def plan(self, *extra):
        return submitter(self.rig, "-o", self.shot, "--tools", "/opt/ccap/bin", "--dry-run", *extra)

    def test_without_shot_json_the_label_and_a_submit_job(self):
        script = self.plan("--flags=-q", "--resume")
        self.assertEqual(jobs(script), [("label", None, None), ("submit", None, "label")])
        self.assertIn("/opt/ccap/bin/ccap-label -q -j 1 %s -o %s/SHOT.json" % (self.rig, self.shot), script)
        # The submit job runs the script again with the same options (not the dry run), after the label.
        self.assertRegex(script, r"exec python3 \S*ccap_slurm.py %s -o %s --tools /opt/ccap/bin --flags=-q --resume "
                                 r"--after-label'" % (re.escape(self.rig), re.escape(self.shot)))
        self.assertFalse(os.path.exists(self.shot), "a dry run writes nothing")

    def test_a_fresh_submission_runs_everything(self):
        self.finished_shot()
        self.assertEqual(jobs(self.plan()), [("label", None, None), ("submit", None, "label")])
        script = self.plan("--after-label")
        self.assertEqual(jobs(script), [("pretrack", "0-2", None), ("pretrack_merge", None, "pretrack"),
                                        ("solve", "0-2", "pretrack_merge"), ("solve_merge", None, "solve"),
                                        ("snap", "0-2", "solve_merge"), ("snap_merge", None, "snap")])
        # The slice command lines of docs/farm.md, the task's K from SLURM_ARRAY_TASK_ID, logs with %a.
        s = self.shot
        self.assertIn("/opt/ccap/bin/ccap-pretrack -j 1 {s}/SHOT.json --subsequence $k -o {s}/slices/CENTERS.$k.json "
                      "--fields {s}/fields".format(s=s), script)
        self.assertIn("/opt/ccap/bin/ccap-solve -j 1 {s}/SHOT.json --centers {s}/CENTERS.json --fields {s}/fields "
                      "--subsequence $k -o {s}/slices/SOLVED.$k.json".format(s=s), script)
        self.assertIn("/opt/ccap/bin/ccap-snap -j 1 {s}/SOLVED.json --subsequence $k -o {s}/slices/SNAPPED.$k.json "
                      "--mattes {s}/mattes --svg {s}/svg --merged {s}/SNAPPED.json".format(s=s), script)
        self.assertIn("/opt/ccap/bin/ccap-merge {s}/slices/SOLVED.0.json {s}/slices/SOLVED.1.json "
                      "{s}/slices/SOLVED.2.json -o {s}/SOLVED.json".format(s=s), script)
        self.assertIn("--output=%s/logs/solve.%%a.out" % s, script)
        self.assertIn("--output=%s/logs/solve-merge.out" % s, script)
        self.assertEqual(script.count("k=${SLURM_ARRAY_TASK_ID:-}"), 6)

    def test_resume_submits_only_the_missing_task_and_what_follows(self):
        self.finished_shot()
        self.assertIn("nothing to do", self.plan("--resume"))
        os.remove(path("shot", "slices", "SOLVED.1.json"))
        self.assertEqual(jobs(self.plan("--resume")), [("solve", "1", None), ("solve_merge", None, "solve"),
                                                       ("snap", "0-2", "solve_merge"), ("snap_merge", None, "snap")])
        os.remove(path("shot", "slices", "SNAPPED.2.json"))
        os.remove(path("shot", "slices", "CENTERS.0.json"))
        self.assertEqual(jobs(self.plan("--resume"))[:2], [("pretrack", "0", None), ("pretrack_merge", None, "pretrack")])

    def test_resume_redoes_what_is_older_than_its_input(self):
        self.finished_shot()
        os.utime(path("shot", "CENTERS.json"), (5000, 5000))  # a centre edited by hand
        self.assertEqual([j[:2] for j in jobs(self.plan("--resume"))],
                         [("solve", "0-2"), ("solve_merge", None), ("snap", "0-2"), ("snap_merge", None)])
        shutil.rmtree(self.shot)
        self.finished_shot()
        os.remove(path("shot", "SNAPPED.json"))  # a merge that did not run: only the merge
        self.assertEqual([j[:2] for j in jobs(self.plan("--resume"))], [("snap_merge", None)])
        os.utime(self.rig, (9000, 9000))  # a new RIG.json: the label again, and everything after it
        self.assertEqual([j[0] for j in jobs(self.plan("--resume"))], ["label", "submit"])

    def test_options_pass_through(self):
        self.finished_shot()
        script = self.plan("--after-label", "--flags=-q --weights w.json", "--solve-flags=--energy paper",
                           "--snap-flags=--outline outer", "--merge-flags=-q", "--overlays", "--cpus", "4",
                           "--sbatch-arg=--partition=short", "--sbatch-arg=--mem=4G", "--name", "sh010", "--retries", "2")
        lines = [l for l in script.split("\n") if "/opt/ccap/bin/ccap-" in l]
        self.assertEqual(len(lines), 6)
        for l in lines:
            if "ccap-merge" in l:
                self.assertNotIn("--weights", l)
                self.assertIn("ccap-merge -q ", l)
            else:
                self.assertIn(" -q --weights w.json ", l)
                self.assertIn(" -j 4 ", l)
                self.assertEqual("--energy paper" in l, "ccap-solve" in l, l)
                self.assertEqual("--outline outer" in l, "ccap-snap" in l, l)
                self.assertRegex(l, r"--overlay %s/overlay/(pretrack|solve|snap)\b" % re.escape(self.shot))
        sbatch = [l for l in script.split("\n") if "=$(sbatch " in l]
        self.assertEqual(len(sbatch), 6)
        for l in sbatch:
            self.assertIn("--partition=short --mem=4G", l)
            self.assertRegex(l, r"--job-name=sh010\.\w+")
        self.assertEqual(script.count("--cpus-per-task=4"), 3)  # the arrays; a merge is one CPU
        self.assertEqual(script.count("for try in $(seq 3)"), 6)
        # -j in the flags wins over --cpus.
        self.assertNotIn(" -j 4", self.plan("--after-label", "--flags=-j 2", "--cpus", "4"))

    def test_submits_with_sbatch_and_chains_the_job_ids(self):
        self.finished_shot()
        os.remove(path("shot", "slices", "SOLVED.1.json"))
        bin_dir = path("bin")
        os.makedirs(bin_dir)
        with open(os.path.join(bin_dir, "sbatch"), "w") as f:
            f.write(FAKE_SBATCH)
        os.chmod(os.path.join(bin_dir, "sbatch"), 0o755)
        record = path("sbatch.jsonl")
        env = dict(os.environ, PATH=bin_dir + os.pathsep + os.environ["PATH"], SBATCH_RECORD=record)
        submitter(self.rig, "-o", self.shot, "--resume", env=env)
        with open(record) as f:
            calls = [json.loads(l) for l in f]
        names = [next(a for a in c if a.startswith("--job-name=")) for c in calls]
        self.assertEqual(names, ["--job-name=shot.solve", "--job-name=shot.solve-merge", "--job-name=shot.snap",
                                 "--job-name=shot.snap-merge"])
        deps = [next((a for a in c if a.startswith("--dependency=")), None) for c in calls]
        self.assertEqual(deps, [None, "--dependency=afterok:100", "--dependency=afterok:101",
                                "--dependency=afterok:102"])
        self.assertIn("--array=1", calls[0])
        self.assertTrue(os.path.isdir(path("shot", "logs")), "sbatch does not make the --output folder")

    def test_array_spec(self):
        self.assertEqual(ccap_slurm.array_spec([0, 1, 2, 5, 7, 8]), "0-2,5,7-8")
        self.assertEqual(ccap_slurm.array_spec([3]), "3")


if __name__ == "__main__":
    unittest.main(argv=[sys.argv[0], "-v"])

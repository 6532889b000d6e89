#!/usr/bin/python3
"""Submits a ccap shot to Slurm (docs/farm.md, "Slurm").

  ccap_slurm.py RIG.json -o SHOT_DIR [--tools DIR] [--flags=...] [--pretrack-flags=...] [--solve-flags=...]
                [--snap-flags=...] [--label-flags=...] [--merge-flags=...] [--overlays] [--cpus N] [--retries N]
                [--sbatch-arg=ARG]... [--name NAME] [--resume] [--dry-run]

Jobs: label (one task), then for pretrack, solve and snap one array task per subsequence running the slice
command lines of docs/farm.md, and after each array its ccap-merge job; each job starts when the one before
finished with success (afterok). The number of subsequences is in SHOT.json, which the label job writes,
so when SHOT.json is not there yet a small "submit" job after the label runs this script again
(--after-label) to submit the rest. Each task logs to SHOT_DIR/logs/<stage>[.K].out.

--resume submits only what is not finished: a task is finished when its slice file exists and is not
older than its stage's input (SHOT.json, CENTERS.json, SOLVED.json), a merge when its output exists and is
not older than its slices, the label when SHOT.json is not older than RIG.json; after a stage that runs
anything, every later stage runs whole. --dry-run prints the sbatch command lines as a shell script and
submits nothing. Standard library only.
"""

import argparse
import json
import os
import shlex
import subprocess
import sys

K = "$k"  # the subsequence in a task's command line: the shell variable the task sets from SLURM_ARRAY_TASK_ID


def parse_args(argv):
    p = argparse.ArgumentParser(prog="ccap_slurm.py", description="Submit a ccap shot to Slurm as job arrays.")
    p.add_argument("rig", help="RIG.json")
    p.add_argument("-o", "--output", required=True, help="the shot's folder (SHOT.json, slices/, logs/, ...)")
    p.add_argument("--tools", help="folder of the ccap tools (default: the tasks' PATH)")
    for stage in ["", "label-", "pretrack-", "solve-", "snap-", "merge-"]:
        p.add_argument("--%sflags" % stage, default="", metavar="'OPTIONS'",
                       help="options for every stage tool" if not stage else "options for ccap-" + stage[:-1])
    p.add_argument("--overlays", action="store_true", help="also write SHOT_DIR/overlay/<stage>/")
    p.add_argument("--cpus", type=int, default=1, help="CPUs of each task: --cpus-per-task and the tools' -j (1)")
    p.add_argument("--retries", type=int, default=1,
                   help="a task that fails is run again up to this many times, except on exit 2, bad input (1)")
    p.add_argument("--sbatch-arg", action="append", default=[], metavar="ARG",
                   help="passed to every sbatch, e.g. --sbatch-arg=--partition=short (repeatable)")
    p.add_argument("--name", help="job name prefix (default: the shot folder's name)")
    p.add_argument("--resume", action="store_true", help="submit only the tasks and merges not finished yet")
    p.add_argument("--dry-run", action="store_true", help="print the sbatch command lines, submit nothing")
    p.add_argument("--after-label", action="store_true", help=argparse.SUPPRESS)  # the submit job's run
    args = p.parse_args(argv)
    args.argv = list(argv)
    if args.cpus < 1 or args.retries < 0:
        p.error("--cpus must be at least 1 and --retries at least 0")
    args.rig = os.path.abspath(args.rig)
    args.output = os.path.abspath(args.output)
    args.tools = args.tools and os.path.abspath(args.tools)
    args.name = args.name or os.path.basename(args.output)
    return args


def tool(args, name):
    return os.path.join(args.tools, name) if args.tools else name


def stage_command(args, stage, *operands):
    """ccap-STAGE with --flags, --STAGE-flags, then the operands, and -j unless the flags set it."""
    flags = shlex.split(args.flags) + shlex.split(getattr(args, stage + "_flags"))
    threads = [] if {"-j", "--threads"} & set(flags) else ["-j", str(args.cpus)]
    return [tool(args, "ccap-" + stage)] + flags + threads + list(operands)


class Shot:
    """The files of docs/farm.md "The commands", under the shot folder."""

    def __init__(self, args):
        self.dir = args.output
        self.shot_json = self.path("SHOT.json")

    def path(self, *parts):
        return os.path.join(self.dir, *parts)

    def stages(self, args):
        """(stage, its input, its slice file of K, its task command, its merged output) per stage."""
        d, over = self.path, (lambda s: ["--overlay", d("overlay", s)] if args.overlays else [])
        centers, solved, snapped = d("CENTERS.json"), d("SOLVED.json"), d("SNAPPED.json")
        sl = lambda kind: d("slices", "%s.%s.json" % (kind, K))
        return [
            ("pretrack", self.shot_json, sl("CENTERS"), stage_command(
                args, "pretrack", self.shot_json, "--subsequence", K, "-o", sl("CENTERS"), "--fields", d("fields"),
                *over("pretrack")), centers),
            ("solve", centers, sl("SOLVED"), stage_command(
                args, "solve", self.shot_json, "--centers", centers, "--fields", d("fields"), "--subsequence", K,
                "-o", sl("SOLVED"), *over("solve")), solved),
            ("snap", solved, sl("SNAPPED"), stage_command(
                args, "snap", solved, "--subsequence", K, "-o", sl("SNAPPED"), "--mattes", d("mattes"),
                "--svg", d("svg"), "--merged", snapped, *over("snap")), snapped),
        ]


def finished(path, newer_than):
    """PATH exists and is not older than every file of NEWER_THAN (which must exist too)."""
    if not os.path.exists(path) or not all(os.path.exists(p) for p in newer_than):
        return False
    return all(os.path.getmtime(path) >= os.path.getmtime(p) for p in newer_than)


def array_spec(indices):
    """[0, 1, 2, 5] -> '0-2,5'."""
    runs, start = [], None
    for i, k in enumerate(indices):
        if start is None:
            start = k
        if i + 1 == len(indices) or indices[i + 1] != k + 1:
            runs.append(str(start) if start == k else "%d-%d" % (start, k))
            start = None
    return ",".join(runs)


def shell_line(words):
    """A command line for sh; the task's $k stays a variable (it only appears as a word or before a '.')."""
    return " ".join(K.join(shlex.quote(part) if part else "" for part in w.split(K)) for w in words)


def task_script(args, title, command):
    """The job's shell script: COMMAND up to 1 + --retries times (not again after exit 2: bad input)."""
    tries = args.retries + 1
    return ("k=${SLURM_ARRAY_TASK_ID:-}\n"
            "for try in $(seq %d); do\n"
            "  echo \"ccap_slurm: %s try $try of %d, job ${SLURM_JOB_ID} on $(hostname), $(date -u +%%FT%%TZ)\"\n"
            "  %s && exit 0\n"
            "  rc=$?; [ $rc -eq 2 ] && break\n"
            "done\n"
            "exit $rc\n") % (tries, title, tries, shell_line(command))


class Submitter:
    def __init__(self, args):
        self.args = args
        self.lines = []  # the dry run's script

    def sbatch(self, job, log, script, after=None, array=None, cpus=1):
        """Submits one job (or prints its line); returns its id (the dry run: a shell variable)."""
        a = self.args
        cmd = ["sbatch", "--parsable", "--job-name=%s.%s" % (a.name, job), "--output=" + log,
               "--open-mode=append", "--requeue", "--kill-on-invalid-dep=yes", "--cpus-per-task=%d" % cpus]
        cmd += ["--array=" + array] if array else []
        cmd += a.sbatch_arg
        dep = ["--dependency=afterok:" + after] if after else []
        cmd_tail = ["--wrap", script]
        var = job.replace("-", "_")
        if a.dry_run:
            self.lines.append("%s=$(%s)" % (var, " ".join([shlex.quote(w) for w in cmd] + dep +
                                                          [shlex.quote(w) for w in cmd_tail])))
            return "$" + var
        r = subprocess.run(cmd + dep + cmd_tail, stdout=subprocess.PIPE, universal_newlines=True)
        if r.returncode != 0:
            sys.exit("ccap_slurm: sbatch failed (exit %d) for the %s job" % (r.returncode, job))
        job_id = r.stdout.strip().split(";")[0]
        print("%s %s" % (job_id, job), file=sys.stderr)
        return job_id

    def run(self):
        a, shot = self.args, Shot(self.args)
        logs = shot.path("logs")
        if not a.dry_run:
            os.makedirs(logs, exist_ok=True)  # sbatch does not make the --output folder
        redo = not a.resume
        if not a.after_label and (redo or not finished(shot.shot_json, [a.rig])):
            label = self.sbatch("label", os.path.join(logs, "label.out"), task_script(
                a, "label", stage_command(a, "label", a.rig, "-o", shot.shot_json)), cpus=a.cpus)
            again = ["python3", os.path.abspath(__file__)] + [w for w in a.argv if w != "--dry-run"]
            again.append("--after-label")
            self.sbatch("submit", os.path.join(logs, "submit.out"), "exec " + shell_line(again), after=label)
            self.lines.append("# the submit job submits the pretrack, solve and snap jobs when SHOT.json exists")
            return
        try:
            with open(shot.shot_json) as f:
                subsequences = len(json.load(f)["keys"]) - 1
        except (OSError, ValueError, KeyError, TypeError) as e:
            sys.exit("ccap_slurm: %s: cannot read the keys (%s)" % (shot.shot_json, e))
        after = None
        for stage, stage_input, slice_file, command, merged in shot.stages(a):
            slices = [slice_file.replace(K, str(k)) for k in range(subsequences)]
            todo = [k for k, s in enumerate(slices) if redo or not finished(s, [stage_input])]
            if todo:
                after = self.sbatch(stage, os.path.join(logs, stage + ".%a.out"),
                                    task_script(a, stage + " $k", command), after, array_spec(todo), a.cpus)
            if todo or not finished(merged, slices):
                merge = [tool(a, "ccap-merge")] + shlex.split(a.merge_flags) + slices + ["-o", merged]
                after = self.sbatch(stage + "-merge", os.path.join(logs, stage + "-merge.out"),
                                    task_script(a, stage + "-merge", merge), after)
                redo = True  # what follows reads the new merged file
        if after is None:
            self.lines.append("# nothing to do: every task and merge is finished")


def main(argv):
    submitter = Submitter(parse_args(argv))
    submitter.run()
    if submitter.lines:
        print("\n".join(submitter.lines), file=sys.stdout if submitter.args.dry_run else sys.stderr)


if __name__ == "__main__":
    main(sys.argv[1:])

"""plugins/slurm/ccap_slurm.py on a real single-node Slurm cluster that the test starts and stops.

python3 tests/plugins/test_slurm.py TOOLS_DIR

A private munged and slurmctld + slurmd (generated slurm.conf, every file in a temporary folder, free
ports) run the bundled sample shot and a 3-subsequence shot through the submitter; every merged file
and every per-frame folder must be byte-identical to a local one-process run of the same stages. The
3-subsequence shot's solve task 1 fails on its first submission (a wrapper of ccap-solve), so the
chain stops there; a --resume then runs only that task (its retry is exercised too) and what follows;
then one finished snap slice is removed and a --resume runs only that task and the snap merge.
Without Slurm or munge the test is skipped (exit 77), or fails when CI is set. CCAP_TEST_KEEP=1 keeps
the temporary folder (shots, logs, the cluster's logs) for a look.
"""

import ctypes
import json
import os
import pwd
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE = os.path.normpath(os.path.join(HERE, "..", ".."))
SUBMITTER = os.path.join(SOURCE, "plugins", "slurm", "ccap_slurm.py")
TOOLS = os.path.abspath(sys.argv[1]) if len(sys.argv) > 1 else None
NEEDED = ["munged", "mungekey", "slurmctld", "slurmd", "sbatch", "squeue", "sinfo", "scontrol", "scancel"]
SKIP = 77  # ctest's SKIP_RETURN_CODE for this test
TMP = None  # the temporary folder: the cluster's files and the shots
# The paper's pretrack and solve (1 s each instead of 20 and 9 s); sbatch options reach every job.
SAMPLE_FLAGS = ["--pretrack-flags=--mode paper", "--solve-flags=--energy paper", "--sbatch-arg=--partition=ccap",
                "--sbatch-arg=--time=10"]


START = time.time()


def log(what):
    print("test_slurm: %s at %.1f s" % (what, time.time() - START), file=sys.stderr, flush=True)


def die_with_parent():
    """The daemons get SIGTERM if the test is killed (a ctest timeout) before it can stop them."""
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def path(*p):
    return os.path.join(TMP, *p)


def read(p):
    with open(p, "rb") as f:
        return f.read()


class Cluster:
    """munged, slurmctld and slurmd as root on private sockets, ports and folders under DIR."""

    def __init__(self, d):
        self.dir, self.daemons = d, []
        for sub in ["munge", "state", "spool", "log"]:
            os.makedirs(os.path.join(d, sub))
        self.conf = os.path.join(d, "slurm.conf")
        self.env = dict(os.environ, SLURM_CONF=self.conf)

    def write_conf(self):
        node = subprocess.check_output(["slurmd", "-C"], universal_newlines=True).split("\n")[0]
        cpus = re.search(r"CPUs=(\d+)", node).group(1)
        memory = re.search(r"RealMemory=(\d+)", node).group(1)
        host = socket.gethostname().split(".")[0]
        d = self.dir
        conf = """ClusterName=ccaptest
SlurmctldHost={host}(127.0.0.1)
SlurmctldPort={ctld_port}
SlurmdPort={d_port}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket={d}/munge/socket
CredType=cred/munge
StateSaveLocation={d}/state
SlurmdSpoolDir={d}/spool
SlurmctldPidFile={d}/slurmctld.pid
SlurmdPidFile={d}/slurmd.pid
SlurmctldLogFile={d}/log/slurmctld.log
SlurmdLogFile={d}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
MailProg=/bin/true
ReturnToService=2
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} RealMemory={memory} State=UNKNOWN
PartitionName=ccap Nodes={host} Default=YES MaxTime=INFINITE State=UP
""".format(host=host, ctld_port=free_port(), d_port=free_port(), d=d, cpus=cpus, memory=memory)
        with open(self.conf, "w") as f:
            f.write(conf)
        return host

    def start_daemon(self, *cmd):
        log = open(os.path.join(self.dir, "log", os.path.basename(cmd[0]) + ".out"), "w")
        self.daemons.append(subprocess.Popen(list(cmd), stdout=log, stderr=subprocess.STDOUT, env=self.env,
                                             preexec_fn=die_with_parent))

    def start(self):
        m = os.path.join(self.dir, "munge")
        subprocess.check_call(["mungekey", "--create", "--keyfile", os.path.join(m, "munge.key")])
        self.start_daemon("munged", "--foreground", "--socket", os.path.join(m, "socket"),
                          "--key-file", os.path.join(m, "munge.key"), "--log-file", os.path.join(m, "munged.log"),
                          "--pid-file", os.path.join(m, "munged.pid"), "--seed-file", os.path.join(m, "munged.seed"))
        host = self.write_conf()
        self.wait_for(lambda: os.path.exists(os.path.join(m, "socket")), 10, "munged's socket")
        self.start_daemon("slurmctld", "-D", "-f", self.conf)
        self.start_daemon("slurmd", "-D", "-f", self.conf, "-N", host)
        self.wait_for(lambda: self.query("sinfo", "-h", "-o", "%T").strip() == "idle", 30, "an idle node")

    def query(self, *cmd):
        r = subprocess.run(list(cmd), stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=self.env,
                           universal_newlines=True)
        return r.stdout if r.returncode == 0 else ""

    def wait_for(self, ready, seconds, what):
        end = time.time() + seconds
        while not ready():
            if time.time() > end or any(p.poll() is not None for p in self.daemons):
                raise RuntimeError("the test cluster did not come up (waiting for %s); logs:\n%s" % (what, self.logs()))
            time.sleep(0.2)

    def wait_idle(self, seconds=120):
        """Until no job is queued or running; the jobs' names and states if it times out."""
        end = time.time() + seconds
        while True:
            jobs = self.query("squeue", "-h", "-o", "%i %j %T %r")
            if not jobs.strip():
                return
            if time.time() > end:
                raise AssertionError("jobs still in the queue after %d s:\n%s" % (seconds, jobs))
            time.sleep(0.25)

    def logs(self):
        out = []
        for root, _, files in os.walk(os.path.join(self.dir, "log")):
            for f in files:
                with open(os.path.join(root, f), errors="replace") as fh:
                    out.append("== %s\n%s" % (f, "".join(fh.readlines()[-15:])))
        return "\n".join(out)

    def stop(self):
        """Jobs left (a failed test) cancelled, so no task outlives the cluster; scontrol shutdown stops slurmctld
        and slurmd; then munged (the Slurm daemons need it to shut down)."""
        if self.query("squeue", "-h", "-o", "%i").strip():
            subprocess.run(["scancel", "--user", pwd.getpwuid(os.getuid()).pw_name], env=self.env)
            try:
                self.wait_idle(15)
            except AssertionError:
                pass
        subprocess.run(["scontrol", "shutdown"], env=self.env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for p in reversed(self.daemons):
            if p.args[0] == "munged":
                p.terminate()
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


CLUSTER = None


def submit(*args, tools=None):
    cmd = [sys.executable, SUBMITTER] + list(args) + ["--tools", tools or TOOLS, "--flags=-q"]
    r = subprocess.run(cmd, cwd=TMP, env=CLUSTER.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                       universal_newlines=True)
    if r.returncode != 0:
        raise AssertionError("%s failed (%d):\n%s%s" % (cmd, r.returncode, r.stdout, r.stderr))
    return r.stdout


def run_local(rig, out, label=(), pretrack=(), solve=(), snap=(), overlays=False):
    """The four stages in one process each on the whole shot: the bytes the farm run must give."""
    t = lambda name: os.path.join(TOOLS, name)
    over = lambda stage: ["--overlay", os.path.join(out, "overlay", stage)] if overlays else []
    o = lambda f: os.path.join(out, f)
    for cmd in [[t("ccap-label"), rig, "-o", o("SHOT.json")] + list(label),
                [t("ccap-pretrack"), o("SHOT.json"), "-o", o("CENTERS.json"), "--fields", o("fields")] +
                over("pretrack") + list(pretrack),
                [t("ccap-solve"), o("SHOT.json"), "--centers", o("CENTERS.json"), "--fields", o("fields"),
                 "-o", o("SOLVED.json")] + over("solve") + list(solve),
                [t("ccap-snap"), o("SOLVED.json"), "-o", o("SNAPPED.json"), "--mattes", o("mattes"), "--svg", o("svg")] +
                over("snap") + list(snap)]:
        subprocess.check_call(cmd + ["-q", "-j", "2"])


def files_under(d):
    """Every file under D, relative, sorted; the farm's own folders (slices/, logs/) and timing sidecars left out."""
    out = []
    for root, _, files in os.walk(d):
        for f in files:
            rel = os.path.relpath(os.path.join(root, f), d)
            if not rel.startswith(("slices/", "logs/")) and ".timing.json" not in rel:
                out.append(rel)
    return sorted(out)


def tries(log):
    """How many times a task ran, from the lines its script prints before each try."""
    with open(log) as f:
        return len(re.findall(r"^ccap_slurm: .* try \d+ of", f.read(), re.M))


class SlurmFarm(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        # Both shots are submitted at once (they share the node); the local runs go while the farm works.
        synth = [os.path.join(TOOLS, "ccap-synth"), "-q", "-o", path("three", "synth"), "--width", "480", "--height",
                 "270", "--frames", "7", "--keys", "1001,1003,1005,1007"]
        subprocess.check_call(synth)
        cls.flaky = make_flaky_tools()
        set_failures(2)  # both tries of solve task 1 fail: the chain stops after the solve array
        submit(path("three", "synth", "rig.json"), "-o", path("three", "farm"), "--overlays", tools=cls.flaky)
        submit(os.path.join(SOURCE, "data", "sample", "rig.json"), "-o", path("sample", "farm"), *SAMPLE_FLAGS)
        run_local(path("three", "synth", "rig.json"), path("three", "local"), overlays=True)
        run_local(os.path.join(SOURCE, "data", "sample", "rig.json"), path("sample", "local"),
                  pretrack=["--mode", "paper"], solve=["--energy", "paper"])
        log("local runs done")
        CLUSTER.wait_idle()
        log("farm runs done")

    def assertSameFiles(self, local, farm):
        a, b = files_under(local), files_under(farm)
        self.assertEqual(a, b)
        for f in a:
            self.assertTrue(read(os.path.join(local, f)) == read(os.path.join(farm, f)), "%s differs" % f)
        for f in ["SHOT.json", "CENTERS.json", "SOLVED.json", "SNAPPED.json"]:
            self.assertIn(f, a)
        for d in ["fields/", "mattes/", "svg/"]:
            self.assertTrue(any(f.startswith(d) for f in a), d)
        return len(a)

    def test_sample_shot_is_byte_identical_to_a_local_run(self):
        farm = path("sample", "farm")
        self.assertGreaterEqual(self.assertSameFiles(path("sample", "local"), farm), 4 + 12 * 3)
        for log in ["label.out", "submit.out", "pretrack.0.out", "pretrack-merge.out", "solve.0.out",
                    "solve-merge.out", "snap.0.out", "snap-merge.out"]:
            self.assertTrue(os.path.isfile(os.path.join(farm, "logs", log)), log)
        self.assertEqual(tries(os.path.join(farm, "logs", "snap.0.out")), 1)
        # Finished: a resubmission has nothing to do.
        self.assertIn("nothing to do", submit(os.path.join(SOURCE, "data", "sample", "rig.json"), "-o", farm,
                                              *SAMPLE_FLAGS, "--resume", "--dry-run"))

    def test_three_subsequences_failed_task_resumed_alone(self):
        farm, logs = path("three", "farm"), path("three", "farm", "logs")
        rig = path("three", "synth", "rig.json")
        # The first submission: solve task 1 failed twice (one retry), its merge and the snap cancelled.
        self.assertEqual([tries(os.path.join(logs, "solve.%d.out" % k)) for k in range(3)], [1, 2, 1])
        self.assertTrue(os.path.isfile(os.path.join(farm, "slices", "SOLVED.0.json")))
        self.assertFalse(os.path.exists(os.path.join(farm, "slices", "SOLVED.1.json")))
        self.assertFalse(os.path.exists(os.path.join(farm, "SOLVED.json")))
        self.assertFalse(os.path.exists(os.path.join(logs, "snap.0.out")))
        # What a resume submits: solve task 1 alone, the solve merge, the whole snap and its merge.
        plan = submit(rig, "-o", farm, "--overlays", "--resume", "--dry-run", tools=self.flaky)
        jobs = [(m.group(1), re.findall(r"--array=(\S+)", m.group(0)))
                for m in re.finditer(r"^(\w+)=\$\(sbatch .*", plan, re.M)]
        self.assertEqual(jobs, [("solve", ["1"]), ("solve_merge", []), ("snap", ["0-2"]), ("snap_merge", [])], plan)
        set_failures(1)  # the first try fails again, the retry succeeds
        submit(rig, "-o", farm, "--overlays", "--resume", tools=self.flaky)
        CLUSTER.wait_idle()
        log("resumed run done")
        self.assertEqual([tries(os.path.join(logs, "solve.%d.out" % k)) for k in range(3)], [1, 4, 1])
        self.assertEqual([tries(os.path.join(logs, "pretrack.%d.out" % k)) for k in range(3)], [1, 1, 1])
        self.assertEqual([tries(os.path.join(logs, "snap.%d.out" % k)) for k in range(3)], [1, 1, 1])
        self.assertGreaterEqual(self.assertSameFiles(path("three", "local"), farm), 4 + 7 * 6)
        # A finished slice removed: --resume runs only that task (and the merge), the bytes are the same again.
        os.remove(os.path.join(farm, "slices", "SNAPPED.2.json"))
        submit(rig, "-o", farm, "--overlays", "--resume", tools=self.flaky)
        CLUSTER.wait_idle()
        log("snap task 2 re-run")
        self.assertEqual([tries(os.path.join(logs, "snap.%d.out" % k)) for k in range(3)], [1, 1, 2])
        self.assertEqual(tries(os.path.join(logs, "snap-merge.out")), 2)
        self.assertEqual(tries(os.path.join(logs, "solve.1.out")), 4)
        self.assertSameFiles(path("three", "local"), farm)


def make_flaky_tools():
    """The tools, but ccap-solve's subsequence 1 exits 1 while TMP/solve-failures counts down from N."""
    d = path("flaky-tools")
    os.makedirs(d)
    for name in os.listdir(TOOLS):
        if name.startswith("ccap-") and name != "ccap-solve":
            os.symlink(os.path.join(TOOLS, name), os.path.join(d, name))
    counter = path("solve-failures")
    with open(os.path.join(d, "ccap-solve"), "w") as f:
        f.write("""#!/bin/sh
case " $* " in *" --subsequence 1 "*)
  n=$(cat {c}); if [ "$n" -gt 0 ]; then echo $((n - 1)) > {c}; echo "flaky ccap-solve: failing" >&2; exit 1; fi;;
esac
exec {tool} "$@"
""".format(c=counter, tool=os.path.join(TOOLS, "ccap-solve")))
    os.chmod(os.path.join(d, "ccap-solve"), 0o755)
    return d


def set_failures(n):
    with open(path("solve-failures"), "w") as f:
        f.write("%d\n" % n)


def main():
    global TMP, CLUSTER
    missing = [p for p in NEEDED if shutil.which(p) is None]
    if missing or os.geteuid() != 0:
        print("test_slurm: " + ("%s not found (bash .ci/setup installs slurm-wlm and munge)" % " ".join(missing)
                                if missing else "slurmd must run as root to start the jobs"))
        return 1 if os.environ.get("CI") else SKIP
    signal.signal(signal.SIGTERM, lambda *_: sys.exit("test_slurm: terminated"))  # so the cluster is stopped
    TMP = tempfile.mkdtemp(prefix="ccap-slurm-")
    os.chmod(TMP, 0o755)  # munged wants every folder above its socket searchable by all
    try:
        CLUSTER = Cluster(path("cluster"))
        CLUSTER.start()
        log("cluster up")
        result = unittest.main(argv=[sys.argv[0], "-v"], exit=False).result
        if not result.wasSuccessful():
            print(CLUSTER.logs())
        return 0 if result.wasSuccessful() else 1
    finally:
        if CLUSTER:
            CLUSTER.stop()
        if os.environ.get("CCAP_TEST_KEEP"):
            print("test_slurm: kept", TMP)
        else:
            shutil.rmtree(TMP, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())

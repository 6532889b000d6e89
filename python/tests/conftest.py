"""Shared fixtures: the bundled sample run by the tools, the reference the Python results are compared with
byte for byte. CCAP_TOOLS_DIR and CCAP_SOURCE_DIR come from the ctest entry (python/CMakeLists.txt)."""
import os
import shutil
import subprocess

import pytest

import ccap

SOURCE_DIR = os.environ.get("CCAP_SOURCE_DIR", os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..")))
TOOLS_DIR = os.environ.get("CCAP_TOOLS_DIR", os.path.join(SOURCE_DIR, "build", "tools"))
SAMPLE_RIG = os.path.join(SOURCE_DIR, "data", "sample", "rig.json")

# A cheap chain with options that are not the defaults, given to the tools as flags and --set NAME=VALUE
# and to Python by the same names: paper modes (a few seconds), another prefilter, other snap options.
PAPER_PRETRACK = {"window": 90, "flag_below": 0.6}
PAPER_SOLVE = {"maxIterations": 60, "edgeSamples": 6}
PINS = [ccap.Pin(1005, 16, (331.5, 96.25)), ccap.Pin(1008, 3, (300.0, 150.0))]


def tool(name, *args):
    return subprocess.run([os.path.join(TOOLS_DIR, name), "--quiet", *map(str, args)], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True)


def run_tool(name, *args):
    r = tool(name, *args)
    assert r.returncode == 0, name + " failed: " + r.stderr
    return r


def set_args(settings):
    out = []
    for k, v in settings.items():
        out += ["--set", "%s=%s" % (k, v)]
    return out


@pytest.fixture(scope="session")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("ccap")


@pytest.fixture(scope="session")
def paper_tools(work):
    """The sample through the tools in paper mode with other options, into WORK/paper-tools."""
    d = work / "paper-tools"
    d.mkdir()
    run_tool("ccap-label", SAMPLE_RIG, "-o", d / "shot.json")
    run_tool("ccap-pretrack", d / "shot.json", "-o", d / "centers.json", "--fields", d / "fields", "--mode", "paper",
             "--prefilter", "bilateral", "--canny-low", "40", *set_args(PAPER_PRETRACK))
    run_tool("ccap-solve", d / "shot.json", "--centers", d / "centers.json", "--fields", d / "fields", "-o",
             d / "solved.json", "--energy", "paper", *set_args(PAPER_SOLVE))
    run_tool("ccap-snap", d / "solved.json", "-o", d / "snapped.json", "--mattes", d / "mattes", "--svg", d / "svg",
             "--overlay", d / "overlay", "--band", "7", "--engine", "opencv", "--outline", "outer", "--no-cryptomatte")
    # The paper's adjustment: a pinned point and the re-solve from the solve.
    ccap.write_pins_file(str(d / "pins.json"), PINS)
    run_tool("ccap-solve", d / "shot.json", "--centers", d / "centers.json", "--fields", d / "fields", "-o",
             d / "resolved.json", "--energy", "paper", *set_args(PAPER_SOLVE), "--pins", d / "pins.json",
             "--init", d / "solved.json", "--no-timing")
    return d


def td_layout(root):
    """ROOT/data -> the source's data/ (README's example runs from the source folder), outputs in ROOT/out/td."""
    os.symlink(os.path.join(SOURCE_DIR, "data"), root / "data")
    return root / "out" / "td"


@pytest.fixture(scope="session")
def td_tools(work):
    """README's Python example done by the tools, as plugins/make/ccap.mk runs them (default options): label,
    pretrack, solve; the head's centre on frame 1006 moved 4 px right in CENTERS.json; the re-solve from the
    solve (--init); the snap with mattes. The first CENTERS.json and SOLVED.json are kept in ROOT/first."""
    root = work / "td-tools"
    root.mkdir()
    out = td_layout(root)
    cwd = os.getcwd()
    os.chdir(root)
    try:
        run_tool("ccap-label", "data/sample/rig.json", "-o", "out/td/shot.json")
        run_tool("ccap-pretrack", "out/td/shot.json", "-o", "out/td/centers.json", "--fields", "out/td/fields")
        run_tool("ccap-solve", "out/td/shot.json", "--centers", "out/td/centers.json", "--fields", "out/td/fields",
                 "-o", "out/td/solved.json")
        os.mkdir("first")
        for name in ("centers.json", "solved.json"):
            shutil.copy(out / name, root / "first" / name)
        # The person's edit of CENTERS.json (its reader and writer; the tools' part is the re-solve and the snap).
        centers = ccap.read_centers_file(str(out / "centers.json"))
        head = centers.part_names.index("head")
        x, y = centers.xy(1006)[head]
        centers.move(1006, head, (x + 4.0, y))
        ccap.write_centers_file(str(out / "centers.json"), centers)
        run_tool("ccap-solve", "out/td/shot.json", "--centers", "out/td/centers.json", "--fields", "out/td/fields",
                 "-o", "out/td/solved.json", "--init", "out/td/solved.json")
        run_tool("ccap-snap", "out/td/solved.json", "-o", "out/td/snapped.json", "--mattes", "out/td/mattes")
    finally:
        os.chdir(cwd)
    return root

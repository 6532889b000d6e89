"""plugins/make/ccap.mk driven by GNU Make on a tiny synthetic shot: which stages each change re-runs.

python3 tests/plugins/test_make.py TOOLS_DIR WORK_DIR

Each case runs `make` and reads which tools it ran from the recipe lines Make echoes; the outputs
are checked too (a deleted folder is back, a pin sits at its xy, dropping the pins gives the
unpinned solve byte for byte).
"""

import json
import os
import re
import shutil
import subprocess
import sys
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
MK = os.path.normpath(os.path.join(HERE, "..", "..", "plugins", "make", "ccap.mk"))
TOOLS = os.path.abspath(sys.argv[1]) if len(sys.argv) > 1 else None
WORK = os.path.abspath(sys.argv[2]) if len(sys.argv) > 2 else None
ALL = ["label", "pretrack", "solve", "snap"]


def make(*args):
    cmd = ["make", "-f", MK, "RIG=shot/rig.json", "OUT=out", "BIN=" + TOOLS, "FLAGS=-q", "J=2"] + list(args)
    r = subprocess.run(cmd, cwd=WORK, stdout=subprocess.PIPE, stderr=subprocess.PIPE, universal_newlines=True)
    if r.returncode != 0:
        raise AssertionError("make failed (%d): %s\n%s" % (r.returncode, r.stdout, r.stderr))
    return [m.group(1) for m in re.finditer(r"ccap-(label|pretrack|solve|snap) ", r.stdout)]


def path(*p):
    return os.path.join(WORK, *p)


def load(*p):
    with open(path(*p)) as f:
        return json.load(f)


def read(*p):
    with open(path(*p), "rb") as f:
        return f.read()


class MakePipeline(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        shutil.rmtree(WORK, ignore_errors=True)
        os.makedirs(WORK)
        subprocess.check_call([os.path.join(TOOLS, "ccap-synth"), "-q", "-o", path("shot"), "--width", "160",
                               "--height", "90", "--frames", "5", "--detail", "0", "--seed", "3"])
        cls.first = make()
        cls.unpinned = read("out", "solved.json")

    def setUp(self):
        self.assertEqual(make(), [], "the pipeline should be up to date before each case")

    def test_00_fresh_run_makes_every_stage(self):
        self.assertEqual(self.first, ALL)
        for f in ["shot.json", "centers.json", "solved.json", "snapped.json"]:
            self.assertTrue(os.path.isfile(path("out", f)), f)
        frames = load("out", "shot.json")["frames"]
        for f in range(frames[0], frames[1] + 1):
            for d, stem, ext in [("mattes", "matte", "exr"), ("svg", "snapped", "svg"), ("fields", "distance", "exr")]:
                self.assertTrue(os.path.isfile(path("out", d, "%s.%04d.%s" % (stem, f, ext))), (d, f))

    def test_plate_change_reruns_everything(self):
        plate = sorted(os.listdir(path("shot", "plates")))[2]
        os.utime(path("shot", "plates", plate))
        self.assertEqual(make(), ALL)

    def test_rig_change_reruns_everything(self):
        os.utime(path("shot", "rig.json"))
        self.assertEqual(make(), ALL)

    def test_deleted_mattes_are_remade(self):
        shutil.rmtree(path("out", "mattes"))
        self.assertEqual(make(), ["snap"])
        self.assertEqual(len(os.listdir(path("out", "mattes"))), 5)

    def test_deleted_field_reruns_the_pretrack(self):
        os.remove(path("out", "fields", sorted(os.listdir(path("out", "fields")))[1]))
        self.assertEqual(make()[0], "pretrack")
        self.assertEqual(len([f for f in os.listdir(path("out", "fields")) if f.endswith(".exr")]), 5)

    def test_edited_centers_resolve_only(self):
        os.utime(path("out", "centers.json"))
        self.assertEqual(make(), ["solve", "snap"])

    def test_options_are_prerequisites(self):
        self.assertEqual(make("SNAP_FLAGS=--supersample 2"), ["snap"])
        self.assertEqual(make("SNAP_FLAGS=--supersample 2"), [], "unchanged options re-run nothing")
        self.assertEqual(make(), ["snap"], "dropping the option is a change too")
        self.assertEqual(make("SOLVE_FLAGS=--energy paper"), ["solve", "snap"])
        self.assertEqual(make(), ["solve", "snap"])
        self.assertEqual(read("out", "solved.json"), self.unpinned)
        self.assertEqual(make("J=1"), [], "the thread count changes no result")

    def test_pins_by_content(self):
        shot = load("out", "shot.json")
        frame = next(f for f in range(shot["frames"][0], shot["frames"][1] + 1) if f not in shot["keys"])
        xy = load("out", "solved.json")["frames"][str(frame)]["xy"][1]
        pin_xy = [round(xy[0] + 1.5, 3), round(xy[1] - 1.0, 3)]
        pins = path("pins.json")
        with open(pins, "w") as f:
            json.dump({"ccap": "pins", "version": 1, "pins": [{"frame": frame, "point": 1, "xy": pin_xy}]}, f)
        self.assertEqual(make("PINS=pins.json"), ["solve", "snap"])
        solved = load("out", "solved.json")
        self.assertEqual(solved["frames"][str(frame)]["xy"][1], pin_xy)
        pinned = read("out", "solved.json")
        os.utime(pins)
        self.assertEqual(make("PINS=pins.json"), [], "a touched PINS with the same content re-runs nothing")
        self.assertEqual(read("out", "solved.json"), pinned)
        with open(pins, "w") as f:
            json.dump({"ccap": "pins", "version": 1, "pins": [{"frame": frame, "point": 1, "xy": [pin_xy[0] + 1, pin_xy[1]]}]}, f)
        self.assertEqual(make("PINS=pins.json"), ["solve", "snap"])
        # Left out: solved again without pins, from scratch (no --init), so exactly the first solve.
        self.assertEqual(make(), ["solve", "snap"])
        self.assertEqual(read("out", "solved.json"), self.unpinned)


if __name__ == "__main__":
    if not TOOLS or not WORK:
        sys.exit(__doc__)
    unittest.main(argv=sys.argv[:1], verbosity=2)

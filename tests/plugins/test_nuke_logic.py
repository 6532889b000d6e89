"""The pure-Python part of plugins/nuke/ccap_nuke.py, with plain python3 (no Nuke).

python3 tests/plugins/test_nuke_logic.py [SNAPPED.json [TOOLS_DIR]]

With a real SNAPPED.json (from the tools) the Roto conversion is also checked on it; with the tools
folder, run_stage is run for real (ccap-snap, byte-identical re-run, and exit 2 on bad input).
"""

import json
import math
import os
import shutil
import sys
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.dont_write_bytecode = True  # no __pycache__ in the source tree
sys.path.insert(0, os.path.normpath(os.path.join(HERE, "..", "..", "plugins", "nuke")))
sys.path.insert(0, HERE)
import ccap_nuke as cn  # noqa: E402
import mini_schema  # noqa: E402

REAL_SNAPPED = os.path.abspath(sys.argv[1]) if len(sys.argv) > 1 else None
TOOLS = sys.argv[2] if len(sys.argv) > 2 else None


def dist_to_polyline(p, pts):
    best = float("inf")
    for a, b in zip(pts, pts[1:]):
        dx, dy = b[0] - a[0], b[1] - a[1]
        L2 = dx * dx + dy * dy
        t = 0.0 if L2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / L2))
        best = min(best, math.hypot(p[0] - (a[0] + t * dx), p[1] - (a[1] + t * dy)))
    return best


def dump(d, path):
    with open(path, "w") as f:
        json.dump(d, f)
    return path


def load(path):
    with open(path) as f:
        return json.load(f)


def tiny_files(folder):
    """Two squares sharing the edge 1-4 (points 0..5), two frames; the shared segment's snapped path bends."""
    H = 40
    xy = {1001: [(10, 10), (20, 10), (30, 10), (30, 20), (20, 20), (10, 20)],
          1002: [(11, 10), (21, 10), (31, 10), (31, 21), (21, 20), (11, 20)]}
    shot = {"ccap": "shot", "version": 1, "plates": "p.####.png", "image": {"width": 40, "height": H},
            "frames": [1001, 1002], "keys": [1001, 1002], "points": [{}] * 6,
            "parts": [{"name": "left", "points": [0, 1, 4, 5]}, {"name": "right", "points": [1, 2, 3, 4]}],
            "segments": [[0, 1], [1, 4], [4, 5], [5, 0], [1, 2], [2, 3], [3, 4]]}
    frames = {}
    for f, P in xy.items():
        segs = []
        for a, b in shot["segments"]:
            pa, pb = P[a], P[b]
            mid = ((pa[0] + pb[0]) / 2 + (1.5 if (a, b) == (1, 4) else 0), (pa[1] + pb[1]) / 2)
            segs.append({"path": [list(pa), list(mid), list(pb)], "fallback": False})
        parts = []
        for part in shot["parts"]:
            outline = []
            q = part["points"]
            for k in range(len(q)):
                a, b = q[k], q[(k + 1) % len(q)]
                s = shot["segments"].index([a, b]) if [a, b] in shot["segments"] else shot["segments"].index([b, a])
                path = segs[s]["path"] if shot["segments"][s] == [a, b] else segs[s]["path"][::-1]
                outline.extend(path[:-1])
            parts.append({"name": part["name"], "outline": outline})
        frames[str(f)] = {"segments": segs, "parts": parts}
    snapped = {"ccap": "snapped", "version": 1, "solved": "solved.json", "shot": "shot.json", "plates": "p.####.png",
               "image": {"width": 40, "height": H}, "options": {}, "parts": ["left", "right"],
               "segments": shot["segments"], "fallbacks": [], "frames": frames}
    dump(shot, os.path.join(folder, "shot.json"))
    dump(snapped, os.path.join(folder, "snapped.json"))
    return snapped, shot, xy, H


class Mapping(unittest.TestCase):
    def test_flip(self):
        self.assertEqual(cn.to_nuke(0, 0, 90), (0.5, 89.5))        # top-left pixel centre
        self.assertEqual(cn.to_nuke(159, 89, 90), (159.5, 0.5))    # bottom-right pixel centre
        self.assertEqual(cn.to_nuke(-0.5, 89.5, 90), (0.0, 0.0))   # bottom-left corner = Nuke origin
        for p in ((3.25, 7.5), (100.0, 0.0)):
            self.assertEqual(cn.from_nuke(*cn.to_nuke(*p, 90), 90), p)

    def test_patterns(self):
        self.assertEqual(cn.nuke_pattern("plates/shot.####.png"), "plates/shot.%04d.png")
        self.assertEqual(cn.nuke_pattern("a.######.exr"), "a.%06d.exr")
        self.assertEqual(cn.nuke_pattern("a.%04d.exr"), "a.%04d.exr")
        self.assertEqual(cn.nuke_pattern("a.#.exr"), "a.%04d.exr")
        self.assertEqual(cn.nuke_pattern("a.@@.exr"), "a.%02d.exr")
        self.assertEqual(cn.nuke_pattern("a.$F3.exr"), "a.%03d.exr")
        self.assertEqual(cn.nuke_pattern("a.1-12#.exr"), "a.%04d.exr")
        self.assertEqual(cn.nuke_pattern("a.%d.exr"), "a.%d.exr")
        self.assertEqual(cn.resolve("/a/b/x.json", "../p/q.png"), "/a/p/q.png")


class Resample(unittest.TestCase):
    def test_equal_steps(self):
        pts = [(0, 0), (4, 0), (4, 6)]
        r = cn.resample(pts, 5)
        self.assertEqual(r[0], (0, 0))
        expect = [(0, 0), (2, 0), (4, 0), (4, 2), (4, 4)]
        for a, b in zip(r, expect):
            self.assertAlmostEqual(a[0], b[0])
            self.assertAlmostEqual(a[1], b[1])
        self.assertEqual(cn.resample(pts, 1), [(0, 0)])

    def test_degenerate(self):
        self.assertEqual(cn.resample([(1, 1), (1, 1)], 2), [(1, 1), (1, 1)])


class TinyRoto(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="ccap-nuke-")
        self.snapped, self.shot, self.xy, self.H = tiny_files(self.dir)
        # The hand-made fixture is a valid SNAPPED.json.
        mini_schema.validate(self.snapped, load(os.path.join(HERE, "..", "..", "data", "schema", "snapped.schema.json")))

    def tearDown(self):
        shutil.rmtree(self.dir)

    def test_part_segments_orientation(self):
        e = cn.part_segments(self.shot, self.snapped)
        self.assertEqual(e[0], [(0, False), (1, False), (2, False), (3, False)])
        self.assertEqual(e[1], [(4, False), (5, False), (6, False), (1, True)])   # shared edge run backwards

    def test_shapes_keep_control_points_and_count(self):
        snapped, shapes = cn.load_roto_shapes(os.path.join(self.dir, "snapped.json"), spacing=2.0)
        self.assertEqual([s["name"] for s in shapes], ["left", "right"])
        for p, sh in enumerate(shapes):
            self.assertEqual(sorted(sh["frames"]), [1001, 1002])
            for f, pts in sh["frames"].items():
                self.assertEqual(len(pts), sh["count"])
                got = [cn.from_nuke(X, Y, self.H) for X, Y in pts]
                for q in self.shot["parts"][p]["points"]:
                    want = self.xy[f][q]
                    self.assertTrue(any(math.hypot(g[0] - want[0], g[1] - want[1]) < 1e-9 for g in got),
                                    "control point %d is a vertex of %s on %d" % (q, sh["name"], f))
                outline = snapped["frames"][str(f)]["parts"][p]["outline"]
                for g in got:
                    self.assertLess(dist_to_polyline(g, outline + [outline[0]]), 1e-9)
        # Each segment gets ceil(longest length over the frames / spacing) vertices, the same in both parts
        # for the shared edge 1-4.
        edges = cn.part_segments(self.shot, snapped)
        for p, sh in enumerate(shapes):
            want = sum(math.ceil(max(cn.polyline_length(snapped["frames"][f]["segments"][s]["path"])
                                     for f in ("1001", "1002")) / 2.0) for s, _ in edges[p])
            self.assertEqual(sh["count"], want)

    def test_offset_outline_followed(self):
        # Outer/inner outlines (ccap-snap --outline) run beside the segment paths with the same
        # vertex counts: the shapes must follow the outline, one piece per segment.
        _, centre = cn.load_roto_shapes(os.path.join(self.dir, "snapped.json"), spacing=2.0)
        d = json.loads(json.dumps(self.snapped))
        for fr in d["frames"].values():
            for part in fr["parts"]:
                part["outline"] = [[x + 0.5, y + 0.25] for x, y in part["outline"]]
        _, shapes = cn.load_roto_shapes(self.write("outer.json", d), spacing=2.0)
        for p, (sh, c) in enumerate(zip(shapes, centre)):
            self.assertEqual(sh["count"], c["count"])
            for f, pts in sh["frames"].items():
                outline = d["frames"][str(f)]["parts"][p]["outline"]
                for g in pts:
                    self.assertLess(dist_to_polyline(cn.from_nuke(*g, self.H), outline + [outline[0]]), 1e-9)
                q0 = self.xy[f][self.shot["parts"][p]["points"][0]]
                self.assertEqual(cn.from_nuke(*pts[0], self.H), (q0[0] + 0.5, q0[1] + 0.25))
        # Pieces that do not add up (a vertex less on one frame): the whole outline, resampled.
        d["frames"]["1002"]["parts"][0]["outline"].pop(1)
        _, shapes = cn.load_roto_shapes(self.write("odd.json", d), spacing=2.0)
        self.assertEqual(len(shapes[0]["frames"][1001]), len(shapes[0]["frames"][1002]))

    def test_without_shot(self):
        os.remove(os.path.join(self.dir, "shot.json"))
        _, shapes = cn.load_roto_shapes(os.path.join(self.dir, "snapped.json"), spacing=2.0)
        for p, sh in enumerate(shapes):
            for f, pts in sh["frames"].items():
                self.assertEqual(len(pts), sh["count"])
                first = self.xy[f][self.shot["parts"][p]["points"][0]]
                self.assertEqual(cn.from_nuke(*pts[0], self.H), tuple(float(v) for v in first))

    def write(self, name, d):
        return dump(d, os.path.join(self.dir, name))

    def test_errors(self):
        with self.assertRaisesRegex(cn.CcapInputError, r'shot.json: /ccap: is "shot", expected "snapped"'):
            cn.load_roto_shapes(os.path.join(self.dir, "shot.json"))
        with self.assertRaisesRegex(cn.CcapInputError, r"/version: .*upgrade"):
            cn.load_roto_shapes(self.write("v2.json", dict(self.snapped, version=2)))
        bad = json.loads(json.dumps(self.snapped))
        bad["frames"]["1002"]["parts"][1]["outline"][2] = ["x", 1]
        with self.assertRaisesRegex(cn.CcapInputError, r"/frames/1002/parts/1/outline/2: expected \[x, y\]"):
            cn.load_roto_shapes(self.write("bad.json", bad))
        with self.assertRaisesRegex(cn.CcapInputError, r"not JSON"):
            with open(os.path.join(self.dir, "broken.json"), "w") as f:
                f.write("{")
            cn.load_roto_shapes(os.path.join(self.dir, "broken.json"))
        with self.assertRaisesRegex(cn.CcapInputError, r"unknown stage"):
            cn.stage_command("paint", "a.json", "b.json")

    def test_stage_commands(self):
        tools = tempfile.mkdtemp(dir=self.dir)
        for t in ("ccap-label", "ccap-pretrack", "ccap-solve", "ccap-snap"):
            open(os.path.join(tools, t), "w").close()
        out = os.path.join(self.dir, "o")
        self.assertEqual(cn.stage_command("label", "rig.json", out + "/shot.json", tools_dir=tools),
                         [tools + "/ccap-label", "rig.json", "-o", out + "/shot.json"])
        self.assertEqual(cn.stage_command("pretrack", "shot.json", out + "/centers.json", tools_dir=tools),
                         [tools + "/ccap-pretrack", "shot.json", "-o", out + "/centers.json", "--fields", out + "/fields"])
        self.assertEqual(cn.stage_command("solve", "shot.json", out + "/solved.json", tools_dir=tools, pins="p.json",
                                          init=out + "/solved.json", threads=2),
                         [tools + "/ccap-solve", "shot.json", "-o", out + "/solved.json", "--fields", out + "/fields",
                          "--centers", out + "/centers.json", "--pins", "p.json", "--init", out + "/solved.json", "-j", "2"])
        self.assertEqual(cn.stage_command("snap", "solved.json", "s.json", tools_dir=tools, mattes="m"),
                         [tools + "/ccap-snap", "solved.json", "-o", "s.json", "--mattes", "m"])


class FakeNuke(unittest.TestCase):
    """The Nuke layer against a stand-in 'nuke' module that records calls. This checks our side
    (which calls, with what values); it says nothing about real Nuke, which is untested."""

    def setUp(self):
        import types
        self.dir = tempfile.mkdtemp(prefix="ccap-nuke-")
        self.snapped, self.shot, self.xy, self.H = tiny_files(self.dir)
        self.log = log = {"formats": [], "reads": []}

        class Knob:
            def __init__(self):
                self.v = None

            def setValue(self, v):
                self.v = v

            def value(self):
                return self.v

        class Layer(list):
            pass

        class Curves:
            def __init__(self):
                self.rootLayer = Layer()
                self.changes = 0

            def changed(self):
                self.changes += 1

        class Node(dict):
            def __init__(self, cls, **kw):
                super().__init__(format=Knob(), label=Knob(), curves=Curves())
                self.cls, self.kw = cls, kw

            def knobs(self):
                return self

            def setName(self, n):
                self.name = n

        class Anim:
            def __init__(self):
                self.keys = {}

            def addPositionKey(self, t, v):
                self.keys[t] = (v.x, v.y)

        class SCP:
            def __init__(self, x, y):
                self.center = Anim()
                self.xy = (x, y)

        class Shape(list):
            def __init__(self, curves):
                super().__init__()

        class CVec2:
            def __init__(self, x, y):
                self.x, self.y = x, y

        nuke = types.ModuleType("nuke")
        nuke.createNode = lambda cls, inpanel=True: Node(cls)
        nuke.addFormat = log["formats"].append
        nuke.nodes = types.SimpleNamespace(Read=lambda **kw: log["reads"].append(kw) or Node("Read", **kw))
        rp = types.ModuleType("nuke.rotopaint")
        rp.Shape, rp.ShapeControlPoint = Shape, SCP
        cl = types.ModuleType("nuke.curvelib")
        cl.CVec2 = CVec2
        nuke.rotopaint, nuke.curvelib = rp, cl
        self.saved = {k: sys.modules.get(k) for k in ("nuke", "nuke.rotopaint", "nuke.curvelib")}
        sys.modules.update({"nuke": nuke, "nuke.rotopaint": rp, "nuke.curvelib": cl})

    def tearDown(self):
        for k, v in self.saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v
        shutil.rmtree(self.dir)

    def test_create_roto(self):
        path = os.path.join(self.dir, "snapped.json")
        node = cn.create_roto(path, spacing=2.0)
        _, shapes = cn.load_roto_shapes(path, spacing=2.0)
        self.assertEqual(self.log["formats"], ["40 40 1 ccap_40x40"])
        self.assertEqual(node["format"].value(), "ccap_40x40")
        layer = node["curves"].rootLayer
        self.assertEqual([s.name for s in layer], ["left", "right"])
        for shape, want in zip(layer, shapes):
            self.assertEqual(len(shape), want["count"])
            for i, cp in enumerate(shape):
                self.assertEqual(cp.center.keys, {f: tuple(want["frames"][f][i]) for f in want["frames"]})
        self.assertEqual(node["curves"].changes, 1)

    def test_create_reads(self):
        path = os.path.join(self.dir, "snapped.json")
        cn.create_reads(path)
        self.assertEqual(self.log["reads"], [{"file": os.path.join(self.dir, "p.%04d.png"), "first": 1001, "last": 1002,
                                              "origfirst": 1001, "origlast": 1002}])


class RealFiles(unittest.TestCase):
    @unittest.skipUnless(REAL_SNAPPED, "no SNAPPED.json given")
    def test_real_snapped(self):
        path = REAL_SNAPPED
        snapped, shapes = cn.load_roto_shapes(path)
        mini_schema.validate(snapped, load(os.path.join(HERE, "..", "..", "data", "schema", "snapped.schema.json")))
        shot = cn.read_json(cn.resolve(path, snapped["shot"]), ["shot"])
        solved = load(cn.resolve(path, snapped["solved"]))
        H = snapped["image"]["height"]
        self.assertEqual(len(shapes), len(snapped["parts"]))
        for p, sh in enumerate(shapes):
            for f, pts in sh["frames"].items():
                self.assertEqual(len(pts), sh["count"])
                # The shape starts at the part's first control point: the solved position, flipped.
                x, y = solved["frames"][str(f)]["xy"][shot["parts"][p]["points"][0]]
                self.assertAlmostEqual(pts[0][0], x + 0.5, places=2)
                self.assertAlmostEqual(pts[0][1], H - 0.5 - y, places=2)
                outline = snapped["frames"][str(f)]["parts"][p]["outline"]
                worst = max(dist_to_polyline(cn.from_nuke(X, Y, H), outline + [outline[0]]) for X, Y in pts)
                self.assertLess(worst, 1e-6)

    @unittest.skipUnless(REAL_SNAPPED and TOOLS, "no SNAPPED.json and tools folder given")
    def test_run_stage(self):
        folder = os.path.dirname(REAL_SNAPPED)
        snapped = load(REAL_SNAPPED)
        again = os.path.join(folder, "snapped.nuke.json")
        cn.run_stage("snap", cn.resolve(REAL_SNAPPED, snapped["solved"]), again, tools_dir=TOOLS)
        with open(again, "rb") as a, open(REAL_SNAPPED, "rb") as b:
            self.assertEqual(a.read(), b.read(), "re-run is byte-identical")
        os.remove(again)
        with self.assertRaisesRegex(cn.CcapInputError, r"ccap-snap: exit 2: .*shot.json"):
            cn.run_stage("snap", os.path.join(folder, "shot.json"), again, tools_dir=TOOLS)
        self.assertFalse(os.path.exists(again), "nothing written on bad input")


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)

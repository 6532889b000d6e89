"""The four stages from Python write exactly the tools' bytes on the bundled sample, with options given by
the names the tools' --set takes (README's example, run by test_readme.py, covers the default options)."""
import filecmp
import os

import numpy as np

import ccap
from conftest import PAPER_PRETRACK, PAPER_SOLVE, PINS, SAMPLE_RIG


def same_files(a, b, names):
    for n in names:
        assert filecmp.cmp(os.path.join(a, n), os.path.join(b, n), shallow=False), n + " differs"


def same_folders(a, b):
    names = sorted(os.listdir(a))
    assert names and names == sorted(os.listdir(b)), a
    same_files(a, b, names)


def test_python_chain_writes_the_tools_bytes(work, paper_tools):
    d = work / "paper-python"
    shot = ccap.label(SAMPLE_RIG, output=d / "shot.json")
    edges = ccap.EdgeParams(prefilter="bilateral", canny_low=40)
    reports = []
    progress = lambda step, done, total, what: reports.append((step, done, total, what))  # noqa: E731
    centers = ccap.pretrack(shot, fields=d / "fields", output=d / "centers.json", mode="paper", settings=PAPER_PRETRACK,
                            edges=edges, progress=progress)
    solved = ccap.solve(shot, centers, output=d / "solved.json", energy="paper", settings=PAPER_SOLVE, progress=progress)
    snapped = ccap.snap(solved, output=d / "snapped.json", mattes=d / "mattes", svg=d / "svg", overlay=d / "overlay",
                        settings={"bandPx": 7, "engine": "opencv"}, outline="outer", cryptomatte=False)

    ccap.write_pins_file(d / "pins.json", PINS)
    resolved = ccap.solve(shot, centers, output=d / "resolved.json", energy="paper", settings=PAPER_SOLVE,
                          pins=d / "pins.json", init=solved, timing=False)
    assert [resolved.frames[p.frame].state[p.point] for p in PINS] == ["pin", "pin"]
    assert [tuple(resolved.xy(p.frame)[p.point]) for p in PINS] == [p.xy for p in PINS]

    # Progress as the tools print it: every step reaches its total, "fields" once per frame.
    for step in ("fields", "centres", "solve"):
        done = [(r[1], r[2]) for r in reports if r[0] == step]
        assert done and max(done) == (done[0][1], done[0][1]), step
    assert sorted(r[3] for r in reports if r[0] == "fields") == sorted("frame %d" % f for f in range(1001, 1013))

    same_files(paper_tools, d, ["shot.json", "centers.json", "solved.json", "snapped.json", "resolved.json"])
    assert not (d / "resolved.timing.json").exists() and (d / "solved.timing.json").exists()
    for sub in ("fields", "mattes", "svg", "overlay"):
        same_folders(paper_tools / sub, d / sub)

    # What the stages returned is what the files hold, and names them.
    assert ccap.format_json(solved.to_json(str(d / "solved.json"))) == (d / "solved.json").read_text()
    assert ccap.format_json(snapped.to_json(str(d / "snapped.json"))) == (d / "snapped.json").read_text()
    assert (centers.path, solved.path, snapped.path) == tuple(str(d / n) for n in ("centers.json", "solved.json", "snapped.json"))
    assert centers.mode == "paper" and centers.parameters["window"] == 90
    assert solved.options["maxIterations"] == 60 and solved.options["edgeSamples"] == 6
    assert snapped.options["bandPx"] == 7 and snapped.options["outline"] == "outer"


def test_stages_take_paths(work, paper_tools):
    """Files instead of objects: read and checked against the shot, the same result. Without output nothing is written."""
    before = sorted(os.listdir(paper_tools))
    snapped = ccap.snap(str(paper_tools / "solved.json"), settings={"bandPx": 7, "engine": "opencv"}, outline="outer",
                        cryptomatte=False)
    ref = ccap.read_snapped_file(str(paper_tools / "snapped.json"))
    assert sorted(snapped.frames) == sorted(ref.frames)
    for f in ref.frames:
        for a, b in zip(snapped.frames[f].outlines, ref.frames[f].outlines):
            np.testing.assert_allclose(a, b, rtol=0, atol=5e-4)  # the file holds 1/1000 px
    assert sorted(os.listdir(paper_tools)) == before


def test_a_failing_progress_callable_stops_before_anything_is_written(work, paper_tools):
    def progress(step, done, total, what):
        raise KeyboardInterrupt("stop")
    out = work / "stopped" / "solved.json"
    try:
        ccap.solve(str(paper_tools / "shot.json"), str(paper_tools / "centers.json"), output=out, energy="paper",
                   progress=progress)
    except KeyboardInterrupt as e:
        assert str(e) == "stop"
    else:
        raise AssertionError("the callable's exception was not raised")
    assert not out.exists()

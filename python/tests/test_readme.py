"""README.md's Python example runs as printed (so that it cannot rot), does what it says, and writes the bytes
the tools write for the same steps (default options, as plugins/make/ccap.mk runs them)."""
import filecmp
import os
import re

import ccap
from conftest import SOURCE_DIR, td_layout


def readme_example():
    text = open(os.path.join(SOURCE_DIR, "README.md"), encoding="utf-8").read()
    m = re.search(r"<!-- python example: python/tests/test_readme.py runs this block -->\n```python\n(.*?)```", text, re.S)
    assert m, "README.md has no marked Python example"
    return m.group(1)


def test_readme_example(work, td_tools, monkeypatch):
    code = readme_example()
    assert len(code.strip().splitlines()) <= 11
    root = work / "td-python"
    root.mkdir()
    out = td_layout(root)
    monkeypatch.chdir(root)
    # Each stage's result as the file it wrote held it then (the example writes CENTERS and SOLVED.json twice).
    written = []
    for name in ("pretrack", "solve"):
        stage = getattr(ccap, name)

        def recording(*a, _stage=stage, **k):
            result = _stage(*a, **k)
            written.append(open(k["output"], encoding="utf-8").read())
            return result
        monkeypatch.setattr(ccap, name, recording)
    exec(compile(code, "README.md", "exec"), {"__name__": "readme"})

    first_centers, first_solved, second_solved = written
    assert first_centers == (td_tools / "first" / "centers.json").read_text()
    assert first_solved == (td_tools / "first" / "solved.json").read_text()
    tools_out = td_tools / "out" / "td"
    for name in ("shot.json", "centers.json", "solved.json", "snapped.json"):
        assert filecmp.cmp(tools_out / name, out / name, shallow=False), name
    for sub in ("fields", "mattes"):
        names = sorted(os.listdir(tools_out / sub))
        assert names and names == sorted(os.listdir(out / sub))
        for n in names:
            assert filecmp.cmp(tools_out / sub / n, out / sub / n, shallow=False), n

    # What the example says it does: the head's centre moved 4 px, the re-solve started from the solve and followed it.
    shot = ccap.read_shot_file(str(out / "shot.json"))
    head = shot.rig.part_index("head")
    edited = ccap.read_centers_file(str(out / "centers.json"), shot).frames[1006][head]
    assert edited.edited and abs(edited.xy[0] - edited.pretracked[0] - 4.0) < 1e-9
    solved = ccap.read_solved_file(str(out / "solved.json"), shot)
    assert solved.init_path == str(out / "solved.json")
    points = shot.rig.parts[head].points
    first = ccap.read_solved_file(str(td_tools / "first" / "solved.json"), shot).xy(1006)[points].mean(axis=0)
    assert solved.xy(1006)[points].mean(axis=0)[0] > first[0]

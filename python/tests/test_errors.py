"""Bad input raises ccap.InputError naming the file and the field, the line the tools print."""
import json
import os
import shutil

import pytest

import ccap
from conftest import SAMPLE_RIG, tool


def bad_rig(tmp_path, edit):
    rig = json.load(open(SAMPLE_RIG))
    edit(rig)
    d = tmp_path / "shot"
    shutil.copytree(os.path.dirname(SAMPLE_RIG), d, ignore=shutil.ignore_patterns("rig.json"))
    path = d / "rig.json"
    path.write_text(json.dumps(rig, indent=1))
    return str(path)


@pytest.mark.parametrize("edit, pointer", [
    (lambda r: r["parts"][2].__setitem__("points", [0, 1]), "/parts/2/points"),      # schema: too few points
    (lambda r: r["parts"][1]["points"].__setitem__(0, 999), "/parts/1/points/0"),    # an unknown point
    (lambda r: r.__setitem__("keys", [1001, 1099]), "/keys/1"),                       # a key outside the frames
])
def test_bad_rig_raises_with_file_and_pointer(tmp_path, edit, pointer):
    path = bad_rig(tmp_path, edit)
    with pytest.raises(ccap.InputError) as info:
        ccap.label(path, output=tmp_path / "shot.json")
    e = info.value
    assert isinstance(e, ValueError)
    assert e.file == path and e.pointer == pointer, (e.file, e.pointer, str(e))
    # The same words as ccap-label's one line on stderr, and neither writes anything.
    r = tool("ccap-label", path, "-o", tmp_path / "tool-shot.json")
    assert r.returncode == 2 and r.stderr == "ccap-label: " + str(e) + "\n"
    assert str(e) == e.file + ": " + e.pointer + ": " + e.message
    assert not (tmp_path / "shot.json").exists() and not (tmp_path / "tool-shot.json").exists()


def test_unknown_option_names_the_option():
    with pytest.raises(ccap.InputError) as info:
        ccap.solve_options(noSuchOption=1)
    assert (info.value.file, info.value.pointer) == ("option", "--set")
    with pytest.raises(ccap.InputError) as info:
        ccap.pretrack_params(child_weight=-1)
    assert (info.value.file, info.value.pointer) == ("option", "--set") and "child_weight=-1" in info.value.message
    with pytest.raises(ccap.InputError):
        ccap.SolveOptions("exact")


def test_missing_file(tmp_path):
    with pytest.raises(ccap.InputError) as info:
        ccap.read_shot_file(str(tmp_path / "nothing.json"))
    assert info.value.file == str(tmp_path / "nothing.json")

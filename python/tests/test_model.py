"""The shot model: arrays, round trips through the files, distance fields, edits."""
import filecmp

import numpy as np
import pytest

import ccap


def test_shot_model(td_tools):
    TD = td_tools / "out" / "td"
    shot = ccap.read_shot_file(str(TD / "shot.json"))
    rig = shot.rig
    assert rig.num_points == len(rig.point_names) and rig.num_parts == len(rig.parts)
    assert all(isinstance(s, ccap.Segment) for s in rig.segments)
    assert [s.first_key for s in shot.subsequences()] == shot.keys[:-1]
    xy = shot.key_positions[shot.keys[0]]
    assert xy.dtype == np.float64 and xy.shape == (rig.num_points, 2)
    mid = (shot.keys[0] + shot.keys[1]) // 2
    t = (mid - shot.keys[0]) / (shot.keys[1] - shot.keys[0])
    np.testing.assert_allclose(shot.interpolate(mid),
                               (1 - t) * xy + t * shot.key_positions[shot.keys[1]], rtol=0, atol=1e-12)
    plate = shot.read_plate(shot.first_frame)
    assert plate.dtype == np.uint8 and plate.shape == (shot.image_size[1], shot.image_size[0], 3)
    # A rig built in Python is checked as the file's is.
    with pytest.raises(ccap.InputError):
        ccap.Rig(["a", "b"], [ccap.Part("p", [0, 1])])


def test_files_round_trip(td_tools, tmp_path):
    TD = td_tools / "out" / "td"
    shot = ccap.read_shot_file(str(TD / "shot.json"))
    for name, read, write in [
        ("centers.json", lambda p: ccap.read_centers_file(p, shot), ccap.write_centers_file),
        ("solved.json", lambda p: ccap.read_solved_file(p, shot), ccap.write_solved_file),
        ("snapped.json", ccap.read_snapped_file, ccap.write_snapped_file),
    ]:
        obj = read(str(TD / name))
        # Written beside the original (paths inside are relative to the file): the same bytes.
        copy = TD / ("copy." + name)
        write(str(copy), obj)
        assert filecmp.cmp(copy, TD / name, shallow=False), name
        assert obj.path == str(copy)
    ccap.write_shot_file(str(TD / "copy.shot.json"), shot)
    assert filecmp.cmp(TD / "copy.shot.json", TD / "shot.json", shallow=False)

    pins = [ccap.Pin(1004, 3, (100.5, 200.25)), ccap.Pin(1006, 0, (10.0, 20.0))]
    ccap.write_pins_file(str(tmp_path / "pins.json"), pins)
    back = ccap.read_pins_file(str(tmp_path / "pins.json"), shot)
    assert [(p.frame, p.point, p.xy) for p in back] == [(p.frame, p.point, p.xy) for p in pins]


def test_distance_field_from_a_plate_is_the_pretrack_one(td_tools):
    TD = td_tools / "out" / "td"
    shot = ccap.read_shot_file(str(TD / "shot.json"))
    frame = shot.first_frame + 3
    stored = ccap.read_distance_field(ccap.distance_field_path(str(TD / "fields"), frame), shot.image_size)
    assert stored.dtype == np.float32 and stored.shape == (shot.image_size[1], shot.image_size[0])
    computed = ccap.distance_field(shot.read_plate(frame), ccap.EdgeParams())
    np.testing.assert_array_equal(computed, stored)
    edges = ccap.detect_edges(shot.read_plate(frame))
    np.testing.assert_array_equal(ccap.l1_distance_field(edges), stored)
    assert stored[edges > 0].max() == 0 and stored.max() > 0


def test_editing_centres(td_tools):
    TD = td_tools / "out" / "td"
    shot = ccap.read_shot_file(str(TD / "shot.json"))
    centers = ccap.read_centers_file(str(TD / "centers.json"), shot)
    f = centers.frame_numbers()[2]
    xy = centers.xy(f)
    assert xy.shape == (shot.rig.num_parts, 2)
    assert not any(pc.is_edited for pc in centers.frames[f])
    centers.move(f, shot.rig.parts[1].name, (xy[1, 0] + 2, xy[1, 1]))
    moved = centers.frames[f][1]
    assert moved.edited and moved.xy == (xy[1, 0] + 2, xy[1, 1]) and moved.pretracked == tuple(xy[1])
    xy2 = centers.xy(f)
    xy2[0] += 1
    centers.set_xy(f, xy2)
    assert [pc.edited for pc in centers.frames[f]][:3] == [True, True, False]
    with pytest.raises(KeyError):
        centers.xy(shot.keys[0])  # keys have no centres


def test_options_by_their_file_names():
    o = ccap.solve_options(flagEdgeShare=0.6, blurSigmas=[4, 2, 1], flowStart=False)
    j = o.to_json()
    assert j["flagEdgeShare"] == 0.6 and j["blurSigmas"] == [4, 2, 1] and j["flowStart"] is False
    assert ccap.SolveOptions("paper").energy == "paper"
    p = ccap.pretrack_params(child_weight=0.3, fuse_keys=False)
    assert p.to_json()["child_weight"] == 0.3 and p.to_json()["fuse_keys"] is False
    s = ccap.SnapParams()
    s.read({"bandPx": 9, "engine": "opencv"})
    assert s.to_json()["bandPx"] == 9 and s.to_json()["engine"] == "opencv"

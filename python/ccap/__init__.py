"""ccap for pipeline scripts: the shot model, its files, the four stages and the metrics (docs/python.md).

    import ccap
    shot = ccap.label("data/sample/rig.json", output="out/shot.json")
    centers = ccap.pretrack(shot, fields="out/fields", output="out/centers.json")
    solved = ccap.solve(shot, centers, output="out/solved.json")
    snapped = ccap.snap(solved, output="out/snapped.json", mattes="out/mattes")

Each stage is what its tool does (ccap-label, ccap-pretrack, ccap-solve, ccap-snap) and, given the same
files and options, writes the same bytes. A stage given output= returns what that file holds (what the
next tool would read), so a chain in Python and one of tools see the same numbers. Points, centres and outlines are float64 NumPy arrays of
shape (N, 2); distance fields float32 (H, W). Bad input raises ccap.InputError (a ValueError) whose
.file and .pointer name the file and the field, as the tools' one line on stderr does.
"""
import os

from ._ccap import *  # noqa: F401,F403 (the classes and functions of the C++ module)
from ._ccap import (InputError, PretrackParams, EdgeParams, SolveOptions, SnapParams,
                    _label, _pretrack, _solve, _snap, _read_centers_file, _write_centers_file,
                    _read_solved_file, _write_solved_file, _read_snapped_file, _write_snapped_file,
                    _write_shot_file, _write_pins_file, read_rig_file, read_shot_file, read_pins_file)

__all__ = [n for n in dir() if not n.startswith("_")] + [
    "label", "pretrack", "solve", "snap", "read_centers_file", "write_centers_file", "read_solved_file",
    "write_solved_file", "read_snapped_file", "write_snapped_file", "write_shot_file", "write_pins_file",
    "solve_options", "pretrack_params"]


def _abs(path):
    return os.path.normpath(os.path.abspath(path)) if path else ""


def _same_file(a, b):
    try:
        return os.path.samefile(a, b)
    except OSError:
        return _abs(a) == _abs(b)


def _prepare(path):
    """The folder of an output file, made when missing (as the tools do); the path as text."""
    path = os.fspath(path)
    folder = os.path.dirname(path)
    if folder:
        os.makedirs(folder, exist_ok=True)
    return path


# ---- Files that do not name themselves: the objects remember the file they came from or went to
# (.path), because the next stage's file records it (SOLVED.json names its CENTERS.json, SNAPPED.json its SOLVED.json).

def write_shot_file(path, shot):
    """Writes SHOT.json atomically; shot.path then names it (the later stages' files name it)."""
    _write_shot_file(_prepare(path), shot)


def write_pins_file(path, pins):
    _write_pins_file(_prepare(path), pins)


def read_centers_file(path, shot=None):
    """CENTERS.json; with a shot, checked against it (parts, frames)."""
    c = _read_centers_file(path, shot)
    c.path = _abs(path)
    return c


def write_centers_file(path, centers):
    """Writes CENTERS.json atomically; centers.path then names it."""
    _write_centers_file(_prepare(path), centers)
    centers.path = _abs(path)


def read_solved_file(path, shot=None):
    """SOLVED.json; with a shot, checked against it (frames, points)."""
    s = _read_solved_file(path, shot)
    s.path = _abs(path)
    return s


def write_solved_file(path, solved, timing=False):
    """Writes SOLVED.json atomically (with timing=True also its SOLVED.timing.json, as ccap-solve does)."""
    _write_solved_file(_prepare(path), solved, timing)
    solved.path = _abs(path)


def read_snapped_file(path):
    s = _read_snapped_file(path)
    s.path = _abs(path)
    return s


def write_snapped_file(path, snapped):
    _write_snapped_file(_prepare(path), snapped)
    snapped.path = _abs(path)


# ---- Options by the names the files and `--set NAME=VALUE` use

def pretrack_params(mode="robust", **settings):
    """PretrackParams of a mode ('robust' or 'paper') with parameters by their CENTERS.json names
    (ccap-pretrack --set NAME=VALUE), e.g. pretrack_params(child_weight=0.3)."""
    p = PretrackParams(mode)
    p.update(settings)
    return p


def solve_options(energy="improved", **settings):
    """SolveOptions of an energy ('improved' or 'paper') with options by their SOLVED.json names
    (ccap-solve --set NAME=VALUE), e.g. solve_options(flagEdgeShare=0.6, blurSigmas=[4, 2, 1])."""
    o = SolveOptions(energy)
    o.update(settings)
    o.validate()
    return o


def _path_of(obj, what):
    path = getattr(obj, "path", "")
    if not path:
        raise ValueError(what + " has no file: write it first (its file is named in the next stage's)")
    return path


# ---- The four stages

def label(rig, output=None, color_space="auto", color_config=""):
    """ccap-label: RIG.json (a path or RigLabels read from one) checked against its plates and
    normalised into a Shot (every key with positions). With output, SHOT.json is written there."""
    labels = read_rig_file(rig) if isinstance(rig, (str, os.PathLike)) else rig
    shot = _label(labels, color_space, color_config)
    if output:
        write_shot_file(output, shot)
        shot = read_shot_file(os.fspath(output))  # what the next stage's tool would read
    return shot


def pretrack(shot, fields, output=None, params=None, edges=None, mode="robust", settings=None,
             write_fields=True, write_edges=False, subsequence=-1, keep_edits=True, progress=None):
    """ccap-pretrack: the distance fields of the shot's frames into the folder `fields` and the rough part
    centres of every intermediate frame (Centers). params: PretrackParams (or mode and settings by their
    CENTERS.json names); edges: EdgeParams. With output, CENTERS.json is written there, keeping the
    centres a person edited in an existing one unless keep_edits is False (--overwrite-edits).
    subsequence >= 0: a farm slice (--subsequence). progress: see solve."""
    if isinstance(shot, (str, os.PathLike)):
        shot = read_shot_file(os.fspath(shot))
    if params is None:
        params = pretrack_params(mode, **(settings or {}))
    elif settings:
        raise ValueError("give params or mode/settings, not both")
    previous = None
    if output and keep_edits and os.path.exists(output):
        try:
            previous = read_centers_file(os.fspath(output))
        except InputError as e:
            raise _input_error(e.file, e.pointer, e.message + " (existing output; keep_edits=False replaces it)") from e
        if previous.part_names != [p.name for p in shot.rig.parts]:
            raise _input_error(os.fspath(output), "/parts",
                               "existing output was made for other parts; keep_edits=False replaces it")
    centers = _pretrack(shot, os.fspath(fields), params, edges or EdgeParams(), write_fields, write_edges,
                        subsequence, previous, progress)
    if output:
        write_centers_file(output, centers)
        centers = read_centers_file(os.fspath(output), shot)  # the file's 1/1000 px, as the next tool reads them
    return centers


def solve(shot, centers, output=None, options=None, energy="improved", settings=None, fields=None, pins=None,
          init=None, timing=True, subsequence=-1, progress=None):
    """ccap-solve: the control points of every intermediate frame (Solved). centers: Centers (from pretrack
    or read_centers_file; as edited) or a CENTERS.json path; fields: the distance fields' folder (default:
    the one the centres name); pins: a PINS.json path or a list of Pin; init: a Solved (or SOLVED.json path)
    to start from, the paper's re-solve. options: SolveOptions, or energy and settings by their SOLVED.json
    names (--set NAME=VALUE). With output, SOLVED.json is written there (and SOLVED.timing.json unless
    timing is False). progress: a callable progress(step, done, total, what), e.g. ("solve", 3, 10,
    "frame 1004"), called as the tools print their progress lines (from worker threads, one at a time)."""
    if isinstance(shot, (str, os.PathLike)):
        shot = read_shot_file(os.fspath(shot))
    if isinstance(centers, (str, os.PathLike)):
        centers = read_centers_file(os.fspath(centers), shot)
    if options is None:
        options = solve_options(energy, **(settings or {}))
    elif settings:
        raise ValueError("give options or energy/settings, not both")
    if subsequence >= 0:
        options.subsequence = subsequence
    pins_path, pin_list = "", []
    if isinstance(pins, (str, os.PathLike)):
        pins_path, pin_list = os.fspath(pins), read_pins_file(os.fspath(pins), shot)
    elif pins:
        pin_list = list(pins)
        pins_path = getattr(pins, "path", "")
    init_path = ""
    if isinstance(init, (str, os.PathLike)):
        init = read_solved_file(os.fspath(init), shot)
    if init is not None:
        init_path = _path_of(init, "init")
        if init.shot_path and shot.path and not _same_file(init.shot_path, shot.path):
            raise _input_error(init_path, "/shot", "was solved for " + init.shot_path + ", not for " + shot.path)
    # The centres as edited in memory are the ones solved; the file recorded is the one they were read from or
    # are about to be written to.
    centers_path = _path_of(centers, "centers")
    solved = _solve(shot, centers, options, centers_path, os.fspath(fields) if fields else centers.fields_dir,
                    pins_path, pin_list, init, init_path, progress)
    if output:
        write_solved_file(output, solved, timing)
        solved = read_solved_file(os.fspath(output), shot)  # as the next tool reads it
    return solved


def snap(solved, output=None, shot=None, mattes=None, svg=None, overlay=None, settings=None, params=None,
         outline="centre", supersample=4, holdout=True, cryptomatte=True, progress=None):
    """ccap-snap: every segment snapped to the drawn line (Snapped); with output SNAPPED.json is written,
    with mattes / svg / overlay the per-frame EXR mattes, SVG outlines and overlays into those folders.
    solved: Solved (written or read, so it has a file) or a SOLVED.json path. settings: SnapParams
    options by their SNAPPED.json names (engine, feature, weights, lineWidth, bandPx, bandRel,
    bandMaxPx, subpixel, side, maxDeviation, minContrast, minSupport)."""
    from_file = isinstance(solved, (str, os.PathLike))
    if from_file:
        solved = read_solved_file(os.fspath(solved))
    solved_path = _path_of(solved, "solved")
    if shot is None:
        if not solved.shot_path:
            raise _input_error(solved_path, "/shot", "the solve does not name its SHOT.json")
        shot = read_shot_file(solved.shot_path)
    if from_file:
        solved = read_solved_file(solved_path, shot)  # checked against the shot, as ccap-snap does
    if params is None:
        params = SnapParams()
        if settings:
            params.read(settings)
    elif settings:
        raise ValueError("give params or settings, not both")
    snapped = _snap(solved, solved_path, shot, params, _prepare(output) if output else "",
                    os.fspath(mattes) if mattes else "", os.fspath(svg) if svg else "",
                    os.fspath(overlay) if overlay else "", outline, supersample, holdout, cryptomatte, progress)
    if output:
        snapped = read_snapped_file(os.fspath(output))
    return snapped


def _input_error(file, pointer, message):
    e = InputError(file + ": " + (pointer + ": " if pointer else "") + message)
    e.file, e.pointer, e.message = file, pointer, message
    return e


# ---- Metrics (the benchmark's, bench/metrics.cpp)

def point_error(truth, solved):
    """ErrorStats of the control-point error against the truth on its scored frames (what the benchmark
    reports as mean / median px). solved: Solved or frame -> (points, 2)."""
    positions = solved.positions() if hasattr(solved, "positions") else solved
    return error_stats(list(point_errors(truth, positions)))  # noqa: F405


def read_truth(path, shot=None):
    """A truth to score against: ccap-synth's groundtruth.json, a hand-labelled truth_frames.json or a
    Lottie truth.json (the last two need the shot)."""
    import json
    with open(path, encoding="utf-8") as f:
        head = json.load(f)
    if head.get("ccap") == "groundtruth":
        return read_synthetic_truth(path)  # noqa: F405
    if shot is None:
        raise ValueError(path + ": this truth needs the shot")
    if str(head.get("format", "")).startswith("cartoon-contour-lottie"):
        return read_lottie_truth(path, shot)  # noqa: F405
    return read_labelled_truth(path, shot)  # noqa: F405


def error_components(truth, positions):
    """Each point's error on the scored frames present in positions (frame -> (points, 2)), frame-major as
    point_errors: rows (distance, across, along), the error split across the true contour and along it (the
    tangent of the true polygon at the point, from its predecessor to its successor in the first part that
    has it: Rig.curvature_neighbours). bench/solve_accuracy.py's "median across / along" are the medians of
    the last two columns."""
    import numpy as np
    neighbours = np.asarray(truth.rig.curvature_neighbours, dtype=int).reshape(-1, 2)
    rows = []
    for f in truth.scored_frames():
        if f not in positions:
            continue
        gt = truth.points(f)
        e = np.asarray(positions[f], dtype=np.float64)[:len(gt)] - gt
        t = gt[neighbours[:, 1]] - gt[neighbours[:, 0]]
        n = np.hypot(t[:, 0], t[:, 1])
        t /= np.where(n > 0, n, 1.0)[:, None]
        rows.append(np.stack([np.hypot(e[:, 0], e[:, 1]), np.abs(e[:, 0] * t[:, 1] - e[:, 1] * t[:, 0]),
                              np.abs(e[:, 0] * t[:, 0] + e[:, 1] * t[:, 1])], axis=1))
    return np.concatenate(rows) if rows else np.zeros((0, 3))


def centre_error(truth, centers, tolerance=5.0, pretracked=False):
    """CentreStats of a Centers against the truth's part centres: the share within tolerance px is
    bench/pretrack_accuracy.py's "within 5 px" (which scores the pretracked centres: pretracked=True)."""
    import numpy as np
    centres = {f: np.array([pc.pretracked if pretracked else pc.xy for pc in pcs], dtype=np.float64)
               for f, pcs in centers.frames.items()}
    return centre_stats(truth, centres, tolerance)  # noqa: F405

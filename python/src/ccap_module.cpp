// The ccap Python module (`import ccap`, docs/python.md): the shot model, the file readers and writers,
// the four stages over the same structures as the files, and the accuracy metrics of bench/. The stages
// do what the tools do around the library calls (tools/ccap-*.cpp), so that a script writes the bytes
// the tools write; the tools' own checks of outputs against inputs and their overlays of the solve are left out.
#include <filesystem>
#include <map>
#include <sstream>

#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <opencv2/ccap.hpp>
#include <opencv2/ccap/edges.hpp>
#include <opencv2/ccap/merge.hpp>
#include <opencv2/ccap/pretrack.hpp>
#include <opencv2/ccap/solver.hpp>
#include <opencv2/ccap/synth.hpp>
#include <opencv2/core/utility.hpp>

#include "util/round.hpp"

#ifdef CCAP_PYTHON_METRICS
#include "bench_core.hpp"
#endif

namespace py = pybind11;
namespace fs = std::filesystem;
using namespace cv::ccap;

namespace {

using Points = py::array_t<double, py::array::c_style | py::array::forcecast>;

// ---------------------------------------------------------------------------------------------
// Conversions: points as float64 (N, 2) arrays, images and fields as arrays, JSON as Python objects.

Points toArray(const std::vector<cv::Point2d>& xy) {
    Points a({static_cast<py::ssize_t>(xy.size()), py::ssize_t(2)});
    auto m = a.mutable_unchecked<2>();
    for (size_t i = 0; i < xy.size(); ++i) {
        m(py::ssize_t(i), 0) = xy[i].x;
        m(py::ssize_t(i), 1) = xy[i].y;
    }
    return a;
}

std::vector<cv::Point2d> fromArray(const Points& a) {
    if (a.ndim() != 2 || a.shape(1) != 2)
        throw py::value_error("points must be an array of shape (N, 2), got " + std::to_string(a.ndim()) + " dimensions");
    auto r = a.unchecked<2>();
    std::vector<cv::Point2d> xy(static_cast<size_t>(a.shape(0)));
    for (py::ssize_t i = 0; i < a.shape(0); ++i) xy[size_t(i)] = {r(i, 0), r(i, 1)};
    return xy;
}

py::tuple toTuple(cv::Point2d p) { return py::make_tuple(p.x, p.y); }
cv::Point2d fromPair(const std::pair<double, double>& p) { return {p.first, p.second}; }

py::dict toDict(const std::map<int, Positions>& m) {
    py::dict d;
    for (const auto& [frame, xy] : m) d[py::int_(frame)] = toArray(xy);
    return d;
}
std::map<int, Positions> fromDict(const std::map<int, Points>& d) {
    std::map<int, Positions> m;
    for (const auto& [frame, a] : d) m[frame] = fromArray(a);
    return m;
}

py::object toPython(const Json& j) { return py::module_::import("json").attr("loads")(j.dump()); }
Json fromPython(const py::object& o) {
    return Json::parse(py::module_::import("json").attr("dumps")(o).cast<std::string>());
}

//! A cv::Mat (any depth, 1-4 channels) as a NumPy array, copied.
py::array matToArray(const cv::Mat& m) {
    py::dtype dtype;
    switch (m.depth()) {
    case CV_8U: dtype = py::dtype::of<uint8_t>(); break;
    case CV_16U: dtype = py::dtype::of<uint16_t>(); break;
    case CV_32F: dtype = py::dtype::of<float>(); break;
    case CV_64F: dtype = py::dtype::of<double>(); break;
    default: throw std::runtime_error("unsupported image depth");
    }
    std::vector<py::ssize_t> shape{m.rows, m.cols};
    if (m.channels() > 1) shape.push_back(m.channels());
    py::array a(dtype, shape);
    const cv::Mat c = m.isContinuous() ? m : m.clone();
    std::memcpy(a.mutable_data(), c.data, c.total() * c.elemSize());
    return a;
}

//! A NumPy image (H, W) or (H, W, C) of uint8 or float32 as a cv::Mat (copied).
cv::Mat arrayToMat(const py::array& in, int wantDepth) {
    py::array a = wantDepth == CV_8U
                      ? py::array(py::array_t<uint8_t, py::array::c_style | py::array::forcecast>::ensure(in))
                      : py::array(py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(in));
    if (!a || (a.ndim() != 2 && a.ndim() != 3)) throw py::value_error("image must be an array of shape (H, W) or (H, W, C)");
    const int channels = a.ndim() == 3 ? int(a.shape(2)) : 1;
    cv::Mat m(int(a.shape(0)), int(a.shape(1)), CV_MAKETYPE(wantDepth, channels));
    std::memcpy(m.data, a.data(), m.total() * m.elemSize());
    return m;
}

std::string absolute(const std::string& p) { return p.empty() ? "" : fs::absolute(p).lexically_normal().string(); }

// A Python value as the text a command line's NAME=VALUE gives (lists comma-separated, booleans true/false).
std::string settingText(const py::handle& v) {
    if (py::isinstance<py::bool_>(v)) return v.cast<bool>() ? "true" : "false";
    if (py::isinstance<py::str>(v)) return v.cast<std::string>();
    if (py::isinstance<py::list>(v) || py::isinstance<py::tuple>(v) || py::isinstance<py::array>(v)) {
        std::string out;
        for (const auto& x : v) out += (out.empty() ? "" : ",") + settingText(x);
        return out;
    }
    return py::str(v).cast<std::string>();
}

template <class P>
void applySettings(P& params, const py::dict& settings) {
    for (const auto& [name, value] : settings) params.set(name.template cast<std::string>(), settingText(value));
}

/** A Python callable progress(step, done, total, what) as a ProgressFn for a stage that runs with the GIL
released: each call takes the GIL (the library calls it from its worker threads); the first exception the
callable raises is kept and raised when the stage returns (the work itself cannot be stopped half-way). */
class PythonProgress {
public:
    explicit PythonProgress(py::object callable) : callable_(std::move(callable)) {}
    ~PythonProgress() {
        py::gil_scoped_acquire gil;
        callable_ = py::object();
        error_.reset();
    }
    ProgressFn step(const std::string& name) {
        if (callable_.is_none()) return {};
        return [this, name](int done, int total, const std::string& what) {
            py::gil_scoped_acquire gil;
            if (error_) return;
            try {
                callable_(name, done, total, what);
            } catch (py::error_already_set& e) {
                error_ = std::make_unique<py::error_already_set>(std::move(e));
            }
        };
    }
    //! With the GIL held, after the stage: the callable's exception, if it raised one.
    void rethrow() {
        if (error_) {
            auto e = std::move(error_);
            throw *e;
        }
    }

private:
    py::object callable_;
    std::unique_ptr<py::error_already_set> error_;
};

// ---------------------------------------------------------------------------------------------
// The stages, as the tools run them.

//! ccap-label: labels (read from RIG.json) checked against the plates and normalised into the shot.
Shot labelShot(const RigLabels& labels, const std::string& colorSpace, const std::string& colorConfig) {
    const std::string platesAbs = resolveRelativeTo(labels.path, labels.plates);
    require(hasFrameToken(platesAbs), labels.path, "/plates",
            "pattern '" + labels.plates + "' has no frame token (#, ####, @, %04d, $F4; docs/formats.md)");
    const std::string configAbs = absolute(colorConfig);
    PlateSequence plates(platesAbs, labels.firstFrame, labels.lastFrame, colorSpace, configAbs);
    plates.checkAll();
    Shot shot = makeShot(labels, platesAbs, plates.size(), colorSpace);
    shot.colorConfig = configAbs;
    for (int k : shot.keys) plates.readWorking(k);  // the labelled plates must decode, not only have a header
    return shot;
}

PlateSequence platesOf(const Shot& shot, int first, int last) {
    return PlateSequence(shot.plates, first, last, shot.colorSpace, shot.colorConfig);
}

void requireShotFile(const Shot& shot, const char* stage) {
    if (shot.path.empty())
        throw py::value_error(std::string(stage) + ": the shot has no SHOT.json (write it with write_shot_file first; "
                                                   "the stage's file names it)");
}

//! ccap-pretrack: the distance fields of the slice's frames into @p fieldsDir, then the centres.
Centres pretrackStage(const Shot& shot, const std::string& fieldsDir, const PretrackParams& pp, const EdgeParams& ep,
                      bool writeFields, bool writeEdges, int subsequence, const Centres* previous, PythonProgress& progress) {
    requireShotFile(shot, "pretrack");
    const PlateSequence plates = platesOf(shot, shot.firstFrame, shot.lastFrame);
    plates.checkAll();
    requirePlateSize(plates, shot.imageSize, shot.path, "/image");
    Slice slice;
    slice.wholeFirst = shot.firstFrame;
    slice.wholeLast = shot.lastFrame;
    if (subsequence >= 0) slice = subsequenceSlice(shot, subsequence);
    const auto [ownedFirst, ownedLast] = ownedFrames(slice);
    if (writeFields) {
        ensureDirectory(fieldsDir);
        writeDistanceFields(platesOf(shot, ownedFirst, ownedLast), ep, fieldsDir, writeEdges, progress.step("fields"));
    }
    Centres centres = pretrackShot(shot, [&](int f) { return plates.readWorking(f); }, pp, progress.step("centres"),
                                   subsequence);
    centres.slice = slice;
    centres.shotPath = shot.path;
    centres.fieldsDir = absolute(fieldsDir);
    Json params = centres.parameters;
    params["edges"] = Json::object();
    for (const auto& kv : edgeParamsMetadata(ep)) params["edges"][kv.first.substr(5)] = kv.second;
    centres.parameters = params;
    if (previous) keepEdits(centres, *previous);
    return centres;
}

struct SolveFiles {
    std::string centres, fields, pins, init;
};

//! ccap-solve: every field checked first, the plates when the energy reads them, and a failed minimisation refused.
Solved solveStage(const Shot& shot, const Centres& centres, const SolveOptions& opt, const SolveFiles& files,
                  const std::vector<Pin>& pins, const Solved* init, PythonProgress& progress) {
    requireShotFile(shot, "solve");
    opt.validate();
    Slice slice;
    slice.wholeFirst = shot.firstFrame;
    slice.wholeLast = shot.lastFrame;
    if (opt.subsequence >= 0) slice = subsequenceSlice(shot, opt.subsequence);
    SolveInputs in;
    in.shot = &shot;
    in.centres = &centres;
    in.pins = pins;
    in.init = init;
    if (init) in.initFile = files.init.empty() ? "init" : files.init;
    const std::string fieldsDir = files.fields;
    in.fields = [&](int frame) { return readDistanceField(distanceFieldPath(fieldsDir, frame), shot.imageSize); };
    const int checkFirst = slice.present ? slice.firstFrame : shot.firstFrame;
    const int checkLast = slice.present ? slice.lastFrame : shot.lastFrame;
    for (int f = checkFirst; f <= checkLast; ++f) in.fields(f);
    const PlateSequence plates = platesOf(shot, shot.firstFrame, shot.lastFrame);
    if (opt.mode == EnergyMode::Improved && (opt.appearanceWeight > 0 || opt.flowWeight > 0)) {
        plates.checkAll();
        in.plates = [&](int frame) { return plates.readWorking(frame); };
    }
    Solved solved = solveShot(in, opt, progress.step("solve"));
    const std::string failure = solveFailure(solved);
    if (!failure.empty()) throw std::runtime_error(failure);
    solved.shotPath = shot.path;
    solved.centresPath = absolute(files.centres);
    solved.fieldsDir = absolute(files.fields);
    solved.pinsPath = absolute(files.pins);
    solved.initPath = absolute(files.init);
    solved.slice = slice;
    return solved;
}

/** ccap-snap over a whole solve: the snapped frames, and with @p out's folders the mattes, SVGs and overlays;
with out.source (the SNAPPED.json to write; empty: none) SNAPPED.json too, all renamed into place together
(SNAPPED.json last) as the tool does. */
Snapped snapStage(const Solved& solved, const std::string& solvedPath, const Shot& shot, const SnapParams& params,
                  const cv::ccap::SnapOutputs& out, const std::string& outline, PythonProgress& progress) {
    params.validate();
    if (solvedPath.empty())
        throw py::value_error("snap: the solve has no SOLVED.json (write it with write_solved_file first; SNAPPED.json names it)");
    if (!out.mattes.empty() && out.source.empty())
        throw py::value_error("snap: mattes need output= (the mattes name their SNAPPED.json)");
    require(!solved.frames.empty(), solvedPath, "/frames", "no frames");
    const OutlineSide outlineSide = parseOutlineSide(outline);
    require(out.supersample >= 1 && out.supersample <= 16, "option", "--supersample", "must be 1 to 16");
    const auto snapper = Snapper::create(params);
    const Rig& rig = shot.rig;
    std::map<int, Positions> positions;
    for (const auto& [frame, sf] : solved.frames) positions[frame] = sf.xy;
    const int first = positions.begin()->first, last = positions.rbegin()->first;
    const PlateSequence plates = platesOf(shot, first, last);
    plates.checkAll();
    requirePlateSize(plates, shot.imageSize, shot.plates, "");
    const cv::Size size = shot.imageSize;
    for (const auto* dir : {&out.mattes, &out.overlay, &out.svg})
        if (!dir->empty()) ensureDirectory(*dir);
    OutputBatch batch;
    Snapped result;
    result.frames = snapFrames(*snapper, rig, positions, [&](int frame) { return plates.readWorking(frame); },
                               snapOutputWriter(shot, plates, positions, out), progress.step("snap"), outlineSide);
    result.solvedPath = absolute(solvedPath);
    result.shotPath = solved.shotPath;
    result.plates = shot.plates;
    result.imageSize = size;
    recordSnapOutputs(result, rig, params, outlineSide, out);
    result.slice.wholeFirst = first;
    result.slice.wholeLast = last;
    if (!out.source.empty()) {
        writeSnappedFile(out.source, result);
        batch.commit(out.source);
    }
    return result;
}

int partIndexOf(const Centres& c, const py::object& part) {
    if (py::isinstance<py::str>(part)) {
        const std::string name = part.cast<std::string>();
        for (size_t j = 0; j < c.partNames.size(); ++j)
            if (c.partNames[j] == name) return int(j);
        throw py::key_error("no part named '" + name + "'");
    }
    const int j = part.cast<int>();
    if (j < 0 || j >= int(c.partNames.size())) throw py::index_error("part index " + std::to_string(j) + " out of range");
    return j;
}

std::vector<PartCentre>& centresAt(Centres& c, int frame) {
    auto it = c.frames.find(frame);
    if (it == c.frames.end()) throw py::key_error("no centres on frame " + std::to_string(frame) + " (only intermediate frames have)");
    return it->second;
}

const SolvedFrame& solvedAt(const Solved& s, int frame) {
    auto it = s.frames.find(frame);
    if (it == s.frames.end()) throw py::key_error("frame " + std::to_string(frame) + " is not in the solve");
    return it->second;
}

}  // namespace

PYBIND11_MODULE(_ccap, m) {  // NOLINT
    m.doc() = "ccap: cartoon capture by key-frame based contour tracking (docs/python.md)";
    silenceLibraryLogging();

    // InputError: a ValueError whose .file and .pointer name the file and the field (JSON pointer, frame or option).
    static py::handle inputError = PyErr_NewExceptionWithDoc(
        "ccap.InputError",
        "Bad input a person can fix: .file names the file (or 'option'), .pointer the field (a JSON pointer such as "
        "/parts/2/points), frame or option; .message says what is wrong; str() is the tools' one line.",
        PyExc_ValueError, nullptr);
    m.attr("InputError") = inputError;
    py::register_exception_translator([](std::exception_ptr p) {
        try {
            if (p) std::rethrow_exception(p);
        } catch (const InputError& e) {
            py::object err = py::reinterpret_borrow<py::object>(inputError)(e.what());
            err.attr("file") = e.file();
            err.attr("pointer") = e.where();
            err.attr("message") = e.message();
            PyErr_SetObject(inputError.ptr(), err.ptr());
        }
    });

    m.def("set_num_threads", &cv::setNumThreads, py::arg("n"), "Worker threads of the stages (the tools' -j; 0: one).");
    m.def("get_num_threads", &cv::getNumThreads);

    // ---- Rig
    py::class_<Part>(m, "Part")
        .def(py::init([](std::string name, std::vector<int> points) { return Part{std::move(name), std::move(points)}; }),
             py::arg("name"), py::arg("points"))
        .def_readonly("name", &Part::name)
        .def_readonly("points", &Part::points)
        .def("__repr__", [](const Part& p) { return "Part('" + p.name + "', " + std::to_string(p.points.size()) + " points)"; });
    py::class_<Segment>(m, "Segment")
        .def_readonly("a", &Segment::a)
        .def_readonly("b", &Segment::b)
        .def_readonly("parts", &Segment::parts)
        .def("__repr__", [](const Segment& s) { return "Segment(" + std::to_string(s.a) + ", " + std::to_string(s.b) + ")"; });
    py::class_<Rig>(m, "Rig")
        .def(py::init<std::vector<std::string>, std::vector<Part>, const std::string&>(), py::arg("point_names"),
             py::arg("parts"), py::arg("file") = "rig")
        .def_property_readonly("point_names", &Rig::pointNames)
        .def_property_readonly("parts", &Rig::parts)
        .def_property_readonly("segments", &Rig::segments)
        .def_property_readonly("num_points", &Rig::numPoints)
        .def_property_readonly("num_parts", &Rig::numParts)
        .def_property_readonly("curvature_neighbours", &Rig::curvatureNeighbours)
        .def("part_index", &Rig::partIndex, py::arg("name"))
        .def("point_label", &Rig::pointLabel, py::arg("point"))
        .def("validate_positions", [](const Rig& r, const Points& xy, const std::string& file, const std::string& where) {
            r.validatePositions(fromArray(xy), file, where);
        }, py::arg("xy"), py::arg("file") = "positions", py::arg("where") = "")
        .def("part_polygon", [](const Rig& r, int part, const Points& xy) {
            return toArray(partPolygon(r.parts().at(size_t(part)), fromArray(xy)));
        }, py::arg("part"), py::arg("xy"))
        .def("part_centres", [](const Rig& r, const Points& xy) {
            const Positions p = fromArray(xy);
            std::vector<cv::Point2d> c;
            for (const auto& part : r.parts()) c.push_back(vertexMean(partPolygon(part, p)));
            return toArray(c);
        }, py::arg("xy"), "Each part's centre (the mean of its vertices, the paper's), one row per part.")
        .def("__repr__", [](const Rig& r) {
            return "Rig(" + std::to_string(r.numPoints()) + " points, " + std::to_string(r.numParts()) + " parts, " +
                   std::to_string(r.segments().size()) + " segments)";
        });

    py::class_<Subsequence>(m, "Subsequence")
        .def_readonly("index", &Subsequence::index)
        .def_readonly("first_key", &Subsequence::firstKey)
        .def_readonly("last_key", &Subsequence::lastKey)
        .def_property_readonly("num_frames", &Subsequence::numFrames)
        .def("__repr__", [](const Subsequence& s) {
            return "Subsequence(" + std::to_string(s.index) + ", " + std::to_string(s.firstKey) + ".." + std::to_string(s.lastKey) + ")";
        });

    py::class_<RigLabels>(m, "RigLabels", py::dynamic_attr())
        .def(py::init<>())
        .def_readwrite("rig", &RigLabels::rig)
        .def_readwrite("plates", &RigLabels::plates)
        .def_readwrite("first_frame", &RigLabels::firstFrame)
        .def_readwrite("last_frame", &RigLabels::lastFrame)
        .def_readwrite("keys", &RigLabels::keys)
        .def_property("positions", [](const RigLabels& l) { return toDict(l.positions); },
                      [](RigLabels& l, const std::map<int, Points>& d) { l.positions = fromDict(d); })
        .def_readwrite("layers", &RigLabels::layers)
        .def_readwrite("path", &RigLabels::path);

    py::class_<Shot>(m, "Shot", py::dynamic_attr())
        .def(py::init<>())
        .def_readwrite("rig", &Shot::rig)
        .def_readwrite("plates", &Shot::plates)
        .def_readwrite("color_space", &Shot::colorSpace)
        .def_readwrite("color_config", &Shot::colorConfig)
        .def_readwrite("first_frame", &Shot::firstFrame)
        .def_readwrite("last_frame", &Shot::lastFrame)
        .def_readwrite("keys", &Shot::keys)
        .def_property("key_positions", [](const Shot& s) { return toDict(s.keyPositions); },
                      [](Shot& s, const std::map<int, Points>& d) { s.keyPositions = fromDict(d); })
        .def_readwrite("key_layers", &Shot::keyLayers)
        .def_property("image_size", [](const Shot& s) { return py::make_tuple(s.imageSize.width, s.imageSize.height); },
                      [](Shot& s, std::pair<int, int> wh) { s.imageSize = {wh.first, wh.second}; })
        .def_readwrite("rig_path", &Shot::rigPath)
        .def_readwrite("path", &Shot::path)
        .def_property_readonly("num_frames", &Shot::numFrames)
        .def("is_key", &Shot::isKey, py::arg("frame"))
        .def("subsequences", &Shot::subsequences)
        .def("subsequence_of", &Shot::subsequenceOf, py::arg("frame"))
        .def("interpolate", [](const Shot& s, int frame) { return toArray(s.interpolate(frame)); }, py::arg("frame"))
        .def("plate_path", [](const Shot& s, int frame) { return expandFramePattern(s.plates, frame); }, py::arg("frame"))
        .def("read_plate", [](const Shot& s, int frame) {
            return matToArray(platesOf(s, s.firstFrame, s.lastFrame).readWorking(frame));
        }, py::arg("frame"), "The plate's working image: uint8 (H, W, 3), BGR, sRGB, as the stages see it.")
        .def("__repr__", [](const Shot& s) {
            return "Shot(frames " + std::to_string(s.firstFrame) + ".." + std::to_string(s.lastFrame) + ", " +
                   std::to_string(s.keys.size()) + " keys, " + std::to_string(s.rig.numParts()) + " parts)";
        });

    // ---- Centres, pins
    py::class_<PartCentre>(m, "PartCenter")
        .def(py::init<>())
        .def_property("xy", [](const PartCentre& c) { return toTuple(c.xy); },
                      [](PartCentre& c, std::pair<double, double> p) { c.xy = fromPair(p); })
        .def_property("pretracked", [](const PartCentre& c) { return toTuple(c.pretracked); },
                      [](PartCentre& c, std::pair<double, double> p) { c.pretracked = fromPair(p); })
        .def_readwrite("color_difference", &PartCentre::colourDifference)
        .def_readwrite("from_key", &PartCentre::fromKey)
        .def_readwrite("confidence", &PartCentre::confidence)
        .def_readwrite("flagged", &PartCentre::flagged)
        .def_readwrite("edited", &PartCentre::edited)
        .def_property_readonly("is_edited", &isEdited);

    py::class_<Centres>(m, "Centers", py::dynamic_attr())
        .def(py::init<>())
        .def_readwrite("shot_path", &Centres::shotPath)
        .def_readwrite("fields_dir", &Centres::fieldsDir)
        .def_readwrite("mode", &Centres::mode)
        .def_property("parameters", [](const Centres& c) { return toPython(c.parameters); },
                      [](Centres& c, const py::object& o) { c.parameters = fromPython(o); })
        .def_readwrite("part_names", &Centres::partNames)
        .def_readwrite("frames", &Centres::frames, "frame -> one PartCenter per part (a copy: assign it back to change it)")
        .def("frame_numbers", [](const Centres& c) {
            std::vector<int> f;
            for (const auto& kv : c.frames) f.push_back(kv.first);
            return f;
        })
        .def("xy", [](Centres& c, int frame) {
            std::vector<cv::Point2d> xy;
            for (const auto& pc : centresAt(c, frame)) xy.push_back(pc.xy);
            return toArray(xy);
        }, py::arg("frame"), "The centres the solve uses on an intermediate frame: float64 (parts, 2).")
        .def("set_xy", [](Centres& c, int frame, const Points& a) {
            auto& pcs = centresAt(c, frame);
            const auto xy = fromArray(a);
            if (xy.size() != pcs.size()) throw py::value_error("one centre per part: expected " + std::to_string(pcs.size()) + " rows");
            for (size_t j = 0; j < xy.size(); ++j)
                if (detail::round3(xy[j]) != pcs[j].xy) {
                    pcs[j].xy = detail::round3(xy[j]);
                    pcs[j].edited = true;
                }
        }, py::arg("frame"), py::arg("xy"),
             "Sets a frame's centres (to the 1/1000 px CENTERS.json holds); those that change are marked edited.")
        .def("move", [](Centres& c, int frame, const py::object& part, std::pair<double, double> xy) {
            PartCentre& pc = centresAt(c, frame)[size_t(partIndexOf(c, part))];
            pc.xy = detail::round3(fromPair(xy));  // what CENTERS.json will hold, so that the solve sees the file's centre
            pc.edited = true;
        }, py::arg("frame"), py::arg("part"), py::arg("xy"),
             "Moves one part's centre (part: index or name; to the 1/1000 px CENTERS.json holds) and marks it edited, "
             "as a person editing CENTERS.json does.")
        .def("to_json", [](const Centres& c, const std::string& path) { return toPython(centresToJson(c, path)); },
             py::arg("path"), "The document write_centers_file writes to path.");

    py::class_<Pin>(m, "Pin")
        .def(py::init([](int frame, int point, std::pair<double, double> xy) { return Pin{frame, point, fromPair(xy)}; }),
             py::arg("frame"), py::arg("point"), py::arg("xy"))
        .def_readwrite("frame", &Pin::frame)
        .def_readwrite("point", &Pin::point)
        .def_property("xy", [](const Pin& p) { return toTuple(p.xy); },
                      [](Pin& p, std::pair<double, double> xy) { p.xy = fromPair(xy); })
        .def("__repr__", [](const Pin& p) {
            return "Pin(frame=" + std::to_string(p.frame) + ", point=" + std::to_string(p.point) + ")";
        });

    // ---- Solve
    py::class_<PartEvidence>(m, "PartEvidence")
        .def_readonly("edge", &PartEvidence::edge)
        .def_readonly("centre", &PartEvidence::centre)
        .def_readonly("flow", &PartEvidence::flow)
        .def_readonly("flagged", &PartEvidence::flagged);
    py::class_<SolvedFrame>(m, "SolvedFrame")
        .def_property_readonly("xy", [](const SolvedFrame& f) { return toArray(f.xy); })
        .def_property_readonly("state", [](const SolvedFrame& f) {
            std::vector<std::string> s;
            for (auto st : f.state) s.push_back(pointStateName(st));
            return s;
        })
        .def_readonly("evidence", &SolvedFrame::evidence);
    py::class_<TermEnergies>(m, "TermEnergies")
        .def_readonly("length", &TermEnergies::length)
        .def_readonly("curvature", &TermEnergies::curvature)
        .def_readonly("area", &TermEnergies::area)
        .def_readonly("velocity", &TermEnergies::velocity)
        .def_readonly("edge", &TermEnergies::edge)
        .def_readonly("region", &TermEnergies::region)
        .def_readonly("total", &TermEnergies::total);
    py::class_<StageReport>(m, "StageReport")
        .def_readonly("name", &StageReport::name)
        .def_readonly("iterations", &StageReport::iterations)
        .def_readonly("termination", &StageReport::termination)
        .def_readonly("initial_cost", &StageReport::initialCost)
        .def_readonly("final_cost", &StageReport::finalCost);
    py::class_<SubsequenceReport>(m, "SubsequenceReport")
        .def_readonly("index", &SubsequenceReport::index)
        .def_readonly("first_key", &SubsequenceReport::firstKey)
        .def_readonly("last_key", &SubsequenceReport::lastKey)
        .def_readonly("before", &SubsequenceReport::before)
        .def_readonly("after", &SubsequenceReport::after)
        .def_readonly("iterations", &SubsequenceReport::iterations)
        .def_readonly("termination", &SubsequenceReport::termination)
        .def_readonly("seconds", &SubsequenceReport::seconds)
        .def_readonly("stages", &SubsequenceReport::stages)
        .def_readonly("pins", &SubsequenceReport::pins);
    py::class_<Solved>(m, "Solved", py::dynamic_attr())
        .def(py::init<>())
        .def_readwrite("shot_path", &Solved::shotPath)
        .def_readwrite("centers_path", &Solved::centresPath)
        .def_readwrite("fields_dir", &Solved::fieldsDir)
        .def_readwrite("pins_path", &Solved::pinsPath)
        .def_readwrite("init_path", &Solved::initPath)
        .def_property_readonly("options", [](const Solved& s) { return toPython(s.options); })
        .def_readonly("frames", &Solved::frames)
        .def_readonly("subsequences", &Solved::subsequences)
        .def("frame_numbers", [](const Solved& s) {
            std::vector<int> f;
            for (const auto& kv : s.frames) f.push_back(kv.first);
            return f;
        })
        .def("xy", [](const Solved& s, int frame) { return toArray(solvedAt(s, frame).xy); }, py::arg("frame"),
             "The control points of a frame: float64 (points, 2).")
        .def("positions", [](const Solved& s) {
            std::map<int, Positions> all;
            for (const auto& [f, sf] : s.frames) all[f] = sf.xy;
            return toDict(all);
        }, "frame -> float64 (points, 2) for every solved frame.")
        .def("to_json", [](const Solved& s, const std::string& path) { return toPython(solvedToJson(s, path)); }, py::arg("path"))
        .def("timing_json", [](const Solved& s) { return toPython(solvedTimingJson(s)); });

    py::class_<SolveOptions>(m, "SolveOptions", "The solve's options by their SOLVED.json names (ccap-solve --set NAME=VALUE).")
        .def(py::init([](const std::string& energy) {
            return parseEnergyMode(energy) == EnergyMode::Paper ? paperOptions() : SolveOptions();
        }), py::arg("energy") = "improved", "The defaults of an energy: 'improved' (ccap's) or 'paper'.")
        .def("set", [](SolveOptions& o, const std::string& name, const py::object& value) {
            require(name != "energy", "option", "--set", "'energy' is chosen with --energy");
            o.set(name, settingText(value));
        }, py::arg("name"), py::arg("value"), "One option by its SOLVED.json name (lists as Python lists).")
        .def("update", [](SolveOptions& o, const py::dict& settings) {
            for (const auto& [name, value] : settings) {
                require(name.cast<std::string>() != "energy", "option", "--set", "'energy' is chosen with --energy");
                o.set(name.cast<std::string>(), settingText(value));
            }
        }, py::arg("settings"))
        .def("read", [](SolveOptions& o, const py::object& j) { o.read(fromPython(j), "options"); }, py::arg("options"))
        .def("validate", &SolveOptions::validate)
        .def("to_json", [](const SolveOptions& o) { return toPython(o.toJson()); })
        .def_property_readonly("energy", [](const SolveOptions& o) { return energyModeName(o.mode); })
        .def_readwrite("subsequence", &SolveOptions::subsequence);

    // ---- Pretrack parameters, edges
    py::class_<PretrackParams>(m, "PretrackParams", "The pretrack's parameters by their CENTERS.json names (ccap-pretrack --set).")
        .def(py::init([](const std::string& mode) {
            PretrackParams p;
            p.mode = parseSearchMode(mode);
            return p;
        }), py::arg("mode") = "robust")
        .def("set", [](PretrackParams& p, const std::string& name, const py::object& value) { p.set(name, settingText(value)); },
             py::arg("name"), py::arg("value"))
        .def("update", [](PretrackParams& p, const py::dict& settings) { applySettings(p, settings); }, py::arg("settings"))
        .def("read", [](PretrackParams& p, const py::object& j) { p.read(fromPython(j), "parameters"); }, py::arg("parameters"))
        .def("to_json", [](const PretrackParams& p) { return toPython(p.write()); })
        .def_property("mode", [](const PretrackParams& p) { return searchModeName(p.mode); },
                      [](PretrackParams& p, const std::string& name) { p.mode = parseSearchMode(name); });

    py::class_<EdgeParams>(m, "EdgeParams", "Prefilter and Canny of the distance fields (ccap-pretrack --prefilter, --sp, ...).")
        .def(py::init([](const std::string& prefilter, double sp, double sr, int meanShiftLevels, double cannyLow,
                         double cannyHigh) {
            EdgeParams e;
            e.prefilter = parsePrefilter(prefilter);
            e.spatialRadius = sp;
            e.colorRadius = sr;
            e.meanShiftLevels = meanShiftLevels;
            e.cannyLow = cannyLow;
            e.cannyHigh = cannyHigh;
            return e;
        }), py::arg("prefilter") = prefilterName(EdgeParams().prefilter), py::arg("sp") = EdgeParams().spatialRadius,
             py::arg("sr") = EdgeParams().colorRadius, py::arg("meanshift_levels") = EdgeParams().meanShiftLevels,
             py::arg("canny_low") = EdgeParams().cannyLow, py::arg("canny_high") = EdgeParams().cannyHigh)
        .def_property("prefilter", [](const EdgeParams& e) { return prefilterName(e.prefilter); },
                      [](EdgeParams& e, const std::string& n) { e.prefilter = parsePrefilter(n); })
        .def_readwrite("sp", &EdgeParams::spatialRadius)
        .def_readwrite("sr", &EdgeParams::colorRadius)
        .def_readwrite("meanshift_levels", &EdgeParams::meanShiftLevels)
        .def_readwrite("canny_low", &EdgeParams::cannyLow)
        .def_readwrite("canny_high", &EdgeParams::cannyHigh)
        .def("metadata", &edgeParamsMetadata);

    // ---- Snap
    py::class_<SnapParams>(m, "SnapParams", "Segment snapping by its SNAPPED.json option names (engine, bandPx, ...).")
        .def(py::init<>())
        .def("read", [](SnapParams& p, const py::object& j) { p.read(fromPython(j), "option"); }, py::arg("options"))
        .def("validate", &SnapParams::validate)
        .def("to_json", [](const SnapParams& p) { return toPython(p.write()); });
    py::class_<SegmentSnap>(m, "SegmentSnap")
        .def_property_readonly("path", [](const SegmentSnap& s) { return toArray(s.path); })
        .def_readonly("fallback", &SegmentSnap::fallback)
        .def_readonly("reason", &SegmentSnap::reason)
        .def_readonly("deviation", &SegmentSnap::deviation)
        .def_readonly("support", &SegmentSnap::support);
    py::class_<SnappedFrame>(m, "SnappedFrame")
        .def_readonly("segments", &SnappedFrame::segments)
        .def_property_readonly("outlines", [](const SnappedFrame& f) {
            py::list l;
            for (const auto& o : f.outlines) l.append(toArray(o));
            return l;
        }, "Per part its closed outline: float64 (vertices, 2).")
        .def_property_readonly("curves", [](const SnappedFrame& f) {
            py::list l;
            for (const auto& s : f.segments) l.append(toArray(s.path));
            return l;
        }, "Per segment (Rig.segments order) its snapped path from a to b.");
    py::class_<Snapped>(m, "Snapped", py::dynamic_attr())
        .def(py::init<>())
        .def_readonly("solved_path", &Snapped::solvedPath)
        .def_readonly("shot_path", &Snapped::shotPath)
        .def_readonly("plates", &Snapped::plates)
        .def_property_readonly("image_size", [](const Snapped& s) { return py::make_tuple(s.imageSize.width, s.imageSize.height); })
        .def_property_readonly("options", [](const Snapped& s) { return toPython(s.options); })
        .def_readonly("part_names", &Snapped::partNames)
        .def_readonly("segments", &Snapped::segments)
        .def_readonly("frames", &Snapped::frames)
        .def_readonly("mattes", &Snapped::mattes)
        .def_readonly("svg", &Snapped::svg)
        .def_readonly("overlay", &Snapped::overlay)
        .def("to_json", [](const Snapped& s, const std::string& path) { return toPython(snappedToJson(s, path)); }, py::arg("path"));

    // ---- Files
    m.def("read_rig_file", &readRigFile, py::arg("path"), "RIG.json: the key-frame labels.");
    m.def("read_rig_header", &readRigHeader, py::arg("path"), "Only plates, frames and keys of a RIG.json.");
    m.def("rig_to_json", [](const RigLabels& l) { return toPython(rigToJson(l)); }, py::arg("labels"));
    m.def("write_rig_file", [](const std::string& path, const RigLabels& l) { writeJsonAtomic(path, rigToJson(l)); },
          py::arg("path"), py::arg("labels"));
    m.def("read_shot_file", &readShotFile, py::arg("path"));
    m.def("_write_shot_file", [](const std::string& path, Shot& shot) {
        writeShotFile(path, shot);
        shot.path = absolute(path);
    }, py::arg("path"), py::arg("shot"), "Writes SHOT.json atomically; the shot then names it (shot.path).");
    m.def("shot_to_json", [](const Shot& s, const std::string& path) { return toPython(shotToJson(s, path)); },
          py::arg("shot"), py::arg("path"));
    m.def("_read_centers_file", [](const std::string& path, const Shot* shot) {
        return shot ? readCentresFile(path, *shot) : readCentresFile(path);
    }, py::arg("path"), py::arg("shot") = nullptr);
    m.def("_write_centers_file", &writeCentresFile, py::arg("path"), py::arg("centers"));
    m.def("keep_edits", &keepEdits, py::arg("fresh"), py::arg("previous"),
          "Carries the edited centres of previous into fresh (as a pretrack re-run does); returns how many.");
    m.def("read_pins_file", &readPinsFile, py::arg("path"), py::arg("shot"));
    m.def("_write_pins_file", &writePinsFile, py::arg("path"), py::arg("pins"));
    m.def("_read_solved_file", [](const std::string& path, const Shot* shot) {
        return shot ? readSolvedFile(path, *shot) : readSolvedFile(path);
    }, py::arg("path"), py::arg("shot") = nullptr);
    m.def("_write_solved_file", [](const std::string& path, const Solved& s, bool timing) {
        OutputBatch batch;
        writeSolvedFile(path, s);
        if (timing) writeJsonAtomic(timingSidecarPath(path), solvedTimingJson(s));
        batch.commit(path);
    }, py::arg("path"), py::arg("solved"), py::arg("timing"));
    m.def("_read_snapped_file", &readSnappedFile, py::arg("path"));
    m.def("_write_snapped_file", &writeSnappedFile, py::arg("path"), py::arg("snapped"));
    m.def("read_json_file", [](const std::string& path, const std::string& kind, int maxVersion) {
        return toPython(readJsonFile(path, kind, maxVersion));
    }, py::arg("path"), py::arg("kind"), py::arg("max_version") = 1, "Any ccap JSON file, schema-validated.");
    m.def("format_json", [](const py::object& doc) { return formatJson(fromPython(doc)); }, py::arg("doc"),
          "ccap's JSON layout of a document (what the writers write).");
    m.def("merge_slice_files", [](const std::vector<std::string>& slices, const std::string& out, bool overwriteEdits) {
        const Json doc = mergeSliceFiles(slices, out, overwriteEdits);
        writeJsonAtomic(out, doc);
    }, py::arg("slices"), py::arg("output"), py::arg("overwrite_edits") = false, "ccap-merge SLICE... -o OUTPUT.");

    // ---- Distance fields
    m.def("distance_field_path", &distanceFieldPath, py::arg("fields_dir"), py::arg("frame"));
    m.def("read_distance_field", [](const std::string& path, py::object size) {
        cv::Size expected;
        if (size.is_none()) {
            if (!fs::is_regular_file(path)) throw InputError(path, "", "distance field missing (run ccap-pretrack with --fields)");
            expected = readImageFloat(path).size();
        } else {
            const auto wh = size.cast<std::pair<int, int>>();
            expected = {wh.first, wh.second};
        }
        return matToArray(readDistanceField(path, expected));
    }, py::arg("path"), py::arg("size") = py::none(), "A distance field EXR: float32 (H, W); size=(W, H) checks it.");
    m.def("write_distance_field", [](const std::string& path, const py::array& field, const ImageMetadata& meta) {
        writeDistanceField(path, arrayToMat(field, CV_32F), meta);
    }, py::arg("path"), py::arg("field"), py::arg("metadata") = ImageMetadata{});
    m.def("detect_edges", [](const py::array& bgr, const EdgeParams& e) { return matToArray(detectEdges(arrayToMat(bgr, CV_8U), e)); },
          py::arg("image"), py::arg("edges") = EdgeParams(), "Canny edge map (uint8, 255 on edges) of a BGR uint8 image, prefilter included.");
    m.def("l1_distance_field", [](const py::array& edges) { return matToArray(l1DistanceField(arrayToMat(edges, CV_8U))); },
          py::arg("edges"), "L1 distance (float32) to the nearest non-zero pixel of an edge map.");
    m.def("distance_field", [](const py::array& bgr, const EdgeParams& e) {
        return matToArray(l1DistanceField(detectEdges(arrayToMat(bgr, CV_8U), e)));
    }, py::arg("image"), py::arg("edges") = EdgeParams(), "The distance field D of a plate (BGR uint8), as ccap-pretrack computes it.");
    m.def("write_distance_fields", [](const Shot& shot, const std::string& dir, const EdgeParams& e, bool writeEdges) {
        ensureDirectory(dir);
        py::gil_scoped_release release;
        writeDistanceFields(platesOf(shot, shot.firstFrame, shot.lastFrame), e, dir, writeEdges);
    }, py::arg("shot"), py::arg("fields_dir"), py::arg("edges") = EdgeParams(), py::arg("write_edges") = false,
          "The distance fields of every frame of the shot into fields_dir (ccap-pretrack --fields).");
    m.def("paper_distance", &paperDistance, py::arg("field"), py::arg("x"), py::arg("y"), py::arg("outside_penalty") = 1.0);

    // ---- Stages (the Python layer, ccap/__init__.py, gives them their keyword forms)
    m.def("_label", [](const RigLabels& labels, const std::string& colorSpace, const std::string& colorConfig) {
        py::gil_scoped_release release;
        return labelShot(labels, colorSpace, colorConfig);
    });
    m.def("_pretrack", [](const Shot& shot, const std::string& fieldsDir, const PretrackParams& pp, const EdgeParams& ep,
                          bool writeFields, bool writeEdges, int subsequence, const Centres* previous, py::object progress) {
        PythonProgress report(std::move(progress));
        Centres c;
        {
            py::gil_scoped_release release;
            c = pretrackStage(shot, fieldsDir, pp, ep, writeFields, writeEdges, subsequence, previous, report);
        }
        report.rethrow();
        return c;
    });
    m.def("_solve", [](const Shot& shot, const Centres& centres, const SolveOptions& opt, const std::string& centresPath,
                       const std::string& fieldsDir, const std::string& pinsPath, const std::vector<Pin>& pins,
                       const Solved* init, const std::string& initPath, py::object progress) {
        PythonProgress report(std::move(progress));
        Solved s;
        {
            py::gil_scoped_release release;
            s = solveStage(shot, centres, opt, {centresPath, fieldsDir, pinsPath, initPath}, pins, init, report);
        }
        report.rethrow();
        return s;
    });
    m.def("_snap", [](const Solved& solved, const std::string& solvedPath, const Shot& shot, const SnapParams& params,
                      const std::string& output, const std::string& mattes, const std::string& svg, const std::string& overlay,
                      const std::string& outline, int supersample, bool holdout, bool cryptomatte, py::object progress) {
        const cv::ccap::SnapOutputs out{mattes, svg, overlay, output, supersample, holdout, cryptomatte};
        PythonProgress report(std::move(progress));
        Snapped s;
        {
            py::gil_scoped_release release;
            s = snapStage(solved, solvedPath, shot, params, out, outline, report);
        }
        report.rethrow();
        return s;
    });
    m.def("evaluate_paper_energy", [](const Shot& shot, int subsequence, const std::map<int, Points>& frames,
                                      const Centres* centres, const std::string& fieldsDir, const SolveOptions& opt) {
        const auto subs = shot.subsequences();
        if (subsequence < 0 || subsequence >= int(subs.size())) throw py::index_error("no such subsequence");
        return evaluatePaperEnergy(shot, subs[size_t(subsequence)], fromDict(frames), centres,
                                   [&](int f) { return readDistanceField(distanceFieldPath(fieldsDir, f), shot.imageSize); }, opt);
    }, py::arg("shot"), py::arg("subsequence"), py::arg("frames"), py::arg("centers"), py::arg("fields_dir"),
          py::arg("options") = paperOptions(), "The paper's energy (Eq. 1) of a subsequence at the given positions.");

#ifdef CCAP_PYTHON_METRICS
    // ---- Metrics against the truth: the benchmark's own (bench/metrics.cpp, bench/truth.cpp).
    namespace cb = ccap_bench;
    py::class_<cb::BenchTruth>(m, "Truth")
        .def_readonly("kind", &cb::BenchTruth::kind)
        .def_readonly("path", &cb::BenchTruth::path)
        .def_readonly("rig", &cb::BenchTruth::rig)
        .def_readonly("first_frame", &cb::BenchTruth::firstFrame)
        .def_readonly("last_frame", &cb::BenchTruth::lastFrame)
        .def_readonly("keys", &cb::BenchTruth::keys)
        .def("frame_numbers", [](const cb::BenchTruth& t) {
            std::vector<int> f;
            for (const auto& kv : t.frames) f.push_back(kv.first);
            return f;
        })
        .def("scored_frames", &cb::intermediateFrames, "The frames the errors are measured on: known, inside, not keys.")
        .def("points", [](const cb::BenchTruth& t, int f) { return toArray(t.at(f).points); }, py::arg("frame"))
        .def("centres", [](const cb::BenchTruth& t, int f) { return toArray(t.at(f).centres); }, py::arg("frame"))
        .def("curves", [](const cb::BenchTruth& t, int f) {
            py::list l;
            for (const auto& c : t.at(f).curves) l.append(toArray(c));
            return l;
        }, py::arg("frame"))
        .def_property_readonly("has_centres", &cb::BenchTruth::hasCentres)
        .def_property_readonly("has_curves", &cb::BenchTruth::hasCurves);
    m.def("read_synthetic_truth", [](const std::string& path) { return cb::truthFromSynthetic(readGroundTruthFile(path)); },
          py::arg("path"), "ccap-synth's groundtruth.json.");
    m.def("read_labelled_truth", &cb::readLabelledTruth, py::arg("path"), py::arg("shot"), "truth_frames.json (hand-labelled frames).");
    m.def("read_lottie_truth", &cb::readLottieTruth, py::arg("path"), py::arg("shot"), "A Lottie truth.json (shared/realmotion).");
    m.def("point_errors", [](const cb::BenchTruth& t, const std::map<int, Points>& result) {
        const auto e = cb::pointErrors(t, fromDict(result));
        py::array_t<double> a(static_cast<py::ssize_t>(e.size()));
        std::copy(e.begin(), e.end(), a.mutable_data());
        return a;
    }, py::arg("truth"), py::arg("positions"),
          "Per-point distance to the truth on the scored frames present in positions (frame -> (points, 2)), frame-major.");
    py::class_<cb::ErrorStats>(m, "ErrorStats")
        .def_readonly("count", &cb::ErrorStats::count)
        .def_readonly("mean", &cb::ErrorStats::mean)
        .def_readonly("median", &cb::ErrorStats::median)
        .def_readonly("p95", &cb::ErrorStats::p95)
        .def_readonly("max", &cb::ErrorStats::max)
        .def("__repr__", [](const cb::ErrorStats& s) {
            return cv::format("ErrorStats(count=%d, mean=%.4f, median=%.4f, p95=%.4f, max=%.4f)", s.count, s.mean, s.median, s.p95, s.max);
        });
    m.def("error_stats", [](std::vector<double> v) { return cb::errorStats(std::move(v)); }, py::arg("values"),
          "Mean, median, 95th percentile (nearest rank) and maximum, as the benchmark reports them.");
    py::class_<cb::CentreStats>(m, "CentreStats")
        .def_readonly("count", &cb::CentreStats::count)
        .def_readonly("mean", &cb::CentreStats::mean)
        .def_readonly("median", &cb::CentreStats::median)
        .def_readonly("max", &cb::CentreStats::max)
        .def_readonly("within", &cb::CentreStats::within);
    m.def("centre_stats", [](const cb::BenchTruth& t, const std::map<int, Points>& centres, double tolerance) {
        return cb::centreStats(t, fromDict(centres), tolerance);
    }, py::arg("truth"), py::arg("centres"), py::arg("tolerance") = 5.0,
          "Centre error (frame -> (parts, 2), e.g. Centers.xy) and the share within tolerance px.");
    py::class_<cb::ContourStats>(m, "ContourStats")
        .def_readonly("mean", &cb::ContourStats::mean)
        .def_readonly("within", &cb::ContourStats::within)
        .def_readonly("max", &cb::ContourStats::max)
        .def_readonly("length", &cb::ContourStats::length)
        .def_readonly("segments", &cb::ContourStats::segments);
    m.def("contour_stats", [](const cb::BenchTruth& t, const std::map<int, std::vector<Points>>& curves, double tolerance) {
        std::map<int, std::vector<std::vector<cv::Point2d>>> c;
        for (const auto& [f, list] : curves)
            for (const auto& a : list) c[f].push_back(fromArray(a));
        return cb::contourStats(t, c, tolerance);
    }, py::arg("truth"), py::arg("curves"), py::arg("tolerance") = 1.0,
          "Contour error: per frame, per segment (Rig.segments order) a curve, against the true drawn curves.");
    m.def("chord_curves", [](const Rig& rig, const std::map<int, Points>& positions) {
        py::dict d;
        for (const auto& [f, list] : cb::chordCurves(rig, fromDict(positions))) {
            py::list l;
            for (const auto& c : list) l.append(toArray(c));
            d[py::int_(f)] = l;
        }
        return d;
    }, py::arg("rig"), py::arg("positions"), "Each segment as its chord, for contour_stats of unsnapped results.");
    m.def("distance_to_polyline", [](std::pair<double, double> p, const Points& poly) {
        return cb::distanceToPolyline(fromPair(p), fromArray(poly));
    }, py::arg("point"), py::arg("polyline"));
    m.attr("HAS_METRICS") = true;
#else
    m.attr("HAS_METRICS") = false;
#endif
}

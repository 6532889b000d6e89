// ccap-solve SHOT.json --centers CENTERS.json --fields DIR -o SOLVED.json [--pins PINS.json]
// [--init SOLVED.json] [--overlay DIR]: the control points of every intermediate frame, by minimising
// the space-time energy of paper section 2.2 (docs/solve.md).
#include <atomic>
#include <cmath>
#include <filesystem>
#include <memory>
#include <sstream>

#include <opencv2/ccap.hpp>
#include <opencv2/ccap/edges.hpp>
#include <opencv2/ccap/merge.hpp>
#include <opencv2/ccap/solver.hpp>
#include <opencv2/core/utility.hpp>

#include "tool_common.hpp"

namespace fs = std::filesystem;
using namespace cv::ccap;

namespace {

std::string absolute(const std::string& p) { return p.empty() ? "" : fs::absolute(p).lexically_normal().string(); }

std::string fmt(double v, int decimals) {
    std::ostringstream s;
    s.setf(std::ios::fixed);
    s.precision(decimals);
    s << v;
    return s.str();
}

cv::Mat drawFrame(const PlateSequence& plates, const Shot& shot, const Centres& centres, const Solved& solved,
                  int frame, const std::string& mode) {
    cv::Mat canvas = plates.readWorking(frame);
    const OverlayStyle style;
    const double lw = styleLineWidth(canvas, style);
    const SolvedFrame& sf = solved.frames.at(frame);
    drawRig(canvas, shot.rig, sf.xy, style);
    int pins = 0;
    for (size_t p = 0; p < sf.xy.size(); ++p)
        if (sf.state[p] == PointState::Pin) {
            drawMarker(canvas, sf.xy[p], Marker::Circle, cv::Scalar(255, 255, 255), 6 * lw, lw);
            ++pins;
        }
    auto it = centres.frames.find(frame);
    if (it != centres.frames.end())
        for (int j = 0; j < shot.rig.numParts() && j < static_cast<int>(it->second.size()); ++j) {
            const cv::Scalar colour = partColour(j);
            const cv::Point2d target = it->second[static_cast<size_t>(j)].xy;
            const cv::Point2d centre = vertexMean(partPolygon(shot.rig.parts()[static_cast<size_t>(j)], sf.xy));
            // Cross: the CENTERS.json centre the region term pulls to; dot: the solved part centre.
            drawMarker(canvas, target, Marker::Cross, colour, 5 * lw, lw);
            drawMarker(canvas, centre, Marker::Dot, colour, 1.5 * lw, lw);
            drawPolyline(canvas, {centre, target}, false, colour, std::max(1.0, 0.5 * lw));
        }
    // Flagged parts (SOLVED.json evidence): outlined again in red with a "?" at their centre.
    int flagged = 0;
    for (size_t j = 0; j < sf.evidence.size(); ++j) {
        if (!sf.evidence[j].flagged) continue;
        const std::vector<cv::Point2d> poly = partPolygon(shot.rig.parts()[j], sf.xy);
        drawPolyline(canvas, poly, true, cv::Scalar(40, 40, 255), 2 * lw);
        drawLabel(canvas, "? " + shot.rig.parts()[j].name, vertexMean(poly), cv::Scalar(40, 40, 255),
                  styleFontScale(canvas, style));
        ++flagged;
    }
    std::string title = "ccap-solve " + mode + "  frame " + std::to_string(frame);
    title += shot.isKey(frame) ? "  key" : "  cross: centre target, dot: solved centre";
    if (pins) title += ", white circle: pin (" + std::to_string(pins) + ")";
    if (flagged) title += ", red ?: flagged part (" + std::to_string(flagged) + ")";
    drawTitle(canvas, title);
    return canvas;
}

//! The command line as given, before it becomes SolveOptions (solveOptions()).
struct SolveArgs {
    std::string shotPath, centresPath, fieldsDir, outPath, pinsPath, initPath, overlayDir;
    std::string energy = "improved", interpolation, backend = "auto";
    std::vector<double> weights, blurSigmas, keyLine;
    std::vector<std::string> settings;
    int subsequence = SolveOptions().subsequence;
    int samples = -1, maxIterations = -1;
    double shapeWeight = -1, flowWeight = -1, flowLoop = -1, flowCheck = -1, trackWeight = -1;
    bool noTiming = false, noFlowStart = false, noLucasKanade = false, pickWithCentres = false;
};

void addFileOptions(CLI::App& app, SolveArgs& a) {
    app.add_option("shot", a.shotPath, "SHOT.json (from ccap-label)")->required();
    app.add_option("--centers", a.centresPath, "CENTERS.json (from ccap-pretrack, possibly edited)")->required();
    app.add_option("--fields", a.fieldsDir, "Folder of the distance fields distance.FRAME.exr")->required();
    app.add_option("-o,--output", a.outPath, "SOLVED.json to write")->required();
    app.add_option("--pins", a.pinsPath, "PINS.json: points moved by hand on intermediate frames (hard constraints)");
    app.add_option("--init", a.initPath, "Start from this SOLVED.json (re-solve after pinning)");
    app.add_option("--overlay", a.overlayDir, "Write solve.FRAME.png per solved frame");
}

void addEnergyOptions(CLI::App& app, SolveArgs& a) {
    app.add_option("--energy", a.energy, "paper: the paper's energy exactly; improved (default): ccap's staged, "
                                         "robust solve (docs/solve.md)")
        ->check(CLI::IsMember({"paper", "improved"}));
    app.add_option("--subsequence", a.subsequence, "Solve only this subsequence index (0-based): a farm slice, "
                                                   "SOLVED.json with its frames; overlays of its frames but its last "
                                                   "key (the next slice's first); ccap-merge joins the slices (docs/farm.md)")
        ->check(ccap_tool::nonNegativeNumber());
    app.add_option("--samples", a.samples, "t: points sampled per segment in the edge term (Eq. 7; default 5)")
        ->check(CLI::Range(2, 100));
    app.add_option("--interpolation", a.interpolation, "Distance field between pixels: paper (Eq. 12, default), "
                                                       "bilinear, bicubic")
        ->check(CLI::IsMember({"paper", "bilinear", "bicubic"}));
    app.add_option("--weights", a.weights, "wL,wC,wA,wV,wE,wR (default: paper 8,9,3,4,4,32; improved 8,9,3,1,4,64)")
        ->delimiter(',')
        ->expected(6)
        ->check(ccap_tool::nonNegativeNumber());
}

void addImprovedOptions(CLI::App& app, SolveArgs& a) {
    app.add_option("--blur-sigmas", a.blurSigmas, "Improved mode: blur (px at 540 lines) of the distance fields in the "
                                                  "space-time stages, coarse to fine (default 4,1; 0: unblurred)")
        ->delimiter(',')
        ->check(ccap_tool::nonNegativeNumber());
    app.add_option("--shape-weight", a.shapeWeight, "Improved mode: weight of each point's distance to the affine copy "
                                                    "of its key part (default 20; 0 for parts drawn freely)")
        ->check(ccap_tool::nonNegativeNumber());
    app.add_option("--flow-weight", a.flowWeight, "Improved mode: weight of the flow term (dense optical flow between "
                                                  "neighbouring plates, per point and direction; default 50; 0: off)")
        ->check(ccap_tool::nonNegativeNumber());
    app.add_option("--flow-loop", a.flowLoop, "Improved mode: a point's flow weight is exp(-(miss / this)^2), miss: how "
                                              "far the flow carries it off its label on the other key (px at 540 lines, "
                                              "default 5)")
        ->check(ccap_tool::positiveNumber());
    app.add_option("--flow-check", a.flowCheck, "Improved mode: a pretracked centre more than this many px (at 540 "
                                                "lines) from where the flow puts its part loses region weight "
                                                "(default 8; 0: off)")
        ->check(ccap_tool::nonNegativeNumber());
    app.add_option("--key-line", a.keyLine, "Improved mode: edge samples count fully within NEAR px of a line on the "
                                            "keys and not beyond FAR (px at 540 lines; default 2,5; 0,0: every sample)")
        ->delimiter(',')
        ->expected(2)
        ->check(ccap_tool::nonNegativeNumber());
    app.add_option("--track-weight", a.trackWeight, "Improved mode: weight of the track term (each point pulled to "
                                                    "where Lucas-Kanade's tracks put it, where their round trip, the "
                                                    "dense flow, the key's look and the key's depth order say they "
                                                    "held; default 100; 0: off; docs/solve.md item 15)")
        ->check(ccap_tool::nonNegativeNumber());
    app.add_flag("--no-flow-start", a.noFlowStart, "Improved mode: no third start from the flow tracks blended in time");
    app.add_flag("--no-lk-tracks", a.noLucasKanade, "Improved mode: the flow tracks from the dense flow only (no "
                                                    "Lucas-Kanade tracks where their loop closes better)");
    app.add_flag("--pick-with-centres", a.pickWithCentres, "Improved mode: compare the starts by their whole final "
                                                           "energy (default: without the centres' region term)");
}

void addRunOptions(CLI::App& app, SolveArgs& a) {
    app.add_option("--max-iterations", a.maxIterations, "Levenberg-Marquardt iterations per stage (default 200)")
        ->check(ccap_tool::positiveNumber());
    app.add_option("--sparse", a.backend,
                   "Sparse Cholesky back end: auto (default: eigen up to 48 moving frames per stage, suitesparse "
                   "in time order above), eigen or suitesparse")
        ->check(CLI::IsMember({"auto", "eigen", "suitesparse"}));
    app.add_flag("--no-timing", a.noTiming, "Do not write the timing sidecar SOLVED.timing.json");
    app.add_option("--set", a.settings, "NAME=VALUE: set any solve option by its SOLVED.json name (e.g. "
                                        "flagEdgeShare=0.6, blurSigmas=4,2,1; repeatable; applied after the other "
                                        "options; docs/formats/solved.md lists them)");
}

//! The mode's defaults, then each option given, then --set; validated.
SolveOptions solveOptions(const SolveArgs& a) {
    SolveOptions opt = parseEnergyMode(a.energy) == EnergyMode::Paper ? paperOptions() : SolveOptions();
    const bool improved = opt.mode == EnergyMode::Improved;
    opt.subsequence = a.subsequence;
    if (a.samples > 0) opt.edgeSamples = a.samples;
    if (!a.interpolation.empty()) opt.interpolation = parseInterpolation(a.interpolation);
    if (a.maxIterations > 0) opt.maxIterations = a.maxIterations;
    if (!a.blurSigmas.empty() && improved) opt.blurSigmas = a.blurSigmas;
    if (a.shapeWeight >= 0) opt.shapeWeight = improved ? a.shapeWeight : 0.0;
    if (a.flowWeight >= 0 && improved) opt.flowWeight = a.flowWeight;
    if (a.flowLoop > 0) opt.flowLoopTolerance = a.flowLoop;
    if (a.flowCheck >= 0 && improved) {
        opt.flowCheckCentres = a.flowCheck > 0;
        if (a.flowCheck > 0) opt.flowCheckTolerance = a.flowCheck;
    }
    if (a.trackWeight >= 0 && improved) opt.trackWeight = a.trackWeight;
    if (a.noFlowStart) opt.flowStart = false;
    if (a.noLucasKanade) opt.lucasKanadeTracks = false;
    if (a.pickWithCentres) opt.pickWithoutCentres = false;
    if (!a.keyLine.empty() && improved) {
        opt.edgeFromKeys = a.keyLine[1] > 0;
        if (opt.edgeFromKeys) {
            if (a.keyLine[1] <= a.keyLine[0])
                throw InputError("option", "--key-line", "FAR must be larger than NEAR (or both 0)");
            opt.keyLineNear = a.keyLine[0];
            opt.keyLineFar = a.keyLine[1];
        }
    }
    opt.set("sparseBackend", a.backend);  // the library's spellings (SOLVED.json's sparseBackend)
    if (!a.weights.empty()) {
        const std::vector<double>& w = a.weights;
        opt.weights = {w[0], w[1], w[2], w[3], w[4], w[5]};
    }
    ccap_tool::applySettings(a.settings, [&](const std::string& name, const std::string& value) {
        // The mode also picks every default: only --energy sets it.
        require(name != "energy", "option", "--set", "'energy' is chosen with --energy");
        opt.set(name, value);
    });
    opt.validate();
    return opt;
}

//! Every input, read and checked before anything is written; `in` points into the others.
struct LoadedInputs {
    Shot shot;
    Centres centres;
    Slice slice;
    Solved init;
    std::unique_ptr<PlateSequence> plates;
    SolveInputs in;
};

void loadInputs(const SolveArgs& a, const SolveOptions& opt, LoadedInputs& l) {
    l.shot = readShotFile(a.shotPath);
    const Shot& shot = l.shot;
    l.centres = readCentresFile(a.centresPath, shot);
    l.slice.wholeFirst = shot.firstFrame;
    l.slice.wholeLast = shot.lastFrame;
    if (opt.subsequence >= 0) l.slice = subsequenceSlice(shot, opt.subsequence);
    l.in.shot = &shot;
    l.in.centres = &l.centres;
    if (!a.pinsPath.empty()) l.in.pins = readPinsFile(a.pinsPath, shot);
    if (!a.initPath.empty()) {
        l.init = readSolvedFile(a.initPath);
        require(l.init.shotPath.empty() || ccap_tool::sameFile(l.init.shotPath, a.shotPath), a.initPath, "/shot",
                "was solved for " + l.init.shotPath + ", not for " + a.shotPath);
        l.init = readSolvedFile(a.initPath, shot);
        l.in.init = &l.init;
        l.in.initFile = a.initPath;
    }
    const std::string fieldsDir = a.fieldsDir;
    l.in.fields = [&shot, fieldsDir](int frame) {
        return readDistanceField(distanceFieldPath(fieldsDir, frame), shot.imageSize);
    };
    // A bad field is then the only line on stderr, not one after minutes of progress.
    checkDistanceFields(a.fieldsDir, shot.imageSize, l.slice.present ? l.slice.firstFrame : shot.firstFrame,
                        l.slice.present ? l.slice.lastFrame : shot.lastFrame);
    l.plates = std::make_unique<PlateSequence>(shot.plates, shot.firstFrame, shot.lastFrame, shot.colorSpace,
                                               shot.colorConfig);
    const bool readsPlates = opt.mode == EnergyMode::Improved && (opt.appearanceWeight > 0 || opt.flowWeight > 0);
    if (readsPlates) {
        l.plates->checkAll();
        PlateSequence* plates = l.plates.get();
        l.in.plates = [plates](int frame) { return plates->readWorking(frame); };
    }
    if (!a.overlayDir.empty()) l.plates->checkAll();
}

void refuseOutputsOverInputs(const SolveArgs& a, const LoadedInputs& l) {
    // Not --init: a re-solve may replace its SOLVED.json in place (the Blender add-on does), as
    // the file is read whole before anything is written and is replaced atomically.
    std::vector<ccap_tool::NamedPath> inputs = {{"SHOT.json", a.shotPath}, {"--centers", a.centresPath}, {"--pins", a.pinsPath}};
    for (int f = l.shot.firstFrame; f <= l.shot.lastFrame; ++f) {
        inputs.push_back({"--fields", distanceFieldPath(a.fieldsDir, f)});
        inputs.push_back({"plate", l.plates->framePath(f)});
    }
    std::vector<ccap_tool::NamedPath> outputs = {{"-o", a.outPath}};
    if (!a.noTiming) outputs.push_back({"timing sidecar", timingSidecarPath(a.outPath)});
    const auto [ownedFirst, ownedLast] = ownedFrames(l.slice);
    if (!a.overlayDir.empty())
        for (int f = ownedFirst; f <= ownedLast; ++f)
            outputs.push_back({"--overlay", framePngPath(a.overlayDir, "solve", f)});
    ccap_tool::refuseOutputsOverInputs(outputs, inputs);
}

//! The one-line summary of the solve and, when the evidence flagged parts, where to look.
void reportSolve(const ccap_tool::CommonOptions& common, const Solved& solved, const Shot& shot,
                 const SolveOptions& opt, const std::string& outPath) {
    double before = 0, after = 0, seconds = 0;
    int iterations = 0, frames = 0, partFrames = 0, flagged = 0;
    std::string firstFlag;
    for (const auto& [f, sf] : solved.frames)
        for (size_t j = 0; j < sf.evidence.size(); ++j) {
            ++partFrames;
            if (!sf.evidence[j].flagged) continue;
            if (!flagged++) firstFlag = " (first: frame " + std::to_string(f) + " " + shot.rig.parts()[j].name + ")";
        }
    for (const auto& r : solved.subsequences) {
        before += r.before.total;
        after += r.after.total;
        iterations += r.iterations;
        seconds += r.seconds;
        frames += std::max(0, r.lastKey - r.firstKey - 1);
    }
    ccap_tool::info(common, std::to_string(solved.subsequences.size()) + " subsequence(s), " +
                                std::to_string(frames) + " intermediate frames, energy " + fmt(before, 0) +
                                " -> " + fmt(after, 0) + ", " + std::to_string(iterations) + " iterations, " +
                                fmt(frames ? 1000 * seconds / frames : 0, 1) + " ms per frame (" +
                                energyModeName(opt.mode) + ")");
    if (partFrames)
        ccap_tool::info(common, std::to_string(flagged) + " of " + std::to_string(partFrames) +
                                    " part-frames flagged for a look" + firstFlag + "; see frames/F/evidence in " + outPath);
}

//! solve.FRAME.png for every solved frame the run owns (a slice leaves its last key to the next).
void writeOverlays(const ccap_tool::CommonOptions& common, const std::string& overlayDir, const LoadedInputs& l,
                   const Solved& solved, const SolveOptions& opt) {
    const PlateSequence plates(l.shot.plates, l.shot.firstFrame, l.shot.lastFrame, l.shot.colorSpace,
                               l.shot.colorConfig);
    const auto [ownedFirst, ownedLast] = ownedFrames(l.slice);
    ccap_tool::Progress progress(common, "overlay");
    std::vector<int> list;
    for (const auto& kv : solved.frames)
        if (kv.first >= ownedFirst && kv.first <= ownedLast) list.push_back(kv.first);
    const int n = static_cast<int>(list.size());
    std::atomic<int> done{0};
    const std::string mode = energyModeName(opt.mode);
    cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& r) {
        for (int i = r.start; i < r.end; ++i) {
            const int frame = list[static_cast<size_t>(i)];
            writeImageAtomic(framePngPath(overlayDir, "solve", frame),
                             drawFrame(plates, l.shot, l.centres, solved, frame, mode));
            progress.report(++done, n, "frame " + std::to_string(frame));
        }
    });
}

}  // namespace

int main(int argc, char** argv) {
    ccap_tool::keepFreedMemoryForReuse();
    CLI::App app("Tracks the control points on every intermediate frame by minimising the paper's space-time energy "
                 "(Levenberg-Marquardt, keys and pins fixed) and writes SOLVED.json.",
                 "ccap-solve");
    ccap_tool::CommonOptions common;
    SolveArgs a;
    addFileOptions(app, a);
    addEnergyOptions(app, a);
    addImprovedOptions(app, a);
    addRunOptions(app, a);

    return ccap_tool::runTool(app, common, argc, argv, [&]() {
        const SolveOptions opt = solveOptions(a);
        LoadedInputs l;
        loadInputs(a, opt, l);
        refuseOutputsOverInputs(a, l);

        Solved solved;
        {
            ccap_tool::Progress progress(common, "solve");
            solved = solveShot(l.in, opt, progress.callback());
        }
        // A failed minimisation is not a result: one line, exit 1, nothing written.
        const std::string failure = solveFailure(solved);
        if (!failure.empty()) throw std::runtime_error(failure + "; nothing written");
        solved.shotPath = absolute(a.shotPath);
        solved.centresPath = absolute(a.centresPath);
        solved.fieldsDir = absolute(a.fieldsDir);
        solved.pinsPath = absolute(a.pinsPath);
        solved.initPath = absolute(a.initPath);
        solved.slice = l.slice;

        if (!a.overlayDir.empty()) ensureDirectory(a.overlayDir);
        // SOLVED.json, its sidecar and the overlays are one unit, SOLVED.json renamed into place last.
        ccap_tool::prepareOutputFolder(a.outPath);
        OutputBatch batch;
        writeSolvedFile(a.outPath, solved);
        if (!a.noTiming) writeJsonAtomic(timingSidecarPath(a.outPath), solvedTimingJson(solved));
        reportSolve(common, solved, l.shot, opt, a.outPath);
        if (!a.overlayDir.empty()) writeOverlays(common, a.overlayDir, l, solved, opt);
        batch.commit(a.outPath);
        if (!a.overlayDir.empty()) ccap_tool::info(common, "overlays in " + a.overlayDir);
        return ccap_tool::kOk;
    });
}

// ccap-solve SHOT.json --centers CENTERS.json --fields DIR -o SOLVED.json [--pins PINS.json]
// [--init SOLVED.json] [--overlay DIR]: the control points of every intermediate frame, by minimising
// the space-time energy of paper section 2.2 (docs/solve.md).
#include <atomic>
#include <cmath>
#include <filesystem>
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

cv::Mat drawFrame(const PlateSequence& plates, const Shot& shot, const Centers& centers, const Solved& solved,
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
    auto it = centers.frames.find(frame);
    if (it != centers.frames.end())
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

}  // namespace

int main(int argc, char** argv) {
    CLI::App app("Tracks the control points on every intermediate frame by minimising the paper's space-time energy "
                 "(Levenberg-Marquardt, keys and pins fixed) and writes SOLVED.json.",
                 "ccap-solve");
    ccap_tool::CommonOptions common;
    std::string shotPath, centersPath, fieldsDir, outPath, pinsPath, initPath, overlayDir;
    std::string energy = "improved", interpolation, backend = "eigen";
    std::vector<double> weights;
    bool noTiming = false;
    SolveOptions opt;
    int samples = -1, maxIterations = -1;
    app.add_option("shot", shotPath, "SHOT.json (from ccap-label)")->required();
    app.add_option("--centers", centersPath, "CENTERS.json (from ccap-pretrack, possibly edited)")->required();
    app.add_option("--fields", fieldsDir, "Folder of the distance fields distance.FRAME.exr")->required();
    app.add_option("-o,--output", outPath, "SOLVED.json to write")->required();
    app.add_option("--pins", pinsPath, "PINS.json: points moved by hand on intermediate frames (hard constraints)");
    app.add_option("--init", initPath, "Start from this SOLVED.json (re-solve after pinning)");
    app.add_option("--overlay", overlayDir, "Write solve.FRAME.png per solved frame");
    app.add_option("--energy", energy, "paper: the paper's energy exactly; improved (default): ccap's staged, "
                                       "robust solve (docs/solve.md)")
        ->check(CLI::IsMember({"paper", "improved"}));
    app.add_option("--subsequence", opt.subsequence, "Solve only this subsequence index (0-based): a farm slice, "
                                                     "SOLVED.json with its frames; overlays of its frames but its last "
                                                     "key (the next slice's first); ccap-merge joins the slices (docs/farm.md)")
        ->check(ccap_tool::nonNegativeNumber());
    app.add_option("--samples", samples, "t: points sampled per segment in the edge term (Eq. 7; default 5)")
        ->check(CLI::Range(2, 100));
    app.add_option("--interpolation", interpolation, "Distance field between pixels: paper (Eq. 12, default), "
                                                     "bilinear, bicubic")
        ->check(CLI::IsMember({"paper", "bilinear", "bicubic"}));
    app.add_option("--weights", weights, "wL,wC,wA,wV,wE,wR (default: paper 8,9,3,4,4,32; improved 8,9,3,1,4,64)")
        ->delimiter(',')
        ->expected(6)
        ->check(ccap_tool::nonNegativeNumber());
    std::vector<double> blurSigmas;
    app.add_option("--blur-sigmas", blurSigmas, "Improved mode: blur (px at 540 lines) of the distance fields in the "
                                                "space-time stages, coarse to fine (default 4,1; 0: unblurred)")
        ->delimiter(',')
        ->check(ccap_tool::nonNegativeNumber());
    double shapeWeight = -1;
    app.add_option("--shape-weight", shapeWeight, "Improved mode: weight of each point's distance to the affine copy "
                                                  "of its key part (default 20; 0 for parts drawn freely)")
        ->check(ccap_tool::nonNegativeNumber());
    double flowWeight = -1;
    app.add_option("--flow-weight", flowWeight, "Improved mode: weight of the flow term (dense optical flow between "
                                                "neighbouring plates, per point and direction; default 50; 0: off)")
        ->check(ccap_tool::nonNegativeNumber());
    double flowLoop = -1;
    app.add_option("--flow-loop", flowLoop, "Improved mode: a point's flow weight is exp(-(miss / this)^2), miss: how "
                                            "far the flow carries it off its label on the other key (px at 540 lines, "
                                            "default 5)")
        ->check(ccap_tool::positiveNumber());
    double flowCheck = -1;
    app.add_option("--flow-check", flowCheck, "Improved mode: a pretracked centre more than this many px (at 540 "
                                              "lines) from where the flow puts its part loses region weight "
                                              "(default 8; 0: off)")
        ->check(ccap_tool::nonNegativeNumber());
    std::vector<double> keyLine;
    app.add_option("--key-line", keyLine, "Improved mode: edge samples count fully within NEAR px of a line on the "
                                          "keys and not beyond FAR (px at 540 lines; default 2,5; 0,0: every sample)")
        ->delimiter(',')
        ->expected(2)
        ->check(ccap_tool::nonNegativeNumber());
    bool noFlowStart = false;
    app.add_flag("--no-flow-start", noFlowStart, "Improved mode: no third start from the flow tracks blended in time");
    bool noLucasKanade = false;
    app.add_flag("--no-lk-tracks", noLucasKanade, "Improved mode: the flow tracks from the dense flow only (no "
                                                  "Lucas-Kanade tracks where their loop closes better)");
    bool pickWithCentres = false;
    app.add_flag("--pick-with-centres", pickWithCentres, "Improved mode: compare the starts by their whole final energy "
                                                         "(default: without the centres' region term)");
    app.add_option("--max-iterations", maxIterations, "Levenberg-Marquardt iterations per stage (default 200)")
        ->check(ccap_tool::positiveNumber());
    app.add_option("--sparse", backend, "Sparse Cholesky back end: eigen (default) or suitesparse")
        ->check(CLI::IsMember({"eigen", "suitesparse"}));
    app.add_flag("--no-timing", noTiming, "Do not write the timing sidecar SOLVED.timing.json");
    std::vector<std::string> settings;
    app.add_option("--set", settings, "NAME=VALUE: set any solve option by its SOLVED.json name (e.g. "
                                      "flagEdgeShare=0.6, blurSigmas=4,2,1; repeatable; applied after the other "
                                      "options; docs/formats/solved.md lists them)");

    return ccap_tool::runTool(app, common, argc, argv, [&]() {
        const int subsequence = opt.subsequence;
        opt = parseEnergyMode(energy) == EnergyMode::Paper ? paperOptions() : SolveOptions();
        opt.subsequence = subsequence;
        if (samples > 0) opt.edgeSamples = samples;
        if (!interpolation.empty()) opt.interpolation = parseInterpolation(interpolation);
        if (maxIterations > 0) opt.maxIterations = maxIterations;
        if (!blurSigmas.empty() && opt.mode == EnergyMode::Improved) opt.blurSigmas = blurSigmas;
        if (shapeWeight >= 0) opt.shapeWeight = opt.mode == EnergyMode::Improved ? shapeWeight : 0.0;
        if (flowWeight >= 0 && opt.mode == EnergyMode::Improved) opt.flowWeight = flowWeight;
        if (flowLoop > 0) opt.flowLoopTolerance = flowLoop;
        if (flowCheck >= 0 && opt.mode == EnergyMode::Improved) {
            opt.flowCheckCentres = flowCheck > 0;
            if (flowCheck > 0) opt.flowCheckTolerance = flowCheck;
        }
        if (noFlowStart) opt.flowStart = false;
        if (noLucasKanade) opt.lucasKanadeTracks = false;
        if (pickWithCentres) opt.pickWithoutCentres = false;
        if (!keyLine.empty() && opt.mode == EnergyMode::Improved) {
            opt.edgeFromKeys = keyLine[1] > 0;
            if (opt.edgeFromKeys) {
                if (keyLine[1] <= keyLine[0])
                    throw InputError("option", "--key-line", "FAR must be larger than NEAR (or both 0)");
                opt.keyLineNear = keyLine[0];
                opt.keyLineFar = keyLine[1];
            }
        }
        opt.backend = backend == "suitesparse" ? SparseBackend::SuiteSparse : SparseBackend::EigenSparse;
        if (!weights.empty()) {
            const std::vector<double>& w = weights;
            opt.weights = {w[0], w[1], w[2], w[3], w[4], w[5]};
            opt.improvedVelocityWeight = w[3];  // explicit weights hold in both modes
            opt.improvedRegionWeight = w[5];
        }
        ccap_tool::applySettings(settings, [&](const std::string& name, const std::string& value) {
            // The mode also picks every default: only --energy sets it.
            require(name != "energy", "option", "--set", "'energy' is chosen with --energy");
            opt.set(name, value);
        });
        opt.validate();

        // Every input is read and checked before anything is written.
        const Shot shot = readShotFile(shotPath);
        const Centers centers = readCentersFile(centersPath, shot);
        Slice slice;
        slice.wholeFirst = shot.firstFrame;
        slice.wholeLast = shot.lastFrame;
        if (opt.subsequence >= 0) slice = subsequenceSlice(shot, opt.subsequence);
        const int checkFirst = slice.present ? slice.firstFrame : shot.firstFrame;
        const int checkLast = slice.present ? slice.lastFrame : shot.lastFrame;
        const auto [ownedFirst, ownedLast] = ownedFrames(slice);
        SolveInputs in;
        in.shot = &shot;
        in.centers = &centers;
        if (!pinsPath.empty()) in.pins = readPinsFile(pinsPath, shot);
        Solved init;
        if (!initPath.empty()) {
            init = readSolvedFile(initPath);
            require(init.shotPath.empty() || ccap_tool::sameFile(init.shotPath, shotPath), initPath, "/shot",
                    "was solved for " + init.shotPath + ", not for " + shotPath);
            init = readSolvedFile(initPath, shot);
            in.init = &init;
            in.initFile = initPath;
        }
        in.fields = [&](int frame) { return readDistanceField(distanceFieldPath(fieldsDir, frame), shot.imageSize); };
        // Every field the solve reads (a slice: its frames') is checked (channel, size, finite values) before
        // the solve starts, so that a bad one is the only line on stderr, not one after minutes of progress.
        {
            const int n = checkLast - checkFirst + 1;
            std::vector<std::exception_ptr> errors(static_cast<size_t>(n));
            cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& r) {
                for (int i = r.start; i < r.end; ++i) {
                    try {
                        in.fields(checkFirst + i);
                    } catch (...) {
                        errors[static_cast<size_t>(i)] = std::current_exception();
                    }
                }
            });
            for (const auto& e : errors)
                if (e) std::rethrow_exception(e);
        }
        PlateSequence plateSeq(shot.plates, shot.firstFrame, shot.lastFrame, shot.colorSpace, shot.colorConfig);
        const bool readsPlates = opt.mode == EnergyMode::Improved && (opt.appearanceWeight > 0 || opt.flowWeight > 0);
        if (readsPlates) {
            plateSeq.checkAll();
            in.plates = [&](int frame) { return plateSeq.readWorking(frame); };
        }
        if (!overlayDir.empty()) plateSeq.checkAll();

        // Not --init: a re-solve may replace its SOLVED.json in place (the Blender add-on does), as
        // the file is read whole before anything is written and is replaced atomically.
        std::vector<ccap_tool::NamedPath> inputs = {{"SHOT.json", shotPath}, {"--centers", centersPath}, {"--pins", pinsPath}};
        for (int f = shot.firstFrame; f <= shot.lastFrame; ++f) {
            inputs.push_back({"--fields", distanceFieldPath(fieldsDir, f)});
            inputs.push_back({"plate", plateSeq.framePath(f)});
        }
        std::vector<ccap_tool::NamedPath> outputs = {{"-o", outPath}};
        if (!noTiming) outputs.push_back({"timing sidecar", timingSidecarPath(outPath)});
        if (!overlayDir.empty())
            for (int f = ownedFirst; f <= ownedLast; ++f)
                outputs.push_back({"--overlay", framePngPath(overlayDir, "solve", f)});
        ccap_tool::refuseOutputsOverInputs(outputs, inputs);

        Solved solved;
        {
            ccap_tool::Progress progress(common, "solve");
            solved = solveShot(in, opt, progress.callback());
        }
        // A failed minimisation is not a result: one line, exit 1, nothing written.
        const std::string failure = solveFailure(solved);
        if (!failure.empty()) throw std::runtime_error(failure + "; nothing written");
        solved.shotPath = absolute(shotPath);
        solved.centersPath = absolute(centersPath);
        solved.fieldsDir = absolute(fieldsDir);
        solved.pinsPath = absolute(pinsPath);
        solved.initPath = absolute(initPath);
        solved.slice = slice;

        std::unique_ptr<PlateSequence> plates;
        if (!overlayDir.empty()) {
            plates = std::make_unique<PlateSequence>(shot.plates, shot.firstFrame, shot.lastFrame, shot.colorSpace, shot.colorConfig);
            ensureDirectory(overlayDir);
        }
        // SOLVED.json, its sidecar and the overlays are one unit, SOLVED.json renamed into place last.
        ccap_tool::prepareOutputFolder(outPath);
        OutputBatch batch;
        writeSolvedFile(outPath, solved);
        if (!noTiming) writeJsonAtomic(timingSidecarPath(outPath), solvedTimingJson(solved));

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

        if (plates) {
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
                                     drawFrame(*plates, shot, centers, solved, frame, mode));
                    progress.report(++done, n, "frame " + std::to_string(frame));
                }
            });
        }
        batch.commit(outPath);
        if (plates) ccap_tool::info(common, "overlays in " + overlayDir);
        return ccap_tool::kOk;
    });
}

// ccap-snap SOLVED.json -o SNAPPED.json [--mattes DIR] [--overlay DIR] [--svg DIR]: replaces every
// segment by the path along the drawn line (paper section 2.3) and writes what a compositor uses.
#include <cmath>
#include <filesystem>
#include <mutex>

#include <opencv2/ccap.hpp>
#include <opencv2/ccap/merge.hpp>

#include "tool_common.hpp"

namespace fs = std::filesystem;
using namespace cv::ccap;

namespace {
std::string absolute(const std::string& p) { return fs::absolute(p).lexically_normal().string(); }

//! The command line as given, before it becomes SnapParams and SnapOutputs.
struct SnapArgs {
    std::string solvedPath, outPath, mattesDir, overlayDir, svgDir;
    std::string weights, feature, engine, side, outline = "centre";
    SnapParams params;
    bool noSubpixel = false, noHoldout = false, noCryptomatte = false;
    int supersample = 4;
    int subsequence = -1;
    std::string frames, mergedPath;
};

void addOutputOptions(CLI::App& app, SnapArgs& a) {
    app.add_option("solved", a.solvedPath, "SOLVED.json from ccap-solve")->required();
    app.add_option("-o,--output", a.outPath, "SNAPPED.json to write")->required();
    app.add_option("--mattes", a.mattesDir,
                   "Write DIR/matte.FRAME.exr: alpha 'A' (all parts), '<layer>.A' per part (name sanitised) and a Cryptomatte");
    app.add_flag("--no-holdout", a.noHoldout,
                 "Part mattes overlap (each part's own coverage) instead of being held out by the parts in front");
    app.add_flag("--no-cryptomatte", a.noCryptomatte, "Leave the Cryptomatte (CryptoObject00..02) out of the mattes");
    app.add_option("--overlay", a.overlayDir, "Write DIR/snap.FRAME.png: snapped curves on the plate");
    app.add_option("--svg", a.svgDir, "Write DIR/snapped.FRAME.svg: one closed path per part, id = part name");
}

void addSnapOptions(CLI::App& app, SnapArgs& a) {
    SnapParams& params = a.params;
    a.weights = snapWeightsName(params.weights);
    a.feature = snapFeatureName(params.feature);
    a.engine = snapEngineName(params.engine);
    a.side = snapSideName(params.side);
    app.add_option("--weights", a.weights, "Eq. 13 weights: paper (wZ=wG=.43, wD=.14) or mb (wZ=wD=.43, wG=.14)")->capture_default_str();
    app.add_option("--feature", a.feature, "Cost features: ridge (centre of the ink line) or edge (Mortensen-Barrett)")->capture_default_str();
    app.add_option("--engine", a.engine, "Search: band (banded Dijkstra) or opencv (IntelligentScissorsMB on a crop)")->capture_default_str();
    app.add_option("--side", a.side, "Which contour of the ink: centre, left or right (of each segment, point a to b)")->capture_default_str();
    app.add_option("--outline", a.outline,
                   "Part outlines (and mattes, SVG) on the ink's centre, its outer edge (matte includes the ink) or inner edge")
        ->capture_default_str();
    app.add_option("--line-width", params.lineWidth, "Ink line width in px (0: 3 px per 540 lines)")->capture_default_str()
        ->check(ccap_tool::nonNegativeNumber());
    app.add_option("--band", params.bandPx, "Band half-width around the chord: this many px ...")->capture_default_str()
        ->check(ccap_tool::positiveNumber());
    app.add_option("--band-rel", params.bandRel, "... plus this share of the segment length")->capture_default_str()
        ->check(ccap_tool::nonNegativeNumber());
    app.add_option("--band-max", params.bandMaxPx, "... at most this many px")
        ->capture_default_str()
        ->check(ccap_tool::positiveNumber());
    app.add_option("--max-deviation", params.maxDeviation,
                   "Fall back to the chord beyond this share of the band half-width from it")->capture_default_str()
        ->check(ccap_tool::positiveNumber());
    app.add_option("--min-contrast", params.minContrast, "Darkness of an ink line against its surround (0..1)")->capture_default_str()
        ->check(ccap_tool::nonNegativeNumber());
    app.add_option("--min-support", params.minSupport, "Share of a path on an ink line below which it falls back")->capture_default_str()
        ->check(CLI::Range(0.0, 1.0));
    app.add_flag("--no-subpixel", a.noSubpixel, "Keep pixel-centre paths (no refinement across the line)");
    app.add_option("--supersample", a.supersample, "Matte anti-aliasing: samples per pixel side")->capture_default_str()
        ->check(CLI::Range(1, 16));
}

void addSliceOptions(CLI::App& app, SnapArgs& a) {
    auto* subOpt = app.add_option("--subsequence", a.subsequence,
                                  "A farm slice: only this subsequence (0-based) of the shot, its last key left to the "
                                  "next slice (the last slice writes it); ccap-merge joins the slices (docs/farm.md)")
                       ->check(ccap_tool::nonNegativeNumber());
    app.add_option("--frames", a.frames, "A farm slice: only frames FIRST-LAST (e.g. 1001-1006) of SOLVED.json's")
        ->excludes(subOpt);
    app.add_option("--merged", a.mergedPath, "With --mattes in a slice: the SNAPPED.json the slices will be merged into "
                                             "(the mattes name it as their source, ccap:source)");
}

//! A slice snaps the frames it owns of the solve's (docs/farm.md); a whole run all of them.
Slice snapSlice(const SnapArgs& a, const Shot& shot, const Solved& solved) {
    Slice slice;
    slice.wholeFirst = solved.frames.begin()->first;
    slice.wholeLast = solved.frames.rbegin()->first;
    if (a.subsequence >= 0) {
        const Slice sub = subsequenceSlice(shot, a.subsequence);
        require(sub.firstFrame >= slice.wholeFirst && sub.lastFrame <= slice.wholeLast, "option", "--subsequence",
                "subsequence " + std::to_string(a.subsequence) + " (" + std::to_string(sub.firstFrame) + ".." +
                    std::to_string(sub.lastFrame) + ") is not in " + a.solvedPath + "'s frames " +
                    std::to_string(slice.wholeFirst) + ".." + std::to_string(slice.wholeLast));
        Slice ofSolve = sub;  // the subsequence in the solve's frames: its last key is the solve's last frame or the next slice's
        ofSolve.wholeFirst = slice.wholeFirst;
        ofSolve.wholeLast = slice.wholeLast;
        const auto owned = ownedFrames(ofSolve);
        slice = frameSlice(owned.first, owned.second, slice.wholeFirst, slice.wholeLast);
        slice.subsequence = a.subsequence;
    } else if (!a.frames.empty()) {
        const auto [first, last] = parseFrameRange(a.frames);
        slice = frameSlice(first, last, slice.wholeFirst, slice.wholeLast);
    }
    require(a.mergedPath.empty() || slice.present, "option", "--merged", "only for a slice (--subsequence or --frames)");
    require(!slice.present || a.mattesDir.empty() || !a.mergedPath.empty(), "option", "--merged",
            "needed with --mattes in a slice: the mattes name the merged SNAPPED.json as their source");
    require(a.mergedPath.empty() || !ccap_tool::sameFile(a.mergedPath, a.outPath), "option", "--merged",
            "is the slice's own -o; name the file ccap-merge will write");
    if (!a.mergedPath.empty()) slice.merged = absolute(a.mergedPath);
    return slice;
}

void refuseOutputsOverInputs(const SnapArgs& a, const Solved& solved, const PlateSequence& plates,
                             const std::map<int, Positions>& positions) {
    std::vector<ccap_tool::NamedPath> inputs = {{"SOLVED.json", a.solvedPath}, {"SHOT.json", solved.shotPath}};
    std::vector<ccap_tool::NamedPath> outputs = {{"-o", a.outPath}};
    for (const auto& kv : positions) {
        const int f = kv.first;
        inputs.push_back({"plate", plates.framePath(f)});
        if (!a.mattesDir.empty()) outputs.push_back({"--mattes", frameFilePath(a.mattesDir, "matte", f, "exr")});
        if (!a.svgDir.empty()) outputs.push_back({"--svg", frameFilePath(a.svgDir, "snapped", f, "svg")});
        if (!a.overlayDir.empty()) outputs.push_back({"--overlay", framePngPath(a.overlayDir, "snap", f)});
    }
    ccap_tool::refuseOutputsOverInputs(outputs, inputs);
}

//! The first ten fallbacks to the chord, then the totals.
void reportSnap(const ccap_tool::CommonOptions& common, const Snapped& out, const Rig& rig, const std::string& outPath) {
    int segments = 0, fallbacks = 0;
    for (const auto& [frame, f] : out.frames)
        for (size_t i = 0; i < f.segments.size(); ++i) {
            ++segments;
            if (!f.segments[i].fallback) continue;
            if (++fallbacks <= 10)
                ccap_tool::info(common, "frame " + std::to_string(frame) + " segment " + std::to_string(i) + " (" +
                                            rig.pointLabel(rig.segments()[i].a) + " - " +
                                            rig.pointLabel(rig.segments()[i].b) + "): " + f.segments[i].reason);
        }
    ccap_tool::info(common, std::to_string(out.frames.size()) + " frames, " + std::to_string(segments) +
                                " segments snapped, " + std::to_string(fallbacks) + " fell back to the chord; wrote " +
                                outPath);
}

}  // namespace

int main(int argc, char** argv) {
    ccap_tool::keepFreedMemoryForReuse();
    CLI::App app("Snap solved segments to the drawn lines; write SNAPPED.json, mattes, SVG and overlays.", "ccap-snap");
    ccap_tool::CommonOptions common;
    SnapArgs a;
    addOutputOptions(app, a);
    addSnapOptions(app, a);
    addSliceOptions(app, a);

    return ccap_tool::runTool(app, common, argc, argv, [&]() {
        SnapParams& params = a.params;
        params.weights = parseSnapWeights(a.weights);
        params.feature = parseSnapFeature(a.feature);
        params.side = parseSnapSide(a.side);
        params.subpixel = !a.noSubpixel;
        const OutlineSide outlineSide = parseOutlineSide(a.outline);
        params.engine = parseSnapEngine(a.engine);
        const auto snapper = Snapper::create(params);

        // Validate every input before writing anything.
        Solved solved = readSolvedFile(a.solvedPath);
        require(!solved.shotPath.empty(), a.solvedPath, "/shot", "the solve does not name its SHOT.json");
        const Shot shot = readShotFile(solved.shotPath);
        const Rig& rig = shot.rig;
        solved = readSolvedFile(a.solvedPath, shot);
        const Slice slice = snapSlice(a, shot, solved);
        // The snap slice holds exactly the frames it owns.
        const int ownedFirst = slice.present ? slice.firstFrame : slice.wholeFirst;
        const int ownedLast = slice.present ? slice.lastFrame : slice.wholeLast;
        std::map<int, Positions> positions;
        for (const auto& [frame, sf] : solved.frames)
            if (frame >= ownedFirst && frame <= ownedLast) positions[frame] = sf.xy;
        const PlateSequence plates(shot.plates, ownedFirst, ownedLast, shot.colorSpace, shot.colorConfig);
        plates.checkAll();
        requirePlateSize(plates, shot.imageSize, shot.plates, "");
        refuseOutputsOverInputs(a, solved, plates, positions);
        for (const auto* dir : {&a.mattesDir, &a.overlayDir, &a.svgDir})
            if (!dir->empty()) ensureDirectory(*dir);
        // Mattes, SVGs, overlays and SNAPPED.json are one unit, SNAPPED.json renamed into place last.
        ccap_tool::prepareOutputFolder(a.outPath);
        OutputBatch batch;
        SnapOutputs sideOutputs;
        sideOutputs.mattes = a.mattesDir;
        sideOutputs.svg = a.svgDir;
        sideOutputs.overlay = a.overlayDir;
        sideOutputs.source = slice.present ? a.mergedPath : a.outPath;
        sideOutputs.supersample = a.supersample;
        sideOutputs.holdout = !a.noHoldout;
        sideOutputs.cryptomatte = !a.noCryptomatte;
        ccap_tool::Progress progress(common, "snap");
        Snapped out;
        out.frames = snapFrames(*snapper, rig, positions, [&](int frame) { return plates.readWorking(frame); },
                                snapOutputWriter(shot, plates, positions, sideOutputs), progress.callback(), outlineSide);

        out.solvedPath = absolute(a.solvedPath);
        out.shotPath = solved.shotPath;
        out.plates = shot.plates;
        out.imageSize = shot.imageSize;
        recordSnapOutputs(out, rig, params, outlineSide, sideOutputs);
        out.slice = slice;
        writeSnappedFile(a.outPath, out);
        batch.commit(a.outPath);
        reportSnap(common, out, rig, a.outPath);
        return ccap_tool::kOk;
    });
}

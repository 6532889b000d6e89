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
}  // namespace

int main(int argc, char** argv) {
    CLI::App app("Snap solved segments to the drawn lines; write SNAPPED.json, mattes, SVG and overlays.", "ccap-snap");
    ccap_tool::CommonOptions common;
    std::string solvedPath, outPath, mattesDir, overlayDir, svgDir;
    std::string weights, feature, engine, side, outline = "centre";
    SnapParams params;
    weights = snapWeightsName(params.weights);
    feature = snapFeatureName(params.feature);
    engine = snapEngineName(params.engine);
    side = snapSideName(params.side);
    bool noSubpixel = false;
    int supersample = 4;
    app.add_option("solved", solvedPath, "SOLVED.json from ccap-solve")->required();
    app.add_option("-o,--output", outPath, "SNAPPED.json to write")->required();
    app.add_option("--mattes", mattesDir,
                   "Write DIR/matte.FRAME.exr: alpha 'A' (all parts), '<layer>.A' per part (name sanitised) and a Cryptomatte");
    bool noHoldout = false, noCryptomatte = false;
    app.add_flag("--no-holdout", noHoldout,
                 "Part mattes overlap (each part's own coverage) instead of being held out by the parts in front");
    app.add_flag("--no-cryptomatte", noCryptomatte, "Leave the Cryptomatte (CryptoObject00..02) out of the mattes");
    app.add_option("--overlay", overlayDir, "Write DIR/snap.FRAME.png: snapped curves on the plate");
    app.add_option("--svg", svgDir, "Write DIR/snapped.FRAME.svg: one closed path per part, id = part name");
    app.add_option("--weights", weights, "Eq. 13 weights: paper (wZ=wG=.43, wD=.14) or mb (wZ=wD=.43, wG=.14)")->capture_default_str();
    app.add_option("--feature", feature, "Cost features: ridge (centre of the ink line) or edge (Mortensen-Barrett)")->capture_default_str();
    app.add_option("--engine", engine, "Search: band (banded Dijkstra) or opencv (IntelligentScissorsMB on a crop)")->capture_default_str();
    app.add_option("--side", side, "Which contour of the ink: centre, left or right (of each segment, point a to b)")->capture_default_str();
    app.add_option("--outline", outline,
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
    app.add_flag("--no-subpixel", noSubpixel, "Keep pixel-centre paths (no refinement across the line)");
    app.add_option("--supersample", supersample, "Matte anti-aliasing: samples per pixel side")->capture_default_str()
        ->check(CLI::Range(1, 16));

    int subsequence = -1;
    std::string frames, mergedPath;
    auto* subOpt = app.add_option("--subsequence", subsequence,
                                  "A farm slice: only this subsequence (0-based) of the shot, its last key left to the "
                                  "next slice (the last slice writes it); ccap-merge joins the slices (docs/farm.md)")
                       ->check(ccap_tool::nonNegativeNumber());
    app.add_option("--frames", frames, "A farm slice: only frames FIRST-LAST (e.g. 1001-1006) of SOLVED.json's")
        ->excludes(subOpt);
    app.add_option("--merged", mergedPath, "With --mattes in a slice: the SNAPPED.json the slices will be merged into "
                                           "(the mattes name it as their source, ccap:source)");

    return ccap_tool::runTool(app, common, argc, argv, [&]() {
        params.weights = parseSnapWeights(weights);
        params.feature = parseSnapFeature(feature);
        params.side = parseSnapSide(side);
        params.subpixel = !noSubpixel;
        const OutlineSide outlineSide = parseOutlineSide(outline);
        params.engine = parseSnapEngine(engine);
        const auto snapper = Snapper::create(params);

        // Validate every input before writing anything.
        Solved solved = readSolvedFile(solvedPath);
        require(!solved.shotPath.empty(), solvedPath, "/shot", "the solve does not name its SHOT.json");
        const Shot shot = readShotFile(solved.shotPath);
        const Rig& rig = shot.rig;
        solved = readSolvedFile(solvedPath, shot);
        // A slice snaps the frames it owns of the solve's (docs/farm.md); a whole run all of them.
        Slice slice;
        slice.wholeFirst = solved.frames.begin()->first;
        slice.wholeLast = solved.frames.rbegin()->first;
        if (subsequence >= 0) {
            const Slice sub = subsequenceSlice(shot, subsequence);
            require(sub.firstFrame >= slice.wholeFirst && sub.lastFrame <= slice.wholeLast, "option", "--subsequence",
                    "subsequence " + std::to_string(subsequence) + " (" + std::to_string(sub.firstFrame) + ".." +
                        std::to_string(sub.lastFrame) + ") is not in " + solvedPath + "'s frames " +
                        std::to_string(slice.wholeFirst) + ".." + std::to_string(slice.wholeLast));
            Slice ofSolve = sub;  // the subsequence in the solve's frames: its last key is the solve's last frame or the next slice's
            ofSolve.wholeFirst = slice.wholeFirst;
            ofSolve.wholeLast = slice.wholeLast;
            const auto owned = ownedFrames(ofSolve);
            slice = frameSlice(owned.first, owned.second, slice.wholeFirst, slice.wholeLast);
            slice.subsequence = subsequence;
        } else if (!frames.empty()) {
            const auto [a, b] = parseFrameRange(frames);
            slice = frameSlice(a, b, slice.wholeFirst, slice.wholeLast);
        }
        require(mergedPath.empty() || slice.present, "option", "--merged", "only for a slice (--subsequence or --frames)");
        require(!slice.present || mattesDir.empty() || !mergedPath.empty(), "option", "--merged",
                "needed with --mattes in a slice: the mattes name the merged SNAPPED.json as their source");
        require(mergedPath.empty() || !ccap_tool::sameFile(mergedPath, outPath), "option", "--merged",
                "is the slice's own -o; name the file ccap-merge will write");
        if (!mergedPath.empty()) slice.merged = absolute(mergedPath);
        // The snap slice holds exactly the frames it owns.
        const int ownedFirst = slice.present ? slice.firstFrame : slice.wholeFirst;
        const int ownedLast = slice.present ? slice.lastFrame : slice.wholeLast;
        std::map<int, Positions> positions;
        for (const auto& [frame, sf] : solved.frames)
            if (frame >= ownedFirst && frame <= ownedLast) positions[frame] = sf.xy;
        const PlateSequence plates(shot.plates, ownedFirst, ownedLast, shot.colorSpace, shot.colorConfig);
        plates.checkAll();
        requirePlateSize(plates, shot.imageSize, shot.plates, "");
        const cv::Size size = shot.imageSize;

        std::vector<ccap_tool::NamedPath> inputs = {{"SOLVED.json", solvedPath}, {"SHOT.json", solved.shotPath}};
        std::vector<ccap_tool::NamedPath> outputs = {{"-o", outPath}};
        for (const auto& kv : positions) {
            const int f = kv.first;
            inputs.push_back({"plate", plates.framePath(f)});
            if (!mattesDir.empty()) outputs.push_back({"--mattes", frameFilePath(mattesDir, "matte", f, "exr")});
            if (!svgDir.empty()) outputs.push_back({"--svg", frameFilePath(svgDir, "snapped", f, "svg")});
            if (!overlayDir.empty()) outputs.push_back({"--overlay", framePngPath(overlayDir, "snap", f)});
        }
        ccap_tool::refuseOutputsOverInputs(outputs, inputs);
        for (const auto* dir : {&mattesDir, &overlayDir, &svgDir})
            if (!dir->empty()) ensureDirectory(*dir);
        // Mattes, SVGs, overlays and SNAPPED.json are one unit, SNAPPED.json renamed into place last.
        ccap_tool::prepareOutputFolder(outPath);
        OutputBatch batch;
        SnapOutputs sideOutputs;
        sideOutputs.mattes = mattesDir;
        sideOutputs.svg = svgDir;
        sideOutputs.overlay = overlayDir;
        sideOutputs.source = slice.present ? mergedPath : outPath;
        sideOutputs.supersample = supersample;
        sideOutputs.holdout = !noHoldout;
        sideOutputs.cryptomatte = !noCryptomatte;
        ccap_tool::Progress progress(common, "snap");
        Snapped out;
        out.frames = snapFrames(*snapper, rig, positions, [&](int frame) { return plates.readWorking(frame); },
                                snapOutputWriter(shot, plates, positions, sideOutputs), progress.callback(), outlineSide);

        out.solvedPath = absolute(solvedPath);
        out.shotPath = solved.shotPath;
        out.plates = shot.plates;
        out.imageSize = size;
        recordSnapOutputs(out, rig, params, outlineSide, sideOutputs);
        out.slice = slice;
        writeSnappedFile(outPath, out);
        batch.commit(outPath);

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
        return ccap_tool::kOk;
    });
}

// ccap-pretrack SHOT.json -o CENTERS.json --fields DIR [--overlay DIR]: the distance fields D_i and
// the rough part centres of every intermediate frame (paper section 2.2.1), editable before the solve.
#include <atomic>
#include <filesystem>
#include <map>
#include <sstream>

#include <opencv2/ccap.hpp>
#include <opencv2/ccap/edges.hpp>
#include <opencv2/ccap/merge.hpp>
#include <opencv2/ccap/pretrack.hpp>
#include <opencv2/core/utility.hpp>

#include "tool_common.hpp"

namespace fs = std::filesystem;
using namespace cv::ccap;

namespace {

std::string fmt(double v, int decimals = 1) {
    std::ostringstream s;
    s.setf(std::ios::fixed);
    s.precision(decimals);
    s << v;
    return s.str();
}

cv::Mat drawFrame(const PlateSequence& plates, const Shot& shot, const Centres& centres, int frame) {
    cv::Mat canvas = plates.readWorking(frame);
    const OverlayStyle style;
    const double lw = styleLineWidth(canvas, style), fs_ = styleFontScale(canvas, style);
    if (shot.isKey(frame)) {
        drawRig(canvas, shot.rig, shot.keyPositions.at(frame), style);
        drawTitle(canvas, "ccap-pretrack  key frame " + std::to_string(frame));
        return canvas;
    }
    const Positions interp = shot.interpolate(frame);
    const auto& pcs = centres.frames.at(frame);
    int flagged = 0, edited = 0;
    for (int j = 0; j < shot.rig.numParts(); ++j) {
        const auto& part = shot.rig.parts()[size_t(j)];
        const PartCentre& pc = pcs[size_t(j)];
        const cv::Scalar colour = partColour(j);
        std::vector<cv::Point2d> poly = partPolygon(part, interp);
        const cv::Point2d c0 = vertexMean(poly);
        // Thin: the linear interpolation; thick: the same polygon moved to the found centre.
        drawPolyline(canvas, poly, true, colour, std::max(1.0, lw * 0.5));
        std::vector<cv::Point2d> moved = poly;
        for (auto& p : moved) p += pc.xy - c0;
        drawPolyline(canvas, moved, true, colour, lw);
        const bool fromFirst = pc.fromKey == shot.subsequenceOf(frame).firstKey;
        drawMarker(canvas, pc.xy, fromFirst ? Marker::Circle : Marker::Square, colour, 5 * lw, lw);
        drawMarker(canvas, pc.xy, Marker::Dot, colour, lw, lw);
        std::string label = part.name.empty() ? std::to_string(j) : part.name;
        label += fromFirst ? " <" + std::to_string(pc.fromKey) : " >" + std::to_string(pc.fromKey);
        if (pc.flagged) {
            drawMarker(canvas, pc.xy, Marker::Diamond, cv::Scalar(0, 0, 255), 9 * lw, lw);
            label += " ? " + fmt(pc.confidence, 2);
            ++flagged;
        }
        if (isEdited(pc)) {
            drawMarker(canvas, pc.xy, Marker::Cross, cv::Scalar(255, 255, 255), 7 * lw, lw);
            if (cv::norm(pc.xy - pc.pretracked) > 0.5)
                drawMarker(canvas, pc.pretracked, Marker::Cross, cv::Scalar(128, 128, 128), 4 * lw, lw * 0.5);
            label += " edited";
            ++edited;
        }
        drawLabel(canvas, label, pc.xy + cv::Point2d(6 * lw, -6 * lw), colour, fs_ * 0.8);
    }
    drawTitle(canvas, "ccap-pretrack " + centres.mode + "  frame " + std::to_string(frame) +
                          "  circle: from first key, square: from last key, red diamond: flagged (" +
                          std::to_string(flagged) + ")" + (edited ? ", white cross: edited (" + std::to_string(edited) + ")" : ""));
    return canvas;
}

/** Per frame the plate with the interpolated polygons and the found centres, and a contact sheet per subsequence:
the frames of @p slice (a whole run: the shot), each frame's PNG only where the slice owns it (ownedFrames). */
void writeOverlays(const PlateSequence& plates, const Shot& shot, const Centres& centres, const std::string& overlayDir,
                   const Slice& slice, const ccap_tool::CommonOptions& common) {
    ccap_tool::Progress progress(common, "overlay");
    const int first = slice.present ? slice.firstFrame : shot.firstFrame;
    const int n = (slice.present ? slice.lastFrame : shot.lastFrame) - first + 1;
    const auto owned = ownedFrames(slice);
    std::vector<cv::Mat> images(static_cast<size_t>(n));
    std::atomic<int> done{0};
    cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& r) {
        for (int i = r.start; i < r.end; ++i) {
            const int frame = first + i;
            images[size_t(i)] = drawFrame(plates, shot, centres, frame);
            if (frame >= owned.first && frame <= owned.second)
                writeImageAtomic(framePngPath(overlayDir, "pretrack", frame), images[size_t(i)]);
            progress.report(++done, n, "frame " + std::to_string(frame));
        }
    });
    for (const auto& sub : shot.subsequences()) {
        if (sub.firstKey < first || sub.lastKey >= first + n) continue;
        std::vector<cv::Mat> sheet;
        std::vector<std::string> captions;
        for (int f = sub.firstKey; f <= sub.lastKey; ++f) {
            sheet.push_back(images[size_t(f - first)]);
            std::string cap = std::to_string(f);
            if (shot.isKey(f)) cap += " key";
            else {
                int nf = 0;
                for (const auto& pc : centres.frames.at(f)) nf += pc.flagged;
                if (nf) cap += "  " + std::to_string(nf) + " flagged";
            }
            captions.push_back(cap);
        }
        writeImageAtomic((fs::path(overlayDir) / ("pretrack.sheet." + std::to_string(sub.firstKey) + "-" +
                                                  std::to_string(sub.lastKey) + ".png"))
                             .string(),
                         contactSheet(sheet, captions, 4, 480));
    }
}

//! The existing CENTERS.json at @p path, whose edits a re-run keeps; false when there is none.
bool readPreviousEdits(const std::string& path, const Shot& shot, Centres& previous) {
    std::error_code ec;
    if (!fs::exists(path, ec)) return false;
    try {
        previous = readCentresFile(path);
    } catch (const InputError& e) {
        throw InputError(e.file(), e.where(), e.message() + " (existing output; --overwrite-edits replaces it)");
    }
    std::vector<std::string> names;
    for (const auto& p : shot.rig.parts()) names.push_back(p.name);
    require(previous.partNames == names, path, "/parts", "existing output was made for other parts; --overwrite-edits replaces it");
    return true;
}

}  // namespace

int main(int argc, char** argv) {
    ccap_tool::keepFreedMemoryForReuse();
    CLI::App app("Distance fields of the frames' edges and rough part centres for every intermediate frame "
                 "(CENTERS.json, editable before ccap-solve).",
                 "ccap-pretrack");
    ccap_tool::CommonOptions common;
    std::string shotPath, outPath, fieldsDir, overlayDir, mode = "robust", prefilter;
    PretrackParams pp;
    EdgeParams ep;
    bool writeEdges = false, overwriteEdits = false;
    prefilter = prefilterName(ep.prefilter);
    app.add_option("shot", shotPath, "SHOT.json (from ccap-label)")->required();
    app.add_option("-o,--output", outPath, "CENTERS.json to write (its edited centres are kept on re-run)")->required();
    app.add_option("--fields", fieldsDir, "Folder for the distance fields distance.FRAME.exr")->required();
    app.add_option("--overlay", overlayDir, "Write pretrack.FRAME.png per frame and a contact sheet per subsequence");
    app.add_option("--mode", mode, "Centre search: robust (default: propagation from both keys, pyramid, rig order, "
                                   "reconciliation) or paper (one window around the interpolated centre)")
        ->check(CLI::IsMember({"robust", "paper"}));
    app.add_option("--window", pp.window, "Search window side in px (0: paper's 100 px scaled with plate height / 480)")
        ->check(ccap_tool::nonNegativeNumber());
    app.add_option("--prefilter", prefilter, "Noise filter before Canny: meanshift (paper), meanshift-pyramid, bilateral, none")
        ->check(CLI::IsMember({"meanshift", "meanshift-pyramid", "bilateral", "none"}))
        ->capture_default_str();
    app.add_option("--sp", ep.spatialRadius, "Mean shift spatial radius")->capture_default_str();
    app.add_option("--sr", ep.colorRadius, "Mean shift colour radius")->capture_default_str();
    app.add_option("--meanshift-levels", ep.meanShiftLevels,
                   "pyrMeanShiftFiltering maxLevel (0: mean shift at full resolution everywhere, ~4x slower)")
        ->check(CLI::Range(0, 4))
        ->capture_default_str();
    app.add_option("--canny-low", ep.cannyLow, "Canny low threshold")->capture_default_str();
    app.add_option("--canny-high", ep.cannyHigh, "Canny high threshold")->capture_default_str();
    app.add_flag("--edges", writeEdges, "Also write the edge maps edges.FRAME.png into the fields folder");
    app.add_flag("--overwrite-edits", overwriteEdits, "Replace centres a person edited in an existing CENTERS.json");
    int subsequence = -1;
    app.add_option("--subsequence", subsequence,
                   "A farm slice: only this subsequence (0-based): its centres, and the fields and overlays of its frames "
                   "but its last key (the next slice's first; the last slice writes it); ccap-merge joins the slices' "
                   "CENTERS.json (docs/farm.md)")
        ->check(ccap_tool::nonNegativeNumber());
    std::vector<std::string> settings;
    app.add_option("--set", settings, "NAME=VALUE: set a search parameter by its CENTERS.json name (e.g. "
                                      "child_weight=0.3; repeatable; docs/pretrack.md lists them)");

    return ccap_tool::runTool(app, common, argc, argv, [&]() {
        pp.mode = parseSearchMode(mode);
        ccap_tool::applySettings(settings, [&](const std::string& name, const std::string& value) { pp.set(name, value); });
        ep.prefilter = parsePrefilter(prefilter);
        const Shot shot = readShotFile(shotPath);
        PlateSequence plates(shot.plates, shot.firstFrame, shot.lastFrame, shot.colorSpace, shot.colorConfig);
        plates.checkAll();
        requirePlateSize(plates, shot.imageSize, shotPath, "/image");
        Slice slice;
        slice.wholeFirst = shot.firstFrame;
        slice.wholeLast = shot.lastFrame;
        if (subsequence >= 0) slice = subsequenceSlice(shot, subsequence);
        const auto [ownedFirst, ownedLast] = ownedFrames(slice);

        std::vector<ccap_tool::NamedPath> inputs = {{"SHOT.json", shotPath}};
        for (int f = shot.firstFrame; f <= shot.lastFrame; ++f) inputs.push_back({"plate", plates.framePath(f)});
        std::vector<ccap_tool::NamedPath> outputs = {{"-o", outPath}};
        for (int f = ownedFirst; f <= ownedLast; ++f) {
            outputs.push_back({"--fields", distanceFieldPath(fieldsDir, f)});
            if (writeEdges) outputs.push_back({"--edges", edgeMapPath(fieldsDir, f)});
            if (!overlayDir.empty()) outputs.push_back({"--overlay", framePngPath(overlayDir, "pretrack", f)});
        }
        ccap_tool::refuseOutputsOverInputs(outputs, inputs);
        // Edits in an existing output are read (and its problems reported) before anything is written.
        Centres previous;
        const bool havePrevious = !overwriteEdits && readPreviousEdits(outPath, shot, previous);
        ensureDirectory(fieldsDir);
        if (!overlayDir.empty()) ensureDirectory(overlayDir);
        // Fields, overlays and CENTERS.json are one unit: all renamed into place at the end, CENTERS.json last.
        ccap_tool::prepareOutputFolder(outPath);
        OutputBatch batch;

        {
            ccap_tool::Progress progress(common, "fields");
            const PlateSequence owned(shot.plates, ownedFirst, ownedLast, shot.colorSpace, shot.colorConfig);
            writeDistanceFields(owned, ep, fieldsDir, writeEdges, progress.callback());
        }

        Centres centres;
        {
            ccap_tool::Progress progress(common, "centres");
            centres = pretrackShot(shot, [&](int f) { return plates.readWorking(f); }, pp, progress.callback(), subsequence);
        }
        centres.slice = slice;
        centres.shotPath = fs::absolute(shotPath).lexically_normal().string();
        centres.fieldsDir = fs::absolute(fieldsDir).lexically_normal().string();
        Json params = centres.parameters;
        params["edges"] = Json::object();
        for (const auto& kv : edgeParamsMetadata(ep)) params["edges"][kv.first.substr(5)] = kv.second;
        centres.parameters = params;
        int kept = 0, dropped = 0;
        if (havePrevious) {
            kept = keepEdits(centres, previous);
            for (const auto& [frame, pcs] : previous.frames)
                for (const auto& pc : pcs)
                    if (isEdited(pc) && !centres.frames.count(frame)) ++dropped;
        }
        writeCentresFile(outPath, centres);

        int total = 0, flagged = 0;
        for (const auto& kv : centres.frames)
            for (const auto& pc : kv.second) {
                ++total;
                flagged += pc.flagged;
            }
        ccap_tool::info(common, std::to_string(total) + " centres on " + std::to_string(centres.frames.size()) +
                                    " intermediate frames (" + centres.mode + "), " + std::to_string(flagged) +
                                    " flagged for review; fields in " + fieldsDir +
                                    (pp.mode == SearchMode::Improved ? (shot.keyLayers.empty() ? "; no layers in the shot" : "; layers from the shot") : ""));
        if (havePrevious)
            ccap_tool::info(common, "kept " + std::to_string(kept) + " edited centre" + (kept == 1 ? "" : "s") +
                                        " from " + outPath + (dropped ? "; dropped " + std::to_string(dropped) +
                                                                            " on frames that are no longer intermediate"
                                                                      : ""));

        if (!overlayDir.empty()) writeOverlays(plates, shot, centres, overlayDir, slice, common);
        batch.commit(outPath);
        if (!overlayDir.empty()) ccap_tool::info(common, "overlays in " + overlayDir);
        return ccap_tool::kOk;
    });
}

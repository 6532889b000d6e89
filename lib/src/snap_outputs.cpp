// The snap stage's side outputs per frame (mattes, SVG, overlays) and SNAPPED.json's record of them:
// one implementation for ccap-snap and the Python module.
#include <opencv2/ccap/snap.hpp>

#include <filesystem>

#include <opencv2/ccap/mattes.hpp>
#include <opencv2/ccap/render.hpp>
#include <opencv2/ccap/sequence.hpp>
#include <opencv2/ccap/svg.hpp>

namespace fs = std::filesystem;

namespace cv {
namespace ccap {

namespace {

std::string absolutePath(const std::string& p) { return fs::absolute(p).lexically_normal().string(); }

std::vector<std::string> partNamesOf(const Rig& rig) {
    std::vector<std::string> names;
    for (const auto& p : rig.parts()) names.push_back(p.name);
    return names;
}

}  // namespace

std::string frameFilePath(const std::string& dir, const std::string& stem, int frame, const std::string& ext) {
    return (fs::path(dir) / cv::format("%s.%04d.%s", stem.c_str(), frame, ext.c_str())).string();
}

std::function<void(int, const SnappedFrame&, const cv::Mat&)> snapOutputWriter(const Shot& shot,
                                                                               const PlateSequence& plates,
                                                                               const std::map<int, Positions>& positions,
                                                                               const SnapOutputs& out) {
    const std::vector<std::string> partNames = partNamesOf(shot.rig);
    const std::vector<std::string> channels = matteChannelNames(shot.rig);
    Json channelOf = Json::object();
    for (int p = 0; p < shot.rig.numParts(); ++p) channelOf[partNames[size_t(p)]] = channels[size_t(p) + 1];
    MatteFileOptions matteOptions;
    matteOptions.cryptomatteRanks = out.cryptomatte ? 6 : 0;
    matteOptions.metadata = {
        {"ccap:source", out.mattes.empty() ? std::string()
                                           : fs::path(absolutePath(out.source)).lexically_relative(absolutePath(out.mattes)).string()},
        {"ccap:holdout", out.holdout ? "layers" : "none"},
        {"ccap:channels", channelOf.dump()}};
    const cv::Size size = shot.imageSize;
    return [&shot, &plates, &positions, out, partNames, matteOptions, size](int frame, const SnappedFrame& f,
                                                                            const cv::Mat& image) {
        const Rig& rig = shot.rig;
        if (!out.mattes.empty()) {
            const std::vector<int> order = partsBackToFront(shot, frame);
            const FrameMattes heldOut = computeMattes(f.outlines, size, out.supersample, &order);
            MatteFileOptions o = matteOptions;
            o.metadata["ccap:frame"] = std::to_string(frame);
            writeMatteFile(frameFilePath(out.mattes, "matte", frame, "exr"), rig,
                           out.holdout ? heldOut : computeMattes(f.outlines, size, out.supersample), heldOut, size, o);
        }
        if (!out.svg.empty()) {
            SvgWriteOptions opt;
            opt.plateHref = fs::relative(fs::absolute(plates.framePath(frame)), fs::absolute(out.svg)).string();
            opt.title = "frame " + std::to_string(frame);
            writeSvgFile(frameFilePath(out.svg, "snapped", frame, "svg"), partNames, f.outlines, size, opt);
        }
        if (!out.overlay.empty())
            writeImageAtomic(framePngPath(out.overlay, "snap", frame),
                             snapOverlay(image, rig, positions.at(frame), f, "frame " + std::to_string(frame)));
    };
}

void recordSnapOutputs(Snapped& snapped, const Rig& rig, const SnapParams& params, OutlineSide side,
                       const SnapOutputs& out) {
    snapped.options = params.write();
    snapped.options["outline"] = outlineSideName(side);
    snapped.options["supersample"] = out.supersample;
    snapped.options["holdout"] = out.holdout;
    snapped.options["cryptomatte"] = out.cryptomatte;
    snapped.partNames = partNamesOf(rig);
    snapped.segments.clear();
    for (const auto& s : rig.segments()) snapped.segments.push_back({s.a, s.b});
    snapped.mattes = out.mattes.empty() ? "" : absolutePath((fs::path(out.mattes) / "matte.####.exr").string());
    snapped.svg = out.svg.empty() ? "" : absolutePath((fs::path(out.svg) / "snapped.####.svg").string());
    snapped.overlay = out.overlay.empty() ? "" : absolutePath((fs::path(out.overlay) / "snap.####.png").string());
}

}  // namespace ccap
}  // namespace cv

// ccap-synth: writes a synthetic cartoon shot with exact ground truth (docs/synth.md).
#include <cstdio>
#include <filesystem>
#include <iostream>

#include <opencv2/imgproc.hpp>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/render.hpp>
#include <opencv2/ccap/sequence.hpp>
#include <opencv2/ccap/synth.hpp>

#include "tool_common.hpp"

namespace {

//! The plate with the true polygons, the drawn curves (hidden stretches dashed) and part centres.
cv::Mat truthOverlay(const cv::Mat& plate, const cv::ccap::GroundTruth& gt, const cv::ccap::GroundTruthFrame& f) {
    cv::Mat canvas = plate.clone();
    cv::ccap::OverlayStyle style;
    style.pointIndices = false;
    style.partNames = false;
    const double w = std::max(1.0, canvas.rows / 540.0);
    style.lineWidth = w;
    cv::ccap::drawRig(canvas, gt.rig, f.points, style);
    const auto& segs = gt.rig.segments();
    for (size_t s = 0; s < segs.size(); ++s) {
        const auto& c = f.curves[s];
        for (size_t i = 0; i + 1 < c.size(); ++i) {
            const bool vis = f.visible[s][i] == '1';
            if (!vis && (i / 3) % 2) continue;
            cv::ccap::drawPolyline(canvas, {c[i], c[i + 1]}, false, vis ? cv::Scalar(0, 255, 255) : cv::Scalar(255, 0, 255), w);
        }
    }
    for (int p = 0; p < gt.rig.numParts(); ++p)
        cv::ccap::drawMarker(canvas, f.centres[static_cast<size_t>(p)], cv::ccap::Marker::Cross,
                             cv::ccap::partColour(p), 5 * w, w);
    cv::ccap::drawTitle(canvas, "frame " + std::to_string(f.frame) + " ground truth: polygon (part colours), drawn curve "
                                "(yellow; hidden: magenta dashes), centres (+)");
    return canvas;
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"Writes a synthetic cel-cartoon shot with exact ground truth: DIR/plates/shot.####.png, "
                 "DIR/rig.json (keys = true positions) and DIR/groundtruth.json.",
                 "ccap-synth"};
    ccap_tool::CommonOptions common;
    std::string out, preset, format = "png", overlayDir, motion, character;
    bool listPresets = false;
    cv::ccap::SynthParams cli;
    std::vector<int> keys;
    app.add_option("-o,--output", out, "Output folder")->required();
    app.add_option("--preset", preset, "Preset: easy, fast, occlusion, clutter, noisy, nonhuman, large, sample");
    auto* oW = app.add_option("--width", cli.width, "Image width (default 960)");
    auto* oH = app.add_option("--height", cli.height, "Image height (default 540)");
    auto* oN = app.add_option("--frames", cli.frames, "Number of frames (default 12)");
    auto* oF = app.add_option("--first-frame", cli.firstFrame, "First frame number (default 1001)");
    auto* oS = app.add_option("--seed", cli.seed, "Random seed (default 1)");
    auto* oC = app.add_option("--character", character, "human or quadruped");
    auto* oM = app.add_option("--motion", motion, "walk, jump, dance (human); gallop (quadruped); auto");
    auto* oSp = app.add_option("--speed", cli.speed, "Motion scale (default 1)");
    auto* oK = app.add_option("--keys", keys, "Key frames (absolute numbers, first and last included)")->delimiter(',');
    auto* oMid = app.add_flag("--middle-key", cli.middleKey, "Keys: first, middle and last frame");
    auto* oD = app.add_option("--detail", cli.detail, "Control-point density 0..3 (default 1)");
    auto* oCs = app.add_option("--character-scale", cli.characterScale, "Character size factor (default 1)");
    auto* oCl = app.add_option("--clutter", cli.clutter, "Background clutter 0..1");
    auto* oG = app.add_option("--grain", cli.grain, "Scan grain, std dev in 8-bit levels");
    auto* oB = app.add_option("--blur", cli.blur, "Scan blur sigma, px at 540 lines");
    auto* oT = app.add_option("--tint", cli.paperTint, "Paper yellowing 0..1");
    auto* oJ = app.add_option("--jpeg", cli.jpegQuality, "JPEG round trip at this quality (0: off)");
    auto* oI = app.add_option("--ink-width", cli.inkWidth, "Widest ink line in px (0: 3 px at 540 lines)");
    auto* oBu = app.add_option("--bulge", cli.bulge, "Scale of the curve bulge (default 1)");
    auto* oSq = app.add_option("--squash", cli.squash, "Scale of squash and stretch (default 1)");
    auto* oSh = app.add_option("--shading", cli.shading, "Cel shadows inside parts 0..1 (default 0)");
    app.add_option("--format", format, "Plate format: png (8-bit sRGB) or exr (float, scene-linear)")
        ->check(CLI::IsMember({"png", "exr"}));
    app.add_option("--overlay", overlayDir, "Also write the ground truth drawn on each plate, and a contact sheet");
    app.add_flag("--list-presets", listPresets, "Print the preset names and exit");

    return ccap_tool::runTool(app, common, argc, argv, [&]() {
        if (listPresets) {
            for (const auto& n : cv::ccap::synthPresetNames()) std::cout << n << "\n";
            return 0;
        }
        cv::ccap::SynthParams p = preset.empty() ? cv::ccap::SynthParams() : cv::ccap::synthPreset(preset);
        // Explicit flags override the preset.
        if (*oW) p.width = cli.width;
        if (*oH) p.height = cli.height;
        if (*oN) p.frames = cli.frames;
        if (*oF) p.firstFrame = cli.firstFrame;
        if (*oS) p.seed = cli.seed;
        if (*oC) p.character = character;
        if (*oM) p.motion = motion;
        if (*oC && !*oM) p.motion = "auto";
        if (*oSp) p.speed = cli.speed;
        if (*oK) p.keys = keys;
        if (*oMid) p.middleKey = cli.middleKey;
        if (*oD) p.detail = cli.detail;
        if (*oCs) p.characterScale = cli.characterScale;
        if (*oCl) p.clutter = cli.clutter;
        if (*oG) p.grain = cli.grain;
        if (*oB) p.blur = cli.blur;
        if (*oT) p.paperTint = cli.paperTint;
        if (*oJ) p.jpegQuality = cli.jpegQuality;
        if (*oI) p.inkWidth = cli.inkWidth;
        if (*oBu) p.bulge = cli.bulge;
        if (*oSq) p.squash = cli.squash;
        if (*oSh) p.shading = cli.shading;
        cv::ccap::validateSynthParams(p);
        // Refuse unusable output folders before spending time on rendering.
        for (const std::string& d : {out, overlayDir}) {
            std::error_code ec;
            if (!d.empty() && std::filesystem::exists(d, ec) && !std::filesystem::is_directory(d, ec))
                throw cv::ccap::InputError(d, "", "exists and is not a folder");
        }

        ccap_tool::Progress render(common, "render");
        const cv::ccap::SynthShot shot = cv::ccap::generateShot(p, render.callback());
        ccap_tool::Progress write(common, "write");
        cv::ccap::SynthWriteOptions wo;
        wo.format = format;
        cv::ccap::writeSynthShot(shot, out, wo, write.callback());

        if (!overlayDir.empty()) {
            cv::ccap::ensureDirectory(overlayDir);
            std::vector<cv::Mat> sheet;
            std::vector<std::string> captions;
            for (size_t i = 0; i < shot.plates.size(); ++i) {
                const auto& f = shot.truth.frames[i];
                cv::Mat ov = truthOverlay(shot.plates[i], shot.truth, f);
                cv::ccap::writeImageAtomic(cv::ccap::framePngPath(overlayDir, "truth", f.frame), ov);
                sheet.push_back(shot.plates[i]);
                captions.push_back(std::to_string(f.frame));
            }
            cv::ccap::writeImageAtomic((std::filesystem::path(overlayDir) / "plates_sheet.png").string(),
                                       cv::ccap::contactSheet(sheet, captions, 4, 320));
        }

        const cv::ccap::MotionStats m = cv::ccap::motionStats(shot.truth);
        char line[512];
        std::snprintf(line, sizeof line,
                      "%s: %d frames %dx%d, %d parts, %d points (%d on intermediate frames), %zu segments, keys %zu; "
                      "step mean %.1f median %.1f p95 %.1f max %.1f px; linear-interpolation error mean %.1f max %.1f px; "
                      "curve off chord %.2f px; amplitude %.2f",
                      out.c_str(), p.frames, p.width, p.height, shot.rig.numParts(), m.points, m.intermediatePoints,
                      shot.rig.segments().size(), shot.truth.keys.size(), m.meanStep, m.medianStep, m.p95Step,
                      m.maxStep, m.linearMean, m.linearMax, m.curveMeanOffset,
                      shot.truth.generator.value("amplitude", 1.0));
        ccap_tool::info(common, line);
        return 0;
    });
}

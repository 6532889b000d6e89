// ccap-label RIG.json -o SHOT.json [--overlay DIR]: validates the user's key-frame labels and
// normalises them into SHOT.json (paper section 2.1).
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <unistd.h>

#include <opencv2/ccap.hpp>

#include "tool_common.hpp"

namespace fs = std::filesystem;
using namespace cv::ccap;

namespace {
// The SVGs give topology and key positions; the RIG.json header gives plates, frames and keys.
RigLabels labelsFromSvg(const RigLabels& header, const std::vector<std::pair<int, std::string>>& svgs, double tolerance,
                        bool layers) {
    RigLabels labels = rigFromSvg(svgs, tolerance, layers);
    labels.plates = header.plates;
    labels.firstFrame = header.firstFrame;
    labels.lastFrame = header.lastFrame;
    labels.keys = header.keys;
    labels.path = header.path;
    return labels;
}
// A path as a Make word: spaces, '#', ':' escaped, '$' doubled.
std::string makeWord(const std::string& path) {
    std::string out;
    for (char c : path) {
        if (c == '$')
            out += "$$";
        else {
            if (c == ' ' || c == '#' || c == ':') out += '\\';
            out += c;
        }
    }
    return out;
}

// Make fragment for plugins/make/ccap.mk: the files SHOT.json was made from, and the shot's frames
// spelled as the tools number their per-frame outputs (%04d). Written atomically.
void writeMakeDepfile(const std::string& path, const std::string& target, const std::vector<std::string>& inputs,
                      int firstFrame, int lastFrame) {
    std::ostringstream text;
    text << "# written by ccap-label --depfile\n" << makeWord(target) << ":";
    for (const auto& in : inputs) text << " \\\n  " << makeWord(in);
    text << "\nCCAP_FRAMES :=";
    for (int f = firstFrame; f <= lastFrame; ++f) text << ' ' << cv::format("%04d", f);
    text << "\n";
    const fs::path target_(path);
    if (target_.has_parent_path()) ensureDirectory(target_.parent_path().string());
    const std::string temp = path + ".ccaptmp" + std::to_string(::getpid());
    {
        std::ofstream out(temp, std::ios::binary);
        out << text.str();
        if (!out.flush()) throw std::runtime_error("cannot write " + path);
    }
    std::error_code ec;
    fs::rename(temp, path, ec);
    if (ec) {
        fs::remove(temp, ec);
        throw std::runtime_error("cannot rename into " + path + ": " + ec.message());
    }
}
}  // namespace

int main(int argc, char** argv) {
    CLI::App app("Validate key-frame labels (RIG.json) and write the normalised SHOT.json.", "ccap-label");
    ccap_tool::CommonOptions common;
    std::string rigPath, shotPath, overlayDir, colorSpace = "auto", colorConfig, writeRig, depfile;
    std::vector<std::string> svgArgs;
    double mergeTolerance = 2.0;
    bool svgLayers = false;
    app.add_option("rig", rigPath, "RIG.json: the key-frame labels")->required();
    app.add_option("-o,--output", shotPath, "SHOT.json to write")->required();
    app.add_option("--overlay", overlayDir, "Write one PNG per key frame with the labels drawn on the plate");
    app.add_option("--plate-colorspace", colorSpace,
                   "Colour space of the plates: auto (EXR/HDR linear, others sRGB), sRGB, linear, or an OCIO name");
    app.add_option("--colorconfig", colorConfig, "OCIO config file for --plate-colorspace names (default: $OCIO, else "
                                                 "OpenImageIO's built-in spaces); recorded in SHOT.json for the later stages");
    app.add_option("--depfile", depfile,
                   "Also write FILE: a Make rule making SHOT.json depend on RIG.json (and the key SVGs) and every plate, "
                   "and CCAP_FRAMES := the shot's frames as the tools number their outputs (plugins/make/ccap.mk uses it)");
    app.add_option("--from-svg", svgArgs,
                   "FRAME=FILE.svg: take the key-frame labels of FRAME from an SVG (one closed path or polygon per part, "
                   "id = part name); repeat per key frame. RIG.json then needs only plates, frames and keys")
        ->type_name("FRAME=SVG");
    app.add_option("--merge-tolerance", mergeTolerance, "SVG import: vertices of different parts closer than this (px) are one point")
        ->check(ccap_tool::nonNegativeNumber());
    app.add_option("--write-rig", writeRig, "SVG import: also write the merged labels as a RIG.json");
    app.add_flag("--svg-layers", svgLayers,
                 "SVG import: each key's shape order is the parts' depth order (later shapes nearer; SHOT.json \"layers\")");

    return ccap_tool::runTool(app, common, argc, argv, [&]() {
        RigLabels labels;
        if (svgArgs.empty()) {
            labels = readRigFile(rigPath);
        } else {
            std::vector<std::pair<int, std::string>> svgs;
            for (const auto& arg : svgArgs) {
                const auto eq = arg.find('=');
                require(eq != std::string::npos && eq > 0, "--from-svg", arg, "expected FRAME=FILE.svg");
                int frame = 0;
                try {
                    frame = std::stoi(arg.substr(0, eq));
                } catch (const std::exception&) {
                    throw InputError("--from-svg", arg, "frame is not a number");
                }
                svgs.emplace_back(frame, resolveRelativeTo("./", arg.substr(eq + 1)));
            }
            labels = labelsFromSvg(readRigHeader(rigPath), svgs, mergeTolerance, svgLayers);
        }
        const std::string platesAbs = resolveRelativeTo(rigPath, labels.plates);
        require(hasFrameToken(platesAbs), rigPath, "/plates",
                "pattern '" + labels.plates + "' has no frame token (#, ####, @, %04d, $F4; docs/formats.md)");
        const std::string configAbs = colorConfig.empty() ? "" : fs::absolute(colorConfig).lexically_normal().string();
        PlateSequence plates(platesAbs, labels.firstFrame, labels.lastFrame, colorSpace, configAbs);
        plates.checkAll();  // the colour space too: refused before anything is written, overlays or not
        Shot shot = makeShot(labels, platesAbs, plates.size(), colorSpace);
        shot.colorConfig = configAbs;
        // The key plates are the ones a person labelled: they must decode (in the given colour space),
        // not only have a header.
        std::map<int, cv::Mat> keyPlates;
        for (int k : shot.keys) keyPlates[k] = plates.readWorking(k);

        std::vector<ccap_tool::NamedPath> inputs = {{"RIG.json", rigPath}};
        for (const auto& arg : svgArgs) inputs.push_back({"--from-svg", arg.substr(arg.find('=') + 1)});
        for (int f = shot.firstFrame; f <= shot.lastFrame; ++f) inputs.push_back({"plate", plates.framePath(f)});
        std::vector<ccap_tool::NamedPath> outputs = {{"-o", shotPath}, {"--write-rig", writeRig}};
        if (!overlayDir.empty()) {
            for (int k : shot.keys) outputs.push_back({"--overlay", framePngPath(overlayDir, "label", k)});
            outputs.push_back({"--overlay", (fs::path(overlayDir) / "label.keys.png").string()});
        }
        ccap_tool::refuseOutputsOverInputs(outputs, inputs);

        // Everything is validated; only now is anything written, and all of it at once at the end.
        ccap_tool::prepareOutputFolder(shotPath);
        if (!writeRig.empty()) ccap_tool::prepareOutputFolder(writeRig);
        OutputBatch batch;
        if (!writeRig.empty()) writeJsonAtomic(writeRig, rigToJson(labels));
        writeShotFile(shotPath, shot);
        if (!depfile.empty()) {
            std::vector<std::string> prerequisites{rigPath};
            for (const auto& arg : svgArgs) prerequisites.push_back(arg.substr(arg.find('=') + 1));
            if (!configAbs.empty()) prerequisites.push_back(colorConfig);
            for (int f = shot.firstFrame; f <= shot.lastFrame; ++f) prerequisites.push_back(plates.framePath(f));
            writeMakeDepfile(depfile, shotPath, prerequisites, shot.firstFrame, shot.lastFrame);
        }

        std::ostringstream summary;
        summary << shot.rig.numParts() << " parts, " << shot.rig.numPoints() << " points, " << shot.rig.segments().size()
                << " segments; frames " << shot.firstFrame << ".." << shot.lastFrame << " (" << shot.numFrames()
                << "), " << shot.keys.size() << " keys, " << shot.subsequences().size() << " subsequences; plates "
                << shot.imageSize.width << "x" << shot.imageSize.height
                << (shot.keyLayers.empty() ? "; no layers" : "; layers on every key");
        ccap_tool::info(common, summary.str());
        for (const auto& s : shot.subsequences())
            ccap_tool::info(common, "  subsequence " + std::to_string(s.index) + ": " + std::to_string(s.firstKey) +
                                        ".." + std::to_string(s.lastKey) + " (" + std::to_string(s.numFrames() - 2) +
                                        " intermediate frames)");

        if (!overlayDir.empty()) {
            ensureDirectory(overlayDir);
            ccap_tool::Progress progress(common, "overlay");
            std::vector<cv::Mat> sheet;
            std::vector<std::string> captions;
            int done = 0;
            for (int k : shot.keys) {
                cv::Mat canvas = keyPlates.at(k).clone();
                drawRig(canvas, shot.rig, shot.keyPositions.at(k));
                drawTitle(canvas, "ccap-label  key frame " + std::to_string(k) +
                                      (labels.positions.count(k) ? "" : "  (copied from previous key)"));
                writeImageAtomic(framePngPath(overlayDir, "label", k), canvas);
                sheet.push_back(canvas);
                captions.push_back("key " + std::to_string(k));
                progress.report(++done, static_cast<int>(shot.keys.size()), "frame " + std::to_string(k));
            }
            writeImageAtomic((fs::path(overlayDir) / "label.keys.png").string(), contactSheet(sheet, captions, 4, 480));
        }
        batch.commit(shotPath);
        if (!overlayDir.empty()) ccap_tool::info(common, "overlays in " + overlayDir);
        return ccap_tool::kOk;
    });
}

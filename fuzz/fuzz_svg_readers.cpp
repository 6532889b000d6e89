// libFuzzer target: the SVG readers on arbitrary bytes, as ccap-label --from-svg uses them (the
// shapes, then the rig built from two key-frame SVGs (the same file twice), then the shot). A reader may
// refuse its input only with cv::ccap::InputError (exit 2 in the tools); any other exception, a
// crash or a sanitizer report is a finding.
#include <cstdint>
#include <string>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/shot.hpp>
#include <opencv2/ccap/svg.hpp>

#include "temp_input.hpp"

using namespace cv::ccap;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string text(reinterpret_cast<const char*>(data), size);
    try {
        parseSvgShapes(text, "fuzz.svg");
    } catch (const InputError&) {
        return 0;  // rigFromSvg reads the same text the same way
    }
    const TempInput file(data, size, ".svg");
    const std::string& path = file.path();
    try {
        RigLabels labels = rigFromSvg({{1001, path}, {1004, path}}, 2.0, true);
        // What ccap-label does next with the SVG labels.
        labels.plates = "plates/p.####.png";
        makeShot(labels, labels.plates, {4096, 4096});
    } catch (const InputError&) {
    }
    return 0;
}

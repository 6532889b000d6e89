// libFuzzer target: the image path of the tools on arbitrary bytes, written to a plate / distance
// field file: PlateSequence::checkAll (every header checked against ccap's limits before any pixel
// is allocated, ccap-label/pretrack/solve/snap), then, for headers of modest size, the decode
// (readWorking, readDistanceField as ccap-solve reads a field). The file is named .png or .exr by
// its magic (anything else .png: OpenImageIO then tries every format it has). A reader may refuse
// only with cv::ccap::InputError (exit 2 in the tools); anything else is a finding.
#include <cstdint>
#include <cstring>
#include <string>

#include <OpenImageIO/imageio.h>

#include <opencv2/ccap/edges.hpp>
#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/sequence.hpp>

#include "temp_input.hpp"

using namespace cv::ccap;

namespace {

// Decoding allocates up to the documented limits (gigabytes at 16384x8192); the fuzzer decodes
// only images whose data and display windows are small, so that every input stays fast. The
// header checks see every size.
constexpr long long kFuzzDecodePixels = 1ll << 20;

bool smallEnoughToDecode(const std::string& path) {
    auto in = OIIO::ImageInput::open(path);
    if (!in) return false;
    const OIIO::ImageSpec& s = in->spec();
    return static_cast<long long>(s.width) * s.height * s.nchannels <= kFuzzDecodePixels &&
           static_cast<long long>(s.full_width) * s.full_height <= kFuzzDecodePixels;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
    silenceLibraryLogging();
    // One thread: the fuzzer runs -j1 on a shared machine, and thread pools cost more than these tiny reads.
    cv::setNumThreads(0);
    OIIO::attribute("threads", 1);
    OIIO::attribute("exr_threads", 0);
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    static const unsigned char exrMagic[4] = {0x76, 0x2f, 0x31, 0x01};
    const bool exr = size >= 4 && std::memcmp(data, exrMagic, 4) == 0;
    const TempInput file(data, size, exr ? "plate.0001.exr" : "plate.0001.png", "-images");
    const std::string& path = file.path();
    const std::string pattern = file.folder() + (exr ? "/plate.####.exr" : "/plate.####.png");
    try {
        // "auto", as the tools default: an EXR goes through the colour conversion to sRGB.
        PlateSequence plates(pattern, 1, 1, "auto");
        plates.checkAll();
        if (!smallEnoughToDecode(path)) return 0;
        const cv::Size sz = plates.size();
        try {
            plates.readWorking(1);
        } catch (const InputError&) {
        }
        readDistanceField(path, sz);
    } catch (const InputError&) {
    }
    return 0;
}

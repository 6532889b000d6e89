// libFuzzer target: every JSON reader of ccap on arbitrary bytes. A reader may refuse its input only
// with cv::ccap::InputError (bad input, exit 2 in the tools); any other exception, a crash or a
// sanitizer report is a finding.
#include <cstdint>
#include <cstdio>
#include <string>

#include <unistd.h>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/files.hpp>

using namespace cv::ccap;

namespace {

template <class Fn>
void refusedOnlyAsInputError(Fn fn) {
    try {
        fn();
    } catch (const InputError&) {
    }
}

// A valid shot for the pins reader (which checks pins against a shot).
const Shot& pinsShot() {
    static const Shot shot = [] {
        RigLabels labels;
        labels.path = "fuzz-rig.json";
        labels.rig = Rig({"a", "b", "c", "d"}, {{"body", {0, 1, 2, 3}}}, labels.path);
        labels.firstFrame = 1;
        labels.lastFrame = 5;
        labels.keys = {1, 5};
        labels.positions[1] = {{10, 10}, {20, 10}, {20, 20}, {10, 20}};
        return makeShot(labels, "plates/p.####.png", {64, 48});
    }();
    return shot;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    static const std::string path = "/tmp/ccap-fuzz-" + std::to_string(::getpid()) + ".json";
    if (std::FILE* f = std::fopen(path.c_str(), "wb")) {
        std::fwrite(data, 1, size, f);
        std::fclose(f);
    }
    const std::string text(reinterpret_cast<const char*>(data), size);
    refusedOnlyAsInputError([&] { parseJsonText(text, "fuzz.json"); });
    for (const std::string& kind : schemaKinds())
        refusedOnlyAsInputError([&] { readJsonFile(path, kind, 1); });
    refusedOnlyAsInputError([&] { readRigFile(path); });
    refusedOnlyAsInputError([&] { readRigHeader(path); });
    refusedOnlyAsInputError([&] { readShotFile(path); });
    refusedOnlyAsInputError([&] { readPinsFile(path, pinsShot()); });
    return 0;
}

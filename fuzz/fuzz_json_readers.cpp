// libFuzzer target: every JSON reader of ccap on arbitrary bytes. A reader may refuse its input only
// with cv::ccap::InputError (bad input, exit 2 in the tools); any other exception, a crash or a
// sanitizer report is a finding.
#include <algorithm>
#include <cstdint>
#include <string>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/pretrack.hpp>
#include <opencv2/ccap/solver.hpp>

#include "temp_input.hpp"

using namespace cv::ccap;

namespace {

template <class Fn>
void refusedOnlyAsInputError(Fn fn) {
    try {
        fn();
    } catch (const InputError&) {
    }
}

// A valid shot for the readers that check a file against its shot (pins, centres, solved).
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
    const TempInput file(data, size, ".json");
    const std::string& path = file.path();
    const std::string text(reinterpret_cast<const char*>(data), size);
    Json doc;
    try {
        doc = parseJsonText(text, "fuzz.json");
    } catch (const InputError&) {
        return 0;  // every reader starts with this parse and refuses the same way
    }
    // The schema of every kind, then the reader of the kind the file claims (the others stop at /ccap).
    for (const std::string& kind : schemaKinds()) refusedOnlyAsInputError([&] { validateJson(doc, kind, "fuzz.json"); });
    const std::string kind = doc.is_object() && doc.contains("ccap") && doc["ccap"].is_string() ? doc["ccap"].get<std::string>() : "";
    if (kind == "rig") {
        refusedOnlyAsInputError([&] { readRigFile(path); });
        refusedOnlyAsInputError([&] { readRigHeader(path); });
    } else if (kind == "shot") {
        refusedOnlyAsInputError([&] { readShotFile(path); });
    } else if (kind == "pins") {
        refusedOnlyAsInputError([&] { readPinsFile(path, pinsShot()); });
    } else if (kind == "centers") {
        refusedOnlyAsInputError([&] { readCentresFile(path); });
        refusedOnlyAsInputError([&] { readCentresFile(path, pinsShot()); });
    } else if (kind == "solved") {
        refusedOnlyAsInputError([&] { readSolvedFile(path); });
        refusedOnlyAsInputError([&] { readSolvedFile(path, pinsShot()); });
    } else {
        // The tools ask only for kinds that have a schema.
        const auto kinds = schemaKinds();
        const bool known = std::find(kinds.begin(), kinds.end(), kind) != kinds.end();
        refusedOnlyAsInputError([&] { readJsonFile(path, known ? kind : "rig", 1); });
    }
    return 0;
}

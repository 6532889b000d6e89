// The "slice" object of CENTERS.json, SOLVED.json and SNAPPED.json slices (docs/formats/slices.md).
#include <opencv2/ccap/files.hpp>

#include <opencv2/ccap/error.hpp>

namespace cv {
namespace ccap {

Json sliceToJson(const Slice& slice, const std::string& jsonFile) {
    Json j = Json::object();
    if (slice.subsequence >= 0) j["subsequence"] = slice.subsequence;
    j["frames"] = Json::array({slice.firstFrame, slice.lastFrame});
    j["of"] = Json::array({slice.wholeFirst, slice.wholeLast});
    if (!slice.merged.empty()) j["merged"] = relativeTo(jsonFile, slice.merged);
    return j;
}

Slice sliceFromJson(const Json& j, const std::string& jsonFile) {
    Slice s;
    s.present = true;
    s.subsequence = j.value("subsequence", -1);
    s.firstFrame = j.at("frames").at(0).get<int>();
    s.lastFrame = j.at("frames").at(1).get<int>();
    s.wholeFirst = j.at("of").at(0).get<int>();
    s.wholeLast = j.at("of").at(1).get<int>();
    if (j.contains("merged")) s.merged = resolveRelativeTo(jsonFile, j.at("merged").get<std::string>());
    require(s.wholeFirst <= s.wholeLast, jsonFile, "/slice/of", "the first frame is after the last");
    require(s.firstFrame <= s.lastFrame, jsonFile, "/slice/frames", "the first frame is after the last");
    require(s.firstFrame >= s.wholeFirst && s.lastFrame <= s.wholeLast, jsonFile, "/slice/frames",
            "frames " + std::to_string(s.firstFrame) + ".." + std::to_string(s.lastFrame) + " are not inside /slice/of " +
                std::to_string(s.wholeFirst) + ".." + std::to_string(s.wholeLast));
    return s;
}

}  // namespace ccap
}  // namespace cv

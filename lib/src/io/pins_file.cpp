// PINS.json (input of ccap-solve, the format of shared/PIPELINE.md): every check of a pin is here.
#include <opencv2/ccap/files.hpp>

#include <cmath>
#include <set>

#include <opencv2/ccap/error.hpp>

#include "io/io_internal.hpp"

namespace cv {
namespace ccap {

std::vector<Pin> readPinsFile(const std::string& path, const Shot& shot) {
    const Json doc = readJsonFile(path, "pins", 1);
    std::vector<Pin> pins;
    std::set<std::pair<int, int>> seen;
    const auto& arr = doc.at("pins");
    for (size_t i = 0; i < arr.size(); ++i) {
        const std::string w = "/pins/" + std::to_string(i);
        Pin pin;
        pin.frame = arr[i].at("frame").get<int>();
        pin.point = arr[i].at("point").get<int>();
        pin.xy = cv::Point2d(arr[i].at("xy").at(0).get<double>(), arr[i].at("xy").at(1).get<double>());
        require(pin.frame >= shot.firstFrame && pin.frame <= shot.lastFrame, path, w + "/frame",
                "frame " + std::to_string(pin.frame) + " is outside the shot " + std::to_string(shot.firstFrame) + ".." +
                    std::to_string(shot.lastFrame));
        require(!shot.isKey(pin.frame), path, w + "/frame",
                "frame " + std::to_string(pin.frame) + " is a key frame; move key points in the RIG.json instead");
        require(pin.point >= 0 && pin.point < shot.rig.numPoints(), path, w + "/point",
                "point " + std::to_string(pin.point) + " is not in the rig (0.." + std::to_string(shot.rig.numPoints() - 1) + ")");
        require(std::isfinite(pin.xy.x) && std::isfinite(pin.xy.y), path, w + "/xy", "is not finite");
        detail::requireNearPlate(pin.xy, shot.imageSize, path, w + "/xy");
        require(seen.insert({pin.frame, pin.point}).second, path, w,
                "pins " + shot.rig.pointLabel(pin.point) + " on frame " + std::to_string(pin.frame) + " twice");
        pins.push_back(pin);
    }
    return pins;
}

void writePinsFile(const std::string& path, const std::vector<Pin>& pins) {
    Json arr = Json::array();
    for (const auto& p : pins) arr.push_back({{"frame", p.frame}, {"point", p.point}, {"xy", {p.xy.x, p.xy.y}}});
    writeJsonAtomic(path, Json{{"ccap", "pins"}, {"version", 1}, {"pins", arr}});
}


}  // namespace ccap
}  // namespace cv

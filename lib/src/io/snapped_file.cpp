// SNAPPED.json (output of ccap-snap), docs/formats.md.
#include <opencv2/ccap/snap.hpp>

#include <cmath>

#include <opencv2/ccap/error.hpp>

#include "util/round.hpp"

namespace cv {
namespace ccap {

namespace {
using detail::round3;
Json polyToJson(const std::vector<cv::Point2d>& pts) {
    Json a = Json::array();
    for (const auto& p : pts) a.push_back(Json::array({round3(p.x), round3(p.y)}));
    return a;
}
std::vector<cv::Point2d> polyFromJson(const Json& j) {
    std::vector<cv::Point2d> pts;
    for (const auto& p : j) pts.emplace_back(p.at(0).get<double>(), p.at(1).get<double>());
    return pts;
}
}  // namespace

Json snappedToJson(const Snapped& s, const std::string& path) {
    Json j;
    j["ccap"] = "snapped";
    j["version"] = kSnappedVersion;
    if (s.slice.present) j["slice"] = sliceToJson(s.slice, path);
    j["solved"] = relativeTo(path, s.solvedPath);
    j["shot"] = relativeTo(path, s.shotPath);
    j["plates"] = relativeTo(path, s.plates);
    j["image"] = Json{{"width", s.imageSize.width}, {"height", s.imageSize.height}};
    if (!s.mattes.empty()) j["mattes"] = relativeTo(path, s.mattes);
    if (!s.svg.empty()) j["svg"] = relativeTo(path, s.svg);
    if (!s.overlay.empty()) j["overlay"] = relativeTo(path, s.overlay);
    j["options"] = s.options.is_null() ? Json::object() : s.options;
    j["parts"] = s.partNames;
    Json segs = Json::array();
    for (const auto& sg : s.segments) segs.push_back(Json::array({sg[0], sg[1]}));
    j["segments"] = segs;
    Json fallbacks = Json::array();
    Json frames = Json::object();
    for (const auto& [frame, f] : s.frames) {
        Json fj;
        Json sj = Json::array();
        for (size_t i = 0; i < f.segments.size(); ++i) {
            const auto& sg = f.segments[i];
            Json e;
            e["path"] = polyToJson(sg.path);
            e["fallback"] = sg.fallback;
            if (sg.fallback) {
                e["reason"] = sg.reason;
                fallbacks.push_back(Json{{"frame", frame}, {"segment", i}, {"reason", sg.reason}});
            }
            e["deviation"] = std::round(sg.deviation * 100.0) / 100.0;
            e["support"] = round3(sg.support);
            sj.push_back(e);
        }
        fj["segments"] = sj;
        Json pj = Json::array();
        for (size_t p = 0; p < f.outlines.size(); ++p)
            pj.push_back(Json{{"name", p < s.partNames.size() ? s.partNames[p] : std::string()},
                              {"outline", polyToJson(f.outlines[p])}});
        fj["parts"] = pj;
        frames[std::to_string(frame)] = fj;
    }
    j["fallbacks"] = fallbacks;
    j["frames"] = frames;
    return j;
}

void writeSnappedFile(const std::string& path, const Snapped& snapped) {
    writeJsonAtomic(path, snappedToJson(snapped, path));
}

Snapped readSnappedFile(const std::string& path) {
    const Json j = readJsonFile(path, "snapped", kSnappedVersion);
    Snapped s;
    s.solvedPath = resolveRelativeTo(path, j.at("solved").get<std::string>());
    s.shotPath = resolveRelativeTo(path, j.at("shot").get<std::string>());
    s.plates = resolveRelativeTo(path, j.at("plates").get<std::string>());
    s.imageSize = cv::Size(j.at("image").at("width").get<int>(), j.at("image").at("height").get<int>());
    if (j.contains("mattes")) s.mattes = resolveRelativeTo(path, j["mattes"].get<std::string>());
    if (j.contains("svg")) s.svg = resolveRelativeTo(path, j["svg"].get<std::string>());
    if (j.contains("overlay")) s.overlay = resolveRelativeTo(path, j["overlay"].get<std::string>());
    s.options = j.at("options");
    if (j.contains("slice")) s.slice = sliceFromJson(j.at("slice"), path);
    s.partNames = j.at("parts").get<std::vector<std::string>>();
    for (const auto& sg : j.at("segments")) s.segments.push_back({sg.at(0).get<int>(), sg.at(1).get<int>()});
    for (const auto& [key, fj] : j.at("frames").items()) {
        const std::string where = "/frames/" + key;
        const int frame = parseFrameKey(key, path, where);
        SnappedFrame f;
        require(fj.at("segments").size() == s.segments.size(), path, where + "/segments",
                "has " + std::to_string(fj.at("segments").size()) + " segments; the file lists " +
                    std::to_string(s.segments.size()));
        for (const auto& e : fj.at("segments")) {
            SegmentSnap sg;
            sg.path = polyFromJson(e.at("path"));
            sg.fallback = e.at("fallback").get<bool>();
            sg.reason = e.value("reason", std::string());
            sg.deviation = e.value("deviation", 0.0);
            sg.support = e.value("support", 0.0);
            f.segments.push_back(std::move(sg));
        }
        require(fj.at("parts").size() == s.partNames.size(), path, where + "/parts",
                "has " + std::to_string(fj.at("parts").size()) + " parts; the file lists " +
                    std::to_string(s.partNames.size()));
        for (const auto& pj : fj.at("parts")) f.outlines.push_back(polyFromJson(pj.at("outline")));
        s.frames.emplace(frame, std::move(f));
    }
    return s;
}

}  // namespace ccap
}  // namespace cv

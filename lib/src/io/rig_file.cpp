// RIG.json (input of ccap-label, the format of shared/PIPELINE.md) and what it shares with SHOT.json.
#include <opencv2/ccap/files.hpp>

#include <filesystem>

#include <opencv2/ccap/error.hpp>

#include "io/io_internal.hpp"

namespace fs = std::filesystem;

namespace cv {
namespace ccap {

namespace detail {

//! RIG.json / SHOT.json "layers": {"frame": [layer per part]}.
Json layersToJson(const std::map<int, std::vector<int>>& layers) {
    Json out = Json::object();
    for (const auto& kv : layers) out[std::to_string(kv.first)] = kv.second;
    return out;
}

Rig rigFromJson(const Json& doc, const std::string& file) {
    std::vector<std::string> names;
    for (const auto& p : doc.at("points")) names.push_back(p.value("name", std::string()));
    std::vector<Part> parts;
    for (const auto& p : doc.at("parts")) parts.push_back(Part{p.at("name").get<std::string>(), p.at("points").get<std::vector<int>>()});
    return Rig(std::move(names), std::move(parts), file);
}

void rigToJson(const Rig& rig, Json& doc) {
    Json points = Json::array();
    for (const auto& n : rig.pointNames()) {
        Json p = Json::object();
        if (!n.empty()) p["name"] = n;
        points.push_back(p);
    }
    doc["points"] = points;
    Json parts = Json::array();
    for (const auto& p : rig.parts()) parts.push_back(Json{{"name", p.name}, {"points", p.points}});
    doc["parts"] = parts;
}

// The fields RIG.json and SHOT.json share; rig and positions only when @p withLabels.
RigLabels labelsFromJson(const Json& doc, const std::string& path, bool withLabels) {
    RigLabels labels;
    labels.path = path;
    labels.plates = doc.at("plates").get<std::string>();
    labels.firstFrame = doc.at("frames").at(0).get<int>();
    labels.lastFrame = doc.at("frames").at(1).get<int>();
    // Before anything is done per frame (plates opened, fields allocated).
    require(static_cast<long long>(labels.lastFrame) - labels.firstFrame < kMaxShotFrames, path, "/frames",
            "frames " + std::to_string(labels.firstFrame) + ".." + std::to_string(labels.lastFrame) +
                "; ccap reads shots of at most " + std::to_string(kMaxShotFrames) + " frames");
    labels.keys = doc.at("keys").get<std::vector<int>>();
    if (!withLabels) return labels;
    labels.rig = rigFromJson(doc, path);
    for (const auto& kv : doc.at("positions").items())
        labels.positions[parseFrameKey(kv.key(), path, "/positions/" + kv.key())] = positionsFromJson(kv.value());
    if (doc.contains("layers"))
        for (const auto& kv : doc.at("layers").items())
            labels.layers[parseFrameKey(kv.key(), path, "/layers/" + kv.key())] = kv.value().get<std::vector<int>>();
    return labels;
}

}  // namespace detail

RigLabels readRigHeader(const std::string& path) {
    RigLabels labels = detail::labelsFromJson(readJsonFile(path, "rig", 1), path, false);
    labels.path = fs::absolute(path).lexically_normal().string();
    return labels;
}

RigLabels readRigFile(const std::string& path) {
    const Json doc = readJsonFile(path, "rig", 1);
    for (const char* field : {"points", "parts", "positions"})
        require(doc.contains(field), path, std::string("/") + field, "missing");
    RigLabels labels = detail::labelsFromJson(doc, path, true);
    labels.path = fs::absolute(path).lexically_normal().string();
    return labels;
}

Json rigToJson(const RigLabels& labels) {
    Json doc = {{"ccap", "rig"}, {"version", 1}, {"plates", labels.plates},
                {"frames", {labels.firstFrame, labels.lastFrame}}, {"keys", labels.keys}};
    detail::rigToJson(labels.rig, doc);
    Json positions = Json::object();
    for (const auto& kv : labels.positions) positions[std::to_string(kv.first)] = positionsToJson(kv.second);
    doc["positions"] = positions;
    if (!labels.layers.empty()) doc["layers"] = detail::layersToJson(labels.layers);
    return doc;
}

}  // namespace ccap
}  // namespace cv

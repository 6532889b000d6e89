// SHOT.json (output of ccap-label), docs/formats.md.
#include <opencv2/ccap/files.hpp>

#include <filesystem>

#include <opencv2/ccap/error.hpp>

#include "io/io_internal.hpp"

namespace fs = std::filesystem;

namespace cv {
namespace ccap {

Json shotToJson(const Shot& shot, const std::string& shotPath) {
    Json doc = {{"ccap", "shot"}, {"version", kShotVersion}};
    doc["rig"] = relativeTo(shotPath, shot.rigPath);
    doc["plates"] = relativeTo(shotPath, shot.plates);
    doc["colorspace"] = shot.colorSpace;
    if (!shot.colorConfig.empty()) doc["colorconfig"] = relativeTo(shotPath, shot.colorConfig);
    doc["image"] = {{"width", shot.imageSize.width}, {"height", shot.imageSize.height}};
    doc["frames"] = {shot.firstFrame, shot.lastFrame};
    doc["keys"] = shot.keys;
    detail::rigToJson(shot.rig, doc);
    Json segments = Json::array();
    for (const auto& s : shot.rig.segments()) segments.push_back({s.a, s.b});
    doc["segments"] = segments;
    Json neighbours = Json::array();
    for (const auto& n : shot.rig.curvatureNeighbours()) neighbours.push_back({n[0], n[1]});
    doc["curvature_neighbours"] = neighbours;
    Json subs = Json::array();
    for (const auto& s : shot.subsequences())
        subs.push_back({{"index", s.index}, {"first", s.firstKey}, {"last", s.lastKey}});
    doc["subsequences"] = subs;
    Json positions = Json::object();
    for (const auto& kv : shot.keyPositions) positions[std::to_string(kv.first)] = positionsToJson(kv.second);
    doc["positions"] = positions;
    if (!shot.keyLayers.empty()) doc["layers"] = detail::layersToJson(shot.keyLayers);
    return doc;
}

void writeShotFile(const std::string& path, const Shot& shot) { writeJsonAtomic(path, shotToJson(shot, path)); }

Shot readShotFile(const std::string& path) {
    const Json doc = readJsonFile(path, "shot", kShotVersion);
    const RigLabels labels = detail::labelsFromJson(doc, path, true);
    for (int k : labels.keys)
        require(labels.positions.count(k) == 1, path, "/positions/" + std::to_string(k),
                "missing: a SHOT.json holds positions for every key frame");
    const cv::Size size(doc.at("image").at("width").get<int>(), doc.at("image").at("height").get<int>());
    Shot shot = makeShot(labels, resolveRelativeTo(path, labels.plates), size, doc.at("colorspace").get<std::string>());
    shot.rigPath = resolveRelativeTo(path, doc.at("rig").get<std::string>());
    if (doc.contains("colorconfig")) shot.colorConfig = resolveRelativeTo(path, doc.at("colorconfig").get<std::string>());
    shot.path = fs::absolute(path).lexically_normal().string();
    // The derived fields are there for scripts; a mismatch means a hand edit of the topology.
    const Json derived = shotToJson(shot, path);
    for (const char* field : {"segments", "curvature_neighbours", "subsequences"})
        require(doc.at(field) == derived.at(field), path, std::string("/") + field,
                "does not match the parts and keys (derived field; re-run ccap-label)");
    return shot;
}

}  // namespace ccap
}  // namespace cv

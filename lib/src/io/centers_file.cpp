// CENTERS.json (output of ccap-pretrack, input of ccap-solve), docs/formats.md.
#include <opencv2/ccap/pretrack.hpp>

#include <algorithm>
#include <cmath>

#include <opencv2/ccap/error.hpp>

#include "io/io_internal.hpp"
#include "util/round.hpp"

namespace cv {
namespace ccap {

namespace {

constexpr double kEditTolerance = 1e-6;

Json pointJson(cv::Point2d p) { return Json::array({detail::round3(p.x), detail::round3(p.y)}); }

cv::Point2d pointFrom(const Json& j) { return {j.at(0).get<double>(), j.at(1).get<double>()}; }

}  // namespace

bool isEdited(const PartCentre& c) {
    return c.edited || std::abs(c.xy.x - c.pretracked.x) > kEditTolerance ||
           std::abs(c.xy.y - c.pretracked.y) > kEditTolerance;
}

Centres readCentresFile(const std::string& path) {
    const Json doc = readJsonFile(path, "centers", kCentresVersion);
    Centres c;
    c.shotPath = resolveRelativeTo(path, doc.at("shot").get<std::string>());
    c.fieldsDir = resolveRelativeTo(path, doc.at("fields").get<std::string>());
    c.mode = doc.at("mode").get<std::string>();
    c.parameters = doc.contains("parameters") ? doc.at("parameters") : Json::object();
    if (doc.contains("slice")) c.slice = sliceFromJson(doc.at("slice"), path);
    for (const auto& [key, arr] : doc.at("frames").items()) {
        const std::string w = "/frames/" + key;
        int frame = 0;
        try {
            frame = std::stoi(key);
        } catch (const std::exception&) {
            throw InputError(path, w, "frame number expected");
        }
        std::vector<PartCentre> parts;
        for (size_t i = 0; i < arr.size(); ++i) {
            const Json& e = arr[i];
            const std::string wi = w + "/" + std::to_string(i);
            PartCentre pc;
            pc.xy = pointFrom(e.at("xy"));
            require(std::isfinite(pc.xy.x) && std::isfinite(pc.xy.y), path, wi + "/xy", "is not finite");
            // A centre written without "pretracked" was made by a person or a script: an edit.
            pc.pretracked = e.contains("pretracked") ? pointFrom(e.at("pretracked")) : pc.xy;
            pc.edited = e.value("edited", false) || !e.contains("pretracked");
            pc.colourDifference = e.value("color_difference", 0.0);
            pc.fromKey = e.value("from_key", 0);
            pc.confidence = e.value("confidence", 1.0);
            pc.flagged = e.value("flagged", false);
            parts.push_back(pc);
        }
        c.frames[frame] = std::move(parts);
    }
    for (const auto& nm : doc.at("parts")) c.partNames.push_back(nm.get<std::string>());
    return c;
}

Centres readCentresFile(const std::string& path, const Shot& shot) {
    Centres c = readCentresFile(path);
    require(!c.slice.present, path, "/slice",
            "a slice of the pretrack (subsequence " + std::to_string(c.slice.subsequence) +
                "); merge the slices with ccap-merge first");
    const auto& names = c.partNames;
    const int np = shot.rig.numParts();
    require(int(names.size()) == np, path, "/parts",
            std::to_string(names.size()) + " parts, the shot's rig has " + std::to_string(np));
    for (int j = 0; j < np; ++j)
        require(names[size_t(j)] == shot.rig.parts()[size_t(j)].name, path,
                "/parts/" + std::to_string(j),
                "part '" + names[size_t(j)] + "', the rig has '" + shot.rig.parts()[size_t(j)].name + "'");
    for (int f = shot.firstFrame; f <= shot.lastFrame; ++f) {
        if (shot.isKey(f)) {
            require(!c.frames.count(f), path, "/frames/" + std::to_string(f), "is a key frame; key centres are not stored");
            continue;
        }
        require(c.frames.count(f) > 0, path, "/frames/" + std::to_string(f), "missing (every intermediate frame needs centres)");
        require(int(c.frames[f].size()) == np, path, "/frames/" + std::to_string(f),
                std::to_string(c.frames[f].size()) + " centres, the rig has " + std::to_string(np) + " parts");
    }
    for (const auto& kv : c.frames)
        require(kv.first > shot.firstFrame && kv.first < shot.lastFrame, path, "/frames/" + std::to_string(kv.first),
                "outside the shot " + std::to_string(shot.firstFrame) + ".." + std::to_string(shot.lastFrame));
    for (const auto& [frame, parts] : c.frames)
        for (size_t j = 0; j < parts.size(); ++j)
            detail::requireNearPlate(parts[j].xy, shot.imageSize, path,
                                     "/frames/" + std::to_string(frame) + "/" + std::to_string(j) + "/xy");
    return c;
}

Json centresToJson(const Centres& centres, const std::string& path) {
    Json doc;
    doc["ccap"] = "centers";
    doc["version"] = kCentresVersion;
    if (centres.slice.present) doc["slice"] = sliceToJson(centres.slice, path);
    doc["shot"] = relativeTo(path, centres.shotPath);
    doc["fields"] = relativeTo(path, centres.fieldsDir);
    doc["mode"] = centres.mode;
    doc["parameters"] = centres.parameters.is_object() ? centres.parameters : Json::object();
    const auto& names = centres.partNames;
    doc["parts"] = names;
    Json frames = Json::object();
    for (const auto& [frame, parts] : centres.frames) {
        Json arr = Json::array();
        for (size_t j = 0; j < parts.size(); ++j) {
            const PartCentre& p = parts[j];
            Json e;
            if (j < names.size()) e["part"] = names[j];
            e["xy"] = pointJson(p.xy);
            e["pretracked"] = pointJson(p.pretracked);
            e["color_difference"] = detail::round3(p.colourDifference);
            e["from_key"] = p.fromKey;
            e["confidence"] = detail::round3(std::min(1.0, std::max(0.0, p.confidence)));
            e["flagged"] = p.flagged;
            e["edited"] = isEdited(p);
            arr.push_back(e);
        }
        frames[std::to_string(frame)] = arr;
    }
    doc["frames"] = frames;
    return doc;
}

void writeCentresFile(const std::string& path, const Centres& centres) { writeJsonAtomic(path, centresToJson(centres, path)); }

int keepEdits(Centres& fresh, const Centres& previous) {
    int kept = 0;
    for (const auto& [frame, parts] : previous.frames) {
        auto it = fresh.frames.find(frame);
        if (it == fresh.frames.end()) continue;
        for (size_t j = 0; j < parts.size() && j < it->second.size(); ++j) {
            if (!isEdited(parts[j])) continue;
            it->second[j].xy = parts[j].xy;
            it->second[j].edited = true;
            ++kept;
        }
    }
    return kept;
}

}  // namespace ccap
}  // namespace cv

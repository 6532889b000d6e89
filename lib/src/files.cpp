#include <opencv2/ccap/files.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <set>
#include <sstream>

#include <unistd.h>

#include <valijson/adapters/nlohmann_json_adapter.hpp>
#include <valijson/schema.hpp>
#include <valijson/schema_parser.hpp>
#include <valijson/validator.hpp>

#include <opencv2/ccap/error.hpp>

namespace fs = std::filesystem;

namespace cv {
namespace ccap {

namespace detail {
const std::map<std::string, const char*>& embeddedSchemas();  // generated from data/schema
}

namespace {

// valijson reports a path as ["<root>", "[parts]", "[2]"]; callers want a JSON pointer.
std::string jsonPointer(const std::vector<std::string>& context) {
    std::string out;
    for (const auto& c : context) {
        if (c == "<root>") continue;
        std::string s = c;
        if (s.size() >= 2 && s.front() == '[' && s.back() == ']') s = s.substr(1, s.size() - 2);
        if (s.size() >= 2 && s.front() == '"' && s.back() == '"') s = s.substr(1, s.size() - 2);
        out += "/" + s;
    }
    return out.empty() ? "/" : out;
}

const valijson::Schema& compiledSchema(const std::string& kind) {
    static std::mutex mutex;
    static std::map<std::string, std::unique_ptr<valijson::Schema>> cache;
    std::lock_guard<std::mutex> lock(mutex);
    auto it = cache.find(kind);
    if (it != cache.end()) return *it->second;
    const nlohmann::json doc = nlohmann::json::parse(schemaText(kind));
    auto schema = std::make_unique<valijson::Schema>();
    valijson::SchemaParser parser;
    valijson::adapters::NlohmannJsonAdapter adapter(doc);
    parser.populateSchema(adapter, *schema);
    return *cache.emplace(kind, std::move(schema)).first->second;
}

std::string readText(const std::string& path) {
    std::error_code ec;
    if (!fs::exists(path, ec)) throw InputError(path, "", "no such file");
    if (fs::is_directory(path, ec)) throw InputError(path, "", "is a folder, not a file");
    std::ifstream in(path, std::ios::binary);
    if (!in) throw InputError(path, "", "cannot be opened for reading");
    std::ostringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

std::atomic<unsigned> g_tempCounter{0};

}  // namespace

bool parseFiniteNumber(const std::string& text, double& value) {
    size_t used = 0;
    double v = 0;
    try {
        v = std::stod(text, &used);
    } catch (const std::exception&) {
        return false;
    }
    if (used == 0 || used != text.size() || !std::isfinite(v)) return false;
    value = v;
    return true;
}

int parseFrameKey(const std::string& key, const std::string& file, const std::string& where) {
    size_t used = 0;
    int frame = 0;
    try {
        frame = std::stoi(key, &used);
    } catch (const std::logic_error&) {
        used = 0;
    }
    require(used == key.size() && !key.empty(), file, where, "frame key '" + key + "' is not an integer");
    return frame;
}

const char* schemaText(const std::string& kind) { return detail::embeddedSchemas().at(kind); }

std::vector<std::string> schemaKinds() {
    std::vector<std::string> out;
    for (const auto& kv : detail::embeddedSchemas()) out.push_back(kv.first);
    return out;
}

void validateJson(const Json& doc, const std::string& kind, const std::string& file) {
    if (detail::embeddedSchemas().count(kind) == 0) throw std::logic_error("no embedded schema for '" + kind + "'");
    const nlohmann::json plain = nlohmann::json::parse(doc.dump());
    valijson::Validator validator;
    valijson::ValidationResults results;
    valijson::adapters::NlohmannJsonAdapter target(plain);
    if (validator.validate(compiledSchema(kind), target, &results)) return;
    // The deepest error is the most specific one.
    valijson::ValidationResults::Error best, e;
    while (results.popError(e))
        if (e.context.size() > best.context.size()) best = e;
    throw InputError(file, jsonPointer(best.context), best.description);
}

Json readJsonFile(const std::string& path, const std::string& kind, int maxVersion) {
    const std::string text = readText(path);
    Json doc;
    try {
        doc = Json::parse(text);
    } catch (const nlohmann::json::parse_error& e) {
        throw InputError(path, "byte " + std::to_string(e.byte), "not valid JSON");
    }
    require(doc.is_object(), path, "/", "is not a JSON object");
    require(doc.contains("ccap") && doc["ccap"].is_string(), path, "/ccap",
            "missing; expected \"ccap\": \"" + kind + "\"");
    require(doc["ccap"] == kind, path, "/ccap",
            "is \"" + doc["ccap"].get<std::string>() + "\"; expected a " + kind + " file");
    require(doc.contains("version") && doc["version"].is_number_integer(), path, "/version", "missing or not an integer");
    const int version = doc["version"].get<int>();
    require(version >= 1, path, "/version", "must be 1 or more");
    require(version <= maxVersion, path, "/version",
            "is " + std::to_string(version) + "; this ccap reads " + kind + " files up to version " +
                std::to_string(maxVersion) + " (upgrade ccap)");
    validateJson(doc, kind, path);
    return doc;
}

void writeFileAtomic(const std::string& path, const std::string& bytes) {
    const fs::path target(path);
    const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
    const fs::path temp = dir / ("." + target.filename().string() + ".ccaptmp" + std::to_string(::getpid()) + "_" +
                                 std::to_string(g_tempCounter++));
    {
        std::ofstream out(temp, std::ios::binary | std::ios::trunc);
        if (!out) throw std::runtime_error("cannot write " + temp.string());
        out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
        out.flush();
        if (!out) {
            std::error_code ec;
            fs::remove(temp, ec);
            throw std::runtime_error("write failed for " + temp.string());
        }
    }
    std::error_code ec;
    fs::rename(temp, target, ec);
    if (ec) {
        fs::remove(temp, ec);
        throw std::runtime_error("cannot rename into " + path + ": " + ec.message());
    }
}

namespace {
// Like dump(2), but arrays of scalars (coordinates, index lists) stay on one line so that files
// of thousands of points remain readable and diffable.
void dumpCompact(const Json& j, int indent, std::string& out) {
    const std::string pad(static_cast<size_t>(indent), ' ');
    const std::string inner(static_cast<size_t>(indent + 2), ' ');
    if (j.is_object()) {
        // Small records of scalars ({"name": ...}, {"frame": .., "xy": [..]}) read best on one line.
        const bool scalarRecord = std::all_of(j.begin(), j.end(), [](const Json& v) {
            return v.is_primitive() || (v.is_array() && std::all_of(v.begin(), v.end(), [](const Json& x) { return x.is_primitive(); }));
        });
        if (j.empty() || (scalarRecord && j.dump().size() <= 120)) {
            out += j.dump();
            return;
        }
        out += "{\n";
        bool first = true;
        for (auto it = j.begin(); it != j.end(); ++it) {
            if (!first) out += ",\n";
            first = false;
            out += inner + Json(it.key()).dump() + ": ";
            dumpCompact(it.value(), indent + 2, out);
        }
        out += "\n" + pad + "}";
    } else if (j.is_array()) {
        bool flat = true;
        for (const auto& e : j)
            if (e.is_object() || (e.is_array() && !std::all_of(e.begin(), e.end(), [](const Json& x) { return x.is_primitive(); })))
                flat = false;
        if (flat) {
            out += j.dump();
            return;
        }
        out += "[\n";
        for (size_t i = 0; i < j.size(); ++i) {
            if (i) out += ",\n";
            out += inner;
            dumpCompact(j[i], indent + 2, out);
        }
        out += "\n" + pad + "]";
    } else {
        out += j.dump();
    }
}
}  // namespace

std::string formatJson(const Json& doc) {
    std::string out;
    dumpCompact(doc, 0, out);
    out += "\n";
    return out;
}

void writeJsonAtomic(const std::string& path, const Json& doc) { writeFileAtomic(path, formatJson(doc)); }

void ensureDirectory(const std::string& dir) {
    std::error_code ec;
    if (fs::exists(dir, ec)) {
        require(fs::is_directory(dir, ec), dir, "", "exists and is not a folder");
        return;
    }
    fs::create_directories(dir, ec);
    if (ec) throw std::runtime_error("cannot create folder " + dir + ": " + ec.message());
}

std::string resolveRelativeTo(const std::string& jsonFile, const std::string& p) {
    if (p.empty()) return p;
    fs::path path(p);
    if (path.is_absolute()) return path.lexically_normal().string();
    const fs::path base = fs::absolute(fs::path(jsonFile)).parent_path();
    return (base / path).lexically_normal().string();
}

std::string relativeTo(const std::string& jsonFile, const std::string& target) {
    if (target.empty()) return target;
    const fs::path base = fs::absolute(fs::path(jsonFile)).parent_path().lexically_normal();
    const fs::path t = fs::absolute(fs::path(target)).lexically_normal();
    const fs::path rel = t.lexically_relative(base);
    return rel.empty() ? t.string() : rel.string();
}

Json positionsToJson(const Positions& xy) {
    Json arr = Json::array();
    for (const auto& p : xy) arr.push_back(Json::array({p.x, p.y}));
    return arr;
}

Positions positionsFromJson(const Json& j) {
    Positions out;
    out.reserve(j.size());
    for (const auto& p : j) out.emplace_back(p.at(0).get<double>(), p.at(1).get<double>());
    return out;
}

namespace {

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

}  // namespace

namespace {
// The fields RIG.json and SHOT.json share; rig and positions only when @p withLabels.
RigLabels labelsFromJson(const Json& doc, const std::string& path, bool withLabels) {
    RigLabels labels;
    labels.path = path;
    labels.plates = doc.at("plates").get<std::string>();
    labels.firstFrame = doc.at("frames").at(0).get<int>();
    labels.lastFrame = doc.at("frames").at(1).get<int>();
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
}  // namespace

RigLabels readRigHeader(const std::string& path) {
    RigLabels labels = labelsFromJson(readJsonFile(path, "rig", 1), path, false);
    labels.path = fs::absolute(path).lexically_normal().string();
    return labels;
}

RigLabels readRigFile(const std::string& path) {
    const Json doc = readJsonFile(path, "rig", 1);
    for (const char* field : {"points", "parts", "positions"})
        require(doc.contains(field), path, std::string("/") + field, "missing");
    RigLabels labels = labelsFromJson(doc, path, true);
    labels.path = fs::absolute(path).lexically_normal().string();
    return labels;
}

Json rigToJson(const RigLabels& labels) {
    Json doc = {{"ccap", "rig"}, {"version", 1}, {"plates", labels.plates},
                {"frames", {labels.firstFrame, labels.lastFrame}}, {"keys", labels.keys}};
    rigToJson(labels.rig, doc);
    Json positions = Json::object();
    for (const auto& kv : labels.positions) positions[std::to_string(kv.first)] = positionsToJson(kv.second);
    doc["positions"] = positions;
    if (!labels.layers.empty()) doc["layers"] = layersToJson(labels.layers);
    return doc;
}

Json shotToJson(const Shot& shot, const std::string& shotPath) {
    Json doc = {{"ccap", "shot"}, {"version", kShotVersion}};
    doc["rig"] = relativeTo(shotPath, shot.rigPath);
    doc["plates"] = relativeTo(shotPath, shot.plates);
    doc["colorspace"] = shot.colorSpace;
    if (!shot.colorConfig.empty()) doc["colorconfig"] = relativeTo(shotPath, shot.colorConfig);
    doc["image"] = {{"width", shot.imageSize.width}, {"height", shot.imageSize.height}};
    doc["frames"] = {shot.firstFrame, shot.lastFrame};
    doc["keys"] = shot.keys;
    rigToJson(shot.rig, doc);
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
    if (!shot.keyLayers.empty()) doc["layers"] = layersToJson(shot.keyLayers);
    return doc;
}

void writeShotFile(const std::string& path, const Shot& shot) { writeJsonAtomic(path, shotToJson(shot, path)); }

Shot readShotFile(const std::string& path) {
    const Json doc = readJsonFile(path, "shot", kShotVersion);
    const RigLabels labels = labelsFromJson(doc, path, true);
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

// ccap's JSON files in general: parsing, schemas, versions, atomic writes and output batches, paths.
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

#include <cerrno>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstring>

#include <unistd.h>

#include <valijson/adapters/nlohmann_json_adapter.hpp>
#include <valijson/schema.hpp>
#include <valijson/schema_parser.hpp>
#include <valijson/validator.hpp>

#include <opencv2/ccap/error.hpp>

#include "io/io_internal.hpp"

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
    const auto bytes = fs::file_size(path, ec);
    require(ec || bytes <= kMaxJsonBytes, path, "",
            "is " + std::to_string(bytes) + " bytes; ccap reads JSON files of at most " + std::to_string(kMaxJsonBytes));
    std::ifstream in(path, std::ios::binary);
    if (!in) throw InputError(path, "", "cannot be opened for reading");
    std::ostringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

std::atomic<unsigned> g_tempCounter{0};

// RFC 6901: '~' and '/' in a key are escaped.
std::string pointerToken(const std::string& key) {
    std::string out;
    for (char c : key) {
        if (c == '~') out += "~0";
        else if (c == '/') out += "~1";
        else out += c;
    }
    return out;
}

// A SAX pass before the DOM parse: nlohmann's DOM parser silently keeps the last of duplicate keys
// and reports an overflowing number ("1e999") without saying where. This pass knows the JSON
// pointer of every value, so each refusal names the precise field.
class CheckingSax : public nlohmann::json_sax<nlohmann::json> {
public:
    explicit CheckingSax(std::string file) : file_(std::move(file)) {}

    bool null() override { return value(); }
    bool boolean(bool) override { return value(); }
    bool number_integer(number_integer_t v) override { return integer(static_cast<double>(v)); }
    bool number_unsigned(number_unsigned_t v) override { return integer(static_cast<double>(v)); }
    bool number_float(number_float_t v, const string_t&) override {
        require(std::isfinite(v) && std::abs(v) <= kMaxJsonNumber, file_, pointer(), outOfRange());
        return value();
    }
    bool string(string_t&) override { return value(); }
    bool binary(binary_t&) override { return value(); }
    bool start_object(std::size_t) override { return open(true); }
    bool key(string_t& k) override {
        Level& top = stack_.back();
        top.key = k;
        top.hasKey = true;
        require(top.keys.insert(k).second, file_, pointer(), "duplicate key \"" + k + "\"");
        return true;
    }
    bool end_object() override { return close(); }
    bool start_array(std::size_t) override { return open(false); }
    bool end_array() override { return close(); }
    bool parse_error(std::size_t byte, const std::string&, const nlohmann::detail::exception& e) override {
        // 406: a number too large for a double; everything else is a syntax error at a byte.
        if (e.id == 406) throw InputError(file_, pointer(), outOfRange());
        throw InputError(file_, "byte " + std::to_string(byte), "not valid JSON");
    }

private:
    struct Level {
        bool object = false;
        std::set<std::string> keys;
        std::string key;
        bool hasKey = false;
        size_t index = 0;
    };
    static constexpr size_t kMaxDepth = 64;

    static std::string outOfRange() { return "number out of range (ccap reads numbers up to 1e15 in magnitude)"; }
    std::string pointer() const {
        std::string out;
        for (const Level& l : stack_) {
            if (l.object) {
                if (l.hasKey) out += "/" + pointerToken(l.key);
            } else {
                out += "/" + std::to_string(l.index);
            }
        }
        return out.empty() ? "/" : out;
    }
    bool integer(double v) {
        require(std::abs(v) <= kMaxJsonNumber, file_, pointer(), outOfRange());
        return value();
    }
    bool value() {
        if (!stack_.empty() && !stack_.back().object) ++stack_.back().index;
        return true;
    }
    bool open(bool object) {
        require(stack_.size() < kMaxDepth, file_, pointer(),
                "nested deeper than " + std::to_string(kMaxDepth) + " levels");
        stack_.push_back(Level{});
        stack_.back().object = object;
        return true;
    }
    bool close() {
        stack_.pop_back();
        return value();
    }

    std::string file_;
    std::vector<Level> stack_;
};

}  // namespace

Json parseJsonText(const std::string& text, const std::string& file) {
    CheckingSax sax(file);
    nlohmann::json::sax_parse(text, &sax);
    // The checks passed: the DOM parse cannot fail now.
    return Json::parse(text);
}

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
    // "Missing required property 'frames'." is reported at the parent: name the missing field itself.
    const std::string missing = "Missing required property '";
    if (best.description.rfind(missing, 0) == 0) {
        const size_t end = best.description.find('\'', missing.size());
        if (end != std::string::npos) {
            std::string parent = jsonPointer(best.context);
            if (parent == "/") parent.clear();
            throw InputError(file, parent + "/" + pointerToken(best.description.substr(missing.size(), end - missing.size())),
                             "missing");
        }
    }
    const std::string property = "Failed to validate against schema associated with property name '";
    if (best.description.rfind(property, 0) == 0) {
        const size_t end = best.description.find('\'', property.size());
        if (end != std::string::npos) {
            std::string parent = jsonPointer(best.context);
            if (parent == "/") parent.clear();
            throw InputError(file, parent + "/" + pointerToken(best.description.substr(property.size(), end - property.size())),
                             "does not match data/schema/" + kind + ".schema.json");
        }
    }
    throw InputError(file, jsonPointer(best.context), best.description);
}

Json readJsonFile(const std::string& path, const std::string& kind, int maxVersion) {
    const std::string text = readText(path);
    const Json doc = parseJsonText(text, path);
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
    // Objects keyed by frame number: the schema's propertyNames failure would name only the parent.
    for (const char* field : {"positions", "layers", "frames"})
        if (doc.contains(field) && doc[field].is_object())
            for (const auto& kv : doc[field].items())
                parseFrameKey(kv.key(), path, std::string("/") + field + "/" + pointerToken(kv.key()));
    validateJson(doc, kind, path);
    return doc;
}

namespace {

const std::string kTempTag = ".ccaptmp";

struct BatchState {
    std::mutex mutex;
    OutputBatch* current = nullptr;
    std::set<std::string> cleanedDirs;
};
BatchState& batchState() {
    static BatchState state;
    return state;
}

/** This host in temp names (8 hex digits of its name's FNV-1a hash): farm tasks on several hosts write
into one shared folder, and a pid says nothing about another host's processes. */
const std::string& hostTag() {
    static const std::string tag = [] {
        char name[256] = {0};
        if (::gethostname(name, sizeof(name) - 1) != 0) name[0] = 0;
        std::uint32_t h = 2166136261u;
        for (const char* c = name; *c; ++c) h = (h ^ static_cast<unsigned char>(*c)) * 16777619u;
        char hex[9];
        std::snprintf(hex, sizeof(hex), "%08x", static_cast<unsigned>(h));
        return std::string(hex);
    }();
    return tag;
}

// A temp file's name holds the writer's pid and host: ".NAME.ccaptmpPID@HOST_N[.ext]" (before 0.x without
// "@HOST": judged as this host's). Another host's temp is never stale here.
bool isStaleTemp(const std::string& name) {
    const size_t at = name.find(kTempTag);
    if (name.empty() || name[0] != '.' || at == std::string::npos) return false;
    const std::string rest = name.substr(at + kTempTag.size());
    size_t used = 0;
    long pid = 0;
    try {
        pid = std::stol(rest, &used);
    } catch (const std::exception&) {
        return false;
    }
    if (used < rest.size() && rest[used] == '@') {
        if (rest.compare(used + 1, hostTag().size(), hostTag()) != 0) return false;
        used += 1 + hostTag().size();
    }
    if (used == 0 || used >= rest.size() || rest[used] != '_' || pid <= 0) return false;
    if (pid == ::getpid()) return false;
    // A live process (even one of another user) keeps its temp files.
    return ::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH;
}

}  // namespace

void removeStaleTempFiles(const std::string& dir) {
    const std::string key = fs::absolute(dir.empty() ? "." : dir).lexically_normal().string();
    {
        std::lock_guard<std::mutex> lock(batchState().mutex);
        if (!batchState().cleanedDirs.insert(key).second) return;
    }
    std::error_code ec;
    for (fs::directory_iterator it(key, ec), end; !ec && it != end; it.increment(ec)) {
        std::error_code ignored;
        if (it->is_regular_file(ignored) && isStaleTemp(it->path().filename().string())) fs::remove(it->path(), ignored);
    }
}

std::string tempPathFor(const std::string& path, bool keepExtension) {
    const fs::path target(path);
    const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
    removeStaleTempFiles(dir.string());
    const std::string stem = keepExtension ? target.stem().string() : target.filename().string();
    return (dir / ("." + stem + kTempTag + std::to_string(::getpid()) + "@" + hostTag() + "_" + std::to_string(g_tempCounter++) +
                   (keepExtension ? target.extension().string() : std::string())))
        .string();
}

void commitTempFile(const std::string& temp, const std::string& path) {
    {
        std::lock_guard<std::mutex> lock(batchState().mutex);
        if (OutputBatch* batch = batchState().current) {
            batch->stage(temp, path);
            return;
        }
    }
    std::error_code ec;
    fs::rename(temp, path, ec);
    if (ec) {
        fs::remove(temp, ec);
        throw std::runtime_error("cannot rename into " + path + ": " + ec.message());
    }
}

OutputBatch::OutputBatch() {
    std::lock_guard<std::mutex> lock(batchState().mutex);
    if (batchState().current) throw std::logic_error("OutputBatch: one batch at a time");
    batchState().current = this;
}

OutputBatch::~OutputBatch() {
    {
        std::lock_guard<std::mutex> lock(batchState().mutex);
        if (batchState().current == this) batchState().current = nullptr;
    }
    std::error_code ec;
    for (const auto& kv : staged_) fs::remove(kv.second, ec);
}

// Called with the batch state's mutex held.
void OutputBatch::stage(const std::string& temp, const std::string& path) {
    const std::string key = fs::absolute(path).lexically_normal().string();
    auto it = staged_.find(key);
    if (it != staged_.end()) {
        std::error_code ec;
        fs::remove(it->second, ec);
        it->second = temp;
        return;
    }
    order_.push_back(key);
    staged_[key] = temp;
}

void OutputBatch::commit(const std::string& mainPath) {
    {
        std::lock_guard<std::mutex> lock(batchState().mutex);
        if (batchState().current == this) batchState().current = nullptr;
    }
    const std::string mainKey = mainPath.empty() ? "" : fs::absolute(mainPath).lexically_normal().string();
    std::vector<std::string> order;
    for (const auto& k : order_)
        if (k != mainKey) order.push_back(k);
    if (staged_.count(mainKey)) order.push_back(mainKey);
    for (const auto& key : order) {
        const std::string temp = staged_.at(key);
        std::error_code ec;
        fs::rename(temp, key, ec);
        if (ec) throw std::runtime_error("cannot rename into " + key + ": " + ec.message());
        staged_.erase(key);
    }
    order_.clear();
}

void writeFileAtomic(const std::string& path, const std::string& bytes) {
    const std::string temp = tempPathFor(path, false);
    {
        std::ofstream out(temp, std::ios::binary | std::ios::trunc);
        if (!out) throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
        out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
        out.flush();
        if (!out) {
            std::error_code ec;
            fs::remove(temp, ec);
            throw std::runtime_error("write failed for " + path);
        }
    }
    commitTempFile(temp, path);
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

namespace detail {

void requireNearPlate(cv::Point2d xy, cv::Size plate, const std::string& file, const std::string& where) {
    const double w = plate.width, h = plate.height;
    require(xy.x >= -kPlateSizes * w && xy.x <= (1 + kPlateSizes) * w && xy.y >= -kPlateSizes * h &&
                xy.y <= (1 + kPlateSizes) * h,
            file, where,
            cv::format("[%g, %g] is more than %g plate sizes off the %dx%d plate", xy.x, xy.y, kPlateSizes, plate.width,
                       plate.height));
}

}  // namespace detail

}  // namespace ccap
}  // namespace cv

// SOLVED.json (output of ccap-solve, docs/formats.md) and its timing sidecar.
#include <opencv2/ccap/solver.hpp>

#include <algorithm>
#include <cmath>

#include <opencv2/ccap/error.hpp>

#include "util/params_io.hpp"
#include "util/round.hpp"

namespace cv {
namespace ccap {

namespace {
// The point states' spellings in SOLVED.json.
const detail::EnumSpelling<PointState> kPointStates[] = {
    {PointState::Key, "key"}, {PointState::Pin, "pin"}, {PointState::Solved, "solved"}};
}  // namespace

std::string pointStateName(PointState s) { return detail::enumName(kPointStates, s); }

namespace {
Json energiesToJson(const TermEnergies& e) {
    return Json{{"length", e.length}, {"curvature", e.curvature}, {"area", e.area}, {"velocity", e.velocity},
                {"edge", e.edge},     {"region", e.region},       {"total", e.total}};
}
TermEnergies energiesFromJson(const Json& j) {
    TermEnergies e;
    e.length = j.at("length").get<double>();
    e.curvature = j.at("curvature").get<double>();
    e.area = j.at("area").get<double>();
    e.velocity = j.at("velocity").get<double>();
    e.edge = j.at("edge").get<double>();
    e.region = j.at("region").get<double>();
    e.total = j.at("total").get<double>();
    return e;
}
PointState parseState(const std::string& s, const std::string& file, const std::string& where) {
    return detail::parseEnum(kPointStates, s, file, where, "point state");
}
}  // namespace

Json solvedToJson(const Solved& s, const std::string& solvedPath) {
    Json j;
    j["ccap"] = "solved";
    j["version"] = kSolvedVersion;
    if (s.slice.present) j["slice"] = sliceToJson(s.slice, solvedPath);
    auto rel = [&](const char* key, const std::string& p) {
        if (!p.empty()) j[key] = relativeTo(solvedPath, p);
    };
    rel("shot", s.shotPath);
    rel("centers", s.centresPath);
    rel("fields", s.fieldsDir);
    rel("pins", s.pinsPath);
    rel("init", s.initPath);
    j["options"] = s.options.is_null() ? Json::object() : s.options;
    Json subs = Json::array();
    for (const SubsequenceReport& r : s.subsequences) {
        Json stages = Json::array();
        for (const StageReport& st : r.stages)
            stages.push_back({{"name", st.name},
                              {"iterations", st.iterations},
                              {"termination", st.termination},
                              {"initialCost", st.initialCost},
                              {"finalCost", st.finalCost}});
        subs.push_back({{"index", r.index},
                        {"firstKey", r.firstKey},
                        {"lastKey", r.lastKey},
                        {"pins", r.pins},
                        {"iterations", r.iterations},
                        {"termination", r.termination},
                        {"energyBefore", energiesToJson(r.before)},
                        {"energyAfter", energiesToJson(r.after)},
                        {"stages", stages}});
    }
    j["subsequences"] = subs;
    Json frames = Json::object();
    for (const auto& [f, sf] : s.frames) {
        Json states = Json::array();
        for (PointState st : sf.state) states.push_back(pointStateName(st));
        frames[std::to_string(f)] = {{"xy", positionsToJson(sf.xy)}, {"state", states}};
        if (!sf.evidence.empty()) {
            Json ev = Json::array();
            for (const PartEvidence& e : sf.evidence)
                ev.push_back({{"edge", detail::round3(e.edge)}, {"centre", detail::round3(e.centre)}, {"flow", detail::round3(e.flow)}, {"flagged", e.flagged}});
            frames[std::to_string(f)]["evidence"] = ev;
        }
    }
    j["frames"] = frames;
    return j;
}

void writeSolvedFile(const std::string& path, const Solved& solved) { writeJsonAtomic(path, solvedToJson(solved, path)); }

Solved readSolvedFile(const std::string& path) {
    const Json j = readJsonFile(path, "solved", kSolvedVersion);
    Solved s;
    auto abs = [&](const char* key) { return j.contains(key) ? resolveRelativeTo(path, j[key].get<std::string>()) : ""; };
    s.shotPath = abs("shot");
    s.centresPath = abs("centers");
    s.fieldsDir = abs("fields");
    s.pinsPath = abs("pins");
    s.initPath = abs("init");
    s.options = j.value("options", Json::object());
    if (j.contains("slice")) s.slice = sliceFromJson(j.at("slice"), path);
    for (const Json& r : j.at("subsequences")) {
        SubsequenceReport rep;
        rep.index = r.at("index").get<int>();
        rep.firstKey = r.at("firstKey").get<int>();
        rep.lastKey = r.at("lastKey").get<int>();
        rep.pins = r.value("pins", 0);
        rep.iterations = r.at("iterations").get<int>();
        rep.termination = r.at("termination").get<std::string>();
        rep.before = energiesFromJson(r.at("energyBefore"));
        rep.after = energiesFromJson(r.at("energyAfter"));
        for (const Json& st : r.value("stages", Json::array()))
            rep.stages.push_back({st.at("name").get<std::string>(), st.at("iterations").get<int>(),
                                  st.at("termination").get<std::string>(), st.at("initialCost").get<double>(),
                                  st.at("finalCost").get<double>()});
        s.subsequences.push_back(rep);
    }
    for (const auto& [key, fr] : j.at("frames").items()) {
        const std::string where = "/frames/" + key;
        const int frame = parseFrameKey(key, path, where);
        SolvedFrame sf;
        sf.xy = positionsFromJson(fr.at("xy"));
        for (const Json& st : fr.at("state")) sf.state.push_back(parseState(st.get<std::string>(), path, where + "/state"));
        require(sf.state.size() == sf.xy.size(), path, where + "/xy",
                "has " + std::to_string(sf.xy.size()) + " points, /state has " + std::to_string(sf.state.size()));
        if (fr.contains("evidence")) {
            const Json& ev = fr.at("evidence");
            require(ev.is_array(), path, where + "/evidence", "is not an array");
            for (size_t i = 0; i < ev.size(); ++i) {
                const std::string at = where + "/evidence/" + std::to_string(i);
                const Json& e = ev[i];
                require(e.is_object(), path, at, "is not an object");
                auto number = [&](const char* name, double lo, double hi) {
                    require(e.contains(name) && e[name].is_number(), path, at + "/" + name, "missing or not a number");
                    const double v = e[name].get<double>();
                    require(v >= lo && v <= hi, path, at + "/" + name, "is out of range");
                    return v;
                };
                PartEvidence pe;
                pe.edge = number("edge", 0, 1);
                pe.centre = number("centre", -1, 1e7);
                pe.flow = number("flow", -1, 1e7);
                require(e.contains("flagged") && e["flagged"].is_boolean(), path, at + "/flagged", "missing or not true/false");
                pe.flagged = e["flagged"].get<bool>();
                sf.evidence.push_back(pe);
            }
        }
        s.frames[frame] = sf;
    }
    return s;
}

Solved readSolvedFile(const std::string& path, const Shot& shot) {
    Solved s = readSolvedFile(path);
    require(!s.frames.empty(), path, "/frames", "no solved frames");
    for (const auto& [frame, sf] : s.frames) {
        const std::string where = "/frames/" + std::to_string(frame);
        require(frame >= shot.firstFrame && frame <= shot.lastFrame, path, where,
                "frame is outside the shot " + std::to_string(shot.firstFrame) + ".." + std::to_string(shot.lastFrame));
        require(static_cast<int>(sf.xy.size()) == shot.rig.numPoints(), path, where + "/xy",
                "has " + std::to_string(sf.xy.size()) + " positions; the rig has " + std::to_string(shot.rig.numPoints()));
        for (size_t i = 0; i < sf.xy.size(); ++i)
            require(std::isfinite(sf.xy[i].x) && std::isfinite(sf.xy[i].y), path, where + "/xy/" + std::to_string(i),
                    "non-finite coordinate");
        require(sf.evidence.empty() || static_cast<int>(sf.evidence.size()) == shot.rig.numParts(), path,
                where + "/evidence",
                "has " + std::to_string(sf.evidence.size()) + " entries; the rig has " + std::to_string(shot.rig.numParts()) + " parts");
    }
    // A frame missing inside the solve's range would be a hole in every output.
    for (int f = s.frames.begin()->first; f <= s.frames.rbegin()->first; ++f)
        require(s.frames.count(f) == 1, path, "/frames/" + std::to_string(f),
                "missing: the solve covers frames " + std::to_string(s.frames.begin()->first) + ".." +
                    std::to_string(s.frames.rbegin()->first));
    return s;
}

Json solvedTimingJson(const Solved& s) {
    Json subs = Json::array();
    double total = 0;
    int frames = 0;
    for (const SubsequenceReport& r : s.subsequences) {
        subs.push_back({{"index", r.index}, {"seconds", r.seconds}, {"intermediateFrames", std::max(0, r.lastKey - r.firstKey - 1)}});
        total += r.seconds;
        frames += std::max(0, r.lastKey - r.firstKey - 1);
    }
    return Json{{"ccap", "solved-timing"},
                {"version", 1},
                {"subsequences", subs},
                {"cpuSeconds", total},
                {"secondsPerIntermediateFrame", frames > 0 ? total / frames : 0.0}};
}

std::string timingSidecarPath(const std::string& solvedPath) {
    std::string stem = solvedPath;
    const std::string ext = ".json";
    if (stem.size() >= ext.size() && stem.compare(stem.size() - ext.size(), ext.size(), ext) == 0)
        stem.resize(stem.size() - ext.size());
    return stem + ".timing.json";
}

}  // namespace ccap
}  // namespace cv

// The editing model: a shot's labels, centres, pins and solution, its undo history and its files.
#include <opencv2/ccap/edit.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <tuple>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/sequence.hpp>

namespace fs = std::filesystem;

namespace cv {
namespace ccap {

namespace {

constexpr size_t kMaxUndo = 500;

std::string absolutePath(const std::string& p) { return p.empty() ? p : fs::absolute(p).lexically_normal().string(); }

bool sameCentres(const EditState& a, const EditState& b) {
    // The part names too: a rename must rewrite CENTERS.json, whose names are checked against SHOT.json.
    if (a.hasCentres != b.hasCentres || a.centres.partNames != b.centres.partNames ||
        a.centres.frames.size() != b.centres.frames.size())
        return false;
    for (const auto& [f, cs] : a.centres.frames) {
        auto it = b.centres.frames.find(f);
        if (it == b.centres.frames.end() || it->second.size() != cs.size()) return false;
        for (size_t j = 0; j < cs.size(); ++j)
            if (cs[j].xy != it->second[j].xy || cs[j].edited != it->second[j].edited) return false;
    }
    return true;
}

bool samePins(const std::vector<Pin>& a, const std::vector<Pin>& b) {
    if (a.size() != b.size()) return false;
    for (size_t i = 0; i < a.size(); ++i)
        if (a[i].frame != b[i].frame || a[i].point != b[i].point || a[i].xy != b[i].xy) return false;
    return true;
}

bool sameParts(const std::vector<Part>& a, const std::vector<Part>& b) {
    if (a.size() != b.size()) return false;
    for (size_t i = 0; i < a.size(); ++i)
        if (a[i].name != b[i].name || a[i].points != b[i].points) return false;
    return true;
}

bool sameLabels(const EditState& a, const EditState& b) {
    return a.plates == b.plates && a.firstFrame == b.firstFrame && a.lastFrame == b.lastFrame && a.keys == b.keys &&
           a.pointNames == b.pointNames && sameParts(a.parts, b.parts) && a.keyPositions == b.keyPositions &&
           a.layers == b.layers;
}

// A RIG.json as a draft: schema-checked, but points may belong to no part (a Rig would refuse it).
void readDraftRig(const std::string& path, EditState& s) {
    const Json doc = readJsonFile(path, "rig", 1);
    s.plates = doc.at("plates").get<std::string>();
    s.firstFrame = doc.at("frames").at(0).get<int>();
    s.lastFrame = doc.at("frames").at(1).get<int>();
    require(s.firstFrame <= s.lastFrame, path, "/frames", "the first frame is after the last");
    require(static_cast<long long>(s.lastFrame) - s.firstFrame < kMaxShotFrames, path, "/frames", "too many frames");
    s.keys = doc.at("keys").get<std::vector<int>>();
    require(std::is_sorted(s.keys.begin(), s.keys.end()) && std::adjacent_find(s.keys.begin(), s.keys.end()) == s.keys.end(),
            path, "/keys", "key frames must be sorted and distinct");
    require(s.keys.front() == s.firstFrame && s.keys.back() == s.lastFrame, path, "/keys",
            "must start with the first frame and end with the last");
    if (doc.contains("points"))
        for (const auto& p : doc.at("points")) s.pointNames.push_back(p.value("name", std::string()));
    const int n = static_cast<int>(s.pointNames.size());
    if (doc.contains("parts"))
        for (size_t j = 0; j < doc.at("parts").size(); ++j) {
            const Json& p = doc.at("parts").at(j);
            Part part{p.at("name").get<std::string>(), p.at("points").get<std::vector<int>>()};
            for (size_t i = 0; i < part.points.size(); ++i)
                require(part.points[i] >= 0 && part.points[i] < n, path,
                        "/parts/" + std::to_string(j) + "/points/" + std::to_string(i), "point index out of range");
            s.parts.push_back(std::move(part));
        }
    if (doc.contains("positions"))
        for (const auto& kv : doc.at("positions").items()) {
            const std::string where = "/positions/" + kv.key();
            const int key = parseFrameKey(kv.key(), path, where);
            require(std::binary_search(s.keys.begin(), s.keys.end(), key), path, where, "is not a key frame");
            Positions xy = positionsFromJson(kv.value());
            require(static_cast<int>(xy.size()) == n, path, where,
                    "has " + std::to_string(xy.size()) + " positions; the rig has " + std::to_string(n) + " points");
            s.keyPositions[key] = std::move(xy);
        }
    if (doc.contains("layers"))
        for (const auto& kv : doc.at("layers").items())
            s.layers[parseFrameKey(kv.key(), path, "/layers/" + kv.key())] = kv.value().get<std::vector<int>>();
}

// The "ccap" field of a file (each reader then checks the file whole).
std::string fileKind(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    require(in.good(), path, "", "cannot be read");
    std::ostringstream text;
    text << in.rdbuf();
    const Json doc = parseJsonText(text.str(), path);
    require(doc.is_object() && doc.contains("ccap") && doc.at("ccap").is_string(), path, "/ccap", "missing: not a ccap file");
    return doc.at("ccap").get<std::string>();
}

}  // namespace

EditDocument EditDocument::open(const std::string& path) {
    const std::string kind = fileKind(path);
    EditDocument doc;
    std::string rigPath, colorSpace = "auto", colorConfig;
    if (kind == "rig") {
        rigPath = path;
    } else if (kind == "shot") {
        const Shot shot = readShotFile(path);
        doc.files_.shot = absolutePath(path);
        rigPath = shot.rigPath;
        colorSpace = shot.colorSpace;
        colorConfig = shot.colorConfig;
    } else if (kind == "solved") {
        Solved solved = readSolvedFile(path);
        require(!solved.shotPath.empty(), path, "/shot", "names no SHOT.json");
        const Shot shot = readShotFile(solved.shotPath);
        solved = readSolvedFile(path, shot);
        doc.files_.solved = absolutePath(path);
        doc.files_.shot = solved.shotPath;
        doc.files_.centres = solved.centresPath;
        doc.files_.fields = solved.fieldsDir;
        doc.files_.pins = solved.pinsPath;
        rigPath = shot.rigPath;
        colorSpace = shot.colorSpace;
        colorConfig = shot.colorConfig;
        doc.adoptSolved(std::move(solved), shot, path);
    } else {
        throw InputError(path, "/ccap", "ccap-edit opens a RIG.json, SHOT.json or SOLVED.json, not a '" + kind + "' file");
    }
    doc.files_.rig = absolutePath(rigPath);
    readDraftRig(doc.files_.rig, doc.state_);
    doc.platesAbsolute_ = resolveRelativeTo(doc.files_.rig, doc.state_.plates);
    doc.colorSpace_ = colorSpace;
    doc.colorConfig_ = colorConfig;
    PlateSequence plates(doc.platesAbsolute_, doc.state_.firstFrame, doc.state_.lastFrame, colorSpace, colorConfig);
    doc.imageSize_ = plates.size();
    if (!doc.files_.centres.empty()) doc.setFile("centers", doc.files_.centres);
    if (!doc.files_.pins.empty()) doc.setFile("pins", doc.files_.pins);
    doc.saved_ = doc.state_;
    return doc;
}

EditDocument EditDocument::fromPlates(const std::string& platesPattern, int firstFrame, int lastFrame,
                                      const std::string& rigOut) {
    require(firstFrame < lastFrame, "option", "--frames", "needs a first and a later last frame");
    require(static_cast<long long>(lastFrame) - firstFrame < kMaxShotFrames, "option", "--frames", "too many frames");
    require(hasFrameToken(platesPattern), "option", "--plates", "'" + platesPattern + "' has no frame token (####, %04d)");
    EditDocument doc;
    doc.files_.rig = absolutePath(rigOut);
    doc.platesAbsolute_ = absolutePath(platesPattern);
    doc.state_.plates = relativeTo(doc.files_.rig, doc.platesAbsolute_);
    doc.state_.firstFrame = firstFrame;
    doc.state_.lastFrame = lastFrame;
    doc.state_.keys = {firstFrame, lastFrame};
    PlateSequence plates(doc.platesAbsolute_, firstFrame, lastFrame);
    plates.checkAll();
    doc.imageSize_ = plates.size();
    // A new document is unsaved until its RIG.json exists.
    doc.saved_ = doc.state_;
    doc.saved_.plates.clear();
    return doc;
}

void EditDocument::setFile(const std::string& role, const std::string& path) {
    const std::string p = absolutePath(path);
    if (role == "centers") {
        files_.centres = p;
        if (!fs::exists(p)) return;
        state_.centres = readCentresFile(p, shot());
        state_.hasCentres = true;
        if (files_.fields.empty()) files_.fields = state_.centres.fieldsDir;
    } else if (role == "pins") {
        files_.pins = p;
        if (!fs::exists(p)) return;
        state_.pins = readPinsFile(p, shot());
        sortPins();
    } else if (role == "fields") {
        files_.fields = p;
    } else if (role == "solved") {
        files_.solved = p;
        if (fs::exists(p)) adoptSolved(readSolvedFile(p, shot()), shot(), p);
    } else if (role == "shot") {
        files_.shot = p;
    } else {
        throw InputError("option", role, "unknown file role");
    }
    saved_ = state_;
}

const Solved* EditDocument::saveInit() const {
    if (!hasSolvedOnDisk_) return nullptr;
    // ccap-solve refuses an --init of another rig.
    for (const auto& [f, sf] : solvedOnDisk_.frames)
        if (static_cast<int>(sf.xy.size()) != numPoints()) return nullptr;
    return &solvedOnDisk_;
}

void EditDocument::adoptSolved(Solved solved, const Shot& shot, const std::string& path) {
    solveOptions_.read(solved.options, path, "/options");
    solveOptions_.subsequence = -1;
    for (const auto& [f, sf] : solved.frames)
        if (!shot.isKey(f)) state_.solution[f] = sf.xy;
    solvedOnDisk_ = std::move(solved);
    hasSolvedOnDisk_ = true;
}

bool EditDocument::isKey(int frame) const { return std::binary_search(state_.keys.begin(), state_.keys.end(), frame); }

int EditDocument::keyAtOrBefore(int frame) const {
    auto it = std::upper_bound(state_.keys.begin(), state_.keys.end(), frame);
    return it == state_.keys.begin() ? state_.keys.front() : *(it - 1);
}

Positions EditDocument::keyPositions(int key) const {
    for (auto it = std::upper_bound(state_.keys.begin(), state_.keys.end(), key); it != state_.keys.begin();) {
        --it;
        auto p = state_.keyPositions.find(*it);
        if (p != state_.keyPositions.end()) return p->second;
    }
    return Positions(static_cast<size_t>(numPoints()), cv::Point2d(imageSize_.width / 2.0, imageSize_.height / 2.0));
}

Positions EditDocument::positionsAt(int frame) const {
    if (isKey(frame)) return keyPositions(frame);
    Positions xy;
    auto it = state_.solution.find(frame);
    if (it != state_.solution.end() && static_cast<int>(it->second.size()) == numPoints()) {
        xy = it->second;
    } else {
        const int a = keyAtOrBefore(frame);
        const int b = *std::upper_bound(state_.keys.begin(), state_.keys.end(), frame);
        const Positions pa = keyPositions(a), pb = keyPositions(b);
        const double s = static_cast<double>(frame - a) / (b - a);
        xy.resize(pa.size());
        for (size_t i = 0; i < pa.size(); ++i) xy[i] = (1 - s) * pa[i] + s * pb[i];
    }
    for (const Pin& pin : state_.pins)
        if (pin.frame == frame && pin.point < static_cast<int>(xy.size())) xy[static_cast<size_t>(pin.point)] = pin.xy;
    return xy;
}

const Pin* EditDocument::pinAt(int frame, int point) const {
    for (const Pin& pin : state_.pins)
        if (pin.frame == frame && pin.point == point) return &pin;
    return nullptr;
}

const PartCentre* EditDocument::centreAt(int frame, int part) const {
    if (!state_.hasCentres) return nullptr;
    auto it = state_.centres.frames.find(frame);
    if (it == state_.centres.frames.end() || part < 0 || part >= static_cast<int>(it->second.size())) return nullptr;
    return &it->second[static_cast<size_t>(part)];
}

std::vector<int> EditDocument::layersAt(int key) const {
    for (auto it = std::upper_bound(state_.keys.begin(), state_.keys.end(), key); it != state_.keys.begin();) {
        --it;
        auto l = state_.layers.find(*it);
        if (l != state_.layers.end()) return l->second;
    }
    return {};
}

void EditDocument::push(const std::string& what, bool merge) {
    redo_.clear();
    if (merge && !undo_.empty() && undo_.back().what == what) return;
    undo_.push_back({what, state_});
    if (undo_.size() > kMaxUndo) undo_.erase(undo_.begin());
}

void EditDocument::requirePoint(int point) const {
    require(point >= 0 && point < numPoints(), "edit", "point " + std::to_string(point), "no such point");
}

void EditDocument::requirePart(int part) const {
    require(part >= 0 && part < static_cast<int>(state_.parts.size()), "edit", "part " + std::to_string(part), "no such part");
}

void EditDocument::sortPins() {
    std::sort(state_.pins.begin(), state_.pins.end(),
              [](const Pin& a, const Pin& b) { return std::tie(a.frame, a.point) < std::tie(b.frame, b.point); });
}

int EditDocument::addPoint(int key, cv::Point2d xy) {
    require(isKey(key), "edit", "frame " + std::to_string(key), "points are added on key frames");
    require(numPoints() < kMaxRigPoints, "edit", "points", "a rig has at most " + std::to_string(kMaxRigPoints) + " points");
    push("add point", false);
    if (state_.keyPositions.count(key) == 0) state_.keyPositions[key] = keyPositions(key);
    state_.pointNames.push_back("");
    for (auto& [k, pos] : state_.keyPositions) pos.push_back(xy);
    // Solved frames get the new point where the keys put it (the same place on every key).
    for (auto& [f, pos] : state_.solution) pos.push_back(xy);
    return numPoints() - 1;
}

void EditDocument::movePoint(int frame, int point, cv::Point2d xy, bool merge) {
    requirePoint(point);
    require(frame >= state_.firstFrame && frame <= state_.lastFrame, "edit", "frame " + std::to_string(frame), "outside the shot");
    if (isKey(frame)) {
        push("move point " + std::to_string(point) + " on key " + std::to_string(frame), merge);
        if (state_.keyPositions.count(frame) == 0) state_.keyPositions[frame] = keyPositions(frame);
        state_.keyPositions[frame][static_cast<size_t>(point)] = xy;
        return;
    }
    push("pin point " + std::to_string(point) + " on " + std::to_string(frame), merge);
    for (Pin& pin : state_.pins)
        if (pin.frame == frame && pin.point == point) {
            pin.xy = xy;
            return;
        }
    state_.pins.push_back({frame, point, xy});
    sortPins();
}

void EditDocument::deletePoint(int point) {
    requirePoint(point);
    push("delete point " + std::to_string(point), false);
    state_.pointNames.erase(state_.pointNames.begin() + point);
    for (auto& [k, pos] : state_.keyPositions) pos.erase(pos.begin() + point);
    std::vector<Part> kept;
    std::vector<size_t> keptIndex;
    for (size_t j = 0; j < state_.parts.size(); ++j) {
        Part part = state_.parts[j];
        part.points.erase(std::remove(part.points.begin(), part.points.end(), point), part.points.end());
        for (int& i : part.points)
            if (i > point) --i;
        if (part.points.size() >= 3) {
            kept.push_back(std::move(part));
            keptIndex.push_back(j);
        }
    }
    auto keepParts = [&](auto& perPart) {
        std::remove_reference_t<decltype(perPart)> out;
        for (size_t j : keptIndex)
            if (j < perPart.size()) out.push_back(perPart[j]);
        perPart = std::move(out);
    };
    for (auto& [k, layer] : state_.layers) keepParts(layer);
    keepParts(state_.centres.partNames);
    for (auto& [f, cs] : state_.centres.frames) keepParts(cs);
    state_.parts = std::move(kept);
    for (auto& [f, pos] : state_.solution) pos.erase(pos.begin() + point);
    std::vector<Pin> pins;
    for (Pin pin : state_.pins) {
        if (pin.point == point) continue;
        if (pin.point > point) --pin.point;
        pins.push_back(pin);
    }
    state_.pins = std::move(pins);
}

int EditDocument::addPart(const std::vector<int>& points, std::string name) {
    require(points.size() >= 3, "edit", "part", "a part needs at least 3 points");
    require(static_cast<int>(state_.parts.size()) < kMaxRigParts, "edit", "parts", "too many parts");
    std::set<int> seen;
    for (int p : points) {
        requirePoint(p);
        require(seen.insert(p).second, "edit", "part", "point " + std::to_string(p) + " twice in one part");
    }
    if (name.empty()) name = "part " + std::to_string(state_.parts.size());
    for (const Part& part : state_.parts) require(part.name != name, "edit", "part", "the name '" + name + "' is taken");
    push("add part " + name, false);
    state_.parts.push_back({name, points});
    for (auto& [k, layer] : state_.layers) layer.push_back(0);
    // Until ccap-pretrack runs again, the new part's centre is where the shown positions put it, with
    // no confidence (the improved solve gives it no weight) and flagged for a look.
    if (state_.hasCentres) {
        state_.centres.partNames.push_back(name);
        for (auto& [f, cs] : state_.centres.frames) {
            PartCentre c;
            c.xy = c.pretracked = vertexMean(partPolygon(state_.parts.back(), positionsAt(f)));
            c.fromKey = keyAtOrBefore(f);
            c.confidence = 0;
            c.flagged = true;
            cs.push_back(c);
        }
    }
    return static_cast<int>(state_.parts.size()) - 1;
}

void EditDocument::renamePart(int part, const std::string& name) {
    requirePart(part);
    require(!name.empty(), "edit", "part " + std::to_string(part), "a part needs a name");
    for (size_t j = 0; j < state_.parts.size(); ++j)
        require(static_cast<int>(j) == part || state_.parts[j].name != name, "edit", "part", "the name '" + name + "' is taken");
    push("rename part " + std::to_string(part), false);
    state_.parts[static_cast<size_t>(part)].name = name;
    if (state_.hasCentres && part < static_cast<int>(state_.centres.partNames.size()))
        state_.centres.partNames[static_cast<size_t>(part)] = name;
}

void EditDocument::raisePart(int key, int part, int steps) {
    require(isKey(key), "edit", "frame " + std::to_string(key), "layers are set on key frames");
    requirePart(part);
    push("layer of part " + std::to_string(part) + " on key " + std::to_string(key), false);
    std::vector<int> layer = layersAt(key);
    if (layer.size() != state_.parts.size()) layer.assign(state_.parts.size(), 0);
    if (state_.layers.empty() && key != state_.keys.front()) state_.layers[state_.keys.front()] = layer;
    layer[static_cast<size_t>(part)] += steps;
    state_.layers[key] = layer;
}

void EditDocument::copyKeyToNext(int key) {
    require(isKey(key) && key != state_.keys.back(), "edit", "frame " + std::to_string(key), "is not a key with a key after it");
    const int next = *std::upper_bound(state_.keys.begin(), state_.keys.end(), key);
    push("copy key " + std::to_string(key) + " to " + std::to_string(next), false);
    state_.keyPositions[next] = keyPositions(key);
}

void EditDocument::makeKey(int frame) {
    require(frame > state_.firstFrame && frame < state_.lastFrame && !isKey(frame), "edit", "frame " + std::to_string(frame),
            "is a key already");
    const Positions xy = positionsAt(frame);
    push("make " + std::to_string(frame) + " a key", false);
    state_.keys.insert(std::upper_bound(state_.keys.begin(), state_.keys.end(), frame), frame);
    state_.keyPositions[frame] = xy;
    // A key has labels, not centres, pins or a solution.
    state_.centres.frames.erase(frame);
    state_.solution.erase(frame);
    state_.pins.erase(std::remove_if(state_.pins.begin(), state_.pins.end(), [&](const Pin& p) { return p.frame == frame; }),
                      state_.pins.end());
}

void EditDocument::moveCentre(int frame, int part, cv::Point2d xy, bool merge) {
    requirePart(part);
    require(centreAt(frame, part) != nullptr, "edit", "frame " + std::to_string(frame), "has no centre for this part");
    push("move centre of part " + std::to_string(part) + " on " + std::to_string(frame), merge);
    PartCentre& c = state_.centres.frames[frame][static_cast<size_t>(part)];
    c.xy = xy;
    c.edited = true;
}

void EditDocument::removePin(int frame, int point) {
    auto it = std::find_if(state_.pins.begin(), state_.pins.end(),
                           [&](const Pin& p) { return p.frame == frame && p.point == point; });
    require(it != state_.pins.end(), "edit", "frame " + std::to_string(frame), "no pin on point " + std::to_string(point));
    push("remove pin " + std::to_string(point) + " on " + std::to_string(frame), false);
    state_.pins.erase(it);
}

void EditDocument::setSolution(const std::map<int, Positions>& frames, const std::string& what) {
    for (const auto& [f, xy] : frames)
        require(!isKey(f) && static_cast<int>(xy.size()) == numPoints(), "edit", "frame " + std::to_string(f),
                "a solution needs every point on intermediate frames");
    push(what, false);
    for (const auto& [f, xy] : frames) state_.solution[f] = xy;
}

bool EditDocument::undo() {
    if (undo_.empty()) return false;
    redo_.push_back({undo_.back().what, state_});
    state_ = std::move(undo_.back().state);
    undo_.pop_back();
    return true;
}

bool EditDocument::redo() {
    if (redo_.empty()) return false;
    undo_.push_back({redo_.back().what, state_});
    state_ = std::move(redo_.back().state);
    redo_.pop_back();
    return true;
}

bool EditDocument::dirty() const {
    return !sameLabels(state_, saved_) || !sameCentres(state_, saved_) || !samePins(state_.pins, saved_.pins) ||
           state_.solution != saved_.solution;
}

Json EditDocument::rigJson() const {
    Json doc = {{"ccap", "rig"}, {"version", 1}, {"plates", state_.plates},
                {"frames", {state_.firstFrame, state_.lastFrame}}, {"keys", state_.keys}};
    if (!state_.pointNames.empty()) {
        Json points = Json::array();
        for (const auto& n : state_.pointNames) {
            Json p = Json::object();
            if (!n.empty()) p["name"] = n;
            points.push_back(p);
        }
        doc["points"] = points;
    }
    if (!state_.parts.empty()) {
        Json parts = Json::array();
        for (const auto& p : state_.parts) parts.push_back(Json{{"name", p.name}, {"points", p.points}});
        doc["parts"] = parts;
    }
    if (!state_.keyPositions.empty()) {
        Json positions = Json::object();
        for (const auto& [k, xy] : state_.keyPositions) positions[std::to_string(k)] = positionsToJson(xy);
        doc["positions"] = positions;
    }
    if (!state_.layers.empty()) {
        Json layers = Json::object();
        for (const auto& [k, l] : state_.layers) layers[std::to_string(k)] = l;
        doc["layers"] = layers;
    }
    return doc;
}

Shot EditDocument::shot() const {
    const std::string file = files_.rig.empty() ? std::string("RIG.json") : files_.rig;
    // The same order of checks as ccap-label: the document, then the rig, then the shot.
    const Json doc = rigJson();
    validateJson(doc, "rig", file);
    for (const char* field : {"points", "parts", "positions"})
        require(doc.contains(field), file, std::string("/") + field, "missing");
    RigLabels labels;
    labels.rig = Rig(state_.pointNames, state_.parts, file);
    labels.plates = state_.plates;
    labels.firstFrame = state_.firstFrame;
    labels.lastFrame = state_.lastFrame;
    labels.keys = state_.keys;
    labels.positions = state_.keyPositions;
    labels.layers = state_.layers;
    labels.path = file;
    // The plates' colour space as ccap-label was told it (SHOT.json keeps it; RIG.json does not hold it).
    Shot shot = makeShot(labels, platesAbsolute_, imageSize_, colorSpace_);
    shot.colorConfig = colorConfig_;
    if (!files_.shot.empty()) shot.path = files_.shot;
    return shot;
}

std::string EditDocument::labelCheck() const {
    try {
        shot();
        return "";
    } catch (const InputError& e) {
        return e.what();
    }
}

SaveReport EditDocument::save(const std::function<Solved(const Shot&)>& solveForSave) {
    SaveReport report;
    const bool labelsChanged = !sameLabels(state_, saved_);
    if (labelsChanged || !fs::exists(files_.rig)) {
        require(!files_.rig.empty(), "edit", "RIG.json", "no file to save the labels to (-o)");
        writeJsonAtomic(files_.rig, rigJson());
        report.written.push_back(files_.rig);
    }
    report.labelCheck = labelCheck();
    if (!report.labelCheck.empty()) {
        saved_ = state_;
        return report;
    }
    const Shot shot = this->shot();
    if (labelsChanged && !files_.shot.empty()) {
        writeShotFile(files_.shot, shot);
        report.written.push_back(files_.shot);
    }
    {
        if (state_.hasCentres && !sameCentres(state_, saved_) && !files_.centres.empty()) {
            writeCentresFile(files_.centres, state_.centres);
            report.written.push_back(files_.centres);
        }
        const bool pinsChanged = !samePins(state_.pins, saved_.pins);
        if (pinsChanged) {
            if (files_.pins.empty() && !files_.solved.empty())
                files_.pins = (fs::path(files_.solved).parent_path() / "PINS.json").string();
            require(!files_.pins.empty(), "edit", "PINS.json", "no file to save the pins to (--pins)");
            writePinsFile(files_.pins, state_.pins);
            report.written.push_back(files_.pins);
        }
        const bool solveInputsChanged = labelsChanged || pinsChanged || !sameCentres(state_, saved_) ||
                                        state_.solution != saved_.solution;
        if (solveInputsChanged && solveForSave && !files_.solved.empty()) {
            Solved solved = solveForSave(shot);
            solved.shotPath = files_.shot;
            solved.centresPath = files_.centres;
            solved.fieldsDir = files_.fields;
            solved.pinsPath = state_.pins.empty() ? std::string() : files_.pins;
            solved.initPath = saveInit() ? files_.solved : std::string();
            writeSolvedFile(files_.solved, solved);
            report.written.push_back(files_.solved);
            for (const auto& [f, sf] : solved.frames)
                if (!shot.isKey(f)) state_.solution[f] = sf.xy;
            solvedOnDisk_ = std::move(solved);
            hasSolvedOnDisk_ = true;
        }
    }
    saved_ = state_;
    return report;
}

}  // namespace ccap
}  // namespace cv

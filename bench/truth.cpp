// The truth the benchmark scores against, from the synthetic generator, a hand-labelled
// truth_frames.json (shared/real) or a Lottie truth.json (shared/realmotion); the layers a person
// would label, from the truth's draw order; the fresh generator seeds.
#include "bench_core.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/files.hpp>

namespace ccap_bench {

using cv::ccap::InputError;
using cv::ccap::Json;
using cv::ccap::require;
using cv::ccap::Shot;

bool BenchTruth::isKey(int frame) const { return std::binary_search(keys.begin(), keys.end(), frame); }

bool BenchTruth::hasCentres() const {
    const std::vector<int> scored = intermediateFrames(*this);
    return !scored.empty() && std::all_of(scored.begin(), scored.end(), [&](int f) { return !at(f).centres.empty(); });
}

bool BenchTruth::hasCurves() const {
    const std::vector<int> scored = intermediateFrames(*this);
    return !scored.empty() && std::all_of(scored.begin(), scored.end(), [&](int f) { return !at(f).curves.empty(); });
}

BenchTruth truthFromSynthetic(const cv::ccap::GroundTruth& gt) {
    BenchTruth t;
    t.kind = "synthetic";
    t.path = gt.path;
    t.rig = gt.rig;
    t.plates = gt.plates;
    t.firstFrame = gt.firstFrame;
    t.lastFrame = gt.lastFrame;
    t.keys = gt.keys;
    t.imageSize = gt.imageSize;
    for (const auto& g : gt.frames) t.frames[g.frame] = TruthFrame{g.points, g.centres, g.curves, g.drawOrder};
    return t;
}

namespace {

Json parseFile(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw InputError(path, "", "cannot open");
    try {
        return Json::parse(in);
    } catch (const std::exception& e) {
        throw InputError(path, "", std::string("not valid JSON: ") + e.what());
    }
}

const Json& member(const Json& obj, const std::string& key, const std::string& file, const std::string& where) {
    require(obj.is_object(), file, where.empty() ? "/" : where, "expected an object");
    auto it = obj.find(key);
    require(it != obj.end(), file, where + "/" + key, "missing");
    return *it;
}

double number(const Json& j, const std::string& file, const std::string& where) {
    require(j.is_number() && std::isfinite(j.get<double>()), file, where, "expected a finite number");
    return j.get<double>();
}

cv::Point2d point(const Json& j, const std::string& file, const std::string& where) {
    require(j.is_array() && j.size() == 2, file, where, "expected [x, y]");
    return {number(j[0], file, where + "/0"), number(j[1], file, where + "/1")};
}

Positions points(const Json& j, size_t n, const std::string& file, const std::string& where) {
    require(j.is_array(), file, where, "expected an array of [x, y]");
    require(j.size() == n, file, where,
            "expected " + std::to_string(n) + " points (one per rig point), found " + std::to_string(j.size()));
    Positions out;
    for (size_t i = 0; i < n; ++i) out.push_back(point(j[i], file, where + "/" + std::to_string(i)));
    return out;
}

int integer(const Json& j, const std::string& file, const std::string& where) {
    if (j.is_string()) return cv::ccap::parseFrameKey(j.get<std::string>(), file, where);
    require(j.is_number_integer(), file, where, "expected an integer");
    return j.get<int>();
}

BenchTruth fromShot(const Shot& shot, const std::string& kind, const std::string& path) {
    BenchTruth t;
    t.kind = kind;
    t.path = path;
    t.rig = shot.rig;
    t.plates = shot.plates;
    t.firstFrame = shot.firstFrame;
    t.lastFrame = shot.lastFrame;
    t.keys = shot.keys;
    t.imageSize = shot.imageSize;
    return t;
}

//! The rig segment between points a and b (either direction), or -1.
int segmentIndex(const cv::ccap::Rig& rig, int a, int b) {
    const auto& segs = rig.segments();
    for (size_t k = 0; k < segs.size(); ++k)
        if ((segs[k].a == a && segs[k].b == b) || (segs[k].a == b && segs[k].b == a)) return static_cast<int>(k);
    return -1;
}

}  // namespace

BenchTruth readLabelledTruth(const std::string& path, const Shot& shot) {
    BenchTruth t = fromShot(shot, "labelled", path);
    const Json doc = parseFile(path);
    const Json& frames = member(doc, "frames", path, "");
    require(frames.is_object() && !frames.empty(), path, "/frames", "expected an object of frame -> points, not empty");
    const size_t n = static_cast<size_t>(shot.rig.numPoints());
    for (const auto& [key, value] : frames.items()) {
        const std::string where = "/frames/" + key;
        const int f = cv::ccap::parseFrameKey(key, path, where);
        require(f > shot.firstFrame && f < shot.lastFrame && !shot.isKey(f), path, where,
                "frame " + std::to_string(f) + " is not an intermediate frame of the shot (" +
                    std::to_string(shot.firstFrame) + "-" + std::to_string(shot.lastFrame) + ", keys excluded)");
        t.frames[f].points = points(value, n, path, where);
    }
    return t;
}

BenchTruth readLottieTruth(const std::string& path, const Shot& shot) {
    BenchTruth t = fromShot(shot, "lottie", path);
    const Json doc = parseFile(path);
    const std::string format = "cartoon-contour-lottie/1";
    require(member(doc, "format", path, "") == format, path, "/format", "expected \"" + format + "\"");
    const cv::ccap::Rig& rig = shot.rig;
    const int np = rig.numPoints(), nparts = rig.numParts();

    const Json& size = member(doc, "image_size", path, "");
    require(size.is_array() && size.size() == 2, path, "/image_size", "expected [width, height]");
    const cv::Size imageSize(integer(size[0], path, "/image_size/0"), integer(size[1], path, "/image_size/1"));
    require(shot.imageSize.empty() || imageSize == shot.imageSize, path, "/image_size",
            "the plates are " + std::to_string(shot.imageSize.width) + "x" + std::to_string(shot.imageSize.height));

    const Json& keys = member(doc, "key_frames", path, "");
    require(keys.is_array(), path, "/key_frames", "expected an array of frames");
    std::vector<int> k;
    for (size_t i = 0; i < keys.size(); ++i) k.push_back(integer(keys[i], path, "/key_frames/" + std::to_string(i)));
    require(k == shot.keys, path, "/key_frames", "differs from the rig's keys");

    const Json& names = member(doc, "control_point_names", path, "");
    require(names.is_array() && names.size() == size_t(np), path, "/control_point_names",
            "expected " + std::to_string(np) + " names (the rig's points)");
    for (int i = 0; i < np; ++i)
        require(names[size_t(i)] == rig.pointNames()[size_t(i)], path, "/control_point_names/" + std::to_string(i),
                "differs from the rig's point name \"" + rig.pointNames()[size_t(i)] + "\"");

    // Parts by name; their points must be the rig's.
    const Json& parts = member(doc, "parts", path, "");
    require(parts.is_array() && parts.size() == size_t(nparts), path, "/parts",
            "expected " + std::to_string(nparts) + " parts (the rig's)");
    for (size_t j = 0; j < parts.size(); ++j) {
        const std::string where = "/parts/" + std::to_string(j);
        const Json& name = member(parts[j], "name", path, where);
        require(name.is_string() && rig.partIndex(name.get<std::string>()) >= 0, path, where + "/name", "not a part of the rig");
        const cv::ccap::Part& p = rig.parts()[size_t(rig.partIndex(name.get<std::string>()))];
        const Json& pts = member(parts[j], "points", path, where);
        require(pts.is_array() && pts == Json(p.points), path, where + "/points", "differs from the rig's part \"" + p.name + "\"");
    }

    // Segments by their truth key ("a-b") -> rig segment index; inked per rig segment.
    const Json& segments = member(doc, "segments", path, "");
    require(segments.is_array(), path, "/segments", "expected an array");
    std::map<std::string, int> segmentOf;
    std::vector<bool> inked(rig.segments().size(), false);
    for (size_t j = 0; j < segments.size(); ++j) {
        const std::string where = "/segments/" + std::to_string(j);
        const Json& key = member(segments[j], "key", path, where);
        require(key.is_string(), path, where + "/key", "expected a string");
        const int a = integer(member(segments[j], "a", path, where), path, where + "/a");
        const int b = integer(member(segments[j], "b", path, where), path, where + "/b");
        const int s = segmentIndex(rig, a, b);
        require(s >= 0, path, where, "points " + std::to_string(a) + " and " + std::to_string(b) + " are not a segment of the rig");
        const Json& ink = member(segments[j], "inked", path, where);
        require(ink.is_boolean(), path, where + "/inked", "expected true or false");
        segmentOf[key.get<std::string>()] = s;
        inked[size_t(s)] = ink.get<bool>();
    }
    require(segmentOf.size() == rig.segments().size(), path, "/segments",
            "expected the rig's " + std::to_string(rig.segments().size()) + " segments once each");

    const Json& perFrame = member(doc, "per_frame", path, "");
    require(perFrame.is_array(), path, "/per_frame", "expected an array");
    for (size_t i = 0; i < perFrame.size(); ++i) {
        const std::string where = "/per_frame/" + std::to_string(i);
        const Json& pf = perFrame[i];
        const int f = integer(member(pf, "frame", path, where), path, where + "/frame");
        require(f >= shot.firstFrame && f <= shot.lastFrame, path, where + "/frame", "outside the shot");
        require(!t.has(f), path, where + "/frame", "frame " + std::to_string(f) + " given twice");
        TruthFrame tf;
        tf.points = points(member(pf, "points", path, where), size_t(np), path, where + "/points");

        const Json& centres = member(pf, "part_centers", path, where);
        tf.centres.resize(size_t(nparts));
        for (int j = 0; j < nparts; ++j) {
            const std::string& name = rig.parts()[size_t(j)].name;
            tf.centres[size_t(j)] = point(member(centres, name, path, where + "/part_centers"), path,
                                          where + "/part_centers/" + name);
        }

        const Json& curves = member(pf, "curves", path, where);
        const Json& visibility = member(pf, "segment_visibility", path, where);
        tf.curves.resize(rig.segments().size());
        for (const auto& [key, s] : segmentOf) {
            const double vis = number(member(visibility, key, path, where + "/segment_visibility"), path,
                                      where + "/segment_visibility/" + key);
            require(vis >= 0 && vis <= 1, path, where + "/segment_visibility/" + key, "expected a share in 0..1");
            const Json& c = member(curves, key, path, where + "/curves");
            require(c.is_array() && c.size() >= 2, path, where + "/curves/" + key, "expected at least 2 [x, y]");
            std::vector<cv::Point2d> curve;
            for (size_t q = 0; q < c.size(); ++q) curve.push_back(point(c[q], path, where + "/curves/" + key + "/" + std::to_string(q)));
            if (inked[size_t(s)] && vis >= kVisibleShare) tf.curves[size_t(s)] = curve;
        }

        const Json& z = member(pf, "z_order", path, where);
        require(z.is_array() && z.size() == size_t(nparts), path, where + "/z_order",
                "expected every part's name once, back to front");
        std::set<int> seen;
        for (size_t q = 0; q < z.size(); ++q) {
            const int j = z[q].is_string() ? rig.partIndex(z[q].get<std::string>()) : -1;
            require(j >= 0 && seen.insert(j).second, path, where + "/z_order/" + std::to_string(q),
                    "not a part of the rig, or given twice");
            tf.drawOrder.push_back(j);
        }
        t.frames[f] = tf;
    }
    for (int f = shot.firstFrame; f <= shot.lastFrame; ++f)
        require(t.has(f), path, "/per_frame", "frame " + std::to_string(f) + " is missing");
    return t;
}

std::vector<int> layersFromDrawOrder(const std::vector<int>& drawOrder, int numParts) {
    std::vector<int> layers(size_t(numParts), -1);
    CV_Assert(drawOrder.size() == size_t(numParts));
    for (size_t i = 0; i < drawOrder.size(); ++i) {
        const int p = drawOrder[i];
        CV_Assert(p >= 0 && p < numParts && layers[size_t(p)] < 0);
        layers[size_t(p)] = static_cast<int>(i);
    }
    return layers;
}

std::map<int, std::vector<int>> keyLayersFromTruth(const BenchTruth& truth) {
    std::map<int, std::vector<int>> out;
    for (int k : truth.keys)
        if (truth.has(k) && !truth.at(k).drawOrder.empty())
            out[k] = layersFromDrawOrder(truth.at(k).drawOrder, truth.rig.numParts());
    return out;
}

std::vector<uint64_t> freshSeeds(uint64_t base, size_t kinds) {
    std::vector<uint64_t> out;
    for (size_t i = 0; i < kinds; ++i) {
        // splitmix64 of (base, kind): well spread, the same on every machine.
        uint64_t z = base + 0x9e3779b97f4a7c15ULL * (i + 1);
        z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
        z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
        z ^= z >> 31;
        out.push_back(1000 + z % 1000000000ULL);
    }
    return out;
}

uint64_t dateSeed(std::time_t t) {
    std::tm tm{};
    gmtime_r(&t, &tm);
    return static_cast<uint64_t>((tm.tm_year + 1900) * 10000 + (tm.tm_mon + 1) * 100 + tm.tm_mday);
}

}  // namespace ccap_bench

// Rough part centres (paper 2.2.1, steps 1-3 and Algorithm 1) and the robust search beyond it.
#include <opencv2/ccap/pretrack.hpp>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cmath>
#include <limits>
#include <mutex>
#include <numeric>
#include <queue>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include <opencv2/ccap/error.hpp>

namespace cv {
namespace ccap {

// ---------------------------------------------------------------------------------------------
// CENTERS.json

namespace {

constexpr double kEditTolerance = 1e-6;

double round3(double v) { return std::round(v * 1000.0) / 1000.0; }
double round6(double v) { return std::round(v * 1e6) / 1e6; }

Json pointJson(cv::Point2d p) { return Json::array({round3(p.x), round3(p.y)}); }

cv::Point2d pointFrom(const Json& j) { return {j.at(0).get<double>(), j.at(1).get<double>()}; }

}  // namespace

bool isEdited(const PartCenter& c) {
    return c.edited || std::abs(c.xy.x - c.pretracked.x) > kEditTolerance ||
           std::abs(c.xy.y - c.pretracked.y) > kEditTolerance;
}

Centers readCentersFile(const std::string& path) {
    const Json doc = readJsonFile(path, "centers", kCentersVersion);
    Centers c;
    c.shotPath = resolveRelativeTo(path, doc.at("shot").get<std::string>());
    c.fieldsDir = resolveRelativeTo(path, doc.at("fields").get<std::string>());
    c.mode = doc.at("mode").get<std::string>();
    c.parameters = doc.contains("parameters") ? doc.at("parameters") : Json::object();
    for (const auto& [key, arr] : doc.at("frames").items()) {
        const std::string w = "/frames/" + key;
        int frame = 0;
        try {
            frame = std::stoi(key);
        } catch (const std::exception&) {
            throw InputError(path, w, "frame number expected");
        }
        std::vector<PartCenter> parts;
        for (size_t i = 0; i < arr.size(); ++i) {
            const Json& e = arr[i];
            const std::string wi = w + "/" + std::to_string(i);
            PartCenter pc;
            pc.xy = pointFrom(e.at("xy"));
            require(std::isfinite(pc.xy.x) && std::isfinite(pc.xy.y), path, wi + "/xy", "is not finite");
            // A centre written without "pretracked" was made by a person or a script: an edit.
            pc.pretracked = e.contains("pretracked") ? pointFrom(e.at("pretracked")) : pc.xy;
            pc.edited = e.value("edited", false) || !e.contains("pretracked");
            pc.colorDifference = e.value("color_difference", 0.0);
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

Centers readCentersFile(const std::string& path, const Shot& shot) {
    Centers c = readCentersFile(path);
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
    return c;
}

void writeCentersFile(const std::string& path, const Centers& centers) {
    Json doc;
    doc["ccap"] = "centers";
    doc["version"] = kCentersVersion;
    doc["shot"] = relativeTo(path, centers.shotPath);
    doc["fields"] = relativeTo(path, centers.fieldsDir);
    doc["mode"] = centers.mode;
    doc["parameters"] = centers.parameters.is_object() ? centers.parameters : Json::object();
    const auto& names = centers.partNames;
    doc["parts"] = names;
    Json frames = Json::object();
    for (const auto& [frame, parts] : centers.frames) {
        Json arr = Json::array();
        for (size_t j = 0; j < parts.size(); ++j) {
            const PartCenter& p = parts[j];
            Json e;
            if (j < names.size()) e["part"] = names[j];
            e["xy"] = pointJson(p.xy);
            e["pretracked"] = pointJson(p.pretracked);
            e["color_difference"] = round3(p.colorDifference);
            e["from_key"] = p.fromKey;
            e["confidence"] = round3(std::min(1.0, std::max(0.0, p.confidence)));
            e["flagged"] = p.flagged;
            e["edited"] = isEdited(p);
            arr.push_back(e);
        }
        frames[std::to_string(frame)] = arr;
    }
    doc["frames"] = frames;
    writeJsonAtomic(path, doc);
}

int keepEdits(Centers& fresh, const Centers& previous) {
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

// ---------------------------------------------------------------------------------------------
// Algorithm 1

cv::Matx23d fitAffine(const std::vector<cv::Point2d>& from, const std::vector<cv::Point2d>& to) {
    CV_Assert(from.size() == to.size() && from.size() >= 3);
    const int n = int(from.size());
    // Centre both sets first: better conditioned normal equations for image-sized coordinates.
    cv::Point2d mf(0, 0), mt(0, 0);
    for (int i = 0; i < n; ++i) mf += from[size_t(i)], mt += to[size_t(i)];
    mf *= 1.0 / n;
    mt *= 1.0 / n;
    cv::Mat A(n, 3, CV_64F), B(n, 2, CV_64F);
    for (int i = 0; i < n; ++i) {
        A.at<double>(i, 0) = from[size_t(i)].x - mf.x;
        A.at<double>(i, 1) = from[size_t(i)].y - mf.y;
        A.at<double>(i, 2) = 1.0;
        B.at<double>(i, 0) = to[size_t(i)].x - mt.x;
        B.at<double>(i, 1) = to[size_t(i)].y - mt.y;
    }
    cv::Mat X;
    cv::solve(A, B, X, cv::DECOMP_SVD);  // 3x2, minimum-norm for degenerate (collinear) polygons
    cv::Matx23d T;
    for (int r = 0; r < 2; ++r) {
        const double a = X.at<double>(0, r), b = X.at<double>(1, r), c = X.at<double>(2, r);
        T(r, 0) = a;
        T(r, 1) = b;
        T(r, 2) = c + (r == 0 ? mt.x : mt.y) - a * mf.x - b * mf.y;
    }
    return T;
}

namespace {

constexpr int kShift = 8;  // fixed-point bits for sub-pixel polygon rasterisation

//! Fills a polygon (image coordinates) into an 8-bit mask whose (0,0) is at @p origin.
void fillPolygon(cv::Mat& mask, const std::vector<cv::Point2d>& poly, cv::Point origin) {
    std::vector<cv::Point> pts;
    pts.reserve(poly.size());
    const double s = double(1 << kShift);
    for (const auto& p : poly)
        pts.emplace_back(int(std::lround((p.x - origin.x) * s)), int(std::lround((p.y - origin.y) * s)));
    cv::fillPoly(mask, std::vector<std::vector<cv::Point>>{pts}, cv::Scalar(255), cv::LINE_8, kShift);
}

cv::Rect polygonBox(const std::vector<cv::Point2d>& poly) {
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    for (const auto& p : poly) {
        x0 = std::min(x0, p.x), y0 = std::min(y0, p.y);
        x1 = std::max(x1, p.x), y1 = std::max(y1, p.y);
    }
    const int ix0 = int(std::floor(x0)), iy0 = int(std::floor(y0));
    const int ix1 = int(std::ceil(x1)), iy1 = int(std::ceil(y1));
    return {ix0, iy0, ix1 - ix0 + 1, iy1 - iy0 + 1};
}

//! Dark pixels of a BGR image: the ink lines, which belong to no part's fill.
cv::Mat inkMask(const cv::Mat& bgr) {
    std::vector<cv::Mat> ch;
    cv::split(bgr, ch);
    return cv::max(cv::max(ch[0], ch[1]), ch[2]) < 90;
}

//! A region of @p img that may extend past its borders (replicated).
cv::Mat regionReplicated(const cv::Mat& img, cv::Rect r) {
    const cv::Rect inside = r & cv::Rect(0, 0, img.cols, img.rows);
    if (inside == r) return img(r);
    cv::Mat out;
    if (inside.area() == 0) {
        // Entirely outside: replicate the nearest border pixel.
        const int x = std::min(std::max(r.x, 0), img.cols - 1), y = std::min(std::max(r.y, 0), img.rows - 1);
        cv::Mat px = img(cv::Rect(x, y, 1, 1));
        cv::copyMakeBorder(px, out, 0, r.height - 1, 0, r.width - 1, cv::BORDER_REPLICATE);
        return out;
    }
    cv::copyMakeBorder(img(inside), out, inside.y - r.y, r.br().y - inside.br().y, inside.x - r.x,
                       r.br().x - inside.br().x, cv::BORDER_REPLICATE);
    return out;
}

}  // namespace

ColouredPolygon affineColour(const cv::Mat& source, const std::vector<cv::Point2d>& sourcePolygon,
                             const std::vector<cv::Point2d>& targetPolygon, int ring, double edgeWeight,
                             const cv::Mat& sourceDoubt, double doubtWeight) {
    CV_Assert(source.type() == CV_8UC3 && sourcePolygon.size() == targetPolygon.size() && sourcePolygon.size() >= 3);
    CV_Assert(ring >= 0);
    ColouredPolygon out;
    cv::Rect box = polygonBox(targetPolygon);
    box = cv::Rect(box.x - ring, box.y - ring, box.width + 2 * ring, box.height + 2 * ring);
    out.origin = box.tl();
    out.centre = vertexMean(targetPolygon);
    out.mask = cv::Mat::zeros(box.size(), CV_8U);
    fillPolygon(out.mask, targetPolygon, out.origin);
    cv::Mat band, inner;
    if (ring > 0) {
        inner = out.mask.clone();
        // The outline's ink belongs to the part: take a ring outside the polygon, and weight the band
        // along the outline (inside and out) so flat fills of the same colour do not match as well.
        const cv::Mat k = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * ring + 1, 2 * ring + 1));
        cv::Mat grown, shrunk;
        cv::dilate(out.mask, grown, k);
        cv::erode(out.mask, shrunk, k);
        band = grown & ~shrunk;
        out.mask = grown;
    }
    if (cv::countNonZero(out.mask) == 0) {
        // Sliver polygon: keep the pixel under its centre so the search still has something.
        const cv::Point c(int(std::lround(out.centre.x)) - box.x, int(std::lround(out.centre.y)) - box.y);
        out.mask.at<uchar>(std::min(std::max(c.y, 0), box.height - 1), std::min(std::max(c.x, 0), box.width - 1)) = 255;
    }
    out.pixels = cv::countNonZero(out.mask);

    // Step 1: T maps the target polygon onto the source polygon.
    const cv::Matx23d T = fitAffine(targetPolygon, sourcePolygon);
    // Step 2: sample the source at T p.
    cv::Mat mapx(box.size(), CV_32F), mapy(box.size(), CV_32F);
    for (int y = 0; y < box.height; ++y) {
        float* mx = mapx.ptr<float>(y);
        float* my = mapy.ptr<float>(y);
        const double py = y + box.y;
        for (int x = 0; x < box.width; ++x) {
            const double px = x + box.x;
            mx[x] = float(T(0, 0) * px + T(0, 1) * py + T(0, 2));
            my[x] = float(T(1, 0) * px + T(1, 1) * py + T(1, 2));
        }
    }
    cv::Mat sampled;
    cv::remap(source, sampled, mapx, mapy, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    // Inside the source polygon and the source image.
    cv::Rect sbox = polygonBox(sourcePolygon);
    sbox = cv::Rect(sbox.x - ring, sbox.y - ring, sbox.width + 2 * ring, sbox.height + 2 * ring);
    cv::Mat smask = cv::Mat::zeros(sbox.size(), CV_8U);
    fillPolygon(smask, sourcePolygon, sbox.tl());
    if (ring > 0)
        cv::dilate(smask, smask, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * ring + 1, 2 * ring + 1)));
    cv::Mat inside(box.size(), CV_8U);
    for (int y = 0; y < box.height; ++y) {
        const float* mx = mapx.ptr<float>(y);
        const float* my = mapy.ptr<float>(y);
        const uchar* m = out.mask.ptr<uchar>(y);
        uchar* d = inside.ptr<uchar>(y);
        for (int x = 0; x < box.width; ++x) {
            const int qx = int(std::lround(mx[x])), qy = int(std::lround(my[x]));
            const bool inImage = qx >= 0 && qy >= 0 && qx < source.cols && qy < source.rows;
            const int sx = qx - sbox.x, sy = qy - sbox.y;
            const bool inPoly = sx >= 0 && sy >= 0 && sx < sbox.width && sy < sbox.height && smask.at<uchar>(sy, sx);
            d[x] = (m[x] && inImage && inPoly) ? 255 : 0;
        }
    }
    if (cv::countNonZero(inside) == 0) {
        // Nothing maps inside (degenerate source): take the sampled colours as they are.
        out.mask.copyTo(inside);
    }
    out.direct = inside;

    // Step 3: every other pixel takes the colour of its nearest coloured pixel.
    out.image = cv::Mat::zeros(box.size(), CV_8UC3);
    sampled.copyTo(out.image, inside);
    if (cv::countNonZero(inside) < out.pixels) {
        cv::Mat notColoured = inside == 0, dist, labels;
        cv::distanceTransform(notColoured, dist, labels, cv::DIST_L2, cv::DIST_MASK_5, cv::DIST_LABEL_PIXEL);
        // Labels number the zero (coloured) pixels; map each label back to its pixel.
        std::vector<cv::Point> where(size_t(box.area()) + 1);
        for (int y = 0; y < box.height; ++y)
            for (int x = 0; x < box.width; ++x)
                if (inside.at<uchar>(y, x)) where[size_t(labels.at<int>(y, x))] = {x, y};
        for (int y = 0; y < box.height; ++y)
            for (int x = 0; x < box.width; ++x)
                if (out.mask.at<uchar>(y, x) && !inside.at<uchar>(y, x))
                    out.image.at<cv::Vec3b>(y, x) = out.image.at<cv::Vec3b>(where[size_t(labels.at<int>(y, x))]);
    }
    out.mask.convertTo(out.weight, CV_32F, 1.0 / 255.0);
    if (ring > 0 && edgeWeight != 1.0) out.weight.setTo(cv::Scalar(edgeWeight), band);
    if (ring > 0) {
        // Outside the polygon only the ink counts: what lies beyond it (paper, another part) moves.
        out.weight.setTo(cv::Scalar(0), (inner == 0) & (inkMask(out.image) == 0));
    }
    if (!sourceDoubt.empty() && doubtWeight != 1.0) {
        // Pixels whose source colour may belong to another part (covered by it on the source frame) count less.
        CV_Assert(sourceDoubt.type() == CV_8U && sourceDoubt.size() == source.size());
        cv::Mat doubt;
        cv::remap(sourceDoubt, doubt, mapx, mapy, cv::INTER_NEAREST, cv::BORDER_CONSTANT, cv::Scalar(0));
        out.doubted = (doubt != 0) & out.mask;
        const cv::Mat less = out.weight * doubtWeight;
        less.copyTo(out.weight, doubt);
    }
    out.weightSum = cv::sum(out.weight.mul(out.weight))[0];
    return out;
}

int fillDoubted(ColouredPolygon& templ, const ColouredPolygon& other) {
    if (templ.doubted.empty()) return 0;
    CV_Assert(other.image.size() == templ.image.size() && other.origin == templ.origin && other.weight.size() == templ.image.size());
    cv::Mat take = templ.doubted & other.mask;
    if (!other.doubted.empty()) take &= ~other.doubted;
    const int taken = cv::countNonZero(take);
    if (taken == 0) return 0;
    other.image.copyTo(templ.image, take);
    other.weight.copyTo(templ.weight, take);
    templ.doubted.setTo(0, take);
    templ.weightSum = cv::sum(templ.weight.mul(templ.weight))[0];
    return taken;
}

namespace {

//! The parts' polygons rasterised on a key and each part's fill colour.
struct KeyLayers {
    std::vector<cv::Mat> own;       // CV_8U, 255 inside part j's polygon
    cv::Mat ink;                    // dark pixels
    std::vector<cv::Vec3d> fill;    // per-channel median where no other part overlaps it, ink left out
    std::vector<bool> hasFill;      // false: no pixel of its own (wholly behind others)
    std::vector<int> area;          // pixels of each polygon
};

KeyLayers keyLayers(const cv::Mat& key, const std::vector<std::vector<cv::Point2d>>& polygons) {
    CV_Assert(key.type() == CV_8UC3);
    const size_t np = polygons.size();
    KeyLayers L;
    L.own.resize(np);
    cv::Mat any = cv::Mat::zeros(key.size(), CV_8U), twice = cv::Mat::zeros(key.size(), CV_8U);
    for (size_t j = 0; j < np; ++j) {
        L.own[j] = cv::Mat::zeros(key.size(), CV_8U);
        fillPolygon(L.own[j], polygons[j], cv::Point(0, 0));
        L.area.push_back(cv::countNonZero(L.own[j]));
        twice |= any & L.own[j];
        any |= L.own[j];
    }
    L.ink = inkMask(key);
    L.fill.resize(np);
    L.hasFill.assign(np, false);
    for (size_t j = 0; j < np; ++j) {
        const cv::Mat alone = L.own[j] & ~twice & ~L.ink;
        const int count = cv::countNonZero(alone);
        if (count < 8) continue;
        for (int c = 0; c < 3; ++c) {
            cv::Mat hist;
            const int bins = 256;
            const float range[] = {0, 256};
            const float* ranges[] = {range};
            cv::calcHist(&key, 1, &c, alone, hist, 1, &bins, ranges);
            double acc = 0;
            int v = 0;
            while (v < 255 && (acc += hist.at<float>(v)) * 2 < count) ++v;
            L.fill[j][c] = v;
        }
        L.hasFill[j] = true;
    }
    return L;
}

double squaredDistance(const cv::Vec3b& a, const cv::Vec3d& b) {
    double s = 0;
    for (int c = 0; c < 3; ++c) s += (a[c] - b[c]) * (a[c] - b[c]);
    return s;
}

//! Calls @p f(x, y, colour) for every non-ink pixel where the polygons of parts @p j and @p o overlap.
template <class F>
void forOverlap(const cv::Mat& key, const KeyLayers& L, size_t j, size_t o, F f) {
    const cv::Mat both = L.own[j] & L.own[o] & ~L.ink;
    const cv::Rect box = cv::boundingRect(both);
    for (int y = box.y; y < box.br().y; ++y)
        for (int x = box.x; x < box.br().x; ++x)
            if (both.at<uchar>(y, x)) f(x, y, key.at<cv::Vec3b>(y, x));
}

/** Share of inked pixels along part @p j's outline where it runs inside part @p o (away from o's own
outline), @p box bounding their overlap; -1 when too little of it does. A part drawn in front has its
outline inked there, one behind a part of its own colour does not. */
double inkedOutlineInside(const KeyLayers& L, const std::vector<std::vector<cv::Point2d>>& polygons, size_t j, size_t o,
                          cv::Rect box) {
    if (box.area() == 0) return -1;
    // Away from o's outline: o's polygon shrunk by a little more than a line's width.
    const int margin = 4;
    const cv::Rect roi = (box + cv::Size(2 * margin + 2, 2 * margin + 2) - cv::Point(margin + 1, margin + 1)) &
                         cv::Rect(0, 0, L.ink.cols, L.ink.rows);
    cv::Mat inner;
    cv::erode(L.own[o](roi), inner, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * margin + 1, 2 * margin + 1)),
              cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));
    cv::Mat outline = cv::Mat::zeros(roi.size(), CV_8U);
    std::vector<cv::Point> pts;
    for (const auto& p : polygons[j]) pts.push_back(cv::Point(int(std::lround(p.x)) - roi.x, int(std::lround(p.y)) - roi.y));
    cv::polylines(outline, std::vector<std::vector<cv::Point>>{pts}, true, cv::Scalar(255), 3);
    const cv::Mat along = outline & inner;
    const int n = cv::countNonZero(along);
    if (n < 12) return -1;
    return cv::countNonZero(along & L.ink(roi)) / double(n);
}

}  // namespace

std::vector<cv::Mat> coveredOnKey(const cv::Mat& key, const std::vector<std::vector<cv::Point2d>>& polygons) {
    const KeyLayers L = keyLayers(key, polygons);
    const size_t np = polygons.size();
    std::vector<cv::Mat> out(np);
    for (size_t j = 0; j < np; ++j) {
        out[j] = cv::Mat::zeros(key.size(), CV_8U);
        for (size_t o = 0; o < np; ++o) {
            if (o == j) continue;
            // Fills of one colour (a sleeve and its shirt) cannot tell which is in front; the ink can: a part
            // whose outline is not drawn where it runs over the other is behind it there.
            if (L.hasFill[j] && L.hasFill[o] && cv::norm(L.fill[j] - L.fill[o]) < kDistinctFill) {
                const cv::Mat both = L.own[j] & L.own[o];
                if (cv::countNonZero(both) >= kHiddenOverlap * L.area[j]) {
                    const cv::Rect box = cv::boundingRect(both);
                    const double inked = inkedOutlineInside(L, polygons, j, o, box);
                    const double otherInked = inkedOutlineInside(L, polygons, o, j, box);
                    // ... and the other's is, where it runs over this one (or does not run over it at all): two
                    // polygons nearly on top of each other, neither outline drawn, tell nothing.
                    if (inked >= 0 && inked < kHiddenOutlineInk && (otherInked < 0 || otherInked >= inked + 0.2)) {
                        out[j].setTo(255, both & ~L.ink);
                        continue;
                    }
                }
            }
            forOverlap(key, L, j, o, [&](int x, int y, const cv::Vec3b& v) {
                // No fill of its own seen anywhere: the part is behind others wherever they overlap it.
                if (!L.hasFill[j] || (L.hasFill[o] && squaredDistance(v, L.fill[o]) < squaredDistance(v, L.fill[j])))
                    out[j].at<uchar>(y, x) = 255;
            });
        }
    }
    return out;
}

std::vector<std::vector<int>> depthOnKey(const cv::Mat& key, const std::vector<std::vector<cv::Point2d>>& polygons) {
    const KeyLayers L = keyLayers(key, polygons);
    const size_t np = polygons.size();
    std::vector<std::vector<int>> rel(np, std::vector<int>(np, 0));
    for (size_t j = 0; j < np; ++j) {
        for (size_t k = j + 1; k < np; ++k) {
            int overlap = 0, nearJ = 0, nearK = 0;
            forOverlap(key, L, j, k, [&](int, int, const cv::Vec3b& v) {
                ++overlap;
                if (!L.hasFill[j] || !L.hasFill[k]) return;
                const double dj = squaredDistance(v, L.fill[j]), dk = squaredDistance(v, L.fill[k]);
                if (dk < dj) ++nearK;
                else if (dj < dk) ++nearJ;
            });
            // A shared seam rasterises to a sliver in both polygons: not an overlap.
            if (overlap < std::max({20, L.area[j] / 30, L.area[k] / 30})) continue;
            int r = 0;
            if (!L.hasFill[j] && L.hasFill[k]) r = 1;
            else if (L.hasFill[j] && !L.hasFill[k]) r = -1;
            else if (L.hasFill[j] && cv::norm(L.fill[j] - L.fill[k]) >= kDistinctFill) {
                // One colour must clearly dominate the overlap; parts of one colour (a sleeve on a shirt) say nothing.
                if (nearK >= 2 * nearJ && 10 * nearK >= 3 * overlap) r = 1;
                else if (nearJ >= 2 * nearK && 10 * nearJ >= 3 * overlap) r = -1;
            }
            rel[j][k] = r;
            rel[k][j] = -r;
        }
    }
    return rel;
}

// ---------------------------------------------------------------------------------------------
// Masked search

namespace {

//! Integer shift that puts a template centred at @p centre nearest to @p around.
cv::Point shiftFor(cv::Point2d centre, cv::Point2d around) {
    return {int(std::lround(around.x - centre.x)), int(std::lround(around.y - centre.y))};
}
cv::Point shiftFor(const ColouredPolygon& t, cv::Point2d around) { return shiftFor(t.centre, around); }

cv::Mat costMapAtShift(const cv::Mat& frame, const ColouredPolygon& t, cv::Point s0, int radius) {
    CV_Assert(frame.type() == CV_8UC3 && radius >= 0);
    const cv::Rect roi(t.origin.x + s0.x - radius, t.origin.y + s0.y - radius, t.image.cols + 2 * radius,
                       t.image.rows + 2 * radius);
    cv::Mat region, tpl, res;
    regionReplicated(frame, roi).convertTo(region, CV_32F);
    t.image.convertTo(tpl, CV_32F);
    cv::Mat mask = t.weight;
    if (mask.empty()) t.mask.convertTo(mask, CV_32F, 1.0 / 255.0);
    cv::matchTemplate(region, tpl, res, cv::TM_SQDIFF, mask);
    res *= 1.0 / std::max(1.0, t.weight.empty() ? double(t.pixels) : t.weightSum);
    cv::max(res, 0.0, res);  // the FFT formulation leaves tiny negative round-off
    return res;
}

/** costMapAtShift where the frame pixels under @p occluded (CV_8U, the frame's size) are hidden by a part in
front: a template pixel landing there costs @p hiddenCost instead of its colour difference. The masked SSD
expanded into four correlations (OpenCV has no frame-side mask); unmasked regions take the plain path. */
cv::Mat costMapOccluded(const cv::Mat& frame, const ColouredPolygon& t, cv::Point s0, int radius, const cv::Mat& occluded,
                        double hiddenCost) {
    const cv::Rect roi(t.origin.x + s0.x - radius, t.origin.y + s0.y - radius, t.image.cols + 2 * radius,
                       t.image.rows + 2 * radius);
    if (occluded.empty() || hiddenCost <= 0) return costMapAtShift(frame, t, s0, radius);
    const cv::Mat hidden = regionReplicated(occluded, roi);
    if (cv::countNonZero(hidden) == 0) return costMapAtShift(frame, t, s0, radius);
    cv::Mat region, tpl, visible, w2;
    regionReplicated(frame, roi).convertTo(region, CV_32F);
    t.image.convertTo(tpl, CV_32F);
    cv::Mat(hidden == 0).convertTo(visible, CV_32F, 1.0 / 255.0);
    if (t.weight.empty()) t.mask.convertTo(w2, CV_32F, 1.0 / 255.0);
    else w2 = t.weight.mul(t.weight);
    cv::Mat visible3, w23;
    cv::merge(std::vector<cv::Mat>{visible, visible, visible}, visible3);
    cv::merge(std::vector<cv::Mat>{w2, w2, w2}, w23);
    const cv::Mat vF = region.mul(visible3), wT = tpl.mul(w23);
    cv::Mat vF2, wT2;
    cv::transform(region.mul(vF), vF2, cv::Matx13f(1, 1, 1));
    cv::transform(tpl.mul(wT), wT2, cv::Matx13f(1, 1, 1));
    cv::Mat a, b, c, v;
    cv::matchTemplate(vF2, w2, a, cv::TM_CCORR);
    cv::matchTemplate(vF, wT, b, cv::TM_CCORR);
    cv::matchTemplate(visible, wT2, c, cv::TM_CCORR);
    cv::matchTemplate(visible, w2, v, cv::TM_CCORR);
    const double W = std::max(1e-9, cv::sum(w2)[0]);
    cv::Mat res = a - 2 * b + c + hiddenCost * (W - v);
    res *= 1.0 / std::max(1.0, t.weight.empty() ? double(t.pixels) : t.weightSum);
    cv::max(res, 0.0, res);
    return res;
}

//! Sub-pixel offset of the minimum of three samples (parabola), in [-0.5, 0.5].
double parabola(double a, double b, double c) {
    const double d = a - 2 * b + c;
    if (d <= 1e-12) return 0.0;
    return std::min(0.5, std::max(-0.5, 0.5 * (a - c) / d));
}

Match bestOf(const cv::Mat& cost, cv::Point2d firstCentre) {
    double mn = 0;
    cv::Point p;
    cv::minMaxLoc(cost, &mn, nullptr, &p, nullptr);
    Match m;
    m.cost = mn;
    double dx = 0, dy = 0;
    if (p.x > 0 && p.x < cost.cols - 1)
        dx = parabola(cost.at<float>(p.y, p.x - 1), cost.at<float>(p.y, p.x), cost.at<float>(p.y, p.x + 1));
    if (p.y > 0 && p.y < cost.rows - 1)
        dy = parabola(cost.at<float>(p.y - 1, p.x), cost.at<float>(p.y, p.x), cost.at<float>(p.y + 1, p.x));
    m.atBorder = p.x == 0 || p.y == 0 || p.x == cost.cols - 1 || p.y == cost.rows - 1;
    m.centre = firstCentre + cv::Point2d(p.x + dx, p.y + dy);
    return m;
}

}  // namespace

cv::Mat matchCostMap(const cv::Mat& frame, const ColouredPolygon& templ, cv::Point around, int radius) {
    const cv::Point s0 = shiftFor(templ, cv::Point2d(around));
    return costMapAtShift(frame, templ, s0, radius);
}

cv::Mat matchCostMapHidden(const cv::Mat& frame, const ColouredPolygon& templ, cv::Point around, int radius,
                           const cv::Mat& hidden, double hiddenCost) {
    CV_Assert(hidden.empty() || (hidden.type() == CV_8U && hidden.size() == frame.size()));
    return costMapOccluded(frame, templ, shiftFor(templ, cv::Point2d(around)), radius, hidden, hiddenCost);
}

Match searchCentre(const cv::Mat& frame, const ColouredPolygon& templ, cv::Point2d around, int radius) {
    const cv::Point s0 = shiftFor(templ, around);
    const cv::Mat cost = costMapAtShift(frame, templ, s0, radius);
    return bestOf(cost, templ.centre + cv::Point2d(s0) - cv::Point2d(radius, radius));
}

double matchCost(const cv::Mat& frame, const ColouredPolygon& templ, cv::Point2d centre) {
    return double(costMapAtShift(frame, templ, shiftFor(templ, centre), 0).at<float>(0, 0));
}

cv::Point2d alignCentre(const cv::Mat& frame, const ColouredPolygon& t, cv::Point2d centre, double maxShift) {
    const cv::Point s0 = shiftFor(t, centre);
    const int margin = int(std::ceil(maxShift)) + 2;
    const cv::Rect box(t.origin.x + s0.x - margin, t.origin.y + s0.y - margin, t.image.cols + 2 * margin,
                       t.image.rows + 2 * margin);
    const cv::Mat patch = regionReplicated(frame, box);
    cv::Mat region, regionF, tpl, tplF, mask;
    cv::cvtColor(patch, region, cv::COLOR_BGR2GRAY);
    cv::cvtColor(t.image, tpl, cv::COLOR_BGR2GRAY);
    region.convertTo(regionF, CV_32F);
    tpl.convertTo(tplF, CV_32F);
    mask = t.weight.empty() ? t.mask.clone() : cv::Mat(t.weight > 0);
    if (cv::countNonZero(mask) < 12) return centre;
    // Template pixel = W * (region pixel): region (0,0) is box.tl(), the template's (0,0) is t.origin + s0.
    const cv::Point2d frac = centre - (t.centre + cv::Point2d(s0));
    cv::Mat W = (cv::Mat_<float>(2, 3) << 1, 0, float(-margin - frac.x), 0, 1, float(-margin - frac.y));
    const cv::Mat W0 = W.clone();
    // The colour cost (weighted, as the search's) of the template mapped into the region by a 2x3 map.
    cv::Mat regionColour;
    patch.convertTo(regionColour, CV_32F);
    cv::Mat tplColour, weight;
    t.image.convertTo(tplColour, CV_32F);
    weight = t.weight.empty() ? cv::Mat(t.mask.size(), CV_32F, cv::Scalar(1)) : t.weight;
    auto colourCost = [&](const cv::Mat& map) {
        cv::Mat img, w;
        cv::warpAffine(tplColour, img, map, regionColour.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
        cv::warpAffine(weight, w, map, regionColour.size(), cv::INTER_NEAREST | cv::WARP_INVERSE_MAP);
        cv::Mat d = img - regionColour;
        d = d.mul(d);
        cv::Mat d1;
        cv::transform(d, d1, cv::Matx13f(1, 1, 1));
        const cv::Mat w2 = w.mul(w);
        return d1.dot(w2) / std::max(1e-9, cv::sum(w2)[0]);
    };
    try {
        cv::findTransformECC(regionF, tplF, W, cv::MOTION_AFFINE,
                             cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-4), mask, 3);
    } catch (const cv::Exception&) {
        return centre;  // did not converge: keep the pose's centre
    }

    cv::Matx23d A;
    for (int r = 0; r < 2; ++r)
        for (int c = 0; c < 3; ++c) A(r, c) = W.at<float>(r, c);
    const double det = A(0, 0) * A(1, 1) - A(0, 1) * A(1, 0);
    if (!(det > 0.5 && det < 2.0)) return centre;  // folded or blown up: not a part of this size
    // The template's centre in template coordinates, back through the map into the frame.
    const cv::Point2d ct = t.centre - cv::Point2d(t.origin);
    const cv::Point2d q(ct.x - A(0, 2), ct.y - A(1, 2));
    const cv::Point2d inRegion((A(1, 1) * q.x - A(0, 1) * q.y) / det, (-A(1, 0) * q.x + A(0, 0) * q.y) / det);
    const cv::Point2d out = cv::Point2d(box.tl()) + inRegion;
    if (!(std::isfinite(out.x) && std::isfinite(out.y)) || cv::norm(out - centre) > maxShift) return centre;
    // Edges alone can pull a flat part onto a neighbour's outline: the colours must agree better too.
    if (!(colourCost(W) < colourCost(W0))) return centre;
    return out;
}

namespace {

/** matchCost with each pixel's squared difference capped at @p cap (another part in front costs no more than
that); pixels under @p occluded (CV_8U, the frame's size; may be empty) cost min(@p hiddenCost, cap). */
double truncatedCost(const cv::Mat& frame, const ColouredPolygon& t, cv::Point2d centre, double cap,
                     const cv::Mat& occluded = cv::Mat(), double hiddenCost = 0) {
    const cv::Point s0 = shiftFor(t, centre);
    const cv::Rect box(t.origin + s0, t.image.size());
    const cv::Mat region = regionReplicated(frame, box);
    const bool occ = !occluded.empty() && hiddenCost > 0;
    const cv::Mat hidden = occ ? regionReplicated(occluded, box) : cv::Mat();
    double sum = 0;
    for (int y = 0; y < t.image.rows; ++y)
        for (int x = 0; x < t.image.cols; ++x) {
            const float w = t.weight.at<float>(y, x);
            if (w == 0) continue;
            double d2 = 0;
            if (occ && hidden.at<uchar>(y, x)) {
                d2 = hiddenCost;
            } else {
                const cv::Vec3b a = t.image.at<cv::Vec3b>(y, x), b = region.at<cv::Vec3b>(y, x);
                for (int c = 0; c < 3; ++c) d2 += (double(a[c]) - double(b[c])) * (double(a[c]) - double(b[c]));
            }
            sum += double(w) * double(w) * std::min(d2, cap);
        }
    return sum / std::max(1.0, t.weightSum);
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Modes and parameters

std::string searchModeName(SearchMode m) { return m == SearchMode::Paper ? "paper" : "robust"; }

SearchMode parseSearchMode(const std::string& name) {
    if (name == "paper") return SearchMode::Paper;
    if (name == "robust") return SearchMode::Robust;
    throw InputError("--mode", "", "unknown mode '" + name + "' (paper, robust)");
}

double PretrackParams::flagThreshold() const {
    if (flagBelow >= 0) return flagBelow;
    return mode == SearchMode::Paper ? 0.7 : 0.5;
}

int PretrackParams::windowFor(cv::Size imageSize) const {
    if (window > 0) return window;
    return std::max(8, int(std::lround(100.0 * imageSize.height / 480.0)));
}

namespace {

//! The robust-mode parameters by their CENTERS.json names: one table for writing them (toJson) and
//! for setting them by name (ccap-pretrack --set), so the two cannot drift apart.
struct ParamField {
    const char* name;
    double PretrackParams::*real = nullptr;
    int PretrackParams::*integer = nullptr;
    bool PretrackParams::*flag = nullptr;
};
const std::vector<ParamField>& robustFields() {
    using P = PretrackParams;
    static const std::vector<ParamField> fields = {
        {"pyramid_levels", nullptr, &P::pyramidLevels},
        {"coarse_radius", &P::coarseRadius},
        {"prior_sigma", &P::priorSigma},
        {"prior_weight", &P::priorWeight},
        {"candidates", nullptr, &P::candidates},
        {"elsewhere_candidates", nullptr, &P::elsewhereCandidates},
        {"angle_step", &P::angleStep},
        {"angle_range", &P::angleRange},
        {"root_angle_range", &P::rootAngleRange},
        {"angle_sigma", &P::angleSigma},
        {"angle_weight", &P::angleWeight},
        {"rigid_interpolation", nullptr, nullptr, &P::rigidInterpolation},
        {"squash_range", &P::squashRange},
        {"squash_step", &P::squashStep},
        {"squash_sigma", &P::squashSigma},
        {"squash_weight", &P::squashWeight},
        {"joint_slack", &P::jointSlack},
        {"joint_sigma", &P::jointSigma},
        {"joint_weight", &P::jointWeight},
        {"acceleration_sigma", &P::accelerationSigma},
        {"acceleration_weight", &P::accelerationWeight},
        {"soft_pick", &P::softPick},
        {"soft_pick_radius", &P::softPickRadius},
        {"agree_tolerance", &P::agreeTolerance},
        {"parent_doubt", &P::parentDoubt},
        {"doubt_weight", &P::doubtWeight},
        {"hidden_diff", &P::hiddenDiff},
        {"layered_hidden_diff", &P::layeredHiddenDiff},
        {"layered_tracks", nullptr, nullptr, &P::layeredTracks},
        {"front_first", nullptr, nullptr, &P::frontFirst},
        {"align_shift", &P::alignShift},
        {"align_size_fraction", &P::alignSizeFraction},
        {"truncate", &P::truncate},
        {"child_weight", &P::childWeight},
        {"child_turn_range", &P::childTurnRange},
        {"child_turn_step", &P::childTurnStep},
        {"ring", &P::ring},
        {"edge_weight", &P::edgeWeight},
        {"limb_free_search", nullptr, nullptr, &P::limbFreeSearch},
        {"cross_tracks", nullptr, nullptr, &P::crossTracks},
        {"far_key_handicap", &P::farKeyHandicap},
        {"fuse_keys", nullptr, nullptr, &P::fuseKeys},
    };
    return fields;
}

}  // namespace

Json PretrackParams::toJson() const {
    Json j;
    j["mode"] = searchModeName(mode);
    j["window"] = window;
    if (mode == SearchMode::Robust)
        for (const ParamField& f : robustFields()) {
            if (f.real) j[f.name] = this->*f.real;
            if (f.integer) j[f.name] = this->*f.integer;
            if (f.flag) j[f.name] = this->*f.flag;
        }
    j["flag_below"] = flagThreshold();
    return j;
}

void PretrackParams::set(const std::string& name, const std::string& value) {
    const std::string what = name + "=" + value;
    auto number = [&]() {
        double v = 0;
        if (!parseFiniteNumber(value, v)) throw InputError("option", "--set", "'" + what + "': the value is not a number");
        return v;
    };
    if (name == "window" || name == "flag_below") {
        const double v = number();
        if (name == "window") {
            if (v < 0 || v != std::floor(v)) throw InputError("option", "--set", "'" + what + "': needs a whole number >= 0");
            window = int(v);
        } else {
            flagBelow = v;
        }
        return;
    }
    for (const ParamField& f : robustFields()) {
        if (name != f.name) continue;
        if (f.flag) {
            if (value == "true" || value == "1") this->*f.flag = true;
            else if (value == "false" || value == "0") this->*f.flag = false;
            else throw InputError("option", "--set", "'" + what + "': needs true or false");
        } else if (f.integer) {
            const double v = number();
            const double lowest = name == "candidates" ? 1 : -1;
            if (v != std::floor(v) || v < lowest)
                throw InputError("option", "--set", "'" + what + "': needs a whole number >= " + std::to_string(int(lowest)));
            this->*f.integer = int(v);
        } else {
            const double v = number();
            if (v < 0) throw InputError("option", "--set", "'" + what + "': must not be negative");
            this->*f.real = v;
        }
        return;
    }
    std::string known = "window, flag_below";
    for (const ParamField& f : robustFields()) known += std::string(", ") + f.name;
    throw InputError("option", "--set", "unknown parameter '" + name + "' (" + known + ")");
}

void rigOrder(const Shot& shot, std::vector<int>& order, std::vector<int>& parent) {
    const int np = shot.rig.numParts();
    order.clear();
    parent.assign(size_t(np), -1);
    const Positions& key = shot.keyPositions.at(shot.keys.front());
    std::vector<double> area(static_cast<size_t>(np));
    for (int j = 0; j < np; ++j) area[size_t(j)] = std::abs(signedArea(partPolygon(shot.rig.parts()[size_t(j)], key)));
    // Shared control points make parts neighbours; more shared points, stronger link.
    std::vector<std::vector<int>> shared(static_cast<size_t>(np), std::vector<int>(size_t(np), 0));
    for (int a = 0; a < np; ++a)
        for (int b = a + 1; b < np; ++b) {
            int n = 0;
            for (int p : shot.rig.parts()[size_t(a)].points)
                for (int q : shot.rig.parts()[size_t(b)].points) n += p == q;
            shared[size_t(a)][size_t(b)] = shared[size_t(b)][size_t(a)] = n;
        }
    std::vector<bool> placed(static_cast<size_t>(np), false);
    while (int(order.size()) < np) {
        int root = -1;
        for (int j = 0; j < np; ++j)
            if (!placed[size_t(j)] && (root < 0 || area[size_t(j)] > area[size_t(root)])) root = j;
        std::queue<int> q;
        q.push(root);
        placed[size_t(root)] = true;
        while (!q.empty()) {
            const int a = q.front();
            q.pop();
            order.push_back(a);
            // Children largest first, so a big limb is placed before the hand hanging on it.
            std::vector<int> kids;
            for (int b = 0; b < np; ++b)
                if (!placed[size_t(b)] && shared[size_t(a)][size_t(b)] > 0) kids.push_back(b);
            std::stable_sort(kids.begin(), kids.end(), [&](int x, int y) { return area[size_t(x)] > area[size_t(y)]; });
            for (int b : kids) {
                placed[size_t(b)] = true;
                parent[size_t(b)] = a;
                q.push(b);
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The shot

namespace {

using Polygon = std::vector<cv::Point2d>;

//! Pixel-centre convention across pyramid levels.
cv::Point2d toLevel(cv::Point2d p, int level) {
    const double s = 1.0 / double(1 << level);
    return {(p.x + 0.5) * s - 0.5, (p.y + 0.5) * s - 0.5};
}
cv::Point2d fromLevel(cv::Point2d p, int level) {
    const double s = double(1 << level);
    return {(p.x + 0.5) * s - 0.5, (p.y + 0.5) * s - 0.5};
}
Polygon polyToLevel(const Polygon& poly, int level) {
    Polygon out;
    out.reserve(poly.size());
    for (const auto& p : poly) out.push_back(toLevel(p, level));
    return out;
}

Polygon lerpPolygon(const Polygon& a, const Polygon& b, double t) {
    Polygon out(a.size());
    for (size_t i = 0; i < a.size(); ++i) out[i] = a[i] * (1 - t) + b[i] * t;
    return out;
}

/** Shape-keeping interpolation (robust mode): the key polygons' shapes are blended after turning the last
onto the first, and the blend is turned by the fraction t of the turn between the keys, about the
linearly interpolated vertex mean. A limb that swings between the keys keeps its length; linear
vertex interpolation shrinks it by cos(turn / 2) at mid-way. */
Polygon rigidLerpPolygon(const Polygon& a, const Polygon& b, double t) {
    const cv::Point2d ma = vertexMean(a), mb = vertexMean(b);
    double dot = 0, cross = 0;
    for (size_t i = 0; i < a.size(); ++i) {
        const cv::Point2d p = a[i] - ma, q = b[i] - mb;
        dot += p.dot(q);
        cross += p.x * q.y - p.y * q.x;
    }
    const double phi = (dot == 0 && cross == 0) ? 0.0 : std::atan2(cross, dot);
    const double cb = std::cos(-phi), sb = std::sin(-phi), ct = std::cos(t * phi), st = std::sin(t * phi);
    const cv::Point2d m = ma * (1 - t) + mb * t;
    Polygon out(a.size());
    for (size_t i = 0; i < a.size(); ++i) {
        const cv::Point2d q = b[i] - mb;
        const cv::Point2d qa(cb * q.x - sb * q.y, sb * q.x + cb * q.y);  // b's shape turned onto a's
        const cv::Point2d v = (a[i] - ma) * (1 - t) + qa * t;
        out[i] = m + cv::Point2d(ct * v.x - st * v.y, st * v.x + ct * v.y);
    }
    return out;
}

//! Everything known about one subsequence while it is being tracked.
struct SubseqData {
    Subsequence sub;
    std::vector<cv::Mat> frames;                 // index f - firstKey
    std::vector<std::vector<cv::Mat>> pyramids;  // [frame][level], level 0 = full resolution
    std::vector<Polygon> keyPolyA, keyPolyB;     // per part
    std::vector<std::vector<Polygon>> interp;    // [frame][part]
    // Full-resolution templates coloured from each key: [frame][part][0 first key / 1 last key].
    std::vector<std::vector<std::array<ColouredPolygon, 2>>> templ;
    // Robust mode: where other parts cover each part on each key, [0 first / 1 last key][part][level].
    std::array<std::vector<std::vector<cv::Mat>>, 2> doubt;
    // Robust mode: [0 first / 1 last key][part j][part k] is true when k is in front of j (frontOfParts).
    std::array<std::vector<std::vector<bool>>, 2> front;
    // Per-channel difference a hidden template pixel costs in the reconciliation: hiddenDiff, else
    // layeredHiddenDiff when both keys have layers (Shot::keyLayers); 0: hidden pixels cost their own.
    double reconcileHiddenDiff = 0;
    // The same for the tracks: hiddenDiff, else the reconciliation's with layeredTracks, else 0.
    double trackHiddenDiff = 0;
    // Robust mode: the order parts are tracked and settled in (a parent always before its limbs).
    std::vector<int> placeOrder;
};

//! A part's placement: its interpolated polygon turned by theta about its vertex mean, which goes to c.
struct Pose {
    cv::Point2d c;
    double theta = 0;
    // The character's squash and stretch: scale squash along the direction axis, 1 / squash across it.
    double squash = 1;
    double axis = CV_PI / 2;
};

//! @p v turned by theta, then scaled by squash along axis and by 1 / squash across it (area kept).
cv::Point2d turnSquash(cv::Point2d v, double theta, double squash, double axis) {
    const double cs = std::cos(theta), sn = std::sin(theta);
    const cv::Point2d w(cs * v.x - sn * v.y, sn * v.x + cs * v.y);
    if (squash == 1.0) return w;
    const cv::Point2d a(std::cos(axis), std::sin(axis)), b(-a.y, a.x);
    return a * (w.dot(a) * squash) + b * (w.dot(b) / squash);
}

Polygon posed(const Polygon& P, double theta, cv::Point2d c, double squash = 1.0, double axis = CV_PI / 2) {
    const cv::Point2d m = vertexMean(P);
    Polygon out(P.size());
    for (size_t i = 0; i < P.size(); ++i) out[i] = c + turnSquash(P[i] - m, theta, squash, axis);
    return out;
}

bool sameSquash(const Pose& a, const Pose& b) {
    return std::abs(std::log(a.squash / b.squash)) < 0.02 && (a.squash == 1.0 || std::abs(a.axis - b.axis) < 0.02);
}

struct Candidate {
    Pose pose;
    double cost = 0;  // full-resolution colour cost under the track's key
};

//! What one direction's track found for one part on one frame.
struct TrackStep {
    Pose pick;
    double pickCost = 0;
    std::vector<Candidate> candidates;
};

struct PartTrack {
    std::vector<TrackStep> steps;  // index f - firstKey (keys unused)
    double costScale = -1;         // typical mismatch of this part (median of its first coarse map)
};

//! The rig's structure as the robust search uses it.
struct RigInfo {
    std::vector<int> order, parent;
    std::vector<std::vector<int>> jointChild, jointParent;  // polygon vertex indices of the shared points
};

RigInfo rigInfo(const Shot& shot) {
    RigInfo r;
    rigOrder(shot, r.order, r.parent);
    const int np = shot.rig.numParts();
    r.jointChild.resize(size_t(np));
    r.jointParent.resize(size_t(np));
    for (int j = 0; j < np; ++j) {
        const int p = r.parent[size_t(j)];
        if (p < 0) continue;
        const auto& cj = shot.rig.parts()[size_t(j)].points;
        const auto& cp = shot.rig.parts()[size_t(p)].points;
        for (size_t a = 0; a < cj.size(); ++a)
            for (size_t b = 0; b < cp.size(); ++b)
                if (cj[a] == cp[b]) {
                    r.jointChild[size_t(j)].push_back(int(a));
                    r.jointParent[size_t(j)].push_back(int(b));
                }
    }
    return r;
}

cv::Point2d meanOf(const Polygon& P, const std::vector<int>& idx) {
    cv::Point2d s(0, 0);
    for (int i : idx) s += P[size_t(i)];
    return s * (1.0 / double(std::max<size_t>(1, idx.size())));
}

int autoLevels(const PretrackParams& p, cv::Size size) {
    if (p.pyramidLevels >= 0) return p.pyramidLevels;
    int levels = 0;
    while ((size.height >> (levels + 1)) >= 120) ++levels;
    return levels;
}

//! Coarse level for a part whose template has @p minDim pixels across at full resolution.
int partLevel(int maxLevels, double minDim) {
    int level = 0;
    while (level < maxLevels && minDim / double(1 << (level + 1)) >= 8.0) ++level;
    return level;
}

//! Local minima of @p total (sorted, at least @p sep apart), at most @p k.
std::vector<cv::Point> localMinima(const cv::Mat& total, int k, int sep) {
    std::vector<std::pair<float, cv::Point>> all;
    for (int y = 0; y < total.rows; ++y)
        for (int x = 0; x < total.cols; ++x) {
            const float v = total.at<float>(y, x);
            bool isMin = true;
            for (int dy = -1; dy <= 1 && isMin; ++dy)
                for (int dx = -1; dx <= 1; ++dx) {
                    const int yy = y + dy, xx = x + dx;
                    if ((dx || dy) && yy >= 0 && xx >= 0 && yy < total.rows && xx < total.cols &&
                        total.at<float>(yy, xx) < v) {
                        isMin = false;
                        break;
                    }
                }
            if (isMin) all.push_back({v, {x, y}});
        }
    std::stable_sort(all.begin(), all.end(), [](const auto& a, const auto& b) {
        if (a.first != b.first) return a.first < b.first;
        return a.second.y != b.second.y ? a.second.y < b.second.y : a.second.x < b.second.x;
    });
    std::vector<cv::Point> out;
    for (const auto& c : all) {
        bool far = true;
        for (const auto& o : out)
            if (std::abs(o.x - c.second.x) < sep && std::abs(o.y - c.second.y) < sep) far = false;
        if (far) out.push_back(c.second);
        if (int(out.size()) >= k) break;
    }
    return out;
}

double priorPenalty(cv::Point2d p, const std::vector<cv::Point2d>& hyps, double sigma, double weight) {
    double best = std::numeric_limits<double>::infinity();
    for (const auto& h : hyps) {
        const cv::Point2d d = p - h;
        best = std::min(best, d.dot(d));
    }
    return weight * (1.0 - std::exp(-best / (2 * sigma * sigma)));
}

double anglePenalty(double theta, double predicted, const PretrackParams& p) {
    const double s = p.angleSigma * CV_PI / 180.0, d = theta - predicted;
    return p.angleWeight * (1.0 - std::exp(-d * d / (2 * s * s)));
}

double squashPenalty(double squash, const PretrackParams& p) {
    const double l = std::log(squash), s = std::max(1e-6, p.squashSigma);
    return p.squashWeight * (1.0 - std::exp(-l * l / (2 * s * s)));
}

//! Penalty on a limb's centre @p c lying @p gap pixels from where its parent's joint puts it (Cauchy: limbs stay attached).
double gapPenalty(double gap, double H, const PretrackParams& p) {
    const double s = std::max(1e-6, p.jointSigma * H);
    return p.jointWeight * std::log1p(gap * gap / (s * s));
}

/** Where the parent's settled pose on frame @p fi puts the centre of limb @p j at @p child's turn and squash
(the shared points of the two polygons coincide). False for a root or an unsettled parent. */
bool hangCentre(const SubseqData& d, const RigInfo& rig, const std::vector<std::vector<Pose>>& settled, int j, int fi,
                const Pose& child, cv::Point2d& out) {
    const int pj = rig.parent[size_t(j)];
    if (pj < 0 || settled[size_t(pj)].empty() || rig.jointChild[size_t(j)].empty()) return false;
    const Pose& pp = settled[size_t(pj)][size_t(fi)];
    const Polygon parentNow = posed(d.interp[size_t(fi)][size_t(pj)], pp.theta, pp.c, pp.squash, pp.axis);
    const Polygon& target = d.interp[size_t(fi)][size_t(j)];
    const cv::Point2d jointRel = meanOf(target, rig.jointChild[size_t(j)]) - vertexMean(target);
    out = meanOf(parentNow, rig.jointParent[size_t(j)]) - turnSquash(jointRel, child.theta, child.squash, child.axis);
    return true;
}

/** Who is in front of whom on each key, [key][j][k]: measured on that key (depthOnKey), else on the other key
(depth order seldom changes between keys), else a limb's parent's relation (a far arm is behind the torso
down to the hand). */
std::array<std::vector<std::vector<bool>>, 2> frontOfParts(std::array<std::vector<std::vector<int>>, 2> rel,
                                                           const RigInfo& rig) {
    const size_t np = rel[0].size();
    const auto measured = rel;
    std::array<std::vector<std::vector<bool>>, 2> out;
    for (int side = 0; side < 2; ++side) {
        auto& r = rel[size_t(side)];
        for (size_t j = 0; j < np; ++j)
            for (size_t k = 0; k < np; ++k)
                if (r[j][k] == 0) r[j][k] = measured[size_t(1 - side)][j][k];
        for (int j : rig.order) {
            const int p = rig.parent[size_t(j)];
            if (p < 0) continue;
            for (size_t k = 0; k < np; ++k)
                if (r[size_t(j)][k] == 0 && int(k) != p && int(k) != j) r[size_t(j)][k] = r[size_t(p)][k];
        }
        out[size_t(side)].assign(np, std::vector<bool>(np, false));
        for (size_t j = 0; j < np; ++j)
            for (size_t k = 0; k < np; ++k) out[size_t(side)][j][k] = r[j][k] > 0;
    }
    return out;
}

/** The rig's parts, parents before their limbs, and among the parts whose parent is placed the nearest first
(largest sum of the two keys' layers; ties keep the rig's order): a part behind another is then tracked with
that one already settled over it (the near arm over the near thigh, both before the far leg). */
std::vector<int> frontFirstOrder(const RigInfo& rig, const std::vector<int>& layersA, const std::vector<int>& layersB) {
    const size_t np = rig.order.size();
    std::vector<int> out;
    std::vector<bool> placed(np, false);
    while (out.size() < np) {
        int pick = -1;
        for (int j : rig.order) {
            const int p = rig.parent[size_t(j)];
            if (placed[size_t(j)] || (p >= 0 && !placed[size_t(p)])) continue;
            if (pick < 0 || layersA[size_t(j)] + layersB[size_t(j)] > layersA[size_t(pick)] + layersB[size_t(pick)]) pick = j;
        }
        placed[size_t(pick)] = true;
        out.push_back(pick);
    }
    return out;
}

/** Frame pixels (pyramid @p level) hidden from part @p j on frame @p fi: the settled polygons of the parts in
front of it on key @p side. Empty when there are none. */
cv::Mat hiddenMask(const SubseqData& d, const std::vector<std::vector<Pose>>& settled, int j, int fi, int side,
                   int level) {
    if (d.front[size_t(side)].empty()) return {};
    cv::Mat mask;
    const auto& front = d.front[size_t(side)][size_t(j)];
    for (size_t k = 0; k < front.size(); ++k) {
        if (!front[k] || settled[k].empty()) continue;
        if (mask.empty()) mask = cv::Mat::zeros(d.pyramids[size_t(fi)][size_t(level)].size(), CV_8U);
        const Pose& p = settled[k][size_t(fi)];
        fillPolygon(mask, polyToLevel(posed(d.interp[size_t(fi)][k], p.theta, p.c, p.squash, p.axis), level), cv::Point(0, 0));
    }
    return mask;
}

//! What a template pixel on a part in front costs (squared difference summed over B, G, R); 0: the option is off.
double hiddenCostOf(double hiddenDiff) { return 3.0 * hiddenDiff * hiddenDiff; }

//! A part's typical mismatch: the median of a wide cost map (most offsets miss), at least 25.
double typicalMismatch(const cv::Mat& cost) {
    cv::Mat sorted = cost.reshape(1, 1).clone();
    cv::sort(sorted, sorted, cv::SORT_ASCENDING);
    return std::max(25.0, double(sorted.at<float>(0, sorted.cols / 2)));
}

int ringPx(const PretrackParams& p, double H, int level) {
    return p.ring > 0 ? std::max(1, int(std::lround(p.ring * H / double(1 << level)))) : 0;
}

/** Part @p j's template for @p target (full-resolution polygon) on pyramid @p level, coloured from key @p side
(0 first, 1 last). With fuseKeys, pixels another part covers on that key take the other key's colour and
weight where that key sees them. */
ColouredPolygon keyTemplate(const SubseqData& d, int side, int j, int level, const Polygon& target, int ring,
                            const PretrackParams& params) {
    const int n = d.sub.numFrames();
    auto atLevel = [&](const Polygon& P) { return level == 0 ? P : polyToLevel(P, level); };
    auto colour = [&](int k) {
        return affineColour(d.pyramids[k == 0 ? 0 : size_t(n - 1)][size_t(level)], atLevel((k == 0 ? d.keyPolyA : d.keyPolyB)[size_t(j)]),
                            atLevel(target), ring, params.edgeWeight, d.doubt[size_t(k)][size_t(j)][size_t(level)], params.doubtWeight);
    };
    ColouredPolygon t = colour(side);
    if (params.fuseKeys && !t.doubted.empty() && cv::countNonZero(t.doubted) > 0) fillDoubted(t, colour(1 - side));
    return t;
}

//! The weighted pixels of a template, packed for leastCostNear.
struct PackedTemplate {
    struct Px {
        int x, y;
        float w2;
        int blue, green, red;
    };
    std::vector<Px> px;
    cv::Point origin;
    cv::Size size;
    cv::Point2d centre;
    double norm = 1;
};

PackedTemplate pack(const ColouredPolygon& t) {
    PackedTemplate p;
    p.origin = t.origin;
    p.size = t.image.size();
    p.centre = t.centre;
    p.norm = std::max(1.0, t.weightSum);
    for (int y = 0; y < t.image.rows; ++y) {
        const float* w = t.weight.ptr<float>(y);
        const cv::Vec3b* a = t.image.ptr<cv::Vec3b>(y);
        for (int x = 0; x < t.image.cols; ++x)
            if (w[x] != 0) p.px.push_back({x, y, w[x] * w[x], a[x][0], a[x][1], a[x][2]});
    }
    return p;
}

/** Least cost of @p t with its centre within @p r pixels (each axis) of @p centre, or @p cap if none is
lower. Direct sums with early exit: the templates here are a few dozen pixels and the window a few
pixels across, where matchTemplate's set-up costs more than the arithmetic, and most offsets are
abandoned after a few pixels once one good offset is known. */
double leastCostNear(const cv::Mat& frame, const PackedTemplate& t, cv::Point2d centre, int r, double cap) {
    const cv::Point s0 = shiftFor(t.centre, centre);
    const cv::Mat region = regionReplicated(
        frame, cv::Rect(t.origin.x + s0.x - r, t.origin.y + s0.y - r, t.size.width + 2 * r, t.size.height + 2 * r));
    double best = cap * t.norm;
    for (int oy = 0; oy <= 2 * r; ++oy)
        for (int ox = 0; ox <= 2 * r; ++ox) {
            const uchar* base = region.data + size_t(oy) * region.step + size_t(ox) * 3;
            double sum = 0;
            for (size_t i = 0; i < t.px.size(); ++i) {
                const PackedTemplate::Px& p = t.px[i];
                const uchar* q = base + size_t(p.y) * region.step + size_t(p.x) * 3;
                const int db = q[0] - p.blue, dg = q[1] - p.green, dr = q[2] - p.red;
                sum += double(p.w2) * double(db * db + dg * dg + dr * dr);
                if ((i & 15) == 15 && sum >= best) break;
            }
            best = std::min(best, sum);
        }
    return best / t.norm;
}

// Coarse candidates of a root scored by its children: a root has hundreds (turns x squashes x minima)
// and five children; its best 32 hold the ones that matter, at ~1.5x the pretrack time of no children.
constexpr int kRootChildJudged = 32;
//! An elsewhere candidate lies at least this share of the part's smaller box side from every refined one.
constexpr double kElsewhereShare = 0.5;

//! One child of a part, coloured from one key at a fan of turns, ready to be hung from the part's candidate poses.
struct ChildProbe {
    int level = 0;
    int radius = 1;                // search slack at the probe's level
    std::vector<int> jointParent;  // the parent's polygon vertices at the joint
    cv::Point2d jointRel;          // the child's joint minus its vertex mean (interpolated polygon)
    std::vector<double> turns;
    std::vector<PackedTemplate> templ;
    double scale = 25;             // typical mismatch of the child on this frame
};

//! Probes for the children of part @p j on frame @p fi, coloured from key @p side (0 first, 1 last), turns around @p aroundTurn.
std::vector<ChildProbe> childProbes(const SubseqData& d, const RigInfo& rig, const PretrackParams& params, int levels,
                                    int j, int fi, int side, double aroundTurn, double extraRange = 0) {
    std::vector<ChildProbe> out;
    if (params.childWeight <= 0 || params.childTurnStep <= 0) return out;
    const double H = d.frames[0].rows;
    for (size_t c = 0; c < rig.parent.size(); ++c) {
        if (rig.parent[c] != j || rig.jointChild[c].empty()) continue;
        ChildProbe p;
        const Polygon& target = d.interp[size_t(fi)][c];
        const cv::Rect box = polygonBox(target);
        p.level = partLevel(levels, std::min(box.width, box.height));
        p.radius = std::max(1, int(std::ceil(params.jointSlack * H / double(1 << p.level))));
        p.jointParent = rig.jointParent[c];
        p.jointRel = meanOf(target, rig.jointChild[c]) - vertexMean(target);
        const int K = int(std::lround((params.childTurnRange + extraRange) / params.childTurnStep));
        for (int k = -K; k <= K; ++k) {
            const double b = aroundTurn + k * params.childTurnStep * CV_PI / 180.0;
            p.turns.push_back(b);
            const ColouredPolygon T = keyTemplate(d, side, int(c), p.level, posed(target, b, vertexMean(target)),
                                                  ringPx(params, H, p.level), params);
            p.templ.push_back(pack(T));
            if (k != 0) continue;
            // The scale the child's costs are judged on: its median mismatch over a wide window, as for the parts themselves.
            const int rW = std::max(2, int(std::lround(params.coarseRadius * H / double(1 << p.level))));
            p.scale = typicalMismatch(costMapAtShift(d.pyramids[size_t(fi)][size_t(p.level)], T,
                                                     shiftFor(T, toLevel(vertexMean(target), p.level)), rW));
        }
        out.push_back(std::move(p));
    }
    return out;
}

/** The children's evidence for part @p j at pose @p pose on frame @p fi: each child hung from the
pose's joint at the best of its turns, its normalised cost capped at 1 (a hidden child says nothing),
averaged over the children and weighted. */
double childEvidence(const SubseqData& d, const std::vector<ChildProbe>& probes, int j, int fi, const Pose& pose,
                     const PretrackParams& params) {
    if (probes.empty()) return 0.0;
    const Polygon parentNow = posed(d.interp[size_t(fi)][size_t(j)], pose.theta, pose.c, pose.squash, pose.axis);
    double sum = 0;
    for (const ChildProbe& p : probes) {
        const cv::Point2d joint = meanOf(parentNow, p.jointParent);
        double best = p.scale;  // costs above the scale count as the scale
        for (size_t i = 0; i < p.turns.size(); ++i) {
            const cv::Point2d hung = joint - turnSquash(p.jointRel, p.turns[i], 1.0, CV_PI / 2);
            best = std::min(best, leastCostNear(d.pyramids[size_t(fi)][size_t(p.level)], p.templ[i], toLevel(hung, p.level),
                                                p.radius, best));
        }
        sum += best / p.scale;
    }
    return params.childWeight * sum / double(probes.size());
}

/** One direction of the robust search: frame by frame away from a key, parts in rig order. Each part
is tried at a fan of angles around its predicted turn; a limb is hung from the joint its parent was
found at, every part is also searched coarse to fine around its position predictions (own velocity,
the parent's motion, standing still, the linear interpolation), all under a bounded motion prior. The
templates are coloured from key @p side (0 first, 1 last), usually the one the track starts from. */
void trackDirection(const SubseqData& d, int dir, int side, const PretrackParams& params, const RigInfo& rig, int levels,
                    int only, const std::vector<std::vector<Pose>>& settled, std::vector<PartTrack>& tracks) {
    const int n = d.sub.numFrames();
    const int np = int(rig.order.size());
    const int keyIdx = dir > 0 ? 0 : n - 1;
    const std::vector<Polygon>& keyPoly = dir > 0 ? d.keyPolyA : d.keyPolyB;
    const double H = d.frames[0].rows;
    const double sigma = params.priorSigma * H;
    const double step = params.angleStep * CV_PI / 180.0;
    auto ringAt = [&](int level) { return ringPx(params, H, level); };
    tracks.assign(size_t(np), PartTrack{});
    std::vector<std::vector<Pose>> pose(static_cast<size_t>(np), std::vector<Pose>(static_cast<size_t>(n)));
    for (int j = 0; j < np; ++j) {
        tracks[size_t(j)].steps.resize(size_t(n));
        pose[size_t(j)][size_t(keyIdx)] = {vertexMean(keyPoly[size_t(j)]), 0.0};
    }
    for (int s = 1; s < n - 1; ++s) {
        const int fi = keyIdx + dir * s;
        const int prev = fi - dir;
        const cv::Mat& frame = d.frames[size_t(fi)];
        for (int j : rig.order) {
            if (only >= 0 && j != only) continue;
            const Polygon& target = d.interp[size_t(fi)][size_t(j)];
            const cv::Point2d interpC = vertexMean(target);
            const Pose last = pose[size_t(j)][size_t(prev)];
            cv::Point2d vel;
            double omega = 0;
            if (s >= 2) {
                vel = last.c - pose[size_t(j)][size_t(prev - dir)].c;
                omega = last.theta - pose[size_t(j)][size_t(prev - dir)].theta;
            } else {
                vel = interpC - last.c;  // no measured velocity yet: the interpolation's
            }
            const double thetaPred = last.theta + 0.7 * omega;
            std::vector<cv::Point2d> hyps{last.c + vel, last.c, interpC};
            const int pj = rig.parent[size_t(j)];
            cv::Point2d joint, jointRel;
            // A limb takes its parent's squash (squash and stretch deforms the whole character); a root tries a fan.
            std::vector<std::pair<double, double>> squashes{{1.0, CV_PI / 2}};
            if (pj >= 0) {
                // The parent as reconciled from both keys when it is settled, else as this track found it.
                const auto& pp = settled[size_t(pj)].empty() ? pose[size_t(pj)] : settled[size_t(pj)];
                const cv::Point2d pm = pp[size_t(fi)].c - pp[size_t(prev)].c;
                hyps.push_back(last.c + pm);
                const Polygon parentNow =
                    posed(d.interp[size_t(fi)][size_t(pj)], pp[size_t(fi)].theta, pp[size_t(fi)].c, pp[size_t(fi)].squash, pp[size_t(fi)].axis);
                joint = meanOf(parentNow, rig.jointParent[size_t(j)]);
                jointRel = meanOf(target, rig.jointChild[size_t(j)]) - interpC;
                // ... or none (a limb is not always squashed with the body).
                if (pp[size_t(fi)].squash != 1.0) squashes.insert(squashes.begin(), {pp[size_t(fi)].squash, pp[size_t(fi)].axis});
            } else if (params.squashRange > 0 && params.squashStep > 0) {
                // Squash and stretch against the ground (vertical), stretch along the motion.
                const int S = int(std::lround(params.squashRange / params.squashStep));
                for (int k = 1; k <= S; ++k) {
                    squashes.push_back({std::exp(k * params.squashStep), CV_PI / 2});
                    squashes.push_back({std::exp(-k * params.squashStep), CV_PI / 2});
                }
                const double speed = std::hypot(vel.x, vel.y);
                const double motionAxis = std::atan2(vel.y, vel.x);
                if (speed > 0.01 * H && std::abs(std::sin(motionAxis)) < 0.97)
                    for (int k = 1; k <= S; ++k) squashes.push_back({std::exp(k * params.squashStep), motionAxis});
            }
            auto hungAt = [&](double theta, const std::pair<double, double>& sq) {
                return joint - turnSquash(jointRel, theta, sq.first, sq.second);
            };
            if (pj >= 0) hyps.push_back(hungAt(thetaPred, squashes[0]));
            double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
            for (const auto& h : hyps) x0 = std::min(x0, h.x), y0 = std::min(y0, h.y), x1 = std::max(x1, h.x), y1 = std::max(y1, h.y);
            const cv::Point2d mid((x0 + x1) / 2, (y0 + y1) / 2);
            const double radiusFull = params.coarseRadius * H + std::max(x1 - x0, y1 - y0) / 2;
            const cv::Rect box = polygonBox(target);
            const int level = partLevel(levels, std::min(box.width, box.height));
            const double range = (pj >= 0 ? params.angleRange : params.rootAngleRange) * CV_PI / 180.0;
            const int K = int(std::lround(range / step));
            PartTrack& tr = tracks[size_t(j)];
            // Templates from one key. (Trying both keys' within one track was measured: fast unchanged,
            // occlusion 87.0 -> 83.5 %, 1.5x slower; crossTracks runs separate tracks instead.)
            // Pixels hidden by parts already placed in front of this one (by the track's key's depth order).
            const double hiddenCost = hiddenCostOf(d.trackHiddenDiff);
            const cv::Mat hiddenL = hiddenCost > 0 ? hiddenMask(d, settled, j, fi, side, level) : cv::Mat();
            const cv::Mat hidden0 = level == 0 ? hiddenL : hiddenCost > 0 ? hiddenMask(d, settled, j, fi, side, 0) : cv::Mat();

            struct Coarse {
                double total;
                Pose pose;
            };
            std::vector<Coarse> coarse;
            for (const auto& sq : squashes)
            for (int k = -K; k <= K; ++k) {
                const double a = thetaPred + k * step;
                const ColouredPolygon T =
                    keyTemplate(d, side, j, level, posed(target, a, interpC, sq.first, sq.second), ringAt(level), params);
                const cv::Point2d hung = pj >= 0 ? hungAt(a, sq) : cv::Point2d();
                auto scan = [&](cv::Point2d aroundFull, double radius, int keep) {
                    const int rL = std::max(1, int(std::ceil(radius / double(1 << level))));
                    const cv::Point s0 = shiftFor(T, toLevel(aroundFull, level));
                    const cv::Mat cost = costMapOccluded(d.pyramids[size_t(fi)][size_t(level)], T, s0, rL, hiddenL, hiddenCost);
                    const cv::Point2d first = T.centre + cv::Point2d(s0) - cv::Point2d(rL, rL);
                    if (tr.costScale < 0) tr.costScale = typicalMismatch(cost);
                    const double ap = anglePenalty(a, thetaPred, params) + squashPenalty(sq.first, params);
                    cv::Mat total(cost.size(), CV_32F);
                    for (int y = 0; y < cost.rows; ++y)
                        for (int x = 0; x < cost.cols; ++x) {
                            const cv::Point2d pf = fromLevel(first + cv::Point2d(x, y), level);
                            total.at<float>(y, x) = float(cost.at<float>(y, x) / tr.costScale +
                                                          priorPenalty(pf, hyps, sigma, params.priorWeight) + ap +
                                                          (pj >= 0 ? gapPenalty(cv::norm(pf - hung), H, params) : 0.0));
                        }
                    const int sep = std::max(2, std::min(T.image.cols, T.image.rows) / 3);
                    for (const cv::Point& m : localMinima(total, keep, sep))
                        coarse.push_back({double(total.at<float>(m.y, m.x)), {fromLevel(first + cv::Point2d(m), level), a, sq.first, sq.second}});
                };
                // Free search around the position predictions: every angle for a root, the predicted one for a limb.
                if (pj < 0 || k == 0 || params.limbFreeSearch) scan(mid, radiusFull, k == 0 ? std::max(1, params.candidates) : 1);
                // A limb hangs from its parent's joint, give or take a little.
                if (pj >= 0) scan(hungAt(a, sq), params.jointSlack * H, 1);
            }
            std::stable_sort(coarse.begin(), coarse.end(), [](const Coarse& x, const Coarse& y) { return x.total < y.total; });
            // A part with limbs of its own is also judged by them: every coarse candidate of a limb (one per turn),
            // the best few of a root (its fan of squashes gives hundreds); the rest count as if no child fitted.
            const std::vector<ChildProbe> probes = childProbes(d, rig, params, levels, j, fi, side, thetaPred);
            if (!probes.empty()) {
                const size_t judged = pj >= 0 ? coarse.size() : std::min(coarse.size(), size_t(kRootChildJudged));
                for (size_t i = 0; i < coarse.size(); ++i)
                    coarse[i].total += i < judged ? childEvidence(d, probes, j, fi, coarse[i].pose, params) : params.childWeight;
                std::stable_sort(coarse.begin(), coarse.end(), [](const Coarse& x, const Coarse& y) { return x.total < y.total; });
            }
            // Refine the best distinct ones at full resolution, angle included.
            TrackStep& st = tr.steps[size_t(fi)];
            double bestTotal = std::numeric_limits<double>::infinity();
            const double sepPx = std::max(2.0, 0.25 * std::min(box.width, box.height));
            // Refines one coarse pose (a few turns, +-2^L + 1 px) into a candidate; mayPick: it may become the track's pick.
            auto refine = [&](const Coarse& cc, bool mayPick) {
                Candidate best;
                best.cost = std::numeric_limits<double>::infinity();
                for (double da : {-step / 3, 0.0, step / 3}) {
                    const double a = cc.pose.theta + da;
                    const ColouredPolygon T =
                        keyTemplate(d, side, j, 0, posed(target, a, interpC, cc.pose.squash, cc.pose.axis), ringAt(0), params);
                    const int r0 = (1 << level) + 1;
                    const cv::Point s0 = shiftFor(T, cc.pose.c);
                    const Match r = bestOf(costMapOccluded(frame, T, s0, r0, hidden0, hiddenCost),
                                           T.centre + cv::Point2d(s0) - cv::Point2d(r0, r0));
                    if (r.cost < best.cost) best = {{r.centre, a, cc.pose.squash, cc.pose.axis}, r.cost};
                }
                st.candidates.push_back(best);
                if (!mayPick) return;
                double t = best.cost / tr.costScale + priorPenalty(best.pose.c, hyps, sigma, params.priorWeight) +
                           anglePenalty(best.pose.theta, thetaPred, params) + squashPenalty(best.pose.squash, params);
                if (pj >= 0)
                    t += gapPenalty(cv::norm(best.pose.c - (joint - turnSquash(jointRel, best.pose.theta, best.pose.squash,
                                                                                 best.pose.axis))), H, params);
                t += childEvidence(d, probes, j, fi, best.pose, params);
                if (t < bestTotal) {
                    bestTotal = t;
                    st.pick = best.pose;
                    st.pickCost = best.cost;
                }
            };
            for (const Coarse& cc : coarse) {
                if (int(st.candidates.size()) >= std::max(1, params.candidates)) break;
                bool dup = false;
                for (const auto& o : st.candidates)
                    if (cv::norm(o.pose.c - cc.pose.c) < sepPx && std::abs(o.pose.theta - cc.pose.theta) < 1.5 * step &&
                        sameSquash(o.pose, cc.pose))
                        dup = true;
                if (!dup) refine(cc, true);
            }
            // A few more, each the best coarse pose well away from every one refined so far: the reconciliation
            // then also sees a limb swung far from its predicted turn, whose cost the turn prior and a child
            // matching elsewhere had ranked below poses crowding one place. Not the track's pick (measured: worse).
            const double farPx = std::max(4.0, kElsewhereShare * std::min(box.width, box.height));
            for (int k = 0; k < params.elsewhereCandidates; ++k) {
                const size_t refined = st.candidates.size();
                for (const Coarse& cc : coarse) {
                    bool near = false;
                    for (size_t i = 0; i < refined && !near; ++i) near = cv::norm(st.candidates[i].pose.c - cc.pose.c) < farPx;
                    if (!near) {
                        refine(cc, false);
                        break;
                    }
                }
            }
            pose[size_t(j)][size_t(fi)] = st.pick;
        }
    }
}

struct Reconciled {
    cv::Point2d centre;   // the chosen pose's: the children hang from it
    cv::Point2d written;  // the centre written (softPick: the mean of the chosen pose and its close rivals)
    double theta = 0;
    double squash = 1, axis = CV_PI / 2;
    double cost = 0;
    int fromKey = 0;
    double confidence = 0;
};

/** Picks one candidate pose per frame for one part: unary colour cost (better of the two keys'
colourings at that pose, each weighted up with the frame's distance from its key) plus penalties on
the acceleration of the centre and of the turn, along the path from the first key's centre to the
last key's, solved exactly by dynamic programming over pairs of consecutive candidates. */
std::vector<Reconciled> reconcile(const SubseqData& d, int j, const PartTrack& fw, const PartTrack& bw,
                                  const std::vector<const PartTrack*>& cross, const PretrackParams& params, const RigInfo& rig, int levels,
                                  const std::vector<std::vector<Pose>>& settled,
                                  const std::vector<std::vector<Reconciled>>& done) {
    const int n = d.sub.numFrames();
    const double H = d.frames[0].rows;
    const double scale = std::max(25.0, 0.5 * (fw.costScale + bw.costScale));
    const double sa = params.accelerationSigma * H;
    const double sth = params.angleSigma * CV_PI / 180.0;
    struct Node {
        Pose p;
        double unary = 0, costA = 0, costB = 0;
    };
    std::vector<std::vector<Node>> nodes(static_cast<size_t>(n));
    nodes[0].push_back({{vertexMean(d.keyPolyA[size_t(j)]), 0.0}, 0, 0, 0});
    nodes[size_t(n - 1)].push_back({{vertexMean(d.keyPolyB[size_t(j)]), 0.0}, 0, 0, 0});
    for (int fi = 1; fi < n - 1; ++fi) {
        std::vector<Pose> cs;
        auto add = [&](const Pose& p) {
            for (const auto& o : cs)
                if (std::abs(o.c.x - p.c.x) < 1.0 && std::abs(o.c.y - p.c.y) < 1.0 && std::abs(o.theta - p.theta) < 0.02 &&
                    sameSquash(o, p))
                    return;
            cs.push_back(p);
        };
        add(fw.steps[size_t(fi)].pick);
        add(bw.steps[size_t(fi)].pick);
        for (const auto& c : fw.steps[size_t(fi)].candidates) add(c.pose);
        for (const auto& c : bw.steps[size_t(fi)].candidates) add(c.pose);
        for (const PartTrack* x : cross) {
            add(x->steps[size_t(fi)].pick);
            for (const auto& c : x->steps[size_t(fi)].candidates) add(c.pose);
        }
        const Polygon& target = d.interp[size_t(fi)][size_t(j)];
        const double hiddenCost = hiddenCostOf(d.reconcileHiddenDiff);
        std::array<cv::Mat, 2> hidden;
        if (hiddenCost > 0)
            for (int side = 0; side < 2; ++side) hidden[size_t(side)] = hiddenMask(d, settled, j, fi, side, 0);
        std::array<std::vector<ChildProbe>, 2> probes;
        {
            const double around = 0.5 * (fw.steps[size_t(fi)].pick.theta + bw.steps[size_t(fi)].pick.theta);
            const double spread = std::abs(fw.steps[size_t(fi)].pick.theta - bw.steps[size_t(fi)].pick.theta) * 90.0 / CV_PI;
            for (int side = 0; side < 2; ++side)
                probes[size_t(side)] = childProbes(d, rig, params, levels, j, fi, side, around, spread);
        }
        for (const auto& p : cs) {
            Node nd;
            nd.p = p;
            const Polygon q = posed(target, p.theta, vertexMean(target), p.squash, p.axis);
            const int ring = std::max(0, int(std::lround(params.ring * H)));
            const ColouredPolygon tA = keyTemplate(d, 0, j, 0, q, ring, params);
            const ColouredPolygon tB = keyTemplate(d, 1, j, 0, q, ring, params);
            if (params.truncate > 0) {
                const double cap = 3.0 * params.truncate * params.truncate;
                nd.costA = truncatedCost(d.frames[size_t(fi)], tA, p.c, cap, hidden[0], hiddenCost);
                nd.costB = truncatedCost(d.frames[size_t(fi)], tB, p.c, cap, hidden[1], hiddenCost);
            } else {
                nd.costA = costMapOccluded(d.frames[size_t(fi)], tA, shiftFor(tA, p.c), 0, hidden[0], hiddenCost).at<float>(0, 0);
                nd.costB = costMapOccluded(d.frames[size_t(fi)], tB, shiftFor(tB, p.c), 0, hidden[1], hiddenCost).at<float>(0, 0);
            }
            // A key's colouring is less to be trusted the farther the frame is from it (the part turns, overlaps change).
            const double t = double(fi) / double(n - 1);
            nd.unary = std::min(nd.costA * (1 + params.farKeyHandicap * t), nd.costB * (1 + params.farKeyHandicap * (1 - t))) / scale;
            if (!probes[0].empty())
                nd.unary += std::min(childEvidence(d, probes[0], j, fi, p, params), childEvidence(d, probes[1], j, fi, p, params));
            cv::Point2d hc;
            if (hangCentre(d, rig, settled, j, fi, p, hc)) nd.unary += gapPenalty(cv::norm(p.c - hc), H, params);
            nodes[size_t(fi)].push_back(nd);
        }
    }
    auto acc = [&](const Pose& a, const Pose& b, const Pose& c) {
        const cv::Point2d q = a.c - 2 * b.c + c.c;
        const double t = a.theta - 2 * b.theta + c.theta;
        // Cauchy, not quadratic: cartoon motion has impacts (a landing, a snap), which must stay affordable.
        return params.accelerationWeight *
               (std::log1p(q.dot(q) / (sa * sa)) + std::log1p(t * t / (sth * sth)));
    };
    // cost[fi][k][m]: best path ending with node k at fi-1 and node m at fi.
    std::vector<std::vector<std::vector<double>>> cost(static_cast<size_t>(n));
    std::vector<std::vector<std::vector<int>>> back(static_cast<size_t>(n));
    cost[1].assign(1, std::vector<double>(nodes[1].size()));
    back[1].assign(1, std::vector<int>(nodes[1].size(), -1));
    for (size_t k = 0; k < nodes[1].size(); ++k) cost[1][0][k] = nodes[1][k].unary;
    for (int fi = 2; fi < n; ++fi) {
        const auto& P = nodes[size_t(fi - 2)];
        const auto& Q = nodes[size_t(fi - 1)];
        const auto& R = nodes[size_t(fi)];
        cost[size_t(fi)].assign(Q.size(), std::vector<double>(R.size(), std::numeric_limits<double>::infinity()));
        back[size_t(fi)].assign(Q.size(), std::vector<int>(R.size(), -1));
        for (size_t k = 0; k < Q.size(); ++k)
            for (size_t m = 0; m < R.size(); ++m)
                for (size_t i = 0; i < P.size(); ++i) {
                    const double v = cost[size_t(fi - 1)][i][k] + acc(P[i].p, Q[k].p, R[m].p) + R[m].unary;
                    if (v < cost[size_t(fi)][k][m]) {
                        cost[size_t(fi)][k][m] = v;
                        back[size_t(fi)][k][m] = int(i);
                    }
                }
    }
    std::vector<int> choice(static_cast<size_t>(n), 0);
    {
        size_t bestK = 0;
        double best = std::numeric_limits<double>::infinity();
        for (size_t k = 0; k < nodes[size_t(n - 2)].size(); ++k)
            if (cost[size_t(n - 1)][k][0] < best) best = cost[size_t(n - 1)][k][0], bestK = k;
        choice[size_t(n - 2)] = int(bestK);
        for (int fi = n - 1; fi >= 2; --fi)
            choice[size_t(fi - 2)] = back[size_t(fi)][size_t(choice[size_t(fi - 1)])][size_t(choice[size_t(fi)])];
    }
    // Max-marginals: the best path through each node (forward cost plus the best continuation).
    std::vector<std::vector<double>> through(static_cast<size_t>(n));
    if (params.softPick > 0) {
        std::vector<std::vector<std::vector<double>>> ahead(static_cast<size_t>(n));
        ahead[size_t(n - 1)].assign(nodes[size_t(n - 2)].size(), std::vector<double>(1, 0.0));
        for (int fi = n - 2; fi >= 1; --fi) {
            const auto& P = nodes[size_t(fi - 1)];
            const auto& Q = nodes[size_t(fi)];
            const auto& R = nodes[size_t(fi + 1)];
            ahead[size_t(fi)].assign(P.size(), std::vector<double>(Q.size(), std::numeric_limits<double>::infinity()));
            for (size_t k = 0; k < P.size(); ++k)
                for (size_t m = 0; m < Q.size(); ++m)
                    for (size_t o = 0; o < R.size(); ++o)
                        ahead[size_t(fi)][k][m] = std::min(ahead[size_t(fi)][k][m], acc(P[k].p, Q[m].p, R[o].p) + R[o].unary +
                                                                                           ahead[size_t(fi + 1)][m][o]);
            through[size_t(fi)].assign(Q.size(), std::numeric_limits<double>::infinity());
            for (size_t k = 0; k < P.size(); ++k)
                for (size_t m = 0; m < Q.size(); ++m)
                    through[size_t(fi)][m] = std::min(through[size_t(fi)][m], cost[size_t(fi)][k][m] + ahead[size_t(fi)][k][m]);
        }
    }
    std::vector<Reconciled> out(static_cast<size_t>(n));
    const double tol = std::max(1.5, params.agreeTolerance * H);
    // CCAP_PRETRACK_DEBUG=1 prints every frame's candidates and choice (for tuning).
    static const bool debug = std::getenv("CCAP_PRETRACK_DEBUG") != nullptr;
    // The part's typical colour cost on this subsequence: costs are judged against it, since a
    // textured or half-hidden part never matches as well as a flat one.
    std::vector<double> chosen;
    for (int fi = 1; fi < n - 1; ++fi) chosen.push_back(nodes[size_t(fi)][size_t(choice[size_t(fi)])].unary);
    std::vector<double> sortedU = chosen;
    std::sort(sortedU.begin(), sortedU.end());
    const double typical = std::max(1e-3, sortedU.empty() ? 1.0 : sortedU[sortedU.size() / 2]);
    for (int fi = 1; fi < n - 1; ++fi) {
        const Node& nd = nodes[size_t(fi)][size_t(choice[size_t(fi)])];
        Reconciled r;
        r.centre = r.written = nd.p.c;
        r.theta = nd.p.theta;
        // Near ties a few pixels apart (one pose a turn step along a sleeve from another) are common, and
        // their weighted mean misses the truth by less than the one chosen (measured: docs/pretrack.md).
        if (params.softPick > 0) {
            const auto& M = through[size_t(fi)];
            const double best = M[size_t(choice[size_t(fi)])];
            const double near = params.softPickRadius * H;
            cv::Point2d sum;
            double sumW = 0;
            for (size_t o = 0; o < M.size(); ++o) {
                const Node& on = nodes[size_t(fi)][o];
                if (cv::norm(on.p.c - nd.p.c) > near || !sameSquash(on.p, nd.p)) continue;
                const double w = std::exp(-(M[o] - best) / params.softPick);
                sum += w * on.p.c;
                sumW += w;
            }
            if (sumW > 0) r.written = sum / sumW;
        }
        r.squash = nd.p.squash;
        r.axis = nd.p.axis;
        r.cost = std::min(nd.costA, nd.costB);
        r.fromKey = nd.costA <= nd.costB ? d.sub.firstKey : d.sub.lastKey;
        // Confidence: both directions found the same place (the strongest sign, measured), no other
        // candidate far away matches about as well, and the colours match as well as usual for this part.
        const cv::Point2d df = fw.steps[size_t(fi)].pick.c - r.centre, db = bw.steps[size_t(fi)].pick.c - r.centre;
        const bool fwAgrees = std::max(std::abs(df.x), std::abs(df.y)) <= tol;
        const bool bwAgrees = std::max(std::abs(db.x), std::abs(db.y)) <= tol;
        double ambiguity = 0;
        for (const Node& o : nodes[size_t(fi)]) {
            const cv::Point2d dd = o.p.c - nd.p.c;
            if (std::max(std::abs(dd.x), std::abs(dd.y)) <= 2 * tol) continue;
            // A rival within 20 % of the part's typical cost is an ambiguity.
            const double gap = (o.unary - nd.unary) / typical;
            ambiguity = std::max(ambiguity, 1.0 - std::min(1.0, std::max(0.0, gap / 0.2)));
        }
        const double agreement = (fwAgrees && bwAgrees) ? 1.0 : (fwAgrees || bwAgrees) ? 0.6 : 0.3;
        const double colour = std::exp(-std::max(0.0, nd.unary / typical - 1.5));
        r.confidence = agreement * (1.0 - 0.5 * ambiguity) * colour;
        // A limb away from its parent's joint, or hanging from a doubtful parent, is doubtful too (measured).
        cv::Point2d hc;
        const double gap = hangCentre(d, rig, settled, j, fi, nd.p, hc) ? cv::norm(nd.p.c - hc) : -1.0;
        if (gap >= 0) {
            const double g = gap / std::max(1e-6, params.jointSigma * H);
            r.confidence *= 1.0 / (1.0 + g * g);
        }
        const int pj = rig.parent[size_t(j)];
        if (pj >= 0) r.confidence *= 1.0 - params.parentDoubt * (1.0 - done[size_t(pj)][size_t(fi)].confidence);
        out[size_t(fi)] = r;
        static const bool features = std::getenv("CCAP_PRETRACK_FEATURES") != nullptr;
        if (features) {
            std::fprintf(stderr, "F %d %d fw %d bw %d amb %.3f u %.4f typ %.4f cA %.1f cB %.1f gap %.2f dfw %.2f dbw %.2f pconf %.3f\n", j,
                         d.sub.firstKey + fi, int(fwAgrees), int(bwAgrees), ambiguity, nd.unary, typical, nd.costA, nd.costB, gap,
                         cv::norm(df), cv::norm(db), pj >= 0 ? done[size_t(pj)][size_t(fi)].confidence : -1.0);
        }
        if (debug) {
            std::fprintf(stderr, "part %d frame %d fw (%.1f,%.1f %.0f) bw (%.1f,%.1f %.0f) pick (%.1f,%.1f %.0f) u%.3f conf %.2f:", j,
                         d.sub.firstKey + fi, fw.steps[size_t(fi)].pick.c.x, fw.steps[size_t(fi)].pick.c.y,
                         fw.steps[size_t(fi)].pick.theta * 180 / CV_PI, bw.steps[size_t(fi)].pick.c.x,
                         bw.steps[size_t(fi)].pick.c.y, bw.steps[size_t(fi)].pick.theta * 180 / CV_PI, nd.p.c.x, nd.p.c.y,
                         nd.p.theta * 180 / CV_PI, nd.unary, r.confidence);
            for (const Node& o : nodes[size_t(fi)])
                std::fprintf(stderr, " (%.0f,%.0f %.0f s%.2f u%.2f)", o.p.c.x, o.p.c.y, o.p.theta * 180 / CV_PI, o.p.squash, o.unary);
            std::fprintf(stderr, "\n");
        }
    }
    return out;
}

//! Paper mode on one frame and part: window around the interpolated centre, better of two keys.
Reconciled paperSearch(const SubseqData& d, int fi, int j, int radius) {
    const cv::Point2d c = vertexMean(d.interp[size_t(fi)][size_t(j)]);
    const Match a = searchCentre(d.frames[size_t(fi)], d.templ[size_t(fi)][size_t(j)][0], c, radius);
    const Match b = searchCentre(d.frames[size_t(fi)], d.templ[size_t(fi)][size_t(j)][1], c, radius);
    const Match& w = a.cost <= b.cost ? a : b;
    Reconciled r;
    r.centre = w.centre;
    r.cost = w.cost;
    r.fromKey = a.cost <= b.cost ? d.sub.firstKey : d.sub.lastKey;
    // The paper has no confidence; a minimum on the window border means the part was likely lost.
    // The colour part is added once the part's typical cost over the subsequence is known.
    r.confidence = w.atBorder ? 0.3 : 1.0;
    return r;
}

}  // namespace

Centers pretrackShot(const Shot& shot, const FrameLoader& frames, const PretrackParams& params,
                     const ProgressFn& progress) {
    Centers out;
    out.mode = searchModeName(params.mode);
    out.parameters = params.toJson();
    for (const auto& p : shot.rig.parts()) out.partNames.push_back(p.name);

    const int np = shot.rig.numParts();
    const RigInfo rig = rigInfo(shot);
    const auto subs = shot.subsequences();
    int totalFrames = 0;
    for (const auto& s : subs) totalFrames += std::max(0, s.numFrames() - 2);
    int done = 0;
    std::mutex progressMutex;

    for (const auto& sub : subs) {
        const int n = sub.numFrames();
        if (n <= 2) continue;
        SubseqData d;
        d.sub = sub;
        d.frames.resize(size_t(n));
        cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& r) {
            for (int i = r.start; i < r.end; ++i) d.frames[size_t(i)] = frames(sub.firstKey + i);
        });
        const cv::Size size = d.frames[0].size();
        const int levels = params.mode == SearchMode::Robust ? autoLevels(params, size) : 0;
        const Positions& pa = shot.keyPositions.at(sub.firstKey);
        const Positions& pb = shot.keyPositions.at(sub.lastKey);
        for (int j = 0; j < np; ++j) {
            d.keyPolyA.push_back(partPolygon(shot.rig.parts()[size_t(j)], pa));
            d.keyPolyB.push_back(partPolygon(shot.rig.parts()[size_t(j)], pb));
        }
        d.interp.resize(size_t(n));
        d.templ.resize(size_t(n));
        d.pyramids.resize(size_t(n));
        cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& r) {
            for (int i = r.start; i < r.end; ++i) {
                auto& pyr = d.pyramids[size_t(i)];
                pyr.push_back(d.frames[size_t(i)]);
                for (int l = 1; l <= levels; ++l) {
                    cv::Mat down;
                    cv::pyrDown(pyr.back(), down);
                    pyr.push_back(down);
                }
                if (i == 0 || i == n - 1) continue;
                const double t = double(i) / double(n - 1);
                d.interp[size_t(i)].resize(size_t(np));
                d.templ[size_t(i)].resize(size_t(np));
                for (int j = 0; j < np; ++j) {
                    // Shape-keeping for every part (docs/pretrack.md: once measured worse for the parts limbs hang
                    // from, better for them too since the children's evidence and the covered-on-key weights).
                    d.interp[size_t(i)][size_t(j)] = params.mode == SearchMode::Robust && params.rigidInterpolation
                                                         ? rigidLerpPolygon(d.keyPolyA[size_t(j)], d.keyPolyB[size_t(j)], t)
                                                         : lerpPolygon(d.keyPolyA[size_t(j)], d.keyPolyB[size_t(j)], t);
                    d.templ[size_t(i)][size_t(j)][0] = affineColour(d.frames[0], d.keyPolyA[size_t(j)], d.interp[size_t(i)][size_t(j)]);
                    d.templ[size_t(i)][size_t(j)][1] = affineColour(d.frames[size_t(n - 1)], d.keyPolyB[size_t(j)], d.interp[size_t(i)][size_t(j)]);
                }
            }
        });

        if (params.mode == SearchMode::Robust) {
            std::array<std::vector<std::vector<int>>, 2> depth;
            // The layers a person gave order the parts; where they say nothing (equal), the keys are measured.
            const auto layersA = shot.keyLayers.find(d.sub.firstKey), layersB = shot.keyLayers.find(d.sub.lastKey);
            const bool layered = layersA != shot.keyLayers.end() && layersB != shot.keyLayers.end();
            d.reconcileHiddenDiff = params.hiddenDiff > 0 ? params.hiddenDiff : layered ? params.layeredHiddenDiff : 0.0;
            d.trackHiddenDiff = params.hiddenDiff > 0 || params.layeredTracks ? d.reconcileHiddenDiff : 0.0;
            const bool usesDepth = d.reconcileHiddenDiff > 0;
            for (int k = 0; k < 2; ++k) {
                const auto& pyr = d.pyramids[k == 0 ? 0 : size_t(n - 1)];
                const std::vector<cv::Mat> covered = coveredOnKey(pyr[0], k == 0 ? d.keyPolyA : d.keyPolyB);
                auto& dk = d.doubt[size_t(k)];
                dk.assign(size_t(np), std::vector<cv::Mat>(pyr.size()));
                for (int j = 0; j < np; ++j)
                    for (size_t l = 0; l < pyr.size(); ++l) {
                        if (l == 0) dk[size_t(j)][l] = covered[size_t(j)];
                        else cv::resize(covered[size_t(j)], dk[size_t(j)][l], pyr[l].size(), 0, 0, cv::INTER_NEAREST);
                    }
                if (usesDepth) depth[size_t(k)] = depthOnKey(pyr[0], k == 0 ? d.keyPolyA : d.keyPolyB);
            }
            if (usesDepth && layered)
                for (int k = 0; k < 2; ++k) {
                    const std::vector<int>& layer = (k == 0 ? layersA : layersB)->second;
                    for (size_t a = 0; a < size_t(np); ++a)
                        for (size_t b = 0; b < size_t(np); ++b)
                            if (layer[a] != layer[b]) depth[size_t(k)][a][b] = layer[b] > layer[a] ? 1 : -1;
                }
            if (usesDepth) d.front = frontOfParts(depth, rig);
            d.placeOrder = usesDepth && layered && params.frontFirst ? frontFirstOrder(rig, layersA->second, layersB->second) : rig.order;
            if (usesDepth && std::getenv("CCAP_PRETRACK_DEBUG"))
                for (int k = 0; k < 2; ++k)
                    for (int j = 0; j < np; ++j) {
                        std::fprintf(stderr, "front key %d part %d:", k, j);
                        for (int o = 0; o < np; ++o)
                            if (d.front[size_t(k)][size_t(j)][size_t(o)]) std::fprintf(stderr, " %d", o);
                        std::fprintf(stderr, "\n");
                    }
        }
        std::vector<std::vector<Reconciled>> result(static_cast<size_t>(n), std::vector<Reconciled>(size_t(np)));
        auto report = [&](int frames_, const std::string& what) {
            if (!progress) return;
            std::lock_guard<std::mutex> lock(progressMutex);
            done += frames_;
            progress(done, totalFrames, what);
        };
        if (params.mode == SearchMode::Paper) {
            const int radius = params.windowFor(size) / 2;
            cv::parallel_for_(cv::Range(1, n - 1), [&](const cv::Range& r) {
                for (int i = r.start; i < r.end; ++i) {
                    for (int j = 0; j < np; ++j) result[size_t(i)][size_t(j)] = paperSearch(d, i, j, radius);
                    report(1, "frame " + std::to_string(sub.firstKey + i));
                }
            });
            for (int j = 0; j < np; ++j) {
                std::vector<double> costs;
                for (int i = 1; i < n - 1; ++i) costs.push_back(result[size_t(i)][size_t(j)].cost);
                std::sort(costs.begin(), costs.end());
                const double typical = std::max(1.0, costs[costs.size() / 2]);
                for (int i = 1; i < n - 1; ++i) {
                    Reconciled& r = result[size_t(i)][size_t(j)];
                    r.confidence *= std::exp(-std::max(0.0, r.cost / typical - 1.5));
                }
            }
        } else {
            // Parts in placeOrder (the rig's, or nearest first with layers); each is tracked from both keys and
            // reconciled before its children, which then hang from where it settled.
            std::vector<std::vector<Reconciled>> perPart(static_cast<size_t>(np));
            std::vector<std::vector<Pose>> settled(static_cast<size_t>(np));
            for (int j : d.placeOrder) {
                // Forward and backward, each with its own key's templates; with crossTracks also each with the
                // other key's (a part seen differently on the two keys is often recognised only by the far one).
                std::array<std::vector<PartTrack>, 4> tracks;
                const int numTracks = params.crossTracks ? 4 : 2;
                cv::parallel_for_(cv::Range(0, numTracks), [&](const cv::Range& r) {
                    for (int k = r.start; k < r.end; ++k)
                        trackDirection(d, k % 2 == 0 ? 1 : -1, (k % 2) ^ (k / 2), params, rig, levels, j, settled, tracks[size_t(k)]);
                });
                std::vector<const PartTrack*> cross;
                for (int k = 2; k < numTracks; ++k) cross.push_back(&tracks[size_t(k)][size_t(j)]);
                perPart[size_t(j)] = reconcile(d, j, tracks[0][size_t(j)], tracks[1][size_t(j)], cross, params, rig, levels, settled, perPart);
                auto& sp = settled[size_t(j)];
                sp.resize(size_t(n));
                sp[0] = {vertexMean(d.keyPolyA[size_t(j)]), 0.0};
                sp[size_t(n - 1)] = {vertexMean(d.keyPolyB[size_t(j)]), 0.0};
                for (int i = 1; i < n - 1; ++i) {
                    const Reconciled& rc = perPart[size_t(j)][size_t(i)];
                    sp[size_t(i)] = {rc.centre, rc.theta, rc.squash, rc.axis};
                }
            }
            // Every part is placed: the centres written take over from the chosen poses (softPick).
            for (auto& part : perPart)
                for (Reconciled& rc : part) rc.centre = rc.written;
            // The centres written are aligned last: the limbs hung from the unaligned poses (aligning before
            // placing the children was measured: the children's tracks changed, for the worse on three kinds).
            if (params.alignShift > 0) {
                const double H = d.frames[0].rows;
                const int ring = std::max(0, int(std::lround(params.ring * H)));
                cv::parallel_for_(cv::Range(1, n - 1), [&](const cv::Range& r) {
                    for (int i = r.start; i < r.end; ++i)
                        for (int j = 0; j < np; ++j) {
                            Reconciled& rc = perPart[size_t(j)][size_t(i)];
                            const int side = rc.fromKey == sub.firstKey ? 0 : 1;
                            const Polygon& target = d.interp[size_t(i)][size_t(j)];
                            const ColouredPolygon t =
                                keyTemplate(d, side, j, 0, posed(target, rc.theta, vertexMean(target), rc.squash, rc.axis), ring, params);
                            // A centre moves at most a fraction of the part's own size (its area's square root) too.
                            const double partSize = std::sqrt(std::abs(cv::contourArea(std::vector<cv::Point2f>(target.begin(), target.end()))));
                            rc.centre = alignCentre(d.frames[size_t(i)], t, rc.centre,
                                                    std::min(params.alignShift * H, params.alignSizeFraction * partSize));
                        }
                });
            }
            for (int i = 1; i < n - 1; ++i)
                for (int j = 0; j < np; ++j) result[size_t(i)][size_t(j)] = perPart[size_t(j)][size_t(i)];
            report(n - 2, "keys " + std::to_string(sub.firstKey) + "-" + std::to_string(sub.lastKey));
        }
        for (int i = 1; i < n - 1; ++i) {
            std::vector<PartCenter> pcs(static_cast<size_t>(np));
            for (int j = 0; j < np; ++j) {
                const Reconciled& r = result[size_t(i)][size_t(j)];
                PartCenter& pc = pcs[size_t(j)];
                pc.xy = pc.pretracked = cv::Point2d(round6(r.centre.x), round6(r.centre.y));
                pc.colorDifference = std::sqrt(std::max(0.0, r.cost));
                pc.fromKey = r.fromKey;
                pc.confidence = std::min(1.0, std::max(0.0, r.confidence));
                pc.flagged = pc.confidence < params.flagThreshold();
            }
            out.frames[sub.firstKey + i] = std::move(pcs);
        }
    }
    return out;
}

}  // namespace ccap
}  // namespace cv

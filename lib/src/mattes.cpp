// Mattes: exact supersampled coverage, depth hold-out, EXR channel names and Cryptomatte.
#include <opencv2/ccap/mattes.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <set>

#include <unistd.h>

#include <OpenImageIO/imageio.h>

#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/snap.hpp>

namespace fs = std::filesystem;
namespace OIIO = OIIO_NAMESPACE;

namespace cv {
namespace ccap {

namespace {
// Exact point sampling: S x S samples per pixel, sample (u, v) of the supersampled grid at
// ((u + 0.5) / S - 0.5, (v + 0.5) / S - 0.5) in pixel-centre coordinates. Each polygon is filled
// even-odd on its own. (cv::fillPoly also paints boundary pixels, which inflates areas by half a
// sample along the perimeter.)
using SampleSpans = std::vector<std::vector<std::pair<int, int>>>;  // per sample row: [u0, u1] inclusive

// Adds the spans of @p polyFull inside @p box (pixels of the full image) to @p spans (box.height * S rows).
void addSampleSpans(const std::vector<cv::Point2d>& polyFull, cv::Rect box, int S, SampleSpans& spans) {
    if (polyFull.size() < 3 || box.area() == 0) return;
    const int W = box.width * S, R = box.height * S;
    const cv::Point2d origin(box.x, box.y);
    // Sample row v lies at y = (v + 0.5) / S - 0.5; an edge crosses it when y is in [ymin, ymax).
    // Clamped so that far-off vertices (a wild solve) cannot overflow the int conversion.
    auto firstRowAtOrAbove = [S](double y) {
        return static_cast<int>(std::min(1e8, std::max(-1e8, std::ceil((y + 0.5) * S - 0.5))));
    };
    std::vector<cv::Point2d> poly(polyFull.size());
    for (size_t i = 0; i < poly.size(); ++i) poly[i] = polyFull[i] - origin;
    double y0 = poly[0].y, y1 = poly[0].y;
    for (const auto& p : poly) {
        y0 = std::min(y0, p.y);
        y1 = std::max(y1, p.y);
    }
    const int v0 = std::max(0, firstRowAtOrAbove(y0)), v1 = std::min(R - 1, firstRowAtOrAbove(y1) - 1);
    if (v1 < v0) return;
    std::vector<std::vector<double>> xs(static_cast<size_t>(v1 - v0 + 1));
    for (size_t i = 0; i < poly.size(); ++i) {
        const cv::Point2d& p = poly[i];
        const cv::Point2d& q = poly[(i + 1) % poly.size()];
        if (p.y == q.y) continue;
        const double lo = std::min(p.y, q.y), hi = std::max(p.y, q.y);
        const int a = std::max(v0, firstRowAtOrAbove(lo)), b = std::min(v1, firstRowAtOrAbove(hi) - 1);
        for (int v = a; v <= b; ++v) {
            const double y = (v + 0.5) / S - 0.5;
            xs[static_cast<size_t>(v - v0)].push_back(p.x + (y - p.y) * (q.x - p.x) / (q.y - p.y));
        }
    }
    for (int v = v0; v <= v1; ++v) {
        auto& row = xs[static_cast<size_t>(v - v0)];
        std::sort(row.begin(), row.end());
        for (size_t i = 0; i + 1 < row.size(); i += 2) {
            const int u0 = std::max(0, firstRowAtOrAbove(row[i]));
            const int u1 = std::min(W - 1, firstRowAtOrAbove(row[i + 1]) - 1);
            if (u1 >= u0) spans[static_cast<size_t>(v)].emplace_back(u0, u1);
        }
    }
}

// Coverage (box-sized CV_32F) of the union of the spans: a sample counts once however many cover it.
cv::Mat coverageOfSpans(SampleSpans& spans, cv::Size box, int S) {
    cv::Mat out(box, CV_32F, cv::Scalar(0));
    const float w = 1.0f / static_cast<float>(S * S);
    for (size_t v = 0; v < spans.size(); ++v) {
        auto& row = spans[v];
        if (row.empty()) continue;
        std::sort(row.begin(), row.end());
        float* dst = out.ptr<float>(static_cast<int>(v) / S);
        int filledTo = -1;
        for (const auto& [a, b] : row) {
            const int start = std::max(a, filledTo + 1);
            if (start > b) continue;
            // Whole pixels at once, partial ones sample by sample.
            int u = start;
            while (u <= b && u % S != 0) dst[u++ / S] += w;
            while (u + S - 1 <= b) {
                dst[u / S] += w * static_cast<float>(S);
                u += S;
            }
            while (u <= b) dst[u++ / S] += w;
            filledTo = std::max(filledTo, b);
        }
    }
    return out;
}

cv::Mat coverageOf(const std::vector<std::vector<cv::Point2d>>& polygons, cv::Rect box, int S) {
    CV_Assert(S >= 1 && S <= 16);
    SampleSpans spans(static_cast<size_t>(box.height * S));
    for (const auto& poly : polygons) addSampleSpans(poly, box, S, spans);
    return coverageOfSpans(spans, box.size(), S);
}

cv::Rect boxOf(const std::vector<std::vector<cv::Point2d>>& polygons, cv::Size size) {
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    for (const auto& poly : polygons) {
        if (poly.size() < 3) continue;
        for (const auto& p : poly) {
            x0 = std::min(x0, p.x);
            y0 = std::min(y0, p.y);
            x1 = std::max(x1, p.x);
            y1 = std::max(y1, p.y);
        }
    }
    if (x1 < x0) return {};
    const double lim = 1e8;  // keep the int conversions defined for far-off vertices
    x0 = std::min(lim, std::max(-lim, x0));
    x1 = std::min(lim, std::max(-lim, x1));
    y0 = std::min(lim, std::max(-lim, y0));
    y1 = std::min(lim, std::max(-lim, y1));
    // Pixel i spans [i - 0.5, i + 0.5].
    const cv::Rect r(cv::Point(static_cast<int>(std::floor(x0 + 0.5)), static_cast<int>(std::floor(y0 + 0.5))),
                     cv::Point(static_cast<int>(std::floor(x1 + 0.5)) + 1, static_cast<int>(std::floor(y1 + 0.5)) + 1));
    return r & cv::Rect(0, 0, size.width, size.height);
}
}  // namespace

cv::Mat renderCoverage(const std::vector<cv::Point2d>& polygon, cv::Size size, int supersample) {
    cv::Mat out(size, CV_32F, cv::Scalar(0));
    const cv::Rect box = boxOf({polygon}, size);
    if (box.area() > 0) coverageOf({polygon}, box, supersample).copyTo(out(box));
    return out;
}

std::vector<int> partsBackToFront(const Shot& shot, int frame) {
    const int n = shot.rig.numParts();
    std::vector<int> depth(static_cast<size_t>(n), 0);
    if (!shot.keyLayers.empty()) {
        auto add = [&](int key) {
            const auto it = shot.keyLayers.find(key);
            if (it == shot.keyLayers.end() || static_cast<int>(it->second.size()) != n) return;
            for (int p = 0; p < n; ++p) depth[size_t(p)] += it->second[size_t(p)];
        };
        if (shot.isKey(frame)) {
            add(frame);
        } else {
            const Subsequence sub = shot.subsequenceOf(frame);
            add(sub.firstKey);
            add(sub.lastKey);
        }
    }
    std::vector<int> order(static_cast<size_t>(n));
    for (int p = 0; p < n; ++p) order[size_t(p)] = p;
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return depth[size_t(a)] < depth[size_t(b)]; });
    return order;
}

FrameMattes computeMattes(const std::vector<std::vector<cv::Point2d>>& outlines, cv::Size size, int S,
                          const std::vector<int>* backToFront) {
    CV_Assert(S >= 1 && S <= 16);
    const int n = static_cast<int>(outlines.size());
    FrameMattes m;
    m.box = boxOf(outlines, size);
    m.all = cv::Mat(m.box.size(), CV_32F, cv::Scalar(0));
    m.parts.assign(size_t(n), cv::Mat());
    for (auto& p : m.parts) p = cv::Mat(m.box.size(), CV_32F, cv::Scalar(0));
    if (m.box.area() == 0) return m;
    const size_t rows = static_cast<size_t>(m.box.height * S);
    std::vector<SampleSpans> spans(static_cast<size_t>(n), SampleSpans(rows));
    SampleSpans all(rows);
    for (int p = 0; p < n; ++p) {
        addSampleSpans(outlines[size_t(p)], m.box, S, spans[size_t(p)]);
        for (size_t v = 0; v < rows; ++v) all[v].insert(all[v].end(), spans[size_t(p)][v].begin(), spans[size_t(p)][v].end());
    }
    m.all = coverageOfSpans(all, m.box.size(), S);
    if (!backToFront) {
        for (int p = 0; p < n; ++p) m.parts[size_t(p)] = coverageOfSpans(spans[size_t(p)], m.box.size(), S);
        return m;
    }
    CV_Assert(static_cast<int>(backToFront->size()) == n);
    // Each sample belongs to the nearest part covering it: paint back to front, then count.
    const float w = 1.0f / static_cast<float>(S * S);
    std::vector<int> owner(static_cast<size_t>(m.box.width * S));
    for (size_t v = 0; v < rows; ++v) {
        std::fill(owner.begin(), owner.end(), -1);
        bool any = false;
        for (int p : *backToFront)
            for (const auto& [a, b] : spans[size_t(p)][v]) {
                std::fill(owner.begin() + a, owner.begin() + b + 1, p);
                any = true;
            }
        if (!any) continue;
        const int y = static_cast<int>(v) / S;
        for (size_t u = 0; u < owner.size(); ++u)
            if (owner[u] >= 0) m.parts[size_t(owner[u])].at<float>(y, static_cast<int>(u) / S) += w;
    }
    return m;
}

std::string matteLayerName(const std::string& partName) {
    std::string out;
    for (char c : partName) out += std::isalnum(static_cast<unsigned char>(c)) || c == '_' ? c : '_';
    if (out.empty() || std::isdigit(static_cast<unsigned char>(out[0]))) out = "_" + out;
    // Layers and channels of their own in Nuke (rgba.A would be the main alpha) and Cryptomatte's prefix.
    static const std::set<std::string> reserved{"rgba", "rgb", "alpha", "depth", "motion", "forward", "backward",
                                                "mask", "mask_extra", "deep", "A", "R", "G", "B", "Z"};
    if (reserved.count(out) || out.rfind("CryptoObject", 0) == 0) out += "_";
    return out;
}

std::vector<std::string> matteChannelNames(const Rig& rig) {
    std::vector<std::string> names{"A"};
    std::set<std::string> used;
    for (const auto& p : rig.parts()) {
        const std::string base = matteLayerName(p.name);
        std::string layer = base;
        for (int k = 2; used.count(layer); ++k) layer = base + "_" + std::to_string(k);
        used.insert(layer);
        names.push_back(layer + ".A");
    }
    return names;
}

cv::Mat renderMattes(const SnappedFrame& frame, const Rig& rig, cv::Size size, int supersample, int depth,
                     const std::vector<int>* backToFront) {
    CV_Assert(static_cast<int>(frame.outlines.size()) == rig.numParts());
    CV_Assert(depth == CV_32F || depth == CV_16F);
    const int n = 1 + rig.numParts();
    CV_Assert(n <= CV_CN_MAX);
    const FrameMattes m = computeMattes(frame.outlines, size, supersample, backToFront);
    std::vector<cv::Mat> planes;
    planes.push_back(m.all);
    planes.insert(planes.end(), m.parts.begin(), m.parts.end());
    cv::Mat out = cv::Mat::zeros(size, CV_MAKETYPE(depth, n));
    if (m.box.area() == 0) return out;
    for (int c = 0; c < n; ++c) {
        const cv::Mat& src = planes[size_t(c)];
        for (int y = 0; y < m.box.height; ++y) {
            const float* s = src.ptr<float>(y);
            const size_t at = static_cast<size_t>(m.box.x) * n + c;
            if (depth == CV_32F) {
                float* dst = out.ptr<float>(m.box.y + y) + at;
                for (int x = 0; x < m.box.width; ++x) dst[static_cast<size_t>(x) * n] = s[x];
            } else {
                cv::float16_t* dst = out.ptr<cv::float16_t>(m.box.y + y) + at;
                for (int x = 0; x < m.box.width; ++x) dst[static_cast<size_t>(x) * n] = cv::float16_t(s[x]);
            }
        }
    }
    return out;
}

// ---------------------------------------------------------------------------------------------
// Cryptomatte (Psyop's specification, version 1.2: ids, manifest, metadata)

uint32_t murmurHash3_32(const std::string& text) {
    const auto* data = reinterpret_cast<const uint8_t*>(text.data());
    const size_t len = text.size();
    const uint32_t c1 = 0xcc9e2d51u, c2 = 0x1b873593u;
    auto rotl = [](uint32_t x, int r) { return (x << r) | (x >> (32 - r)); };
    uint32_t h = 0;
    const size_t blocks = len / 4;
    for (size_t i = 0; i < blocks; ++i) {
        uint32_t k;
        std::memcpy(&k, data + 4 * i, 4);  // little-endian, as the reference implementation on x86
        k *= c1;
        k = rotl(k, 15);
        k *= c2;
        h ^= k;
        h = rotl(h, 13);
        h = h * 5 + 0xe6546b64u;
    }
    const uint8_t* tail = data + 4 * blocks;
    uint32_t k = 0;
    switch (len & 3) {
        case 3: k ^= uint32_t(tail[2]) << 16; [[fallthrough]];
        case 2: k ^= uint32_t(tail[1]) << 8; [[fallthrough]];
        case 1:
            k ^= tail[0];
            k *= c1;
            k = rotl(k, 15);
            k *= c2;
            h ^= k;
    }
    h ^= static_cast<uint32_t>(len);
    h ^= h >> 16;
    h *= 0x85ebca6bu;
    h ^= h >> 13;
    h *= 0xc2b2ae35u;
    h ^= h >> 16;
    return h;
}

uint32_t cryptomatteId(const std::string& name) {
    uint32_t h = murmurHash3_32(name);
    const uint32_t exponent = (h >> 23) & 0xffu;
    if (exponent == 0 || exponent == 0xffu) h ^= 1u << 23;
    return h;
}

float cryptomatteIdFloat(const std::string& name) {
    const uint32_t id = cryptomatteId(name);
    float f;
    std::memcpy(&f, &id, 4);
    return f;
}

namespace {
}

void writeMatteFile(const std::string& path, const Rig& rig, const FrameMattes& mattes, const FrameMattes& heldOut,
                    cv::Size size, const MatteFileOptions& options) {
    const int parts = rig.numParts();
    CV_Assert(static_cast<int>(mattes.parts.size()) == parts && static_cast<int>(heldOut.parts.size()) == parts);
    CV_Assert(heldOut.box == mattes.box);  // both from the same outlines
    CV_Assert(options.cryptomatteRanks >= 0 && options.cryptomatteRanks % 2 == 0);
    std::vector<std::string> names = matteChannelNames(rig);
    std::vector<OIIO::TypeDesc> formats(names.size(), OIIO::TypeDesc::HALF);
    const int ranks = options.cryptomatteRanks;
    const std::string& layer = options.cryptomatteLayer;
    for (int r = 0; r < ranks / 2; ++r)
        for (const char* c : {"R", "G", "B", "A"}) {
            names.push_back(layer + cv::format("%02d.", r) + c);
            formats.push_back(OIIO::TypeDesc::FLOAT);  // ids are float bit patterns: half would destroy them
        }
    const int nch = static_cast<int>(names.size());

    OIIO::ImageSpec spec(size.width, size.height, nch, OIIO::TypeDesc::HALF);
    spec.channelnames = names;
    spec.channelformats = formats;
    spec.alpha_channel = 0;
    spec.attribute("compression", "zip");
    spec.attribute("DateTime", "");  // re-runs must be byte-identical
    for (const auto& kv : options.metadata) spec.attribute(kv.first, kv.second);
    std::vector<float> ids(static_cast<size_t>(parts));
    if (ranks > 0) {
        // The key is the first 7 hex digits of the layer name's hash (the specification's convention).
        const std::string key = cv::format("%08x", murmurHash3_32(layer)).substr(0, 7);
        Json manifest = Json::object();
        for (int p = 0; p < parts; ++p) {
            const std::string& name = rig.parts()[size_t(p)].name;
            manifest[name] = cv::format("%08x", cryptomatteId(name));
            ids[size_t(p)] = cryptomatteIdFloat(name);
        }
        const std::string prefix = "cryptomatte/" + key + "/";
        spec.attribute(prefix + "name", layer);
        spec.attribute(prefix + "hash", "MurmurHash3_32");
        spec.attribute(prefix + "conversion", "uint32_to_float32");
        spec.attribute(prefix + "manifest", manifest.dump());
    }

    // The same temp naming and commit as every other output (stale temps removed, staged in an OutputBatch).
    const fs::path temp = tempPathFor(path, true);
    auto out = OIIO::ImageOutput::create("exr");
    if (!out) throw std::runtime_error("no EXR writer for " + path + ": " + OIIO::geterror());
    auto fail = [&](const std::string& what) {
        const std::string err = out->geterror();
        out.reset();
        std::error_code ec;
        fs::remove(temp, ec);
        throw std::runtime_error(what + " " + path + ": " + err);
    };
    if (!out->open(temp.string(), spec)) fail("cannot write");
    // Strips of rows, so a frame with many parts never needs all its channels in memory at once.
    const int strip = 32;
    std::vector<float> rowsBuf;
    std::vector<std::pair<float, int>> hits;
    for (int y0 = 0; y0 < size.height; y0 += strip) {
        const int y1 = std::min(size.height, y0 + strip);
        rowsBuf.assign(static_cast<size_t>(y1 - y0) * size.width * nch, 0.0f);
        for (int y = std::max(y0, mattes.box.y); y < std::min(y1, mattes.box.y + mattes.box.height); ++y) {
            const int by = y - mattes.box.y;
            for (int bx = 0; bx < mattes.box.width; ++bx) {
                float* px = rowsBuf.data() + (static_cast<size_t>(y - y0) * size.width + mattes.box.x + bx) * nch;
                px[0] = mattes.all.at<float>(by, bx);
                for (int p = 0; p < parts; ++p) px[1 + p] = mattes.parts[size_t(p)].at<float>(by, bx);
                if (ranks == 0) continue;
                hits.clear();
                for (int p = 0; p < parts; ++p) {
                    const float c = heldOut.parts[size_t(p)].at<float>(by, bx);
                    if (c > 0) hits.emplace_back(c, p);
                }
                // Ranked by coverage, largest first; equal coverage in rig order.
                std::sort(hits.begin(), hits.end(), [](const auto& a, const auto& b) {
                    return a.first != b.first ? a.first > b.first : a.second < b.second;
                });
                float* crypto = px + 1 + parts;
                for (int r = 0; r < ranks && r < static_cast<int>(hits.size()); ++r) {
                    crypto[2 * r] = ids[size_t(hits[size_t(r)].second)];
                    crypto[2 * r + 1] = hits[size_t(r)].first;
                }
            }
        }
        if (!out->write_scanlines(y0, y1, 0, OIIO::TypeDesc::FLOAT, rowsBuf.data())) fail("cannot write");
    }
    if (!out->close()) fail("cannot write");
    out.reset();
    commitTempFile(temp.string(), path);
}

}  // namespace ccap
}  // namespace cv

// Which part covers which on a key frame (beyond the paper: improved mode's doubt weights and depth order).
#include <opencv2/ccap/pretrack.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include <opencv2/ccap/error.hpp>

#include "pretrack/pretrack_internal.hpp"

namespace cv {
namespace ccap {

using namespace detail;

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

}  // namespace ccap
}  // namespace cv

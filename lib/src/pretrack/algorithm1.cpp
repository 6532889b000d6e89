// Algorithm 1 (paper 2.2.1): the affine fit and the affine colouring of a polygon from a key frame.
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

namespace detail {

constexpr int kShift = 8;  // fixed-point bits for sub-pixel polygon rasterisation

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

cv::Mat inkMask(const cv::Mat& bgr) {
    std::vector<cv::Mat> ch;
    cv::split(bgr, ch);
    return cv::max(cv::max(ch[0], ch[1]), ch[2]) < 90;
}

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

MaskCrop MaskCrop::of(const cv::Mat& full) {
    CV_Assert(full.type() == CV_8U);
    MaskCrop c;
    c.fullSize = full.size();
    const cv::Rect box = cv::boundingRect(full);
    if (box.area() == 0) {
        c.mask = cv::Mat::zeros(1, 1, CV_8U);
        return c;
    }
    c.origin = {box.x & ~1, box.y & ~1};
    c.mask = full(cv::Rect(c.origin, box.br())).clone();
    return c;
}

cv::Mat MaskCrop::full() const {
    cv::Mat out = cv::Mat::zeros(fullSize, CV_8U);
    const cv::Rect box = cv::Rect(origin, mask.size()) & cv::Rect(cv::Point(), fullSize);
    mask(box - origin).copyTo(out(box));
    return out;
}

}  // namespace detail

ColouredPolygon affineColour(const cv::Mat& source, const std::vector<cv::Point2d>& sourcePolygon,
                             const std::vector<cv::Point2d>& targetPolygon, int ring, double edgeWeight,
                             const cv::Mat& sourceDoubt, double doubtWeight) {
    MaskCrop doubt;
    if (!sourceDoubt.empty()) {
        doubt.mask = sourceDoubt;
        doubt.fullSize = sourceDoubt.size();
    }
    return affineColourCropped(source, sourcePolygon, targetPolygon, ring, edgeWeight, doubt, doubtWeight);
}

namespace detail {

ColouredPolygon affineColourCropped(const cv::Mat& source, const std::vector<cv::Point2d>& sourcePolygon,
                                    const std::vector<cv::Point2d>& targetPolygon, int ring, double edgeWeight,
                                    const MaskCrop& sourceDoubt, double doubtWeight) {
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
        CV_Assert(sourceDoubt.mask.type() == CV_8U && sourceDoubt.fullSize == source.size());
        cv::Mat doubt;
        if (sourceDoubt.origin == cv::Point()) {
            cv::remap(sourceDoubt.mask, doubt, mapx, mapy, cv::INTER_NEAREST, cv::BORDER_CONSTANT, cv::Scalar(0));
        } else {
            // The crop's coordinates: subtracting the (even) origin is exact for every coordinate that rounds
            // into or next to the crop, and keeps round-half-to-even's choices (MaskCrop).
            cv::Mat cropx = mapx - float(sourceDoubt.origin.x), cropy = mapy - float(sourceDoubt.origin.y);
            cv::remap(sourceDoubt.mask, doubt, cropx, cropy, cv::INTER_NEAREST, cv::BORDER_CONSTANT, cv::Scalar(0));
        }
        out.doubted = (doubt != 0) & out.mask;
        const cv::Mat less = out.weight * doubtWeight;
        less.copyTo(out.weight, doubt);
    }
    out.weightSum = cv::sum(out.weight.mul(out.weight))[0];
    return out;
}

}  // namespace detail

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

}  // namespace ccap
}  // namespace cv

// Drawn test curves with exact ground truth for the snap tests (header-only).
#ifndef CCAP_TESTS_SUPPORT_SNAP_HPP
#define CCAP_TESTS_SUPPORT_SNAP_HPP

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <opencv2/ccap/rig.hpp>

namespace snaptest {

using Poly = std::vector<cv::Point2d>;

inline double segDist(cv::Point2d p, cv::Point2d a, cv::Point2d b) {
    const cv::Point2d ab = b - a;
    const double l2 = ab.dot(ab);
    double t = l2 > 0 ? (p - a).dot(ab) / l2 : 0.0;
    t = std::min(1.0, std::max(0.0, t));
    const cv::Point2d d = p - (a + t * ab);
    return std::sqrt(d.dot(d));
}

inline double polyDist(cv::Point2d p, const Poly& poly) {
    double best = 1e300;
    for (size_t i = 0; i + 1 < poly.size(); ++i) best = std::min(best, segDist(p, poly[i], poly[i + 1]));
    if (poly.size() == 1) best = std::sqrt((p - poly[0]).dot(p - poly[0]));
    return best;
}

//! A curve from a to b bulging by h (and a wiggle h2) to the left of a->b, sampled densely.
inline Poly bulge(cv::Point2d a, cv::Point2d b, double h, double h2 = 0, int n = 400) {
    const cv::Point2d d = b - a;
    const double len = std::sqrt(d.dot(d));
    const cv::Point2d nL(d.y / len, -d.x / len);
    Poly out;
    for (int i = 0; i <= n; ++i) {
        const double t = static_cast<double>(i) / n;
        out.push_back(a + t * d + (h * std::sin(CV_PI * t) + h2 * std::sin(2 * CV_PI * t)) * nL);
    }
    return out;
}

//! Samples a polyline every @p step px of arc length (endpoints included).
inline Poly resample(const Poly& poly, double step = 0.25) {
    Poly out;
    if (poly.empty()) return out;
    out.push_back(poly[0]);
    double carry = 0;
    for (size_t i = 0; i + 1 < poly.size(); ++i) {
        const cv::Point2d d = poly[i + 1] - poly[i];
        const double l = std::sqrt(d.dot(d));
        double s = step - carry;
        while (s <= l) {
            out.push_back(poly[i] + (s / l) * d);
            s += step;
        }
        carry = l - (s - step);
    }
    out.push_back(poly.back());
    return out;
}

struct CurveError {
    double mean = 0;      //!< mean distance from the path to the true curve, px
    double within1 = 0;   //!< share of the path within 1 px of it
    double max = 0;
};
inline CurveError curveError(const Poly& path, const Poly& truth) {
    CurveError e;
    const Poly s = resample(path);
    int in = 0;
    for (const auto& p : s) {
        const double d = polyDist(p, truth);
        e.mean += d;
        e.max = std::max(e.max, d);
        if (d <= 1.0) ++in;
    }
    e.mean /= static_cast<double>(s.size());
    e.within1 = static_cast<double>(in) / static_cast<double>(s.size());
    return e;
}

/** Paints an ink line of @p width px (value @p ink) along @p curve onto a CV_32F image,
anti-aliased by the exact distance to the curve (coverage of a 1-px box filter, approximately). */
inline void paintInk(cv::Mat& img, const Poly& curve, double width, float ink = 0.1f) {
    cv::Mat dist(img.size(), CV_32F, cv::Scalar(1e9));
    const double reach = width / 2 + 1.0;
    for (size_t i = 0; i + 1 < curve.size(); ++i) {
        const cv::Point2d a = curve[i], b = curve[i + 1];
        const int x0 = std::max(0, static_cast<int>(std::floor(std::min(a.x, b.x) - reach)));
        const int x1 = std::min(img.cols - 1, static_cast<int>(std::ceil(std::max(a.x, b.x) + reach)));
        const int y0 = std::max(0, static_cast<int>(std::floor(std::min(a.y, b.y) - reach)));
        const int y1 = std::min(img.rows - 1, static_cast<int>(std::ceil(std::max(a.y, b.y) + reach)));
        for (int y = y0; y <= y1; ++y)
            for (int x = x0; x <= x1; ++x) {
                float& d = dist.at<float>(y, x);
                d = std::min(d, static_cast<float>(segDist(cv::Point2d(x, y), a, b)));
            }
    }
    for (int y = 0; y < img.rows; ++y)
        for (int x = 0; x < img.cols; ++x) {
            const double cov = std::min(1.0, std::max(0.0, width / 2 + 0.5 - dist.at<float>(y, x)));
            float& v = img.at<float>(y, x);
            v = static_cast<float>(v * (1 - cov) + ink * cov);
        }
}

//! Fills a polygon (CV_32F image) with @p value, anti-aliased by 4x4 supersampling.
inline void paintFill(cv::Mat& img, const Poly& polygon, float value) {
    const int S = 4;
    cv::Mat big(img.rows * S, img.cols * S, CV_8U, cv::Scalar(0));
    std::vector<cv::Point> pts;
    for (const auto& p : polygon) pts.emplace_back(cvRound(((p.x + 0.5) * S - 0.5) * 256), cvRound(((p.y + 0.5) * S - 0.5) * 256));
    const cv::Point* ptr = pts.data();
    const int n = static_cast<int>(pts.size());
    cv::fillPoly(big, &ptr, &n, 1, cv::Scalar(255), cv::LINE_8, 8);
    cv::Mat bigF, cov;
    big.convertTo(bigF, CV_32F, 1.0 / 255);
    cv::resize(bigF, cov, img.size(), 0, 0, cv::INTER_AREA);
    img = img.mul(1 - cov) + value * cov;
}

//! A closed shape: control points on an ellipse-ish ring, each edge a bulging curve.
struct Shape {
    std::vector<cv::Point2d> points;  //!< control points (drawing order)
    std::vector<Poly> edges;          //!< true curve of edge i (points[i] -> points[i+1])
    Poly outline() const {
        Poly o;
        for (const auto& e : edges) o.insert(o.end(), e.begin(), e.end() - 1);
        return o;
    }
};
inline Shape makeShape(cv::Point2d centre, double rx, double ry, int n, double bulgeRel, cv::RNG& rng) {
    Shape s;
    for (int i = 0; i < n; ++i) {
        const double t = 2 * CV_PI * (i + rng.uniform(-0.2, 0.2)) / n;
        s.points.push_back(centre + cv::Point2d(rx * std::cos(t), ry * std::sin(t)));
    }
    for (int i = 0; i < n; ++i) {
        const cv::Point2d a = s.points[i], b = s.points[(i + 1) % n];
        const double len = std::sqrt((b - a).dot(b - a));
        // The ring runs clockwise on screen, so "left of a->b" is outward: bulge out or in.
        s.edges.push_back(bulge(a, b, bulgeRel * len * rng.uniform(-0.6, 1.0), bulgeRel * len * rng.uniform(-0.3, 0.3)));
    }
    return s;
}

//! Renders shapes as flat fills with ink outlines (CV_32F grey) plus optional noise.
inline cv::Mat renderShapes(cv::Size size, const std::vector<Shape>& shapes, double width, double noise, cv::RNG& rng,
                            float background = 0.92f) {
    cv::Mat img(size, CV_32F, cv::Scalar(background));
    float fill = 0.55f;
    for (const auto& s : shapes) {
        paintFill(img, s.outline(), fill);
        fill = fill > 0.7f ? 0.5f : fill + 0.1f;
    }
    for (const auto& s : shapes)
        for (const auto& e : s.edges) paintInk(img, e, width);
    if (noise > 0) {
        cv::Mat n(size, CV_32F);
        rng.fill(n, cv::RNG::NORMAL, 0, noise);
        img += n;
    }
    return img;
}

/** A two-part rig ("body", a quad, and "arm", a quad sharing body's right edge) with a drawn
curve per segment, for frame-level and tool tests. */
struct RigScene {
    cv::ccap::Rig rig;
    cv::ccap::Positions xy;
    std::vector<Poly> curves;  //!< per rig segment, from point a to point b
    std::vector<Poly> outlines;  //!< per part, true closed outline
    cv::Mat grey;              //!< CV_32F plate
};
inline RigScene makeRigScene(cv::Size size, cv::Point2d offset, double width, double noise, uint64_t seed) {
    RigScene s;
    s.rig = cv::ccap::Rig({"", "", "", "", "", ""}, {{"body", {0, 1, 2, 3}}, {"arm", {1, 4, 5, 2}}}, "scene");
    const double k = size.height / 360.0;
    s.xy = {{60, 60}, {200, 70}, {190, 260}, {70, 250}, {330, 120}, {320, 220}};
    for (auto& p : s.xy) p = p * k + offset;
    cv::RNG rng(seed);
    for (const auto& seg : s.rig.segments()) {
        const cv::Point2d a = s.xy[seg.a], b = s.xy[seg.b];
        const double len = std::sqrt((b - a).dot(b - a));
        s.curves.push_back(bulge(a, b, len * rng.uniform(-0.08, 0.1), len * rng.uniform(-0.03, 0.03)));
    }
    for (const auto& part : s.rig.parts()) {
        Poly o;
        for (size_t i = 0; i < part.points.size(); ++i) {
            const int a = part.points[i], b = part.points[(i + 1) % part.points.size()];
            for (size_t j = 0; j < s.rig.segments().size(); ++j) {
                const auto& seg = s.rig.segments()[j];
                if (seg.a == a && seg.b == b) o.insert(o.end(), s.curves[j].begin(), s.curves[j].end() - 1);
                else if (seg.a == b && seg.b == a) o.insert(o.end(), s.curves[j].rbegin(), s.curves[j].rend() - 1);
            }
        }
        s.outlines.push_back(o);
    }
    s.grey = cv::Mat(size, CV_32F, cv::Scalar(0.9));
    paintFill(s.grey, s.outlines[0], 0.6f);
    paintFill(s.grey, s.outlines[1], 0.75f);
    for (const auto& c : s.curves) paintInk(s.grey, c, width);
    if (noise > 0) {
        cv::Mat n(size, CV_32F);
        rng.fill(n, cv::RNG::NORMAL, 0, noise);
        s.grey += n;
    }
    return s;
}

}  // namespace snaptest

#endif

// Template matching: the masked colour-difference search of paper 2.2.1 step 3, and the final alignment.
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
#include <opencv2/video/tracking.hpp>

namespace cv {
namespace ccap {

using namespace detail;

namespace detail {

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

}  // namespace detail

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

namespace detail {

double truncatedCost(const cv::Mat& frame, const ColouredPolygon& t, cv::Point2d centre, double cap,
                     const cv::Mat& occluded, double hiddenCost) {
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

}  // namespace detail

}  // namespace ccap
}  // namespace cv

// Error statistics against the truth (docs/benchmarks.md, "What is measured").
#include "bench_core.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

namespace ccap_bench {

namespace {
double medianOfSorted(const std::vector<double>& v) {
    const size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}
}  // namespace

ErrorStats errorStats(std::vector<double> values) {
    ErrorStats s;
    s.count = static_cast<int>(values.size());
    if (values.empty()) return s;
    std::sort(values.begin(), values.end());
    s.mean = std::accumulate(values.begin(), values.end(), 0.0) / static_cast<double>(values.size());
    s.median = medianOfSorted(values);
    // Nearest rank: the smallest value with at least 95 % of the sample at or below it.
    const size_t rank = static_cast<size_t>(std::ceil(0.95 * static_cast<double>(values.size())));
    s.p95 = values[std::max<size_t>(rank, 1) - 1];
    s.max = values.back();
    return s;
}

double median(std::vector<double> v) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    return medianOfSorted(v);
}

std::vector<int> intermediateFrames(const BenchTruth& truth) {
    std::vector<int> out;
    for (const auto& kv : truth.frames)
        if (kv.first > truth.firstFrame && kv.first < truth.lastFrame && !truth.isKey(kv.first)) out.push_back(kv.first);
    return out;
}

std::vector<double> pointErrors(const BenchTruth& truth, const std::map<int, Positions>& result) {
    std::vector<double> e;
    for (int f : intermediateFrames(truth)) {
        auto it = result.find(f);
        if (it == result.end()) continue;
        const Positions& gt = truth.at(f).points;
        const size_t n = std::min(gt.size(), it->second.size());
        for (size_t i = 0; i < n; ++i) e.push_back(cv::norm(it->second[i] - gt[i]));
    }
    return e;
}

CentreStats centreStats(const BenchTruth& truth, const std::map<int, std::vector<cv::Point2d>>& centres,
                        double tolerance) {
    std::vector<double> e;
    for (int f : intermediateFrames(truth)) {
        auto it = centres.find(f);
        const auto& gt = truth.at(f).centres;
        if (it == centres.end() || gt.empty()) continue;
        for (size_t j = 0; j < std::min(gt.size(), it->second.size()); ++j) e.push_back(cv::norm(it->second[j] - gt[j]));
    }
    CentreStats s;
    const ErrorStats st = errorStats(e);
    s.count = st.count;
    s.mean = st.mean;
    s.median = st.median;
    s.max = st.max;
    if (!e.empty())
        s.within = static_cast<double>(std::count_if(e.begin(), e.end(), [&](double v) { return v <= tolerance; })) /
                   static_cast<double>(e.size());
    return s;
}

double distanceToPolyline(cv::Point2d p, const std::vector<cv::Point2d>& polyline) {
    if (polyline.empty()) return std::numeric_limits<double>::infinity();
    double best = cv::norm(p - polyline[0]);
    for (size_t i = 1; i < polyline.size(); ++i) {
        const cv::Point2d a = polyline[i - 1], d = polyline[i] - a;
        const double len2 = d.dot(d);
        const double t = len2 > 0 ? std::clamp((p - a).dot(d) / len2, 0.0, 1.0) : 0.0;
        best = std::min(best, cv::norm(p - (a + t * d)));
    }
    return best;
}

CurveDistance curveDistance(const std::vector<cv::Point2d>& curve, const std::vector<cv::Point2d>& reference,
                            double tolerance, double step) {
    CurveDistance r;
    for (size_t i = 1; i < curve.size(); ++i) {
        const cv::Point2d a = curve[i - 1], d = curve[i] - a;
        const double len = cv::norm(d);
        if (len <= 0) continue;
        const int n = std::max(1, static_cast<int>(std::ceil(len / step)));
        const double piece = len / n;
        for (int k = 0; k < n; ++k) {
            const double dist = distanceToPolyline(a + ((k + 0.5) / n) * d, reference);
            r.length += piece;
            r.weightedSum += piece * dist;
            if (dist <= tolerance) r.withinLength += piece;
            r.max = std::max(r.max, dist);
        }
    }
    return r;
}

ContourStats contourStats(const BenchTruth& truth,
                          const std::map<int, std::vector<std::vector<cv::Point2d>>>& curves, double tolerance) {
    ContourStats s;
    double sum = 0, within = 0;
    for (int f : intermediateFrames(truth)) {
        auto it = curves.find(f);
        if (it == curves.end()) continue;
        const auto& gt = truth.at(f).curves;
        const size_t n = std::min(gt.size(), it->second.size());
        for (size_t k = 0; k < n; ++k) {
            if (gt[k].empty()) continue;  // not scored on this frame
            const CurveDistance d = curveDistance(it->second[k], gt[k], tolerance);
            s.length += d.length;
            sum += d.weightedSum;
            within += d.withinLength;
            s.max = std::max(s.max, d.max);
            ++s.segments;
        }
    }
    if (s.length > 0) {
        s.mean = sum / s.length;
        s.within = within / s.length;
    }
    return s;
}

std::map<int, std::vector<std::vector<cv::Point2d>>> chordCurves(const cv::ccap::Rig& rig,
                                                                 const std::map<int, Positions>& result) {
    std::map<int, std::vector<std::vector<cv::Point2d>>> out;
    for (const auto& [f, xy] : result) {
        auto& v = out[f];
        for (const auto& s : rig.segments()) v.push_back({xy[s.a], xy[s.b]});
    }
    return out;
}

double fitPowerExponent(const std::vector<double>& x, const std::vector<double>& y) {
    std::vector<double> lx, ly;
    for (size_t i = 0; i < std::min(x.size(), y.size()); ++i)
        if (x[i] > 0 && y[i] > 0) {
            lx.push_back(std::log(x[i]));
            ly.push_back(std::log(y[i]));
        }
    const size_t n = lx.size();
    if (n < 2) return 0;
    const double mx = std::accumulate(lx.begin(), lx.end(), 0.0) / static_cast<double>(n);
    const double my = std::accumulate(ly.begin(), ly.end(), 0.0) / static_cast<double>(n);
    double sxy = 0, sxx = 0;
    for (size_t i = 0; i < n; ++i) {
        sxy += (lx[i] - mx) * (ly[i] - my);
        sxx += (lx[i] - mx) * (lx[i] - mx);
    }
    return sxx > 0 ? sxy / sxx : 0;
}

}  // namespace ccap_bench

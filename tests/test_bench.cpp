// The benchmark's own measuring code (bench/metrics.cpp, bench/baselines.cpp): statistics with known
// values, curve distances on analytic curves, and the flow baselines on a known translation.
#include <cmath>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "bench_core.hpp"

using namespace ccap_bench;
using cv::ccap::GroundTruth;
using cv::ccap::GroundTruthFrame;
using cv::ccap::Part;
using cv::ccap::Rig;
using cv::ccap::Shot;

TEST(BenchMetrics, ErrorStatsNearestRank) {
    std::vector<double> v;
    for (int i = 1; i <= 100; ++i) v.push_back(i);
    const ErrorStats s = errorStats(v);
    EXPECT_EQ(s.count, 100);
    EXPECT_DOUBLE_EQ(s.mean, 50.5);
    EXPECT_DOUBLE_EQ(s.median, 50.5);
    EXPECT_DOUBLE_EQ(s.p95, 95);
    EXPECT_DOUBLE_EQ(s.max, 100);
    const ErrorStats one = errorStats({3.0});
    EXPECT_DOUBLE_EQ(one.p95, 3);
    EXPECT_DOUBLE_EQ(one.median, 3);
    EXPECT_DOUBLE_EQ(errorStats({5, 1, 9}).median, 5);
    EXPECT_EQ(errorStats({}).count, 0);
    EXPECT_DOUBLE_EQ(median({4, 1, 3, 2}), 2.5);
}

TEST(BenchMetrics, DistanceToPolyline) {
    const std::vector<cv::Point2d> l = {{0, 0}, {10, 0}, {10, 10}};
    EXPECT_DOUBLE_EQ(distanceToPolyline({5, 3}, l), 3);
    EXPECT_DOUBLE_EQ(distanceToPolyline({13, 5}, l), 3);
    EXPECT_DOUBLE_EQ(distanceToPolyline({-3, -4}, l), 5);  // past the first end point
    EXPECT_DOUBLE_EQ(distanceToPolyline({2, 2}, {{1, 1}}), std::sqrt(2.0));
    EXPECT_TRUE(std::isinf(distanceToPolyline({0, 0}, {})));
}

TEST(BenchMetrics, CurveDistanceOfParallelLines) {
    const std::vector<cv::Point2d> ref = {{0, 0}, {20, 0}};
    const CurveDistance near = curveDistance({{0, 0.5}, {20, 0.5}}, ref);
    EXPECT_NEAR(near.length, 20, 1e-9);
    EXPECT_NEAR(near.weightedSum / near.length, 0.5, 1e-9);
    EXPECT_NEAR(near.withinLength, 20, 1e-9);
    const CurveDistance far = curveDistance({{0, 2}, {20, 2}}, ref);
    EXPECT_NEAR(far.weightedSum / far.length, 2, 1e-9);
    EXPECT_NEAR(far.withinLength, 0, 1e-9);
    // A line rising from 0 to 2 px above the reference: mean distance 1 (the midpoint rule is exact on a
    // linear distance) and half its length within 1 px.
    const CurveDistance ramp = curveDistance({{0, 0}, {20, 2}}, ref);
    EXPECT_NEAR(ramp.weightedSum / ramp.length, 1.0, 1e-9);
    EXPECT_NEAR(ramp.withinLength / ramp.length, 0.5, 0.02);
    EXPECT_NEAR(ramp.max, 2.0, 0.02);
}

namespace {
// A square part of four points; the truth moves it right by 2 px per frame, frames 1..5, keys 1 and 5.
GroundTruth squareTruth() {
    GroundTruth t;
    t.rig = Rig({"a", "b", "c", "d"}, {Part{"sq", {0, 1, 2, 3}}});
    t.firstFrame = 1;
    t.lastFrame = 5;
    t.keys = {1, 5};
    t.imageSize = cv::Size(100, 100);
    for (int f = 1; f <= 5; ++f) {
        GroundTruthFrame g;
        g.frame = f;
        const double x = 20 + 2.0 * (f - 1);
        g.points = {{x, 20}, {x + 10, 20}, {x + 10, 30}, {x, 30}};
        for (const auto& s : t.rig.segments()) g.curves.push_back({g.points[size_t(s.a)], g.points[size_t(s.b)]});
        t.frames.push_back(g);
    }
    return t;
}
}  // namespace

TEST(BenchMetrics, PointAndContourErrorsUseIntermediateFramesOnly) {
    const BenchTruth t = truthFromSynthetic(squareTruth());
    EXPECT_EQ(intermediateFrames(t), (std::vector<int>{2, 3, 4}));
    std::map<int, Positions> result;
    for (int f = 1; f <= 5; ++f) {
        Positions p = t.at(f).points;
        // Keys wildly off: must not count. Intermediate frames: every point 0.5 px down.
        for (auto& q : p) q += (f == 1 || f == 5) ? cv::Point2d(50, 50) : cv::Point2d(0, 0.5);
        result[f] = p;
    }
    const ErrorStats e = errorStats(pointErrors(t, result));
    EXPECT_EQ(e.count, 12);
    EXPECT_NEAR(e.mean, 0.5, 1e-12);
    EXPECT_NEAR(e.max, 0.5, 1e-12);
    const ContourStats c = contourStats(t, chordCurves(t.rig, result));
    EXPECT_EQ(c.segments, 12);
    // Horizontal edges are 0.5 px off; vertical edges lie on the true ones except where they overhang by 0.5 px.
    EXPECT_GT(c.mean, 0.2);
    EXPECT_LT(c.mean, 0.5);
    EXPECT_DOUBLE_EQ(c.within, 1.0);
}

TEST(BenchMetrics, PowerExponent) {
    std::vector<double> x = {1, 2, 5, 10}, y;
    for (double v : x) y.push_back(3 * std::pow(v, 1.5));
    EXPECT_NEAR(fitPowerExponent(x, y), 1.5, 1e-12);
    EXPECT_EQ(fitPowerExponent({1}, {2}), 0);
}

namespace {
// A textured plate translated by (dx, dy) per frame: the flow baselines must follow it.
struct Moving {
    Shot shot;
    std::map<int, cv::Mat> grey;
    std::map<int, Positions> truth;
};
Moving movingTexture(cv::Point2d step) {
    Moving m;
    cv::Mat tex(240, 320, CV_8U);
    cv::RNG rng(3);
    rng.fill(tex, cv::RNG::UNIFORM, 0, 255);
    cv::GaussianBlur(tex, tex, cv::Size(0, 0), 3);
    cv::normalize(tex, tex, 0, 255, cv::NORM_MINMAX);
    m.shot.rig = Rig({"a", "b", "c", "d"}, {Part{"sq", {0, 1, 2, 3}}});
    m.shot.firstFrame = 1;
    m.shot.lastFrame = 6;
    m.shot.keys = {1, 6};
    m.shot.imageSize = tex.size();
    const Positions base = {{120, 90}, {180, 90}, {180, 150}, {120, 150}};
    for (int f = 1; f <= 6; ++f) {
        const cv::Point2d d = (f - 1) * step;
        cv::Mat warped;
        const cv::Matx23d T(1, 0, d.x, 0, 1, d.y);
        cv::warpAffine(tex, warped, T, tex.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
        m.grey[f] = warped;
        Positions p = base;
        for (auto& q : p) q += d;
        m.truth[f] = p;
    }
    m.shot.keyPositions[1] = m.truth[1];
    m.shot.keyPositions[6] = m.truth[6];
    return m;
}
double maxError(const std::map<int, Positions>& a, const std::map<int, Positions>& b) {
    double e = 0;
    for (const auto& [f, xy] : a)
        for (size_t i = 0; i < xy.size(); ++i) e = std::max(e, cv::norm(xy[i] - b.at(f)[i]));
    return e;
}
}  // namespace

TEST(BenchBaselines, LinearIsExactOnConstantVelocity) {
    const Moving m = movingTexture({3, 1});
    EXPECT_LT(maxError(linearBaseline(m.shot), m.truth), 1e-9);
}

TEST(BenchBaselines, LucasKanadeAndDisFollowATranslation) {
    // Accelerating motion (not linear), so interpolation between the keys is wrong and the trackers must see it.
    Moving m = movingTexture({0, 0});
    for (int f = 1; f <= 6; ++f) {
        const cv::Point2d d(0.4 * (f - 1) * (f - 1), 0.2 * (f - 1) * (f - 1));
        cv::Mat warped;
        cv::warpAffine(m.grey[1], warped, cv::Matx23d(1, 0, d.x, 0, 1, d.y), m.grey[1].size(), cv::INTER_LINEAR,
                       cv::BORDER_REFLECT);
        m.grey[f] = warped;
        Positions p = m.truth[1];
        for (auto& q : p) q += d;
        m.truth[f] = p;
    }
    m.shot.keyPositions[6] = m.truth[6];
    GreyLoader grey = [&](int f) { return m.grey.at(f); };
    EXPECT_GT(maxError(linearBaseline(m.shot), m.truth), 1.0);
    EXPECT_LT(maxError(lkBaseline(m.shot, grey), m.truth), 0.3);
    EXPECT_LT(maxError(disBaseline(m.shot, grey), m.truth), 0.6);
}

TEST(BenchProcess, ExitStatusAndLog) {
    const std::string log = ::testing::TempDir() + "bench_process_log.txt";
    std::remove(log.c_str());
    const RunResult ok = runProcess({"/bin/sh", "-c", "echo hello; echo last line >&2"}, log);
    EXPECT_EQ(ok.exitCode, 0);
    EXPECT_FALSE(ok.signalled);
    EXPECT_GT(ok.peakMiB, 0);
    EXPECT_EQ(lastLine(log), "last line");
    EXPECT_EQ(runProcess({"/bin/sh", "-c", "exit 3"}, log).exitCode, 3);
    const RunResult killed = runProcess({"/bin/sh", "-c", "kill -SEGV $$"}, log);
    EXPECT_TRUE(killed.signalled);
    EXPECT_EQ(killed.exitCode, 128 + 11);
    EXPECT_EQ(runProcess({"/nonexistent/tool"}, log).exitCode, 127);
}

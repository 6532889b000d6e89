// The benchmark's own measuring code (bench/metrics.cpp, bench/baselines.cpp, bench/truth.cpp):
// statistics with known values, curve distances on analytic curves, the truth readers on hand-made
// files with known errors (and the shared shots' own truth), and the flow baselines on a known
// translation.
#include <cmath>
#include <filesystem>
#include <set>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include <opencv2/ccap/files.hpp>

#include "bench_core.hpp"
#include "support.hpp"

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

// ------------------------------------------------------------------------------------------------
// Truth readers

namespace {
// The square's shot as ccap-label would give it: frames 1..5, keys 1 and 5.
Shot squareShot() {
    const GroundTruth t = squareTruth();
    Shot s;
    s.rig = t.rig;
    s.firstFrame = 1;
    s.lastFrame = 5;
    s.keys = {1, 5};
    s.imageSize = t.imageSize;
    s.plates = "/plates/sq.####.png";
    s.keyPositions[1] = t.at(1).points;
    s.keyPositions[5] = t.at(5).points;
    return s;
}

std::string labelledJson() {
    // Frame 2: points 0.5 px down; frame 4: the true square (what squareTruth has on 2 and 4).
    return R"({"frames": {"2": [[22, 20.5], [32, 20.5], [32, 30.5], [22, 30.5]],
                         "4": [[26, 20], [36, 20], [36, 30], [26, 30]]}})";
}

// A Lottie-format truth of the square: parts by name, segment "0-3" given in the other direction,
// segment 2-3 not inked and 1-2 hidden on frame 3; centres and draw order on every frame.
cv::ccap::Json lottieDoc() {
    using cv::ccap::Json;
    const GroundTruth t = squareTruth();
    Json doc = {{"format", "cartoon-contour-lottie/1"},
                {"image_size", {100, 100}},
                {"frames", {1, 2, 3, 4, 5}},
                {"key_frames", {1, 5}},
                {"control_point_names", {"a", "b", "c", "d"}},
                {"parts", Json::array({{{"name", "sq"}, {"points", {0, 1, 2, 3}}}})},
                {"segments", Json::array({{{"key", "0-1"}, {"a", 0}, {"b", 1}, {"inked", true}},
                                          {{"key", "1-2"}, {"a", 1}, {"b", 2}, {"inked", true}},
                                          {{"key", "2-3"}, {"a", 2}, {"b", 3}, {"inked", false}},
                                          {{"key", "0-3"}, {"a", 0}, {"b", 3}, {"inked", true}}})}};
    Json perFrame = Json::array();
    for (int f = 1; f <= 5; ++f) {
        const Positions& p = t.at(f).points;
        auto line = [&](int a, int b) { return cv::ccap::positionsToJson({p[size_t(a)], p[size_t(b)]}); };
        const cv::Point2d c = 0.25 * (p[0] + p[1] + p[2] + p[3]);
        perFrame.push_back({{"frame", f},
                            {"points", cv::ccap::positionsToJson(p)},
                            {"part_centers", {{"sq", {c.x, c.y}}}},
                            {"curves", {{"0-1", line(0, 1)}, {"1-2", line(1, 2)}, {"2-3", line(2, 3)}, {"0-3", line(0, 3)}}},
                            {"segment_visibility", {{"0-1", 1.0}, {"1-2", f == 3 ? 0.2 : 1.0}, {"2-3", 1.0}, {"0-3", 0.75}}},
                            {"z_order", {"sq"}}});
    }
    doc["per_frame"] = perFrame;
    return doc;
}

std::string errorOf(const std::function<void()>& fn) { return ccap_test::inputErrorOf(fn); }
}  // namespace

TEST(BenchTruth, SyntheticKeepsEverything) {
    const GroundTruth g = squareTruth();
    const BenchTruth t = truthFromSynthetic(g);
    EXPECT_EQ(t.kind, "synthetic");
    ASSERT_EQ(t.frames.size(), 5u);
    EXPECT_EQ(t.at(3).points, g.at(3).points);
    EXPECT_EQ(t.at(3).curves.size(), g.rig.segments().size());
    EXPECT_TRUE(t.isKey(5));
    EXPECT_FALSE(t.isKey(4));
}

TEST(BenchTruth, LabelledFramesGiveKnownStatistics) {
    ccap_test::ScratchDir dir("bench_truth_labelled");
    const std::string path = dir / "truth_frames.json";
    ccap_test::writeFile(path, labelledJson());
    const BenchTruth t = readLabelledTruth(path, squareShot());
    EXPECT_EQ(t.kind, "labelled");
    EXPECT_EQ(intermediateFrames(t), (std::vector<int>{2, 4}));  // only the labelled frames are scored
    EXPECT_FALSE(t.hasCentres());
    EXPECT_FALSE(t.hasCurves());
    // The truth of the generator on every frame: 0.5 px off on frame 2, exact on 4, frame 3 not scored.
    const GroundTruth g = squareTruth();
    std::map<int, Positions> result;
    for (int f = 1; f <= 5; ++f) result[f] = g.at(f).points;
    result[3][0] += cv::Point2d(100, 0);
    const ErrorStats e = errorStats(pointErrors(t, result));
    EXPECT_EQ(e.count, 8);
    EXPECT_NEAR(e.mean, 0.25, 1e-12);
    EXPECT_NEAR(e.median, 0.25, 1e-12);
    EXPECT_NEAR(e.max, 0.5, 1e-12);
}

TEST(BenchTruth, BadLabelledFilesNameFileAndField) {
    ccap_test::ScratchDir dir("bench_truth_labelled_bad");
    const std::string path = dir / "truth_frames.json";
    const Shot shot = squareShot();
    auto refused = [&](const std::string& text) {
        ccap_test::writeFile(path, text);
        return errorOf([&] { readLabelledTruth(path, shot); });
    };
    EXPECT_NE(refused(R"({"labels": {}})").find(path + ": /frames: missing"), std::string::npos);
    EXPECT_NE(refused(R"({"frames": {"2": [[1, 2], [3, 4]]}})").find(path + ": /frames/2: expected 4 points"), std::string::npos);
    EXPECT_NE(refused(R"({"frames": {"5": [[1, 2], [3, 4], [5, 6], [7, 8]]}})").find(path + ": /frames/5: frame 5 is not an intermediate"),
              std::string::npos);
    EXPECT_NE(refused(R"({"frames": {"3": [[1, 2], [3, "x"], [5, 6], [7, 8]]}})").find(path + ": /frames/3/1/1: expected a finite number"),
              std::string::npos);
    EXPECT_NE(refused(R"({"frames": {"two": []}})").find(path + ": /frames/two"), std::string::npos);
    EXPECT_NE(refused("{not json").find(path + ": not valid JSON"), std::string::npos);
    EXPECT_NE(errorOf([&] { readLabelledTruth(dir / "missing.json", shot); }).find("cannot open"), std::string::npos);
}

TEST(BenchTruth, LottieTruthScoresCentresAndOnlyInkedVisibleCurves) {
    ccap_test::ScratchDir dir("bench_truth_lottie");
    const std::string path = dir / "truth.json";
    ccap_test::writeFile(path, cv::ccap::formatJson(lottieDoc()));
    const BenchTruth t = readLottieTruth(path, squareShot());
    EXPECT_EQ(intermediateFrames(t), (std::vector<int>{2, 3, 4}));
    EXPECT_TRUE(t.hasCentres());
    EXPECT_TRUE(t.hasCurves());
    // Rig segments: 0-1, 1-2, 2-3, 3-0. 2-3 is not inked (never scored); 1-2 is hidden on frame 3.
    ASSERT_EQ(t.at(2).curves.size(), 4u);
    EXPECT_FALSE(t.at(2).curves[0].empty());
    EXPECT_FALSE(t.at(2).curves[1].empty());
    EXPECT_TRUE(t.at(2).curves[2].empty());
    EXPECT_FALSE(t.at(2).curves[3].empty());  // "0-3" matched to the rig's 3-0
    EXPECT_TRUE(t.at(3).curves[1].empty());
    // The exact square: no contour error, on 3 + 2 + 3 scored segments.
    const GroundTruth g = squareTruth();
    std::map<int, Positions> exact;
    for (int f = 1; f <= 5; ++f) exact[f] = g.at(f).points;
    const ContourStats c = contourStats(t, chordCurves(t.rig, exact));
    EXPECT_EQ(c.segments, 8);
    EXPECT_NEAR(c.mean, 0, 1e-12);
    // Centres (3, 4) px off on frames 2 and 3, (6, 8) on frame 4: mean 20/3, two of three within 5 px.
    std::map<int, std::vector<cv::Point2d>> centres;
    for (int f = 2; f <= 4; ++f) centres[f] = {t.at(f).centres[0] + (f == 4 ? cv::Point2d(6, 8) : cv::Point2d(3, 4))};
    const CentreStats cs = centreStats(t, centres, 5.0);
    EXPECT_EQ(cs.count, 3);
    EXPECT_NEAR(cs.mean, 20.0 / 3, 1e-12);
    EXPECT_NEAR(cs.within, 2.0 / 3, 1e-12);
    EXPECT_NEAR(cs.max, 10, 1e-12);
    EXPECT_EQ(t.at(1).drawOrder, (std::vector<int>{0}));
}

TEST(BenchTruth, BadLottieFilesNameFileAndField) {
    ccap_test::ScratchDir dir("bench_truth_lottie_bad");
    const std::string path = dir / "truth.json";
    const Shot shot = squareShot();
    auto refused = [&](const std::function<void(cv::ccap::Json&)>& edit) {
        cv::ccap::Json doc = lottieDoc();
        edit(doc);
        ccap_test::writeFile(path, cv::ccap::formatJson(doc));
        return errorOf([&] { readLottieTruth(path, shot); });
    };
    EXPECT_EQ(refused([](cv::ccap::Json&) {}), "");
    EXPECT_NE(refused([](cv::ccap::Json& d) { d["format"] = "other/1"; }).find(path + ": /format"), std::string::npos);
    EXPECT_NE(refused([](cv::ccap::Json& d) { d["key_frames"] = {1, 3, 5}; }).find(path + ": /key_frames"), std::string::npos);
    EXPECT_NE(refused([](cv::ccap::Json& d) { d["image_size"] = {200, 100}; }).find(path + ": /image_size"), std::string::npos);
    EXPECT_NE(refused([](cv::ccap::Json& d) { d["control_point_names"][2] = "z"; }).find(path + ": /control_point_names/2"),
              std::string::npos);
    EXPECT_NE(refused([](cv::ccap::Json& d) { d["parts"][0]["name"] = "body"; }).find(path + ": /parts/0/name"), std::string::npos);
    EXPECT_NE(refused([](cv::ccap::Json& d) { d["parts"][0]["points"] = {0, 1, 2}; }).find(path + ": /parts/0/points"),
              std::string::npos);
    EXPECT_NE(refused([](cv::ccap::Json& d) { d["segments"][1]["b"] = 3; }).find(path + ": /segments/1"), std::string::npos);
    EXPECT_NE(refused([](cv::ccap::Json& d) { d["per_frame"][2]["points"].erase(0); }).find(path + ": /per_frame/2/points"),
              std::string::npos);
    EXPECT_NE(refused([](cv::ccap::Json& d) { d["per_frame"][1]["part_centers"].erase("sq"); })
                  .find(path + ": /per_frame/1/part_centers/sq: missing"),
              std::string::npos);
    EXPECT_NE(refused([](cv::ccap::Json& d) { d["per_frame"][1]["segment_visibility"]["0-1"] = 1.5; })
                  .find(path + ": /per_frame/1/segment_visibility/0-1"),
              std::string::npos);
    EXPECT_NE(refused([](cv::ccap::Json& d) { d["per_frame"][3]["z_order"] = {"arm"}; }).find(path + ": /per_frame/3/z_order/0"),
              std::string::npos);
    EXPECT_NE(refused([](cv::ccap::Json& d) { d["per_frame"].erase(3); }).find(path + ": /per_frame: frame 4 is missing"),
              std::string::npos);
}

TEST(BenchTruth, LayersFromDrawOrder) {
    // Back to front: part 2, then 0, then 1, so 1 is nearest.
    EXPECT_EQ(layersFromDrawOrder({2, 0, 1}, 3), (std::vector<int>{1, 2, 0}));
    EXPECT_EQ(layersFromDrawOrder({0, 1, 2}, 3), (std::vector<int>{0, 1, 2}));
    EXPECT_THROW(layersFromDrawOrder({0, 0, 1}, 3), cv::Exception);
    EXPECT_THROW(layersFromDrawOrder({0, 1}, 3), cv::Exception);
    BenchTruth t = truthFromSynthetic(squareTruth());
    EXPECT_TRUE(keyLayersFromTruth(t).empty());  // no draw order known
    t.frames[1].drawOrder = {0};
    t.frames[3].drawOrder = {0};  // not a key: not a layer
    const auto layers = keyLayersFromTruth(t);
    ASSERT_EQ(layers.size(), 1u);
    EXPECT_EQ(layers.at(1), (std::vector<int>{0}));
}

TEST(BenchTruth, FreshSeedsAreAFunctionOfTheNumber) {
    const std::vector<uint64_t> a = freshSeeds(20261217, 7);
    EXPECT_EQ(a, freshSeeds(20261217, 7));
    EXPECT_EQ(std::vector<uint64_t>(a.begin(), a.begin() + 3), freshSeeds(20261217, 3));  // kind i's seed does not depend on the count
    EXPECT_NE(a, freshSeeds(20261218, 7));
    EXPECT_EQ(std::set<uint64_t>(a.begin(), a.end()).size(), a.size());
    for (uint64_t s : a) EXPECT_GE(s, 1000u);  // never a tuning (1-5) or fixed bench (101-107) seed
    // Pinned: the same draw on every machine and build.
    EXPECT_EQ(freshSeeds(42, 2), (std::vector<uint64_t>{755276413u, 126893291u}));
    EXPECT_EQ(dateSeed(1797465600), 20261217u);  // 2026-12-17T00:00:00Z
    EXPECT_EQ(dateSeed(1797465600 + 86399), 20261217u);
}

// The shared shots' own truth files read against their rigs: the key frames' truth is the rig's
// labels, and the centres are the mean of each part's points (what the pretrack's centres are).
TEST(BenchTruth, SharedShotsReadAndAgreeWithTheirRigs) {
    namespace fs = std::filesystem;
    const fs::path shared = CCAP_SHARED_DIR;
    if (!fs::exists(shared / "realmotion") || !fs::exists(shared / "real")) GTEST_SKIP() << "no " << shared;
    int shots = 0;
    for (const char* group : {"real", "realmotion"})
        for (const auto& e : fs::directory_iterator(shared / group)) {
            if (!fs::exists(e.path() / "rig.json")) continue;
            SCOPED_TRACE(e.path().string());
            const cv::ccap::RigLabels lab = cv::ccap::readRigFile((e.path() / "rig.json").string());
            const std::string plates = cv::ccap::resolveRelativeTo(lab.path, lab.plates);
            const cv::ccap::PlateSequence seq(plates, lab.firstFrame, lab.lastFrame);
            const Shot shot = cv::ccap::makeShot(lab, plates, seq.size());
            ++shots;
            if (std::string(group) == "real") {
                const BenchTruth t = readLabelledTruth((e.path() / "truth_frames.json").string(), shot);
                EXPECT_FALSE(intermediateFrames(t).empty());
                continue;
            }
            const BenchTruth t = readLottieTruth((e.path() / "truth.json").string(), shot);
            EXPECT_EQ(intermediateFrames(t).size(), size_t(shot.numFrames() - 2));
            EXPECT_TRUE(t.hasCentres());
            EXPECT_TRUE(t.hasCurves());
            EXPECT_EQ(keyLayersFromTruth(t).size(), shot.keys.size());
            for (int k : shot.keys)
                for (size_t i = 0; i < t.at(k).points.size(); ++i)
                    EXPECT_LT(cv::norm(t.at(k).points[i] - shot.keyPositions.at(k)[i]), 1e-6);
            for (int f : intermediateFrames(t))
                for (int j = 0; j < shot.rig.numParts(); ++j) {
                    cv::Point2d mean(0, 0);
                    const auto& pts = shot.rig.parts()[size_t(j)].points;
                    for (int i : pts) mean += t.at(f).points[size_t(i)];
                    mean *= 1.0 / static_cast<double>(pts.size());
                    EXPECT_LT(cv::norm(mean - t.at(f).centres[size_t(j)]), 0.01);
                }
        }
    EXPECT_EQ(shots, 11);
}

TEST(BenchReport, APartialRunReplacesOnlyItsSections) {
    const std::string previous =
        "# Benchmarks\n\nold header\n\n## Accuracy (a)\n\nold a\n\n## Speed\n\nold speed\n\n## Notes\n\nold notes\n";
    const std::string fresh = "# Benchmarks\n\nnew header\n\n## Real motion\n\nnew rm\n\n## Notes\n\nnew notes\n";
    const std::vector<std::string> order = {"## Accuracy", "## Real motion", "## Speed", "## Notes"};
    EXPECT_EQ(mergeReports(previous, fresh, order),
              "# Benchmarks\n\nnew header\n\n## Accuracy (a)\n\nold a\n\n## Real motion\n\nnew rm\n\n## Speed\n\nold speed\n\n"
              "## Notes\n\nnew notes\n");
    const auto sections = reportSections(previous);
    ASSERT_EQ(sections.size(), 4u);
    EXPECT_EQ(sections[0].second, "# Benchmarks\n\nold header\n\n");
    EXPECT_EQ(sections[2].first, "## Speed");
    // A section of no known heading is kept, after the known ones.
    EXPECT_EQ(mergeReports("# B\n## Extra\nx\n", "# B\n## Notes\nn\n", order), "# B\n## Notes\nn\n## Extra\nx\n");
}

// The bench labels the shared shots in place: the rig in a read-only folder, SHOT.json in the work
// folder, its plate path relative to it and pointing back at the shared plates.
TEST(BenchTruth, SharedRigLabelsIntoAnotherFolder) {
    namespace fs = std::filesystem;
    const fs::path rig = fs::path(CCAP_SHARED_DIR) / "realmotion" / "rufo" / "rig.json";
    if (!fs::exists(rig)) GTEST_SKIP() << "no " << rig;
    ccap_test::ScratchDir dir("bench_shared_label");
    const std::string shotPath = dir / "work/rufo/shot.json";
    fs::create_directories(fs::path(shotPath).parent_path());
    const ccap_test::ToolRun run = ccap_test::runTool("ccap-label", {rig.string(), "-o", shotPath, "-q"});
    ASSERT_EQ(run.status, 0) << run.err;
    const Shot shot = cv::ccap::readShotFile(shotPath);
    EXPECT_EQ(fs::weakly_canonical(fs::path(shot.plates).parent_path()), fs::weakly_canonical(rig.parent_path()));
    EXPECT_EQ(fs::weakly_canonical(shot.rigPath), fs::weakly_canonical(rig));
    EXPECT_EQ(ccap_test::listDir(dir / "work/rufo"), (std::vector<std::string>{"shot.json"}));
}

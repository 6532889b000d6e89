// Segment snapping (paper 2.3): accuracy against drawn curves, endpoints, fallbacks, outlines,
// mattes, SNAPPED.json and determinism.
#include <opencv2/ccap/snap.hpp>

#include <cstdio>
#include <filesystem>

#include <gtest/gtest.h>
#include <opencv2/core/utility.hpp>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/sequence.hpp>

#include "support_snap.hpp"

using namespace cv::ccap;
using snaptest::Poly;

namespace {

struct Scene {
    cv::Mat grey;
    std::vector<snaptest::Shape> shapes;
};

Scene makeScene(cv::Size size, double width, double noise, int seed, int shapesN = 3) {
    cv::RNG rng(static_cast<uint64_t>(seed));
    Scene s;
    const double scale = size.height / 540.0;
    for (int k = 0; k < shapesN; ++k) {
        const cv::Point2d c(size.width * (0.22 + 0.28 * k) + rng.uniform(-10.0, 10.0) * scale,
                            size.height * 0.5 + rng.uniform(-40.0, 40.0) * scale);
        s.shapes.push_back(snaptest::makeShape(c, rng.uniform(60.0, 110.0) * scale, rng.uniform(80.0, 160.0) * scale,
                                               rng.uniform(5, 9), 0.12, rng));
    }
    s.grey = snaptest::renderShapes(size, s.shapes, width, noise, rng);
    return s;
}

struct Score {
    double mean = 0, within1 = 0;
    int segments = 0, fallbacks = 0;
};

Score score(const Snapper* snapper, const Scene& scene) {
    Score sc;
    for (const auto& shape : scene.shapes)
        for (size_t i = 0; i < shape.points.size(); ++i) {
            const cv::Point2d a = shape.points[i], b = shape.points[(i + 1) % shape.points.size()];
            Poly path{a, b};
            if (snapper) {
                const SegmentSnap s = snapper->snap(scene.grey, a, b);
                path = s.path;
                if (s.fallback) ++sc.fallbacks;
            }
            const auto e = snaptest::curveError(path, shape.edges[i]);
            sc.mean += e.mean;
            sc.within1 += e.within1;
            ++sc.segments;
        }
    sc.mean /= sc.segments;
    sc.within1 /= sc.segments;
    return sc;
}

}  // namespace

TEST(Snap, FollowsDrawnCurveWithinOnePixel) {
    const Scene scene = makeScene(cv::Size(640, 360), 3.0, 0.01, 7, 2);
    const auto snapper = Snapper::create();
    for (const auto& shape : scene.shapes)
        for (size_t i = 0; i < shape.points.size(); ++i) {
            const cv::Point2d a = shape.points[i], b = shape.points[(i + 1) % shape.points.size()];
            const SegmentSnap s = snapper->snap(scene.grey, a, b);
            EXPECT_FALSE(s.fallback) << s.reason;
            const auto e = snaptest::curveError(s.path, shape.edges[i]);
            EXPECT_LT(e.mean, 0.35) << "segment " << i;
            EXPECT_GE(e.within1, 0.97) << "segment " << i;
            EXPECT_LT(e.max, 1.6) << "segment " << i;
        }
}

TEST(Snap, EndpointsNeverMove) {
    const Scene scene = makeScene(cv::Size(640, 360), 3.0, 0.02, 3, 2);
    std::vector<SnapParams> variants(4);
    variants[1].feature = SnapFeature::Edge;
    variants[2].engine = "opencv";
    variants[3].side = SnapSide::Left;
    for (const auto& params : variants) {
        const auto snapper = Snapper::create(params);
        for (const auto& shape : scene.shapes)
            for (size_t i = 0; i < shape.points.size(); ++i) {
                // Endpoints off the line by a sub-pixel amount must still come back exactly.
                const cv::Point2d a = shape.points[i] + cv::Point2d(0.37, -0.21);
                const cv::Point2d b = shape.points[(i + 1) % shape.points.size()] + cv::Point2d(-0.4, 0.15);
                const SegmentSnap s = snapper->snap(scene.grey, a, b);
                ASSERT_GE(s.path.size(), 2u);
                EXPECT_EQ(s.path.front(), a);
                EXPECT_EQ(s.path.back(), b);
            }
    }
}

TEST(Snap, NoNearbyLineFallsBackToTheChord) {
    cv::Mat grey(200, 300, CV_32F, cv::Scalar(0.8));
    cv::RNG rng(5);
    cv::Mat noise(grey.size(), CV_32F);
    rng.fill(noise, cv::RNG::NORMAL, 0, 0.01);
    grey += noise;
    // A line far away from the segment does not count.
    snaptest::paintInk(grey, snaptest::bulge({20, 180}, {280, 180}, 0), 3.0);
    const cv::Point2d a(40, 60), b(250, 80);
    const SegmentSnap s = Snapper::create()->snap(grey, a, b);
    EXPECT_TRUE(s.fallback);
    EXPECT_NE(s.reason.find("no ink line"), std::string::npos) << s.reason;
    ASSERT_EQ(s.path.size(), 2u);
    EXPECT_EQ(s.path[0], a);
    EXPECT_EQ(s.path[1], b);
}

TEST(Snap, PathStrayingFromTheChordFallsBack) {
    // The only line between a and b loops far out: following it means leaving the chord.
    cv::Mat grey(300, 300, CV_32F, cv::Scalar(0.85));
    const cv::Point2d a(50, 150), b(250, 150);
    snaptest::paintInk(grey, snaptest::bulge(a, b, 150.0), 3.0);
    const SegmentSnap s = Snapper::create()->snap(grey, a, b);
    EXPECT_TRUE(s.fallback);
    EXPECT_EQ(s.path.size(), 2u);
    EXPECT_FALSE(s.reason.empty());
}

TEST(Snap, ShortSegmentIsItsChord) {
    cv::Mat grey(50, 50, CV_32F, cv::Scalar(0.5));
    const SegmentSnap s = Snapper::create()->snap(grey, {10.2, 10.1}, {11.0, 11.3});
    EXPECT_FALSE(s.fallback);
    EXPECT_EQ(s.path.size(), 2u);
}

TEST(Snap, SideOptionFollowsTheInkEdge) {
    cv::Mat grey(200, 300, CV_32F, cv::Scalar(0.9));
    const double width = 5.0;
    const Poly truth = snaptest::bulge({30, 100}, {270, 110}, 20.0);
    snaptest::paintInk(grey, truth, width);
    for (SnapSide side : {SnapSide::Left, SnapSide::Right}) {
        SnapParams p;
        p.lineWidth = width;
        p.side = side;
        const SegmentSnap s = Snapper::create(p)->snap(grey, truth.front(), truth.back());
        ASSERT_FALSE(s.fallback);
        // Away from the fixed endpoints the path is half a line width from the centre, on the
        // chosen side (left of a->b is "up" here since the curve runs left to right).
        int counted = 0;
        double meanOff = 0;
        for (size_t i = s.path.size() / 5; i < s.path.size() * 4 / 5; ++i) {
            meanOff += snaptest::polyDist(s.path[i], truth);
            ++counted;
        }
        meanOff /= counted;
        EXPECT_NEAR(meanOff, width / 2, 0.5) << snapSideName(side);
        const cv::Point2d mid = s.path[s.path.size() / 2];
        const cv::Point2d onTruth = truth[truth.size() / 2];
        if (side == SnapSide::Left) EXPECT_LT(mid.y, onTruth.y);
        else EXPECT_GT(mid.y, onTruth.y);
    }
}

TEST(Snap, RidgeBeatsChordAndEdgeFeatures) {
    const Scene scene = makeScene(cv::Size(960, 540), 3.0, 0.015, 11);
    const Score chord = score(nullptr, scene);
    SnapParams edge;
    edge.feature = SnapFeature::Edge;
    edge.subpixel = false;
    const Score e = score(Snapper::create(edge).get(), scene);
    const Score r = score(Snapper::create().get(), scene);
    EXPECT_LT(r.mean, e.mean);
    EXPECT_LT(r.mean, chord.mean);
    EXPECT_GT(r.within1, 0.95);
}

// Accuracy table for docs/snap.md (accuracy only; speed is measured in bench/).
// Run: test_snap --gtest_filter=Snap.DISABLED_Report --gtest_also_run_disabled_tests
TEST(Snap, DISABLED_Report) {
    struct Variant {
        const char* name;
        bool chord;
        SnapParams p;
    };
    std::vector<Variant> vs;
    vs.push_back({"chord", true, {}});
    for (auto feature : {SnapFeature::Edge, SnapFeature::Ridge})
        for (auto weights : {SnapWeights::Paper, SnapWeights::MortensenBarrett})
            for (bool sub : {false, true}) {
                SnapParams p;
                p.feature = feature;
                p.weights = weights;
                p.subpixel = sub;
                vs.push_back({"", false, p});
            }
    for (auto weights : {SnapWeights::Paper, SnapWeights::MortensenBarrett})
        for (bool sub : {false, true}) {
            SnapParams p;
            p.engine = "opencv";
            p.weights = weights;
            p.subpixel = sub;
            vs.push_back({"", false, p});
        }
    struct Setting {
        cv::Size size;
        double width, noise;
    };
    for (const Setting st : {Setting{{960, 540}, 3.0, 0.015}, Setting{{960, 540}, 3.0, 0.05},
                             Setting{{1920, 1080}, 6.0, 0.015}}) {
        std::vector<Scene> scenes;
        for (int seed = 1; seed <= 4; ++seed) scenes.push_back(makeScene(st.size, st.width, st.noise, seed));
        std::printf("\n%dx%d, line %.0f px, noise %.3f\n", st.size.width, st.size.height, st.width, st.noise);
        std::printf("%-34s %8s %8s %9s\n", "variant", "mean px", "<=1px", "fallback");
        for (auto& v : vs) {
            if (st.width != 3.0) v.p.lineWidth = 0;
            Score total;
            for (const auto& sc : scenes) {
                const Score s = v.chord ? score(nullptr, sc) : score(Snapper::create(v.p).get(), sc);
                total.mean += s.mean * s.segments;
                total.within1 += s.within1 * s.segments;
                total.segments += s.segments;
                total.fallbacks += s.fallbacks;
            }
            std::string name = "chord";
            if (!v.chord) {
                name = v.p.engine == "opencv" ? std::string("opencv") : "band/" + snapFeatureName(v.p.feature);
                name += "/" + snapWeightsName(v.p.weights) + (v.p.subpixel ? "/subpixel" : "/pixel");
            }
            std::printf("%-34s %8.3f %7.1f%% %5d/%d\n", name.c_str(),
                        total.mean / total.segments, 100 * total.within1 / total.segments, total.fallbacks,
                        total.segments);
        }
    }
}

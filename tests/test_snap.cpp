// Segment snapping (paper 2.3): accuracy against drawn curves, endpoints, fallbacks, outlines,
// mattes, SNAPPED.json and determinism.
#include <opencv2/ccap/snap.hpp>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>
#include <opencv2/core/utility.hpp>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/sequence.hpp>

#include "support.hpp"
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

TEST(Snap, ParamsWriteAndReadBackEveryField) {
    SnapParams p;
    p.engine = SnapEngine::OpenCV;
    p.feature = SnapFeature::Edge;
    p.weights = SnapWeights::MortensenBarrett;
    p.side = SnapSide::Left;
    p.bandPx = 9;
    p.subpixel = false;
    const Json j = p.write();
    EXPECT_EQ(j.at("engine"), "opencv");  // SNAPPED.json spells the engine as it always did
    EXPECT_EQ(j.at("weights"), "mb");
    SnapParams back;
    back.read(j, "snapped.json");
    EXPECT_EQ(back.write(), j);
    EXPECT_EQ(SnapParams{}.write().at("engine"), "band");
    Json bad = j;
    bad["side"] = "up";
    EXPECT_THROW(back.read(bad, "snapped.json"), InputError);
    EXPECT_EQ(parseSnapSide("center"), SnapSide::Centre);  // the other spelling is still read
    EXPECT_EQ(snapSideName(SnapSide::Centre), "centre");
    EXPECT_THROW(parseSnapEngine("scissors"), InputError);
}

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
    variants[2].engine = SnapEngine::OpenCV;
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
            p.engine = SnapEngine::OpenCV;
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
                name = v.p.engine == SnapEngine::OpenCV ? std::string("opencv") : "band/" + snapFeatureName(v.p.feature);
                name += "/" + snapWeightsName(v.p.weights) + (v.p.subpixel ? "/subpixel" : "/pixel");
            }
            std::printf("%-34s %8.3f %7.1f%% %5d/%d\n", name.c_str(),
                        total.mean / total.segments, 100 * total.within1 / total.segments, total.fallbacks,
                        total.segments);
        }
    }
}

// ---- frames, outlines, mattes, files ----------------------------------------------------------

TEST(SnapFrame, OutlinesFollowTheDrawnPartContours) {
    const auto scene = snaptest::makeRigScene(cv::Size(640, 360), {0, 0}, 3.0, 0.01, 3);
    const SnappedFrame f = snapFrame(*Snapper::create(), scene.grey, scene.rig, scene.xy);
    ASSERT_EQ(f.segments.size(), scene.rig.segments().size());
    ASSERT_EQ(f.outlines.size(), 2u);
    for (size_t i = 0; i < f.segments.size(); ++i) {
        EXPECT_FALSE(f.segments[i].fallback) << f.segments[i].reason;
        EXPECT_EQ(f.segments[i].path.front(), scene.xy[scene.rig.segments()[i].a]);
        EXPECT_EQ(f.segments[i].path.back(), scene.xy[scene.rig.segments()[i].b]);
    }
    for (int p = 0; p < 2; ++p) {
        Poly closed = f.outlines[p];
        closed.push_back(closed.front());
        Poly truth = scene.outlines[p];
        truth.push_back(truth.front());
        const auto e = snaptest::curveError(closed, truth);
        EXPECT_LT(e.mean, 0.3) << scene.rig.parts()[p].name;
        EXPECT_GT(e.within1, 0.97) << scene.rig.parts()[p].name;
        // The outline starts at the part's first control point and passes every one in order.
        EXPECT_EQ(f.outlines[p].front(), scene.xy[scene.rig.parts()[p].points[0]]);
    }
}

TEST(SnapFrame, OutlineReversesSegmentsRunningAgainstThePart) {
    const Rig rig({"", "", "", "", ""}, {{"a", {0, 1, 2, 3}}, {"b", {2, 1, 4}}});
    std::vector<SegmentSnap> segs(rig.segments().size());
    const Positions xy{{0, 0}, {10, 0}, {10, 10}, {0, 10}, {20, 5}};
    for (size_t i = 0; i < segs.size(); ++i) {
        const auto& s = rig.segments()[i];
        segs[i].path = {xy[s.a], 0.5 * (xy[s.a] + xy[s.b]) + cv::Point2d(0.1 * static_cast<double>(i), 0), xy[s.b]};
    }
    const auto outline = partOutline(rig, 1, segs);
    ASSERT_EQ(outline.size(), 6u);
    EXPECT_EQ(outline[0], xy[2]);
    EXPECT_EQ(outline[2], xy[1]);
    EXPECT_EQ(outline[4], xy[4]);
    // Segment 1-2 belongs to part a in the order 1 -> 2; part b walks it backwards.
    EXPECT_EQ(outline[1], segs[1].path[1]);
}

TEST(SnapMatte, AreaMatchesThePolygonArea) {
    std::vector<cv::Point2d> circle;
    for (int i = 0; i < 200; ++i) {
        const double t = 2 * CV_PI * i / 200;
        circle.emplace_back(100.3 + 61.7 * std::cos(t), 80.6 + 43.2 * std::sin(t));
    }
    const double area = std::abs(signedArea(circle));
    for (int S : {4, 8}) {
        const cv::Mat m = renderCoverage(circle, cv::Size(220, 170), S);
        ASSERT_EQ(m.type(), CV_32F);
        EXPECT_NEAR(cv::sum(m)[0], area, 0.002 * area) << "supersample " << S;
        double mn, mx;
        cv::minMaxLoc(m, &mn, &mx);
        EXPECT_GE(mn, 0.0);
        EXPECT_LE(mx, 1.0);
    }
    // A unit square centred on pixel centres covers exactly its area.
    const std::vector<cv::Point2d> sq{{9.5, 9.5}, {19.5, 9.5}, {19.5, 14.5}, {9.5, 14.5}};
    const cv::Mat m = renderCoverage(sq, cv::Size(30, 30), 4);
    EXPECT_NEAR(cv::sum(m)[0], 50.0, 1e-3);
    EXPECT_NEAR(m.at<float>(12, 15), 1.0f, 1e-6);
    EXPECT_NEAR(m.at<float>(9, 15), 0.0f, 1e-6);
}

TEST(SnapMatte, MultiChannelExrReadsBackWithPartNames) {
    const auto scene = snaptest::makeRigScene(cv::Size(400, 300), {0, 0}, 3.0, 0.0, 4);
    const SnappedFrame f = snapFrame(*Snapper::create(), scene.grey, scene.rig, scene.xy);
    const cv::Mat mattes = renderMattes(f, scene.rig, scene.grey.size());
    ASSERT_EQ(mattes.channels(), 3);
    const auto names = matteChannelNames(scene.rig);
    EXPECT_EQ(names, (std::vector<std::string>{"A", "body.A", "arm.A"}));
    const ccap_test::ScratchDir scratch("snap-exr");  // removed also when an assertion fails
    const std::filesystem::path dir = scratch.path();
    const std::string path = (dir / "matte.0001.exr").string();
    cv::Mat half;
    mattes.convertTo(half, CV_16F);
    writeImageAtomic(path, half, {}, names);
    std::vector<std::string> readNames;
    const cv::Mat back = readImageFloat(path, &readNames);
    ASSERT_EQ(back.channels(), 3);
    std::vector<std::string> sortedRead = readNames, sortedNames = names;
    std::sort(sortedRead.begin(), sortedRead.end());
    std::sort(sortedNames.begin(), sortedNames.end());
    EXPECT_EQ(sortedRead, sortedNames);
    std::vector<cv::Mat> in, out;
    cv::split(mattes, in);
    cv::split(back, out);
    for (size_t c = 0; c < names.size(); ++c) {
        const auto it = std::find(readNames.begin(), readNames.end(), names[c]);
        ASSERT_NE(it, readNames.end());
        const cv::Mat& got = out[static_cast<size_t>(it - readNames.begin())];
        EXPECT_LT(cv::norm(got, in[c], cv::NORM_INF), 1e-3) << names[c];
        if (c > 0) {
            const double area = std::abs(signedArea(f.outlines[c - 1]));
            EXPECT_NEAR(cv::sum(got)[0], area, 0.003 * area) << names[c];
        }
    }
    // The union covers both parts once: body + arm - overlap (they only share an edge).
    EXPECT_NEAR(cv::sum(in[0])[0], cv::sum(in[1])[0] + cv::sum(in[2])[0], 0.01 * cv::sum(in[0])[0]);
}

TEST(SnapFile, SnappedJsonRoundTrip) {
    const auto scene = snaptest::makeRigScene(cv::Size(400, 300), {0, 0}, 3.0, 0.0, 5);
    const ccap_test::ScratchDir scratch("snap-json");  // removed also when an assertion fails
    const std::filesystem::path dir = scratch.path();
    Snapped s;
    s.solvedPath = (dir / "solve" / "SOLVED.json").string();
    s.shotPath = (dir / "SHOT.json").string();
    s.plates = (dir / "plates" / "shot.####.png").string();
    s.imageSize = scene.grey.size();
    s.options = SnapParams{}.write();
    s.partNames = {"body", "arm"};
    for (const auto& sg : scene.rig.segments()) s.segments.push_back({sg.a, sg.b});
    s.frames[1001] = snapFrame(*Snapper::create(), scene.grey, scene.rig, scene.xy);
    s.frames[1001].segments[2].fallback = true;
    s.frames[1001].segments[2].reason = "test";
    s.frames[1001].segments[2].path = {scene.xy[scene.rig.segments()[2].a], scene.xy[scene.rig.segments()[2].b]};
    s.mattes = (dir / "mattes" / "matte.####.exr").string();
    const std::string path = (dir / "out" / "SNAPPED.json").string();
    std::filesystem::create_directories(dir / "out");
    writeSnappedFile(path, s);
    const Json j = readJsonFile(path, "snapped", kSnappedVersion);
    EXPECT_EQ(j["solved"], "../solve/SOLVED.json");
    EXPECT_EQ(j["fallbacks"].size(), 1u);
    const Snapped r = readSnappedFile(path);
    EXPECT_EQ(r.solvedPath, s.solvedPath);
    EXPECT_EQ(r.plates, s.plates);
    EXPECT_EQ(r.mattes, s.mattes);
    EXPECT_EQ(r.partNames, s.partNames);
    EXPECT_EQ(r.segments, s.segments);
    ASSERT_EQ(r.frames.count(1001), 1u);
    const auto& a = s.frames.at(1001);
    const auto& b = r.frames.at(1001);
    ASSERT_EQ(a.segments.size(), b.segments.size());
    for (size_t i = 0; i < a.segments.size(); ++i) {
        ASSERT_EQ(a.segments[i].path.size(), b.segments[i].path.size());
        for (size_t k = 0; k < a.segments[i].path.size(); ++k)
            EXPECT_LT(cv::norm(a.segments[i].path[k] - b.segments[i].path[k]), 1e-3);
        EXPECT_EQ(a.segments[i].fallback, b.segments[i].fallback);
        EXPECT_EQ(a.segments[i].reason, b.segments[i].reason);
    }
    ASSERT_EQ(b.outlines.size(), 2u);
    EXPECT_EQ(a.outlines[1].size(), b.outlines[1].size());
    // Written twice: byte-identical.
    const std::string path2 = (dir / "out" / "SNAPPED2.json").string();
    writeSnappedFile(path2, r);
    std::ifstream f1(path), f2(path2);
    std::stringstream b1, b2;
    b1 << f1.rdbuf();
    b2 << f2.rdbuf();
    EXPECT_EQ(b1.str(), b2.str());
}

TEST(SnapFrames, IdenticalForAnyThreadCount) {
    std::map<int, Positions> positions;
    std::map<int, cv::Mat> images;
    for (int f = 1; f <= 4; ++f) {
        const auto scene = snaptest::makeRigScene(cv::Size(400, 300), {5.0 * f, 3.0 * f}, 3.0, 0.02, 10 + f);
        positions[f] = scene.xy;
        images[f] = scene.grey;
    }
    const Rig rig = snaptest::makeRigScene(cv::Size(400, 300), {0, 0}, 3.0, 0.0, 1).rig;
    const auto snapper = Snapper::create();
    auto run = [&](int threads) {
        const int old = cv::getNumThreads();
        cv::setNumThreads(threads);
        std::vector<int> progressed;
        auto r = snapFrames(*snapper, rig, positions, [&](int f) { return images.at(f); }, {},
                            [&](int done, int total, const std::string&) {
                                EXPECT_EQ(total, 4);
                                EXPECT_GE(done, 1);
                            });
        cv::setNumThreads(old);
        return r;
    };
    const auto a = run(1), b = run(4);
    ASSERT_EQ(a.size(), 4u);
    for (const auto& [f, fa] : a)
        for (size_t i = 0; i < fa.segments.size(); ++i) EXPECT_EQ(fa.segments[i].path, b.at(f).segments[i].path);
    // A failing frame is reported after the others finish, lowest frame first.
    EXPECT_THROW(snapFrames(*snapper, rig, positions,
                            [&](int f) -> cv::Mat {
                                if (f >= 3) throw InputError("plate." + std::to_string(f), "", "broken");
                                return images.at(f);
                            }),
                 InputError);
}

// ---- accuracy on the synthetic shots (ground truth from synth.hpp) ---------------------------
// Run: test_snap --gtest_filter='*SynthReport*' --gtest_also_run_disabled_tests
// Contour error = mean distance from the snapped path to the true drawn line (ink centre),
// over segments whose line is at least 90% visible; control points exact, or moved by a
// Gaussian error (sigma in px at 540 lines) to stand in for the solve's error.
#include <opencv2/ccap/synth.hpp>

TEST(Snap, DISABLED_SynthReport) {
    struct Variant {
        std::string name;
        bool chord = false;
        SnapParams p;
    };
    std::vector<Variant> vs;
    vs.push_back({"chord", true, {}});
    auto add = [&](const std::string& name, auto edit) {
        SnapParams p;
        edit(p);
        vs.push_back({name, false, p});
    };
    add("opencv IntelligentScissorsMB, mb weights", [](SnapParams& p) { p.engine = SnapEngine::OpenCV; p.weights = SnapWeights::MortensenBarrett; p.subpixel = false; });
    add("opencv IntelligentScissorsMB, paper weights", [](SnapParams& p) { p.engine = SnapEngine::OpenCV; p.subpixel = false; });
    add("band edge, paper weights", [](SnapParams& p) { p.feature = SnapFeature::Edge; p.subpixel = false; });
    add("band edge, mb weights", [](SnapParams& p) { p.feature = SnapFeature::Edge; p.weights = SnapWeights::MortensenBarrett; p.subpixel = false; });
    add("band ridge, paper weights", [](SnapParams& p) { p.subpixel = false; });
    add("band ridge, mb weights", [](SnapParams& p) { p.weights = SnapWeights::MortensenBarrett; p.subpixel = false; });
    add("band edge + subpixel, paper", [](SnapParams& p) { p.feature = SnapFeature::Edge; });
    add("band ridge + subpixel, mb", [](SnapParams& p) { p.weights = SnapWeights::MortensenBarrett; });
    add("band ridge + subpixel, paper (default)", [](SnapParams&) {});

    const char* presetEnv = std::getenv("CCAP_SNAP_PRESETS");
    const std::string presets = presetEnv ? presetEnv : "easy,occlusion,clutter,noisy,nonhuman";
    const int height = std::getenv("CCAP_SNAP_HEIGHT") ? std::atoi(std::getenv("CCAP_SNAP_HEIGHT")) : 540;
    for (double jitter : {0.0, 1.5}) {
        std::printf("\n== %dp, control points %s\n", height,
                    jitter > 0 ? cv::format("moved by N(0, %.1f px at 540 lines)", jitter).c_str() : "exact");
        std::printf("%-42s", "variant");
        std::stringstream ss(presets);
        std::vector<std::string> names;
        for (std::string n; std::getline(ss, n, ',');) names.push_back(n);
        for (const auto& n : names) std::printf(" %16s", n.c_str());
        std::printf(" %16s\n", "all");
        // Scenes: 3 frames per preset.
        struct Frame {
            cv::Mat grey;
            GroundTruthFrame truth;
            Positions xy;
            Rig rig;
        };
        std::vector<std::vector<Frame>> scenes;
        for (const auto& n : names) {
            SynthParams sp = synthPreset(n);
            sp.height = height;
            sp.width = height * 16 / 9;
            std::vector<Frame> fs;
            cv::RNG rng(99);
            const SynthScene scene(sp);
            for (int f : {sp.firstFrame + 2, sp.firstFrame + 5, sp.firstFrame + 9}) {
                Frame fr;
                const cv::Mat img = scene.render(f, &fr.truth);
                fr.grey = snapGrey(img);
                fr.xy = fr.truth.points;
                for (auto& p : fr.xy) p += cv::Point2d(rng.gaussian(jitter), rng.gaussian(jitter)) * (height / 540.0);
                fr.rig = scene.rig();
                fs.push_back(std::move(fr));
            }
            scenes.push_back(std::move(fs));
        }
        for (const auto& v : vs) {
            std::printf("%-42s", v.name.c_str());
            const auto snapper = Snapper::create(v.p);
            double allMean = 0, allIn = 0;
            int allN = 0;
            for (const auto& fs : scenes) {
                double mean = 0, in = 0;
                int n = 0, fb = 0;
                for (const auto& fr : fs)
                    for (size_t i = 0; i < fr.rig.segments().size(); ++i) {
                        const std::string& vis = fr.truth.visible[i];
                        if (static_cast<double>(std::count(vis.begin(), vis.end(), '1')) < 0.9 * static_cast<double>(vis.size())) continue;
                        const auto& sg = fr.rig.segments()[i];
                        Poly path{fr.xy[sg.a], fr.xy[sg.b]};
                        if (!v.chord) {
                            const SegmentSnap s = snapper->snap(fr.grey, fr.xy[sg.a], fr.xy[sg.b]);
                            path = s.path;
                            fb += s.fallback;
                        }
                        const auto e = snaptest::curveError(path, fr.truth.curves[i]);
                        mean += e.mean;
                        in += e.within1;
                        ++n;
                    }
                std::printf("  %5.3f %3.0f%% fb%2d", mean / n, 100 * in / n, fb);
                allMean += mean;
                allIn += in;
                allN += n;
            }
            std::printf("  %5.3f %4.1f%% n%d\n", allMean / allN, 100 * allIn / allN, allN);
        }
    }
}

TEST(SnapFrame, OuterAndInnerOutlinesFollowTheInkEdges) {
    const double width = 4.0;
    const auto scene = snaptest::makeRigScene(cv::Size(640, 360), {0, 0}, width, 0.0, 6);
    SnapParams params;
    params.lineWidth = width;
    const auto snapper = Snapper::create(params);
    const SnappedFrame c = snapFrame(*snapper, scene.grey, scene.rig, scene.xy);
    const SnappedFrame o = snapFrame(*snapper, scene.grey, scene.rig, scene.xy, OutlineSide::Outer);
    const SnappedFrame in = snapFrame(*snapper, scene.grey, scene.rig, scene.xy, OutlineSide::Inner);
    for (int p = 0; p < 2; ++p) {
        const double ac = std::abs(signedArea(c.outlines[p]));
        double perimeter = 0;
        for (size_t i = 0; i < c.outlines[p].size(); ++i)
            perimeter += cv::norm(c.outlines[p][(i + 1) % c.outlines[p].size()] - c.outlines[p][i]);
        // Half a line width further out (in) all around, except near the fixed control points.
        const double expected = 0.5 * width * perimeter;
        EXPECT_NEAR(std::abs(signedArea(o.outlines[p])) - ac, expected, 0.25 * expected) << p;
        EXPECT_NEAR(ac - std::abs(signedArea(in.outlines[p])), expected, 0.25 * expected) << p;
    }
}

TEST(Snap, SyntheticShotCurvesWithinOnePixel) {
    // One frame of the synthetic walk: every well-visible segment, snapped from the true control
    // points, lies on the true drawn line.
    SynthParams sp = synthPreset("easy");
    const SynthScene scene(sp);
    GroundTruthFrame truth;
    const cv::Mat grey = snapGrey(scene.render(sp.firstFrame + 4, &truth));
    const auto snapper = Snapper::create();
    double mean = 0, within = 0;
    int n = 0, fallbacks = 0;
    for (size_t i = 0; i < scene.rig().segments().size(); ++i) {
        const std::string& vis = truth.visible[i];
        if (static_cast<double>(std::count(vis.begin(), vis.end(), '1')) < 0.9 * static_cast<double>(vis.size())) continue;
        const auto& sg = scene.rig().segments()[i];
        const SegmentSnap s = snapper->snap(grey, truth.points[sg.a], truth.points[sg.b]);
        fallbacks += s.fallback;
        const auto e = snaptest::curveError(s.path, truth.curves[i]);
        mean += e.mean;
        within += e.within1;
        ++n;
    }
    ASSERT_GT(n, 40);
    EXPECT_LT(mean / n, 0.25);
    EXPECT_GT(within / n, 0.95);
    EXPECT_LE(fallbacks, 1);
}

TEST(SnapMatte, FarOffVerticesAreClippedNotUndefined) {
    const std::vector<cv::Point2d> poly{{-1e12, -5}, {1e12, 10}, {20, 1e15}};
    const cv::Mat m = renderCoverage(poly, cv::Size(40, 30), 4);
    EXPECT_GT(cv::sum(m)[0], 0.0);
    const cv::Mat empty = renderCoverage({{500, 500}, {600, 500}, {550, 600}}, cv::Size(40, 30), 4);
    EXPECT_EQ(cv::sum(empty)[0], 0.0);
}

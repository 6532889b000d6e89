// The synthetic shot generator: determinism, rig structure, ink where the truth says, motion ranges, files.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <numeric>
#include <set>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include <opencv2/ccap.hpp>

#include "support.hpp"

using namespace cv::ccap;

namespace {

SynthParams tiny(uint64_t seed = 3) {
    SynthParams p;
    p.width = 320;
    p.height = 180;
    p.frames = 5;
    p.seed = seed;
    return p;
}

double grey(const cv::Mat& img, cv::Point2d p) {
    // Bilinear luminance at a sub-pixel position.
    cv::Mat patch;
    cv::getRectSubPix(img, cv::Size(1, 1), cv::Point2f(static_cast<float>(p.x), static_cast<float>(p.y)), patch, CV_32F);
    const cv::Vec3f c = patch.at<cv::Vec3f>(0, 0);
    return 0.114 * c[0] + 0.587 * c[1] + 0.299 * c[2];
}

cv::Point2d normalAt(const std::vector<cv::Point2d>& c, size_t i) {
    const cv::Point2d d = c[std::min(c.size() - 1, i + 1)] - c[i == 0 ? 0 : i - 1];
    const double n = std::hypot(d.x, d.y);
    return {-d.y / n, d.x / n};
}

//! Distance from p to the nearest sample of any curve other than @p except.
double clearance(const GroundTruthFrame& f, cv::Point2d p, size_t except) {
    double best = 1e9;
    for (size_t s = 0; s < f.curves.size(); ++s) {
        if (s == except) continue;
        for (const auto& q : f.curves[s]) best = std::min(best, std::hypot(q.x - p.x, q.y - p.y));
    }
    return best;
}

std::vector<double> steps(const SynthScene& scene) {
    std::vector<double> out;
    Positions prev = scene.positions(scene.firstFrame());
    for (int f = scene.firstFrame() + 1; f <= scene.lastFrame(); ++f) {
        const Positions cur = scene.positions(f);
        for (size_t i = 0; i < cur.size(); ++i) out.push_back(std::hypot(cur[i].x - prev[i].x, cur[i].y - prev[i].y));
        prev = cur;
    }
    return out;
}

}  // namespace

TEST(Synth, SameSeedSameShotForAnyThreadCount) {
    SynthParams p = tiny();
    p.clutter = 0.6;
    p.grain = 4;
    p.jpegQuality = 60;
    const int threads = cv::getNumThreads();
    cv::setNumThreads(1);
    const SynthShot a = generateShot(p);
    cv::setNumThreads(std::max(2, threads));
    const SynthShot b = generateShot(p);
    cv::setNumThreads(threads);
    ASSERT_EQ(a.plates.size(), 5u);
    for (size_t i = 0; i < a.plates.size(); ++i) {
        ASSERT_EQ(a.plates[i].type(), CV_8UC3);
        EXPECT_EQ(cv::norm(a.plates[i], b.plates[i], cv::NORM_INF), 0.0) << "frame " << i;
    }
    EXPECT_EQ(formatJson(groundTruthToJson(a.truth, "gt.json")), formatJson(groundTruthToJson(b.truth, "gt.json")));

    // A single frame rendered on its own is the same frame.
    GroundTruthFrame t;
    const cv::Mat single = renderSynthFrame(p, p.firstFrame + 2, &t);
    EXPECT_EQ(cv::norm(single, a.plates[2], cv::NORM_INF), 0.0);
    EXPECT_EQ(t.points, a.truth.frames[2].points);

    // Another seed is another shot.
    const SynthShot c = generateShot(tiny(4));
    EXPECT_GT(cv::norm(a.truth.frames[0].points[0] - c.truth.frames[0].points[0]) +
                  cv::norm(a.plates[0], c.plates[0], cv::NORM_L1),
              0.0);
}

TEST(Synth, NeighbouringPartsShareJointPoints) {
    for (const char* character : {"human", "quadruped"}) {
        SynthParams p = tiny();
        p.character = character;
        const SynthScene scene(p);
        const Rig& rig = scene.rig();
        ASSERT_GE(rig.numParts(), 8) << character;
        // Every part but the root meets its parent at a seam: a segment both parts own, whose two
        // points have the same index in both point lists.
        int seams = 0;
        for (const auto& s : rig.segments()) {
            if (s.parts.size() != 2) continue;
            ++seams;
            for (int part : s.parts) {
                const auto& pts = rig.parts()[static_cast<size_t>(part)].points;
                EXPECT_NE(std::find(pts.begin(), pts.end(), s.a), pts.end());
                EXPECT_NE(std::find(pts.begin(), pts.end(), s.b), pts.end());
            }
        }
        EXPECT_EQ(seams, rig.numParts() - 1) << character;
        // The parts form one connected character through shared points.
        std::vector<int> group(static_cast<size_t>(rig.numParts()));
        std::iota(group.begin(), group.end(), 0);
        std::function<int(int)> find = [&](int x) { return group[static_cast<size_t>(x)] == x ? x : group[static_cast<size_t>(x)] = find(group[static_cast<size_t>(x)]); };
        for (const auto& s : rig.segments())
            if (s.parts.size() == 2) group[static_cast<size_t>(find(s.parts[0]))] = find(s.parts[1]);
        std::set<int> roots;
        for (int i = 0; i < rig.numParts(); ++i) roots.insert(find(i));
        EXPECT_EQ(roots.size(), 1u) << character;
        // Positions of shared points are single values, so both parts see them move together.
        const Positions xy = scene.positions(p.firstFrame + 2);
        EXPECT_EQ(static_cast<int>(xy.size()), rig.numPoints());
    }
}

TEST(Synth, InkCentreLiesOnTheTrueCurve) {
    SynthParams p;  // 960x540 walk on plain paper: ink 2.5-3.4 px wide
    p.frames = 6;
    p.seed = 11;
    const SynthScene scene(p);
    for (int frame : {p.firstFrame + 1, p.firstFrame + 4}) {
        GroundTruthFrame t;
        const cv::Mat img = scene.render(frame, &t);
        int onDark = 0, onTotal = 0, offLight = 0, offTotal = 0;
        double centroidErr = 0;
        int centroidN = 0;
        for (size_t s = 0; s < t.curves.size(); ++s) {
            const auto& c = t.curves[s];
            const double w = t.inkWidth[s];
            EXPECT_GE(w, 1.8);
            EXPECT_LE(w, 4.2);
            for (size_t i = 3; i + 3 < c.size(); ++i) {
                if (t.visible[s].substr(i - 3, 7) != "1111111") continue;
                if (std::hypot(c[i].x - c.front().x, c[i].y - c.front().y) < 3 * w ||
                    std::hypot(c[i].x - c.back().x, c[i].y - c.back().y) < 3 * w)
                    continue;  // lines meet at control points
                const double clear = clearance(t, c[i], s);
                if (clear < 2 * w + 1) continue;  // another line crosses here
                ++onTotal;
                if (grey(img, c[i]) < 50) ++onDark;
                const cv::Point2d n = normalAt(c, i);
                for (double side : {-1.0, 1.0}) {
                    const cv::Point2d q = c[i] + n * (side * (0.5 * w + 2.5));
                    if (clearance(t, q, s) < w + 1.5) continue;
                    ++offTotal;
                    if (grey(img, q) > 50) ++offLight;
                }
                if (clear < w + 6) continue;
                // Darkness-weighted centre of the profile across the line.
                double sw = 0, so = 0;
                for (double o = -5; o <= 5; o += 0.25) {
                    const double dark = std::max(0.0, 50.0 - grey(img, c[i] + n * o));
                    sw += dark;
                    so += dark * o;
                }
                if (sw > 0) {
                    centroidErr += std::abs(so / sw);
                    ++centroidN;
                }
            }
        }
        ASSERT_GT(onTotal, 200);
        ASSERT_GT(offTotal, 200);
        ASSERT_GT(centroidN, 100);
        EXPECT_GE(onDark, 0.98 * onTotal) << "frame " << frame;
        EXPECT_GE(offLight, 0.97 * offTotal) << "frame " << frame;
        EXPECT_LT(centroidErr / centroidN, 0.25) << "frame " << frame;
        std::printf("frame %d: %d/%d on-curve samples dark, %d/%d off-curve light, ink centre %.3f px from the curve\n",
                    frame, onDark, onTotal, offLight, offTotal, centroidErr / centroidN);
    }
}

TEST(Synth, CurvesAreNotThePolygonEdges) {
    const SynthShot shot = generateShot(tiny());
    const MotionStats m = motionStats(shot.truth);
    EXPECT_GT(m.curveMeanOffset, 0.25);  // 320x180: a third of the 540-line size
    double maxBulge = 0;
    for (const auto& f : shot.truth.frames)
        for (size_t s = 0; s < f.curves.size(); ++s) {
            maxBulge = std::max(maxBulge, std::abs(f.bulge[s]));
            // Curves run from a to b with samples at most about a pixel apart.
            const auto& seg = shot.rig.segments()[s];
            EXPECT_EQ(f.curves[s].front(), f.points[static_cast<size_t>(seg.a)]);
            EXPECT_EQ(f.curves[s].back(), f.points[static_cast<size_t>(seg.b)]);
            for (size_t i = 0; i + 1 < f.curves[s].size(); ++i)
                ASSERT_LE(cv::norm(f.curves[s][i + 1] - f.curves[s][i]), 1.0);
        }
    EXPECT_GT(maxBulge, 1.0);
}

TEST(Synth, PresetsMoveInTheStatedRangeAndBreakLinearInterpolation) {
    for (const auto& name : synthPresetNames()) {
        for (uint64_t seed : {1, 2, 3, 4}) {
            SynthParams p = synthPreset(name);
            p.seed = seed;
            p.frames = seed % 2 ? 12 : 24;  // the benchmark's shots are 12 to 24 frames
            const SynthScene scene(p);
            const std::vector<double> st = steps(scene);
            const double mean = std::accumulate(st.begin(), st.end(), 0.0) / static_cast<double>(st.size());
            EXPECT_GE(mean, 10.0) << name << " seed " << seed;
            EXPECT_LE(mean, 40.0) << name << " seed " << seed;
            EXPECT_EQ(scene.amplitude(), 1.0) << name << " seed " << seed << " needed damping";
            // Linear interpolation between the keys is far off in the middle of the shot.
            const Positions a = scene.positions(scene.firstFrame()), b = scene.positions(scene.lastFrame());
            const int mid = (scene.firstFrame() + scene.lastFrame()) / 2;
            const Positions m = scene.positions(mid);
            const double w = static_cast<double>(mid - scene.firstFrame()) / (scene.lastFrame() - scene.firstFrame());
            double err = 0;
            for (size_t i = 0; i < m.size(); ++i) err += cv::norm(a[i] * (1 - w) + b[i] * w - m[i]);
            EXPECT_GT(err / static_cast<double>(m.size()), 8.0) << name << " seed " << seed;
        }
    }
}

TEST(Synth, EveryPolygonValidAndInsideTheFrame) {
    for (const auto& name : synthPresetNames()) {
        for (uint64_t seed : {1, 2, 3, 4}) {
            SynthParams p = synthPreset(name);
            p.seed = seed;
            p.frames = 16;
            const SynthScene scene(p);
            for (int f = scene.firstFrame(); f <= scene.lastFrame(); ++f) {
                const Positions xy = scene.positions(f);
                EXPECT_NO_THROW(scene.rig().validatePositions(xy, "synth", "frame " + std::to_string(f)))
                    << name << " seed " << seed;
                for (const auto& q : xy) {
                    ASSERT_GE(q.x, 0) << name << " seed " << seed << " frame " << f;
                    ASSERT_GE(q.y, 0) << name << " seed " << seed << " frame " << f;
                    ASSERT_LT(q.x, p.width) << name << " seed " << seed << " frame " << f;
                    ASSERT_LT(q.y, p.height) << name << " seed " << seed << " frame " << f;
                }
            }
        }
    }
}

TEST(Synth, OcclusionPresetChangesDrawOrderAndHidesLines) {
    SynthParams p = synthPreset("occlusion");
    p.width = 480;
    p.height = 270;
    const SynthShot shot = generateShot(p);
    std::set<std::vector<int>> orders;
    size_t hidden = 0, total = 0;
    for (const auto& f : shot.truth.frames) {
        orders.insert(f.drawOrder);
        for (const auto& v : f.visible) {
            hidden += static_cast<size_t>(std::count(v.begin(), v.end(), '0'));
            total += v.size();
        }
    }
    EXPECT_GE(orders.size(), 2u);
    EXPECT_GT(hidden, total / 50);
}

TEST(Synth, LargeHasMorePointsAndKeysFollowTheParameters) {
    const SynthScene normal(synthPreset("easy"));
    const SynthScene large(synthPreset("large"));
    EXPECT_GE(large.rig().numPoints(), normal.rig().numPoints() + 25);
    // The default 12-frame shot already has as many intermediate points as the paper's shots.
    EXPECT_GE(normal.rig().numPoints() * 10, 560);

    SynthParams p = tiny();
    EXPECT_EQ(SynthScene(p).keys(), (std::vector<int>{1001, 1005}));
    p.middleKey = true;
    EXPECT_EQ(SynthScene(p).keys(), (std::vector<int>{1001, 1003, 1005}));
    p.keys = {1001, 1002, 1005};
    EXPECT_EQ(SynthScene(p).keys(), p.keys);
}

TEST(Synth, BadParametersAreRefused) {
    EXPECT_THROW(synthPreset("nope"), InputError);
    SynthParams p = tiny();
    p.keys = {1002, 1005};
    EXPECT_THROW(SynthScene{p}, InputError);
    p = tiny();
    p.character = "fish";
    EXPECT_THROW(SynthScene{p}, InputError);
    p = tiny();
    p.motion = "gallop";  // not a human motion
    EXPECT_THROW(SynthScene{p}, InputError);
    p = tiny();
    p.frames = 1;
    EXPECT_THROW(generateShot(p), InputError);
    EXPECT_THROW(renderSynthFrame(tiny(), 999), InputError);
}

TEST(Synth, WrittenShotReadsBackThroughTheFormats) {
    ccap_test::ScratchDir dir("synth_files");
    SynthParams p = tiny();
    p.middleKey = true;
    const SynthShot shot = generateShot(p);
    writeSynthShot(shot, dir.path());
    ASSERT_TRUE(ccap_test::fileExists(dir / "plates/shot.1001.png"));
    ASSERT_TRUE(ccap_test::fileExists(dir / "plates/shot.1005.png"));

    const RigLabels labels = readRigFile(dir / "rig.json");
    EXPECT_EQ(labels.plates, "plates/shot.####.png");
    EXPECT_EQ(labels.keys, (std::vector<int>{1001, 1003, 1005}));
    EXPECT_EQ(labels.rig.numPoints(), shot.rig.numPoints());
    for (int key : labels.keys) EXPECT_EQ(labels.positions.at(key), shot.truth.at(key).points);

    const GroundTruth gt = readGroundTruthFile(dir / "groundtruth.json");
    EXPECT_EQ(gt.firstFrame, 1001);
    EXPECT_EQ(gt.lastFrame, 1005);
    EXPECT_EQ(gt.imageSize, cv::Size(320, 180));
    EXPECT_EQ(gt.generator.value("seed", 0), 3);
    ASSERT_EQ(gt.frames.size(), shot.truth.frames.size());
    for (size_t i = 0; i < gt.frames.size(); ++i) {
        EXPECT_EQ(gt.frames[i].points, shot.truth.frames[i].points);
        EXPECT_EQ(gt.frames[i].centres, shot.truth.frames[i].centres);
        EXPECT_EQ(gt.frames[i].curves, shot.truth.frames[i].curves);
        EXPECT_EQ(gt.frames[i].visible, shot.truth.frames[i].visible);
        EXPECT_EQ(gt.frames[i].drawOrder, shot.truth.frames[i].drawOrder);
    }
    EXPECT_EQ(synthParamsFromJson(gt.generator).seed, p.seed);

    // The plates read back through the sequence reader are the plates generated.
    PlateSequence seq(resolveRelativeTo(dir / "rig.json", labels.plates), 1001, 1005);
    EXPECT_EQ(seq.size(), cv::Size(320, 180));
    EXPECT_EQ(cv::norm(seq.readWorking(1003), shot.plates[2], cv::NORM_INF), 0.0);

    // ccap-label accepts the rig (the shot model validates every key).
    const Shot s = makeShot(labels, resolveRelativeTo(dir / "rig.json", labels.plates), seq.size());
    EXPECT_EQ(s.subsequences().size(), 2u);

    // A tampered file is refused, naming the field.
    Json doc = readJsonFile(dir / "groundtruth.json", "groundtruth", 1);
    doc["truth"][1]["segments"][0]["visible"] = "10x";
    writeJsonAtomic(dir / "bad.json", doc);
    EXPECT_THROW(readGroundTruthFile(dir / "bad.json"), InputError);
    doc = readJsonFile(dir / "groundtruth.json", "groundtruth", 1);
    doc["version"] = 2;
    writeJsonAtomic(dir / "bad.json", doc);
    EXPECT_THROW(readGroundTruthFile(dir / "bad.json"), InputError);
}

TEST(Synth, ExrPlatesAreSceneLinearAndReadBackAsThePngPlates) {
    ccap_test::ScratchDir dir("synth_exr");
    SynthParams p = tiny();
    p.frames = 2;
    const SynthShot shot = generateShot(p);
    SynthWriteOptions o;
    o.format = "exr";
    writeSynthShot(shot, dir.path(), o);
    const RigLabels labels = readRigFile(dir / "rig.json");
    EXPECT_EQ(labels.plates, "plates/shot.####.exr");
    PlateSequence seq(resolveRelativeTo(dir / "rig.json", labels.plates), 1001, 1002);
    const cv::Mat back = seq.readWorking(1002);
    cv::Mat diff;
    cv::absdiff(back, shot.plates[1], diff);
    EXPECT_LE(cv::norm(diff, cv::NORM_INF), 3.0);
    EXPECT_LT(cv::mean(diff)[0], 0.6);
}

TEST(Synth, DegradationsChangeThePlateButNotTheTruth) {
    SynthParams clean = tiny();
    SynthParams noisy = synthPreset("noisy");
    noisy.width = clean.width;
    noisy.height = clean.height;
    noisy.frames = clean.frames;
    noisy.seed = clean.seed;
    noisy.clutter = clean.clutter;
    GroundTruthFrame a, b;
    const cv::Mat ia = renderSynthFrame(clean, 1002, &a);
    const cv::Mat ib = renderSynthFrame(noisy, 1002, &b);
    EXPECT_EQ(a.points, b.points);
    EXPECT_EQ(a.curves, b.curves);
    cv::Mat d;
    cv::absdiff(ia, ib, d);
    EXPECT_GT(cv::mean(d)[0], 2.0);

    // Cel shadows darken part of the fills only: the background and the truth stay.
    SynthParams shaded = clean;
    shaded.shading = 1.0;
    GroundTruthFrame c;
    const cv::Mat ic = renderSynthFrame(shaded, 1002, &c);
    EXPECT_EQ(a.curves, c.curves);
    cv::Mat darker;
    cv::compare(ic, ia, darker, cv::CMP_LT);
    cv::Mat lighter;
    cv::compare(ic, ia, lighter, cv::CMP_GT);
    EXPECT_GT(cv::countNonZero(darker.reshape(1)), 200);
    EXPECT_EQ(cv::countNonZero(lighter.reshape(1)), 0);
}

TEST(Synth, CurveErrorMeasuresDistanceToTheDrawnCurve) {
    GroundTruthFrame t;
    t.curves.push_back({{0, 0}, {10, 0}, {20, 0}});
    EXPECT_DOUBLE_EQ(distanceToTrueCurve(t, 0, {5, 3}), 3.0);
    EXPECT_DOUBLE_EQ(distanceToTrueCurve(t, 0, {23, 4}), 5.0);
    CurveError same = curveError(t, 0, {{0, 0}, {20, 0}});
    EXPECT_NEAR(same.mean, 0.0, 1e-12);
    EXPECT_DOUBLE_EQ(same.within, 1.0);
    EXPECT_DOUBLE_EQ(same.length, 20.0);
    // Half the result 0.5 px off, half 2 px off.
    CurveError off = curveError(t, 0, {{0, 0.5}, {10, 0.5}, {10, 2}, {20, 2}});
    EXPECT_NEAR(off.within, 10.5 / 21.5, 1e-9);  // the step piece is within 1 px for 0.5 px
    EXPECT_NEAR(off.max, 2.0, 1e-12);
    EXPECT_GT(off.mean, 1.0);
    EXPECT_LT(off.mean, 1.5);

    // On a real shot: the truth moved by 1.5 px along its normal is 1.5 px off.
    const SynthShot shot = generateShot(tiny());
    const GroundTruthFrame& f = shot.truth.frames[2];
    const auto& c = f.curves[5];
    std::vector<cv::Point2d> moved;
    for (size_t i = 0; i < c.size(); ++i) {
        const cv::Point2d d = c[std::min(c.size() - 1, i + 1)] - c[i == 0 ? 0 : i - 1];
        moved.push_back(c[i] + cv::Point2d(-d.y, d.x) * (1.5 / std::hypot(d.x, d.y)));
    }
    const CurveError e = curveError(f, 5, moved);
    EXPECT_NEAR(e.mean, 1.5, 0.15);
    EXPECT_LT(e.within, 0.1);
}

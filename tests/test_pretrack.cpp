#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numeric>

#include <nlohmann/json.hpp>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/pretrack.hpp>
#include <opencv2/ccap/sequence.hpp>
#include <opencv2/ccap/synth.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "pretrack/pretrack_internal.hpp"
#include "support.hpp"
#include "support_pretrack.hpp"

using namespace cv::ccap;
using ccap_test::drawToy;
using ccap_test::toyPositions;
using ccap_test::toyRig;

namespace {

// A smooth texture with an analytic value at any real point.
cv::Vec3d texture(double x, double y) {
    return {100 + 60 * std::sin(x * 0.11) + 30 * std::cos(y * 0.07), 120 + 50 * std::cos((x + y) * 0.05),
            90 + 40 * std::sin(y * 0.09 - x * 0.03)};
}

cv::Mat textureImage(cv::Size s) {
    cv::Mat img(s, CV_8UC3);
    for (int y = 0; y < s.height; ++y)
        for (int x = 0; x < s.width; ++x) {
            const cv::Vec3d t = texture(x, y);
            img.at<cv::Vec3b>(y, x) = cv::Vec3b(cv::saturate_cast<uchar>(t[0]), cv::saturate_cast<uchar>(t[1]),
                                                cv::saturate_cast<uchar>(t[2]));
        }
    return img;
}

cv::Point2d apply(const cv::Matx23d& T, cv::Point2d p) {
    return {T(0, 0) * p.x + T(0, 1) * p.y + T(0, 2), T(1, 0) * p.x + T(1, 1) * p.y + T(1, 2)};
}

double dist(cv::Point2d a, cv::Point2d b) { return std::hypot(a.x - b.x, a.y - b.y); }

}  // namespace

TEST(Pretrack, FitAffineRecoversKnownMap) {
    const cv::Matx23d T(0.9, -0.3, 12.5, 0.25, 1.1, -4.0);
    std::vector<cv::Point2d> from{{10, 10}, {80, 15}, {70, 90}, {5, 60}, {40, 40}}, to;
    for (const auto& p : from) to.push_back(apply(T, p));
    const cv::Matx23d got = fitAffine(from, to);
    for (int r = 0; r < 2; ++r)
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(got(r, c), T(r, c), 1e-9);
}

TEST(Pretrack, AffineColouringReproducesTextureUnderKnownMap) {
    const cv::Mat source = textureImage({200, 160});
    // Target polygon B; the source polygon is A = T(B) for a known T (rotation, shear, scale, shift).
    const double a = 0.35;
    const cv::Matx23d T(1.1 * std::cos(a), -std::sin(a), 70.0, 0.9 * std::sin(a), 1.05 * std::cos(a), -10.0);
    const std::vector<cv::Point2d> B{{20, 30}, {90, 25}, {100, 80}, {55, 110}, {15, 85}};
    std::vector<cv::Point2d> A;
    for (const auto& p : B) A.push_back(apply(T, p));
    const ColouredPolygon cp = affineColour(source, A, B);
    ASSERT_EQ(cp.image.type(), CV_8UC3);
    EXPECT_NEAR(cp.centre.x, vertexMean(B).x, 1e-12);
    EXPECT_GT(cp.pixels, 4000);
    // Every pixel whose map lands inside A (all but a rim) is coloured directly, with the texture at T p.
    EXPECT_GT(cv::countNonZero(cp.direct), 0.97 * cp.pixels);
    double worst = 0;
    int checked = 0;
    for (int y = 0; y < cp.image.rows; ++y)
        for (int x = 0; x < cp.image.cols; ++x) {
            if (!cp.direct.at<uchar>(y, x)) continue;
            const cv::Point2d q = apply(T, cv::Point2d(x + cp.origin.x, y + cp.origin.y));
            const cv::Vec3d want = texture(q.x, q.y);
            const cv::Vec3b got = cp.image.at<cv::Vec3b>(y, x);
            for (int c = 0; c < 3; ++c) worst = std::max(worst, std::abs(want[c] - got[c]));
            ++checked;
        }
    EXPECT_GT(checked, 4000);
    EXPECT_LT(worst, 2.5);  // 8-bit rounding of the source plus bilinear interpolation of a smooth texture
    // Nothing outside the polygon.
    cv::Mat outside;
    cv::bitwise_not(cp.mask, outside);
    EXPECT_EQ(cv::norm(cp.image, cv::NORM_L1, outside), 0.0);
}

TEST(Pretrack, AffineColouringFillsTheRestFromNearestColouredPixel) {
    // The source polygon hangs off the left edge of the image: those target pixels are filled (step 3).
    cv::Mat source(100, 100, CV_8UC3, cv::Scalar(0, 0, 0));
    for (int x = 0; x < 100; ++x) source.col(x).setTo(cv::Scalar(x * 2, 255 - x * 2, 100));
    const std::vector<cv::Point2d> A{{-30, 20}, {50, 20}, {50, 70}, {-30, 70}};
    const std::vector<cv::Point2d> B{{10, 10}, {90, 10}, {90, 60}, {10, 60}};  // A shifted by (40, -10)
    const ColouredPolygon cp = affineColour(source, A, B);
    const int filled = cp.pixels - cv::countNonZero(cp.direct);
    EXPECT_GT(filled, 30 * 45);
    // Filled pixels left of the image edge take the colour of the nearest coloured column (x = 0 in the source).
    for (int y = 0; y < cp.image.rows; ++y)
        for (int x = 0; x < cp.image.cols; ++x)
            if (cp.mask.at<uchar>(y, x) && !cp.direct.at<uchar>(y, x)) {
                const cv::Vec3b v = cp.image.at<cv::Vec3b>(y, x);
                EXPECT_LE(std::abs(int(v[0]) - 0), 2);
                EXPECT_LE(std::abs(int(v[1]) - 255), 2);
            }
}

TEST(Pretrack, SearchRecoversKnownShift) {
    const cv::Size size(240, 180);
    const Rig rig = toyRig();
    const Positions p0 = toyPositions({60, 70});
    const cv::Point2d shift(13.0, -7.0);
    const Positions p1 = toyPositions(cv::Point2d(60, 70) + shift);
    const cv::Mat f0 = drawToy(size, rig, p0), f1 = drawToy(size, rig, p1);
    for (int j = 0; j < rig.numParts(); ++j) {
        const auto poly0 = partPolygon(rig.parts()[size_t(j)], p0);
        const ColouredPolygon t = affineColour(f0, poly0, poly0);
        const Match m = searchCentre(f1, t, t.centre, 25);
        EXPECT_LT(dist(m.centre, t.centre + shift), 0.5) << "part " << j;
        EXPECT_FALSE(m.atBorder);
        EXPECT_LT(matchCost(f1, t, t.centre + shift), matchCost(f1, t, t.centre) * 0.2);
        // The cost map has its minimum at the shift.
        const cv::Mat map = matchCostMap(f1, t, cv::Point(t.centre + shift), 3);
        cv::Point at;
        cv::minMaxLoc(map, nullptr, nullptr, &at, nullptr);
        EXPECT_LE(std::abs(at.x - 3) + std::abs(at.y - 3), 1);
    }
}

TEST(Pretrack, SearchRecoversShiftOfPartlyCoveredPart) {
    const cv::Size size(240, 180);
    const Rig rig = toyRig();
    const Positions p0 = toyPositions({60, 70});
    const cv::Point2d shift(-9.0, 11.0);
    const Positions p1 = toyPositions(cv::Point2d(60, 70) + shift);
    const cv::Mat f0 = drawToy(size, rig, p0);
    cv::Mat f1 = drawToy(size, rig, p1);
    // An opaque grey card over the lower third of the body and part of the arm.
    const auto body1 = partPolygon(rig.parts()[0], p1);
    cv::rectangle(f1, cv::Point(0, int(body1[0].y + 34)), cv::Point(239, 179), cv::Scalar(128, 128, 128), cv::FILLED);
    const auto body0 = partPolygon(rig.parts()[0], p0);
    const ColouredPolygon t = affineColour(f0, body0, body0);
    const Match m = searchCentre(f1, t, t.centre, 25);
    EXPECT_LT(dist(m.centre, t.centre + shift), 1.0);
}

namespace {

// The toy on a half-circle path: far from the straight line between the keys in the middle frames.
struct ArcShot {
    cv::Size size{320, 240};
    int first = 1, last = 10;
    double radius = 70;
    cv::Point2d start{50, 130};
    cv::Point2d at(int f) const {
        const double t = double(f - first) / double(last - first);
        return start + cv::Point2d(radius * (1 - std::cos(CV_PI * t)) * 1.4, -radius * std::sin(CV_PI * t));
    }
    Positions positions(int f) const { return toyPositions(at(f), 6 * std::sin(CV_PI * double(f - first) / 9)); }
    Shot shot() const { return ccap_test::toyShot(size, first, last, positions(first), positions(last)); }
    cv::Mat frame(int f) const { return drawToy(size, toyRig(), positions(f)); }
};

}  // namespace

TEST(Pretrack, TallPlatesAreReducedByThePowerOfTwoThatBringsThemUnderTheSearchLines) {
    PretrackParams p;  // searchLines 1080
    for (int rows : {240, 540, 720, 1080}) EXPECT_EQ(searchReduction(rows, p), 1) << rows;
    for (int rows : {1081, 1600, 2160}) EXPECT_EQ(searchReduction(rows, p), 2) << rows;
    for (int rows : {2161, 4320}) EXPECT_EQ(searchReduction(rows, p), 4) << rows;
    p.searchLines = 768;
    EXPECT_EQ(searchReduction(768, p), 1);
    EXPECT_EQ(searchReduction(769, p), 2);
    EXPECT_EQ(searchReduction(1537, p), 4);
    p.searchLines = 0;
    EXPECT_EQ(searchReduction(4320, p), 1);
    PretrackParams paper;
    paper.mode = SearchMode::Paper;
    EXPECT_EQ(searchReduction(4320, paper), 1);  // the paper's method searches the plates as they are
    // Recorded, and a record from before it existed reads as searched at full resolution.
    PretrackParams back;
    back.read(PretrackParams().write(), "CENTERS.json");
    EXPECT_EQ(back.searchLines, 1080);
    Json old = PretrackParams().write();
    old.erase("search_lines");
    back.read(old, "CENTERS.json");
    EXPECT_EQ(back.searchLines, 0);
}

TEST(Pretrack, AReducedSearchMapsItsCentresBackToThePlatesPixels) {
    // The toy standing still on odd-sized plates (padded before the reduction): every centre is the key's,
    // to well under the offset a wrong mapping back would add.
    const cv::Size size(321, 241);
    const Positions still = toyPositions({120, 110});
    const Shot shot = ccap_test::toyShot(size, 1, 5, still, still);
    const cv::Mat plate = drawToy(size, toyRig(), still);
    PretrackParams p;
    p.searchLines = 200;
    ASSERT_EQ(searchReduction(size.height, p), 2);  // an offset of (f - 1) / 2 missed would be 0.7 px
    const Centres c = pretrackShot(shot, [&](int) { return plate.clone(); }, p);
    ASSERT_EQ(c.frames.size(), 3u);
    for (const auto& [f, centres] : c.frames)
        for (int j = 0; j < shot.rig.numParts(); ++j) {
            const cv::Point2d truth = vertexMean(partPolygon(shot.rig.parts()[size_t(j)], still));
            EXPECT_LT(dist(centres[size_t(j)].xy, truth), 0.2) << f << " " << j;
            EXPECT_EQ(centres[size_t(j)].xy, centres[size_t(j)].pretracked);
        }
    EXPECT_EQ(c.parameters.at("search_lines"), 200);
}

TEST(Pretrack, RobustFollowsPathThatCurvesFarFromTheLineBetweenKeys) {
    const ArcShot arc;
    const Shot shot = arc.shot();
    // Half way the path is ~70 px from the straight line: outside the paper's window here.
    const auto loader = [&](int f) { return arc.frame(f); };
    PretrackParams robust;
    const Centres rc = pretrackShot(shot, loader, robust);
    PretrackParams paper;
    paper.mode = SearchMode::Paper;
    const Centres pc = pretrackShot(shot, loader, paper);
    ASSERT_EQ(rc.frames.size(), 8u);
    int robustGood = 0, paperGood = 0, total = 0, lostButUnflagged = 0;
    for (const auto& [f, centres] : rc.frames) {
        const Positions truth = arc.positions(f);
        for (int j = 0; j < shot.rig.numParts(); ++j) {
            const cv::Point2d tc = vertexMean(partPolygon(shot.rig.parts()[size_t(j)], truth));
            const double er = dist(centres[size_t(j)].xy, tc), ep = dist(pc.frames.at(f)[size_t(j)].xy, tc);
            robustGood += er < 2.0;
            paperGood += ep < 2.0;
            lostButUnflagged += er >= 5.0 && !centres[size_t(j)].flagged;
            ++total;
            EXPECT_EQ(centres[size_t(j)].xy, centres[size_t(j)].pretracked);
            EXPECT_TRUE(centres[size_t(j)].fromKey == 1 || centres[size_t(j)].fromKey == 10);
        }
    }
    EXPECT_EQ(robustGood, total);
    EXPECT_EQ(lostButUnflagged, 0);
    EXPECT_LT(paperGood, total / 2);  // the paper's fixed window loses the middle of the arc
}

TEST(Pretrack, AReducedSearchStillFollowsTheArc) {
    // The arc searched at half size (searchLines 120 on 240 lines): each centre within 2 px of the truth,
    // a pixel of the reduced plate; no lost centre unflagged.
    const ArcShot arc;
    const Shot shot = arc.shot();
    PretrackParams reduced;
    reduced.searchLines = 120;
    ASSERT_EQ(searchReduction(arc.size.height, reduced), 2);
    const Centres rc = pretrackShot(shot, [&](int f) { return arc.frame(f); }, reduced);
    ASSERT_EQ(rc.frames.size(), 8u);
    int good = 0, total = 0, lostButUnflagged = 0;
    for (const auto& [f, centres] : rc.frames) {
        const Positions truth = arc.positions(f);
        for (int j = 0; j < shot.rig.numParts(); ++j) {
            const double e = dist(centres[size_t(j)].xy, vertexMean(partPolygon(shot.rig.parts()[size_t(j)], truth)));
            good += e < 2.0;
            lostButUnflagged += e >= 5.0 && !centres[size_t(j)].flagged;
            ++total;
        }
    }
    EXPECT_EQ(good, total);
    EXPECT_EQ(lostButUnflagged, 0);
}

TEST(Pretrack, ResultDoesNotDependOnThreadCount) {
    const ArcShot arc;
    const Shot plain = arc.shot();
    // With layers the tracks and the reconciliation also count the pixels under parts in front (the hidden cost).
    Shot layered = plain;
    std::vector<int> nearer(size_t(plain.rig.numParts()));
    std::iota(nearer.begin(), nearer.end(), 0);
    for (int key : layered.keys) layered.keyLayers[key] = nearer;
    const auto loader = [&](int f) { return arc.frame(f); };
    const PretrackParams params;
    for (const Shot& shot : {plain, layered}) {
        const int before = cv::getNumThreads();
        cv::setNumThreads(1);
        const Centres one = pretrackShot(shot, loader, params);
        cv::setNumThreads(4);
        const Centres four = pretrackShot(shot, loader, params);
        cv::setNumThreads(before);
        ccap_test::ScratchDir dir("pretrack_threads");
        writeCentresFile(dir / "a.json", one);
        writeCentresFile(dir / "b.json", four);
        EXPECT_EQ(ccap_test::readFile(dir / "a.json"), ccap_test::readFile(dir / "b.json")) << shot.keyLayers.size();
    }
}

TEST(Pretrack, RigOrderStartsAtLargestPartAndFollowsSharedPoints) {
    const ArcShot arc;
    std::vector<int> order, parent;
    rigOrder(arc.shot(), order, parent);
    EXPECT_EQ(order, (std::vector<int>{0, 1, 2}));  // body (largest), then arm and head sharing its points
    EXPECT_EQ(parent, (std::vector<int>{-1, 0, 0}));
}

TEST(Pretrack, CentersFileRoundTripDetectsAndKeepsEdits) {
    ccap_test::ScratchDir dir("pretrack_centers");
    const ArcShot arc;
    Shot shot = arc.shot();
    shot.path = dir / "shot.json";
    // The file logic does not depend on the search: the fast paper mode makes the centres.
    PretrackParams paper;
    paper.mode = SearchMode::Paper;
    Centres c = pretrackShot(shot, [&](int f) { return arc.frame(f); }, paper);
    c.shotPath = dir / "shot.json";
    c.fieldsDir = dir / "fields";
    writeCentresFile(dir / "centers.json", c);
    Json doc = Json::parse(ccap_test::readFile(dir / "centers.json"));
    EXPECT_EQ(doc["shot"], "shot.json");
    EXPECT_EQ(doc["fields"], "fields");
    EXPECT_EQ(doc["parts"], Json({"body", "arm", "head"}));

    const Centres back = readCentresFile(dir / "centers.json", shot);
    EXPECT_EQ(back.shotPath, c.shotPath);
    EXPECT_EQ(back.mode, "paper");
    for (const auto& [f, pcs] : back.frames)
        for (const auto& pc : pcs) EXPECT_FALSE(isEdited(pc));

    // A person moves one centre (xy only, no flag) and a script writes another without "pretracked".
    doc["frames"]["5"][1]["xy"] = {123.5, 45.25};
    doc["frames"]["7"][2].erase("pretracked");
    ccap_test::writeFile(dir / "edited.json", doc.dump(2));
    const Centres edited = readCentresFile(dir / "edited.json", shot);
    EXPECT_TRUE(isEdited(edited.frames.at(5)[1]));
    EXPECT_TRUE(isEdited(edited.frames.at(7)[2]));
    EXPECT_FALSE(isEdited(edited.frames.at(5)[0]));

    Centres fresh = pretrackShot(shot, [&](int f) { return arc.frame(f); }, paper);
    EXPECT_EQ(keepEdits(fresh, edited), 2);
    EXPECT_EQ(fresh.frames.at(5)[1].xy, cv::Point2d(123.5, 45.25));
    EXPECT_TRUE(isEdited(fresh.frames.at(5)[1]));
    EXPECT_EQ(fresh.frames.at(5)[1].pretracked, c.frames.at(5)[1].pretracked);
    // Written and read again, the edit is still detected.
    fresh.shotPath = c.shotPath;
    fresh.fieldsDir = c.fieldsDir;
    writeCentresFile(dir / "again.json", fresh);
    EXPECT_TRUE(isEdited(readCentresFile(dir / "again.json", shot).frames.at(5)[1]));
}

TEST(Pretrack, ParametersSetByNameAreTheOnesCentersJsonRecords) {
    PretrackParams p;
    const Json before = p.write();
    // Every recorded improved-mode parameter can be set by its name and reads back as set; the removed switches
    // are still recorded at the value they always had, and refuse any other.
    for (const auto& [name, value] : before.items()) {
        if (name == "mode") continue;
        if (name == "hidden_diff" || name == "limb_free_search" || name == "cross_tracks") {
            EXPECT_NO_THROW(p.set(name, value.dump())) << name;
            EXPECT_THROW(p.set(name, value.is_boolean() ? "true" : "60"), InputError) << name;
            continue;
        }
        if (value.is_boolean()) {
            p.set(name, value.get<bool>() ? "false" : "true");
            EXPECT_EQ(p.write()[name], !value.get<bool>()) << name;
        } else {
            const double v = value.get<double>() <= 0 ? 3 : value.get<double>() * 2;
            p.set(name, std::to_string(v));
            EXPECT_DOUBLE_EQ(p.write()[name].get<double>(), v) << name;
        }
    }
    EXPECT_EQ(before.size(), p.write().size());
    // read() is write()'s inverse.
    PretrackParams back;
    back.read(p.write(), "centers.json");
    EXPECT_EQ(back.write(), p.write());
    // A record from before the point-track candidates reads as the pretrack that wrote it ran: without them.
    Json older = PretrackParams{}.write();
    older.erase("flow_candidates");
    older.erase("flow_agree_tolerance");
    older.erase("flow_agree_weight");
    PretrackParams old;
    old.read(older, "centers.json");
    EXPECT_FALSE(old.flowCandidates);
    PretrackParams now;
    now.read(PretrackParams{}.write(), "centers.json");
    EXPECT_TRUE(now.flowCandidates);
    EXPECT_THROW(p.set("child_weight", "0.3x"), InputError);
    EXPECT_THROW(p.set("no_such", "1"), InputError);
    EXPECT_THROW(p.set("window", "2.5"), InputError);
}

TEST(Pretrack, CentersFileRefusesBadInput) {
    ccap_test::ScratchDir dir("pretrack_centers_bad");
    const ArcShot arc;
    const Shot shot = arc.shot();
    PretrackParams paper;
    paper.mode = SearchMode::Paper;
    Centres c = pretrackShot(shot, [&](int f) { return arc.frame(f); }, paper);
    c.shotPath = dir / "shot.json";
    c.fieldsDir = dir / "fields";
    writeCentresFile(dir / "centers.json", c);
    const Json good = Json::parse(ccap_test::readFile(dir / "centers.json"));
    auto refuses = [&](const Json& bad, const std::string& fragment) {
        ccap_test::writeFile(dir / "bad.json", bad.dump());
        try {
            readCentresFile(dir / "bad.json", shot);
            ADD_FAILURE() << "accepted: " << fragment;
        } catch (const InputError& e) {
            EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
        }
    };
    Json newer = good;
    newer["version"] = 2;
    refuses(newer, "version");
    Json missing = good;
    missing["frames"].erase("4");
    refuses(missing, "/frames/4");
    Json fewer = good;
    fewer["frames"]["6"].erase(2);
    refuses(fewer, "/frames/6");
    Json key = good;
    key["frames"]["10"] = good["frames"]["6"];
    refuses(key, "/frames/10");
    Json names = good;
    names["parts"][0] = "torso";
    refuses(names, "/parts/0");
    Json noXy = good;
    noXy["frames"]["3"][0].erase("xy");
    refuses(noXy, "xy");
}

namespace {

// The toy squashed (area kept, vertical axis) about its feet in the middle frames, as in a crouch.
struct SquashShot {
    cv::Size size{320, 240};
    int first = 1, last = 8;
    Positions positions(int f) const {
        const double t = double(f - first) / double(last - first);
        const Positions p = toyPositions(cv::Point2d(90 + 80 * t, 80), 0);
        const double s = 1.0 - 0.2 * std::sin(CV_PI * t);  // 0.8 at mid-way
        const cv::Point2d feet(130 + 80 * t - 40, 150);
        Positions out = p;
        for (auto& q : out) q = feet + cv::Point2d((q.x - feet.x) / s, (q.y - feet.y) * s);
        return out;
    }
    Shot shot() const { return ccap_test::toyShot(size, first, last, positions(first), positions(last)); }
    cv::Mat frame(int f) const { return drawToy(size, toyRig(), positions(f)); }
};

}  // namespace

TEST(Pretrack, RobustFollowsSquashAndStretch) {
    const SquashShot sq;
    const Shot shot = sq.shot();
    const auto loader = [&](int f) { return sq.frame(f); };
    auto worstError = [&](const PretrackParams& pp) {
        const Centres c = pretrackShot(shot, loader, pp);
        double worst = 0;
        for (const auto& [f, centres] : c.frames) {
            const Positions truth = sq.positions(f);
            for (int j = 0; j < shot.rig.numParts(); ++j)
                worst = std::max(worst, dist(centres[size_t(j)].xy, vertexMean(partPolygon(shot.rig.parts()[size_t(j)], truth))));
        }
        return worst;
    };
    EXPECT_LT(worstError(PretrackParams{}), 2.0);
    PretrackParams rigid;
    rigid.squashRange = 0;  // no squash fan: the squashed body is placed off
    rigid.flowCandidates = false;
    EXPECT_GT(worstError(rigid), 4.0);
    // The point tracks of both keys agree on the squashed body too: they place it without the fan.
    rigid.flowCandidates = true;
    EXPECT_LT(worstError(rigid), 2.0);
}

TEST(Pretrack, AffineColouringDoubtScalesWeights) {
    const cv::Mat src = textureImage({120, 100});
    const std::vector<cv::Point2d> poly{{20, 20}, {80, 25}, {70, 80}, {25, 70}};
    cv::Mat doubt = cv::Mat::zeros(src.size(), CV_8U);
    cv::rectangle(doubt, cv::Rect(0, 0, 50, 100), cv::Scalar(255), cv::FILLED);  // the left part is covered on the source
    const ColouredPolygon plain = affineColour(src, poly, poly);
    const ColouredPolygon doubted = affineColour(src, poly, poly, 0, 1.0, doubt, 0.25);
    int checked = 0;
    for (int y = 0; y < plain.mask.rows; ++y)
        for (int x = 0; x < plain.mask.cols; ++x) {
            if (!plain.mask.at<uchar>(y, x)) continue;
            const bool covered = x + plain.origin.x < 50;
            EXPECT_FLOAT_EQ(doubted.weight.at<float>(y, x), covered ? 0.25f : 1.0f);
            ++checked;
        }
    EXPECT_GT(checked, 1000);
    EXPECT_LT(doubted.weightSum, plain.weightSum);
}

TEST(Pretrack, FillDoubtedTakesTheOtherKeysColourWhereOnlyItSeesThePart) {
    // A bar, green on its left half and blue on its right; on key A a grey part covers the right half
    // (in doubt there), on key B (moved) the bar is seen whole. The frame holds the bar and, elsewhere, a
    // decoy: the green half alone beside grey.
    const cv::Scalar green(40, 200, 40), blue(200, 60, 40), grey(128, 128, 128), paper(235, 240, 245);
    auto bar = [&](cv::Mat& img, cv::Point tl) {
        cv::rectangle(img, cv::Rect(tl, cv::Size(20, 16)), green, cv::FILLED);
        cv::rectangle(img, cv::Rect(tl + cv::Point(20, 0), cv::Size(20, 16)), blue, cv::FILLED);
    };
    auto barPolygon = [](cv::Point2d tl) {
        return std::vector<cv::Point2d>{tl, tl + cv::Point2d(39, 0), tl + cv::Point2d(39, 15), tl + cv::Point2d(0, 15)};
    };
    cv::Mat keyA(120, 160, CV_8UC3, paper), keyB = keyA.clone(), frame = keyA.clone();
    bar(keyA, {20, 20});
    cv::rectangle(keyA, cv::Rect(40, 14, 30, 28), grey, cv::FILLED);
    cv::Mat doubtA = cv::Mat::zeros(keyA.size(), CV_8U);
    cv::rectangle(doubtA, cv::Rect(40, 14, 30, 28), cv::Scalar(255), cv::FILLED);
    bar(keyB, {90, 70});
    bar(frame, {60, 80});
    cv::rectangle(frame, cv::Rect(20, 30, 20, 16), green, cv::FILLED);
    cv::rectangle(frame, cv::Rect(40, 30, 20, 16), grey, cv::FILLED);
    const std::vector<cv::Point2d> target = barPolygon({60, 80});
    ColouredPolygon fromA = affineColour(keyA, barPolygon({20, 20}), target, 0, 1.0, doubtA, 0.0);
    const ColouredPolygon fromB = affineColour(keyB, barPolygon({90, 70}), target, 0, 1.0, cv::Mat::zeros(keyB.size(), CV_8U), 0.0);
    ASSERT_FALSE(fromA.doubted.empty());
    const int doubted = cv::countNonZero(fromA.doubted);
    EXPECT_NEAR(doubted, 20 * 16, 20);  // the covered half (pixel centres on the polygon's edges count)
    // Unfused, only the green half counts: the decoy matches as well as the bar.
    EXPECT_NEAR(matchCost(frame, fromA, vertexMean(target)), 0.0, 1e-6);
    EXPECT_NEAR(matchCost(frame, fromA, vertexMean(barPolygon({20, 30}))), 0.0, 1e-6);
    const double unfusedSum = fromA.weightSum;
    EXPECT_EQ(fillDoubted(fromA, fromB), doubted);
    EXPECT_EQ(cv::countNonZero(fromA.doubted), 0);
    EXPECT_GT(fromA.weightSum, 1.8 * unfusedSum);
    // The covered half now has key B's blue at full weight.
    for (int y = 0; y < fromA.image.rows; ++y)
        for (int x = 0; x < fromA.image.cols; ++x)
            if (fromA.mask.at<uchar>(y, x) && x + fromA.origin.x >= 81) {
                EXPECT_EQ(fromA.image.at<cv::Vec3b>(y, x), cv::Vec3b(200, 60, 40));
                EXPECT_FLOAT_EQ(fromA.weight.at<float>(y, x), 1.0f);
            }
    // Fused, the bar matches and the decoy does not.
    EXPECT_NEAR(matchCost(frame, fromA, vertexMean(target)), 0.0, 1e-6);
    EXPECT_GT(matchCost(frame, fromA, vertexMean(barPolygon({20, 30}))), 1000.0);
    // Nothing to take from a colouring in doubt at the same pixels.
    ColouredPolygon again = affineColour(keyA, barPolygon({20, 20}), target, 0, 1.0, doubtA, 0.0);
    EXPECT_EQ(fillDoubted(again, affineColour(keyA, barPolygon({20, 20}), target, 0, 1.0, doubtA, 0.0)), 0);
}

/** A ccap-synth preset shot (plates in memory) and how many of its pretracked centres lie within 5 px of
the truth. Generated once; each count runs the pretrack with the parameters given. */
struct SynthCase {
    cv::ccap::SynthShot synth;
    Shot shot;

    SynthCase(const std::string& preset, int seed) {
        cv::ccap::SynthParams sp = cv::ccap::synthPreset(preset);
        sp.seed = seed;
        synth = cv::ccap::generateShot(sp);
        shot = makeShot(synth.labels(), "/nonexistent/plates.####.png", synth.plates.front().size());
    }

    //! Centres within 5 px on frames [@p first, @p last]: of part @p part, or of every part when it is empty.
    int within5(const PretrackParams& params, const std::string& part = "", int first = 0,
                int last = std::numeric_limits<int>::max()) const {
        int only = -1;
        for (int k = 0; k < shot.rig.numParts(); ++k)
            if (shot.rig.parts()[size_t(k)].name == part) only = k;
        if (!part.empty() && only < 0) {
            ADD_FAILURE() << "no part " << part;
            return -1;
        }
        const auto loader = [&](int f) { return synth.plates[size_t(f - synth.firstFrame())]; };
        const Centres c = pretrackShot(shot, loader, params);
        int good = 0;
        for (const auto& [f, centres] : c.frames) {
            if (f < first || f > last) continue;
            const auto& truth = synth.truth.frames[size_t(f - synth.firstFrame())].centres;
            for (size_t j = 0; j < centres.size(); ++j)
                if (only < 0 || int(j) == only) good += dist(centres[j].xy, truth[j]) < 5.0;
        }
        return good;
    }
};

TEST(Pretrack, ChildrenPlaceALimbWhoseKeyColouringIsTheTorsos) {
    // The jump of ccap-synth's "fast" preset, seed 1: the right arm swings up ~90 degrees and back, and on
    // both keys its sleeve overlaps the torso, so the upper arm's key colouring is torso colour and no
    // pose of it matches out in the air. Its forearm (a mitten of skin colour) does: hung from the right
    // upper-arm pose, it places the upper arm.
    const SynthCase jump("fast", 1);
    PretrackParams noChildren;
    noChildren.childWeight = 0;
    EXPECT_LE(jump.within5(noChildren, "r_upper_arm", 1002, 1011), 4);         // lost while the arm is up (1004-1010)
    EXPECT_GE(jump.within5(PretrackParams{}, "r_upper_arm", 1002, 1011), 9);  // of 10
}

TEST(Pretrack, AFarCandidateFindsALimbSwungFarFromItsPredictedTurn) {
    // The walk of ccap-synth's "noisy" preset, seed 5: mid-way the far arm swings out to the horizontal,
    // ~65 degrees from the turn either track predicts, while its dark sleeve matches the shirt about as
    // well where the tracks crowd their candidates. The elsewhere candidate offers the reconciliation
    // the arm out in the air.
    const SynthCase walk("noisy", 5);
    PretrackParams none;
    none.elsewhereCandidates = 0;
    EXPECT_LE(walk.within5(none, "l_forearm", 1005, 1008), 1);               // 44-111 px off
    EXPECT_GE(walk.within5(PretrackParams{}, "l_forearm", 1005, 1008), 4);  // of 4
}

TEST(Pretrack, TheMeanOfNearTiesMissesLessThanTheChosenPose) {
    // The jump of ccap-synth's "fast" preset, seed 5: on a few frames the reconciliation's best path and a
    // rival a few pixels away cost about the same (the torso on frame 1005 and the far shin on 1004, 5.7-5.8 px
    // off). Writing their weighted mean brings more centres within 5 px of the truth over the whole shot (82 -> 84
    // of 100 when measured; on the tuning seeds 1-5 127 -> 116 misses of 3550, docs/pretrack.md).
    const SynthCase jump("fast", 5);
    PretrackParams chosenOnly;
    chosenOnly.softPick = 0;
    const int hard = jump.within5(chosenOnly), soft = jump.within5(PretrackParams{});
    EXPECT_GE(soft, hard + 2) << "chosen pose " << hard << ", mean of near ties " << soft << " of 100";
}

TEST(Pretrack, LayersKeepAFarForearmOffThePartsInFrontOfIt) {
    // The jump of ccap-synth's "fast" preset, seed 3: the far forearm swings behind the torso on frames
    // 1005-1008, its hand poking out. Without layers nothing on the keys says the torso is in front of
    // it, and a pose whose template lies on other parts' outlines costs less than the half-hidden truth
    // (19-37 px off). With the keys' layers (the order ccap-synth draws the parts in) the pixels the
    // parts in front hide count as hidden, and the reconciliation takes the hand (2-5 px).
    const SynthCase layered("fast", 3);
    ASSERT_FALSE(layered.shot.keyLayers.empty());
    SynthCase unlayered = layered;
    unlayered.shot.keyLayers.clear();
    const int with = layered.within5(PretrackParams{}, "l_forearm");
    const int without = unlayered.within5(PretrackParams{}, "l_forearm");
    EXPECT_GE(with, without + 2) << "far forearm within 5 px on 10 frames: " << without << " without layers, " << with
                                 << " with";
}

TEST(Pretrack, LayersPlaceTheNearForearmBeforeTheThighItCovers) {
    // The clutter walk of ccap-synth, seed 1: on frames 1007-1008 the near forearm covers 35 % and 61 % of the
    // near thigh. In the rig's order the thigh (a child of the torso) is placed before the forearm (a
    // grandchild), so nothing marks the skin over it as hidden and poses 10-16 px off match better. Placed
    // nearest first, the forearm is settled over it, and the tracks, too, count the pixels it covers as hidden.
    const SynthCase walk("clutter", 1);
    ASSERT_FALSE(walk.shot.keyLayers.empty());
    PretrackParams rigOrder;
    rigOrder.frontFirst = false;
    rigOrder.layeredTracks = false;
    const int nearestFirst = walk.within5(PretrackParams{}, "r_thigh");
    const int inRigOrder = walk.within5(rigOrder, "r_thigh");
    EXPECT_GE(nearestFirst, inRigOrder + 2) << "near thigh within 5 px on 10 frames: " << inRigOrder << " in the rig's order, "
                                            << nearestFirst << " nearest first";
}

TEST(Pretrack, CoveredOnKeyTellsWhichOfTwoOverlappingPartsIsInFront) {
    // Paper background, a green torso drawn over a red arm where they overlap, ink outlines, and a
    // blue hand entirely behind the torso (no pixel of its own colour on the key).
    cv::Mat key(120, 160, CV_8UC3, cv::Scalar(230, 240, 245));
    const std::vector<cv::Point2d> arm{{10, 40}, {90, 40}, {90, 60}, {10, 60}};
    const std::vector<cv::Point2d> torso{{60, 10}, {140, 10}, {140, 110}, {60, 110}};
    const std::vector<cv::Point2d> hand{{100, 70}, {120, 70}, {120, 90}, {100, 90}};
    cv::rectangle(key, cv::Rect(10, 40, 81, 21), cv::Scalar(40, 40, 200), cv::FILLED);
    cv::rectangle(key, cv::Rect(60, 10, 81, 101), cv::Scalar(60, 180, 60), cv::FILLED);
    cv::rectangle(key, cv::Rect(60, 10, 81, 101), cv::Scalar(20, 20, 20), 2);
    const std::vector<cv::Mat> covered = coveredOnKey(key, {arm, torso, hand});
    ASSERT_EQ(covered.size(), 3u);
    // The arm is covered where the torso overlaps it (inside the torso's ink), nowhere else.
    EXPECT_EQ(covered[0].at<uchar>(50, 75), 255);
    EXPECT_EQ(covered[0].at<uchar>(50, 30), 0);
    // The torso is in front: nothing of it is covered, the arm's pixels there are green.
    EXPECT_EQ(cv::countNonZero(covered[1]), 0);
    // The hand shows nowhere: covered wherever the torso overlaps it (all of it).
    EXPECT_EQ(covered[2].at<uchar>(80, 110), 255);
    EXPECT_EQ(covered[2].at<uchar>(70, 100), 255);
    // Ink is neither part's fill and is never marked.
    EXPECT_EQ(covered[0].at<uchar>(50, 60), 0);
}

TEST(Pretrack, CoveredOnKeyTellsBehindFromTheInkWhenThePartsAreOneColour) {
    // A purple shirt and two purple sleeves hanging out of its bottom, each mostly inside the shirt's
    // polygon: the back one drawn first (only its end shows), the front one drawn last with its outline.
    const cv::Scalar purple(150, 70, 140), ink(20, 20, 20);
    cv::Mat key(160, 180, CV_8UC3, cv::Scalar(230, 240, 245));
    const std::vector<cv::Point2d> shirt{{30, 10}, {150, 10}, {150, 110}, {30, 110}};
    const std::vector<cv::Point2d> front{{45, 30}, {85, 30}, {85, 135}, {45, 135}};
    const std::vector<cv::Point2d> back{{100, 30}, {135, 30}, {135, 135}, {100, 135}};
    auto box = [&](const std::vector<cv::Point2d>& p) {
        cv::rectangle(key, cv::Point(int(p[0].x), int(p[0].y)), cv::Point(int(p[2].x), int(p[2].y)), purple, cv::FILLED);
        cv::rectangle(key, cv::Point(int(p[0].x), int(p[0].y)), cv::Point(int(p[2].x), int(p[2].y)), ink, 3);
    };
    box(back);
    box(shirt);
    box(front);
    const std::vector<cv::Mat> covered = coveredOnKey(key, {shirt, front, back});
    ASSERT_EQ(covered.size(), 3u);
    // The back sleeve is behind the shirt wherever they overlap, and only there.
    EXPECT_EQ(covered[2].at<uchar>(70, 117), 255);
    EXPECT_EQ(covered[2].at<uchar>(35, 105), 255);
    EXPECT_EQ(covered[2].at<uchar>(125, 117), 0);
    EXPECT_GT(cv::countNonZero(covered[2]), 0.9 * 36 * 78);
    // The front sleeve's outline is drawn over the shirt: not covered; nor is the shirt by either.
    EXPECT_EQ(cv::countNonZero(covered[1]), 0);
    EXPECT_EQ(cv::countNonZero(covered[0]), 0);

    // Two overlapping polygons drawn as one purple blob (neither outline inside the other): the ink tells
    // nothing, and one colour says nothing either.
    cv::Mat blob(120, 180, CV_8UC3, cv::Scalar(230, 240, 245));
    cv::rectangle(blob, cv::Point(40, 30), cv::Point(130, 90), purple, cv::FILLED);
    cv::rectangle(blob, cv::Point(40, 30), cv::Point(130, 90), ink, 3);
    const std::vector<cv::Point2d> left{{40, 30}, {100, 30}, {100, 90}, {40, 90}};
    const std::vector<cv::Point2d> right{{70, 30}, {130, 30}, {130, 90}, {70, 90}};
    const std::vector<cv::Mat> neither = coveredOnKey(blob, {left, right});
    EXPECT_EQ(cv::countNonZero(neither[0]), 0);
    EXPECT_EQ(cv::countNonZero(neither[1]), 0);
}

TEST(Pretrack, HiddenCostMapIsTheMaskedSumOfSquaresDoneByHand) {
    cv::RNG rng(7);
    cv::Mat frame(60, 80, CV_8UC3);
    rng.fill(frame, cv::RNG::UNIFORM, 0, 256);
    cv::Mat source(60, 80, CV_8UC3);
    rng.fill(source, cv::RNG::UNIFORM, 0, 256);
    const std::vector<cv::Point2d> poly{{20, 20}, {40, 18}, {44, 36}, {22, 40}};
    const ColouredPolygon t = affineColour(source, poly, poly, 2, 2.0);
    cv::Mat hidden = cv::Mat::zeros(frame.size(), CV_8U);
    cv::rectangle(hidden, cv::Rect(30, 10, 30, 40), cv::Scalar(255), cv::FILLED);
    const double hiddenCost = 3.0 * 40 * 40;
    const cv::Point around(32, 30);
    const int radius = 3;
    const cv::Mat fast = matchCostMapHidden(frame, t, around, radius, hidden, hiddenCost);
    ASSERT_EQ(fast.size(), cv::Size(2 * radius + 1, 2 * radius + 1));
    // By hand: every offset, every weighted template pixel (all inside the frame here).
    const cv::Point s0(int(std::lround(around.x - t.centre.x)), int(std::lround(around.y - t.centre.y)));
    for (int dy = -radius; dy <= radius; ++dy)
        for (int dx = -radius; dx <= radius; ++dx) {
            double sum = 0;
            for (int y = 0; y < t.image.rows; ++y)
                for (int x = 0; x < t.image.cols; ++x) {
                    const double w = t.weight.at<float>(y, x);
                    if (w == 0) continue;
                    const cv::Point q = t.origin + s0 + cv::Point(dx + x, dy + y);
                    double d2 = hiddenCost;
                    if (!hidden.at<uchar>(q)) {
                        d2 = 0;
                        for (int c = 0; c < 3; ++c) {
                            const double e = double(frame.at<cv::Vec3b>(q)[c]) - double(t.image.at<cv::Vec3b>(y, x)[c]);
                            d2 += e * e;
                        }
                    }
                    sum += w * w * d2;
                }
            EXPECT_NEAR(fast.at<float>(dy + radius, dx + radius), sum / t.weightSum, 0.5) << dx << "," << dy;
        }
    // Nothing hidden: exactly the plain map.
    const cv::Mat plain = matchCostMap(frame, t, around, radius);
    EXPECT_EQ(cv::norm(matchCostMapHidden(frame, t, around, radius, cv::Mat(), hiddenCost), plain, cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::norm(matchCostMapHidden(frame, t, around, radius, cv::Mat::zeros(frame.size(), CV_8U), hiddenCost), plain,
                       cv::NORM_INF), 0.0);
}

TEST(Pretrack, DepthOnKeyOrdersOverlappingPartsAndIgnoresSeamsAndOneColour) {
    // A red arm under a green torso; a hand that only shares an edge with the arm; a green sleeve on the torso.
    cv::Mat key(120, 200, CV_8UC3, cv::Scalar(230, 240, 245));
    const std::vector<cv::Point2d> arm{{10, 40}, {90, 40}, {90, 60}, {10, 60}};
    const std::vector<cv::Point2d> torso{{60, 10}, {140, 10}, {140, 110}, {60, 110}};
    const std::vector<cv::Point2d> hand{{0, 40}, {10, 40}, {10, 60}, {0, 60}};
    const std::vector<cv::Point2d> sleeve{{120, 20}, {190, 20}, {190, 40}, {120, 40}};
    cv::rectangle(key, cv::Rect(0, 40, 11, 21), cv::Scalar(150, 170, 230), cv::FILLED);
    cv::rectangle(key, cv::Rect(10, 40, 81, 21), cv::Scalar(40, 40, 200), cv::FILLED);
    cv::rectangle(key, cv::Rect(60, 10, 81, 101), cv::Scalar(60, 180, 60), cv::FILLED);
    cv::rectangle(key, cv::Rect(120, 20, 71, 21), cv::Scalar(62, 178, 60), cv::FILLED);
    const auto rel = depthOnKey(key, {arm, torso, hand, sleeve});
    ASSERT_EQ(rel.size(), 4u);
    EXPECT_EQ(rel[0][1], 1);   // the torso is in front of the arm
    EXPECT_EQ(rel[1][0], -1);  // and the arm behind the torso
    EXPECT_EQ(rel[0][2], 0);   // a shared edge is no overlap
    EXPECT_EQ(rel[2][0], 0);
    EXPECT_EQ(rel[1][3], 0);   // one colour: cannot tell
    EXPECT_EQ(rel[3][1], 0);
    EXPECT_EQ(rel[2][1], 0);   // no overlap at all
    for (size_t j = 0; j < 4; ++j) EXPECT_EQ(rel[j][j], 0);
}

TEST(Pretrack, AlignCentreRecoversASubPixelShiftAndASquash) {
    // A flat-colour blob with an ink outline on paper, then the same blob squashed about a point and moved.
    const std::vector<cv::Point2d> poly{{60, 40}, {100, 45}, {110, 80}, {85, 105}, {55, 90}};
    auto draw = [](const std::vector<cv::Point2d>& p) {
        cv::Mat img(160, 200, CV_8UC3, cv::Scalar(225, 235, 240));
        std::vector<cv::Point> q;
        for (const auto& v : p) q.emplace_back(int(std::lround(v.x * 16)), int(std::lround(v.y * 16)));
        cv::fillPoly(img, std::vector<std::vector<cv::Point>>{q}, cv::Scalar(60, 160, 200), cv::LINE_AA, 4);
        cv::polylines(img, std::vector<std::vector<cv::Point>>{q}, true, cv::Scalar(20, 20, 20), 2, cv::LINE_AA, 4);
        cv::GaussianBlur(img, img, cv::Size(3, 3), 0.8);
        return img;
    };
    const cv::Mat key = draw(poly);
    const double sq = 1.05;  // squash about (75, 70), then move
    const cv::Matx23d M(sq, 0.0, 75 * (1 - sq) + 2.4, 0.0, 1.0 / sq, 70 * (1 - 1 / sq) + 1.7);
    std::vector<cv::Point2d> moved;
    for (const auto& p : poly) moved.emplace_back(M(0, 0) * p.x + M(0, 1) * p.y + M(0, 2), M(1, 0) * p.x + M(1, 1) * p.y + M(1, 2));
    const cv::Mat frame = draw(moved);
    cv::Point2d truth(0, 0);
    for (const auto& p : moved) truth += p * (1.0 / double(moved.size()));
    // The template is the unsquashed key drawing; the search put it 2 px off the truth.
    const ColouredPolygon t = affineColour(key, poly, poly, 3, 2.0);
    const cv::Point2d guess = truth + cv::Point2d(1.5, -1.2);
    const cv::Point2d aligned = alignCentre(frame, t, guess, 10.0);
    EXPECT_LT(cv::norm(aligned - truth), 0.4) << aligned << " vs " << truth;
    // A bound smaller than the needed move keeps the centre.
    EXPECT_EQ(alignCentre(frame, t, guess, 0.5), guess);
}

// The key doubt masks are held cropped (MaskCrop); the colouring through a crop is the one through the full mask,
// byte for byte, whatever the crop's position (odd boxes included: its origin is made even) and for any map.
TEST(Pretrack, CroppedDoubtColoursAsTheFullMask) {
    using namespace cv::ccap::detail;
    const cv::Mat src = textureImage({161, 123});
    const std::vector<cv::Point2d> key{{21.3, 17.8}, {92.5, 26.1}, {83.2, 88.9}, {27.7, 79.4}};
    cv::RNG rng(7);
    for (int trial = 0; trial < 40; ++trial) {
        cv::Mat doubt = cv::Mat::zeros(src.size(), CV_8U);
        const cv::Point tl(rng.uniform(0, 120), rng.uniform(0, 90));
        cv::rectangle(doubt, cv::Rect(tl, cv::Size(rng.uniform(1, 40), rng.uniform(1, 30))), cv::Scalar(255), cv::FILLED);
        if (trial % 5 == 0) doubt.setTo(0);  // nothing covered: a one-pixel crop
        const MaskCrop crop = MaskCrop::of(doubt);
        EXPECT_EQ(crop.origin.x % 2, 0);
        EXPECT_EQ(crop.origin.y % 2, 0);
        EXPECT_EQ(cv::norm(crop.full(), doubt, cv::NORM_INF), 0.0);
        if (trial % 5 != 0) {
            EXPECT_LT(crop.mask.total(), doubt.total());
        }
        // A target turned, scaled and moved by a fraction of a pixel, so T p falls between pixels everywhere.
        const double a = rng.uniform(-0.6, 0.6), s = rng.uniform(0.8, 1.25);
        const cv::Point2d shift(rng.uniform(-9.0, 9.0), rng.uniform(-9.0, 9.0));
        std::vector<cv::Point2d> target;
        for (const auto& p : key)
            target.push_back(cv::Point2d(60, 55) + shift +
                             s * cv::Point2d(std::cos(a) * (p.x - 60) - std::sin(a) * (p.y - 55),
                                             std::sin(a) * (p.x - 60) + std::cos(a) * (p.y - 55)));
        const int ring = trial % 3;
        const ColouredPolygon full = affineColour(src, key, target, ring, 1.5, doubt, 0.25);
        const ColouredPolygon cropped = affineColourCropped(src, key, target, ring, 1.5, crop, 0.25);
        ASSERT_EQ(full.origin, cropped.origin);
        EXPECT_EQ(cv::norm(full.image, cropped.image, cv::NORM_INF), 0.0);
        EXPECT_EQ(cv::norm(full.weight, cropped.weight, cv::NORM_INF), 0.0);
        EXPECT_EQ(cv::norm(full.doubted, cropped.doubted, cv::NORM_INF), 0.0);
        EXPECT_EQ(full.weightSum, cropped.weightSum);
    }
}

// A doubt pixel exactly half way between two pixels rounds to the even one (cv::remap): the crop's even origin keeps
// that choice, where an odd origin would move it.
TEST(Pretrack, CroppedDoubtKeepsHalfWayRounding) {
    using namespace cv::ccap::detail;
    const cv::Mat src = textureImage({64, 48});
    cv::Mat doubt = cv::Mat::zeros(src.size(), CV_8U);
    doubt.at<uchar>(20, 31) = 255;  // odd column: the crop starts at column 30
    const MaskCrop crop = MaskCrop::of(doubt);
    EXPECT_EQ(crop.origin, cv::Point(30, 20));
    // The target shifted by half a pixel: T p = p + (0.5, 0) lands half way between columns everywhere.
    const std::vector<cv::Point2d> key{{10, 10}, {50, 10}, {50, 40}, {10, 40}};
    std::vector<cv::Point2d> target;
    for (const auto& p : key) target.push_back(p - cv::Point2d(0.5, 0));
    const ColouredPolygon full = affineColour(src, key, target, 0, 1.0, doubt, 0.25);
    const ColouredPolygon cropped = affineColourCropped(src, key, target, 0, 1.0, crop, 0.25);
    EXPECT_EQ(cv::norm(full.doubted, cropped.doubted, cv::NORM_INF), 0.0);
    // 30.5 rounds to 30 and 31.5 to 32: the odd column is never looked up through the full mask ...
    EXPECT_EQ(cv::countNonZero(full.doubted), 0);
    // ... but would be through a crop starting at it (-0.5 rounds to 0).
    MaskCrop odd;
    odd.fullSize = doubt.size();
    odd.origin = {31, 20};
    odd.mask = doubt(cv::Rect(31, 20, 1, 1)).clone();
    EXPECT_GT(cv::countNonZero(affineColourCropped(src, key, target, 0, 1.0, odd, 0.25).doubted), 0);
}

// TemplateMemo hands back keyTemplate's template for each pose and makes each (side, turn, squash) once.
TEST(Pretrack, TemplateMemoEqualsKeyTemplate) {
    using namespace cv::ccap::detail;
    const cv::Mat f0 = textureImage({120, 100}), f1 = f0.clone();
    SubseqData d;
    d.sub.firstKey = 1;
    d.sub.lastKey = 3;
    d.frames = {f0, f1, f0};
    d.pyramids = {{f0}, {f1}, {f0}};
    d.keyPolyA = {{{20, 20}, {80, 25}, {70, 80}, {25, 70}}};
    d.keyPolyB = {{{24, 22}, {84, 27}, {74, 82}, {29, 72}}};
    d.interp = {{}, {lerpPolygon(d.keyPolyA[0], d.keyPolyB[0], 0.5)}, {}};
    cv::Mat doubt = cv::Mat::zeros(f0.size(), CV_8U);
    doubt(cv::Rect(15, 15, 21, 31)).setTo(255);
    for (int k = 0; k < 2; ++k) d.doubt[size_t(k)] = {{MaskCrop::of(doubt)}};
    PretrackParams params;
    TemplateMemo memo(d, 0, 1, 0, 2, params);
    const Polygon& target = d.interp[1][0];
    for (int side = 0; side < 2; ++side)
        for (double theta : {0.0, 0.2, -0.2})
            for (double squash : {1.0, 1.1}) {
                const ColouredPolygon want = keyTemplate(d, side, 0, 0, posed(target, theta, vertexMean(target), squash, 0.3), 2, params);
                for (int again = 0; again < 2; ++again) {
                    const ColouredPolygon got = memo.get(side, theta, squash, 0.3);
                    ASSERT_EQ(got.origin, want.origin);
                    EXPECT_EQ(cv::norm(got.image, want.image, cv::NORM_INF), 0.0);
                    EXPECT_EQ(cv::norm(got.weight, want.weight, cv::NORM_INF), 0.0);
                    EXPECT_EQ(got.weightSum, want.weightSum);
                }
            }
    EXPECT_EQ(memo.size(), 12u);
}

TEST(Pretrack, PoseOntoRecoversATurnAndAShiftAndFitsANoisyCopy) {
    const detail::Polygon P = {{10, 20}, {40, 22}, {45, 60}, {12, 55}, {5, 38}};
    const double theta = 0.7;
    const cv::Point2d to(130.5, 77.25);
    const detail::Polygon Q = detail::posed(P, theta, to);
    const detail::Pose pose = detail::poseOnto(P, Q);
    EXPECT_NEAR(pose.theta, theta, 1e-12);
    EXPECT_NEAR(pose.c.x, to.x, 1e-12);
    EXPECT_NEAR(pose.c.y, to.y, 1e-12);
    EXPECT_EQ(pose.squash, 1.0);
    // Its pose puts P back on Q: the posed polygon is Q vertex for vertex.
    const detail::Polygon back = detail::posed(P, pose.theta, pose.c);
    for (size_t i = 0; i < P.size(); ++i) EXPECT_LT(dist(back[i], Q[i]), 1e-9);
    // Past a half turn the angle wraps into (-pi, pi].
    EXPECT_NEAR(detail::poseOnto(P, detail::posed(P, 3.5, to)).theta, 3.5 - 2 * CV_PI, 1e-12);
    // A copy whose vertices are nudged (a point tracker's small misses): the least-squares turn, not any one vertex's.
    detail::Polygon nudged = Q;
    nudged[0] += cv::Point2d(1.5, -1.0);
    nudged[2] += cv::Point2d(-1.0, 0.5);
    const detail::Pose fit = detail::poseOnto(P, nudged);
    EXPECT_NEAR(fit.theta, theta, 0.05);
    EXPECT_LT(dist(fit.c, vertexMean(nudged)), 1e-12);
    double sumFit = 0, sumTrue = 0;
    const detail::Polygon a = detail::posed(P, fit.theta, fit.c), b = detail::posed(P, theta, fit.c);
    for (size_t i = 0; i < P.size(); ++i) {
        sumFit += std::pow(dist(a[i], nudged[i]), 2);
        sumTrue += std::pow(dist(b[i], nudged[i]), 2);
    }
    EXPECT_LE(sumFit, sumTrue + 1e-12);  // least squares: no worse than the true turn
}

TEST(Pretrack, PointTracksThatAgreeHoldALegThePoseSearchLosesToALookAlike) {
    // ../shared/realmotion/acrobatics (a tuning shot of docs/benchmarks.md): from frame 1007 on the pose search
    // takes a place 70-135 px off for the right leg, whose key colouring matches it better than the leg where it
    // is; the Lucas-Kanade tracks of its points from both keys agree on the leg to 1-4 px. Measured: with
    // flow_candidates off the leg's centre is within 5 px on 1 of the 14 frames, with them on 14.
    namespace fs = std::filesystem;
    const fs::path dir = fs::path(CCAP_SHARED_DIR) / "realmotion" / "acrobatics";
    if (!fs::exists(dir / "rig.json")) GTEST_SKIP() << "no " << dir;
    const RigLabels labels = readRigFile((dir / "rig.json").string());
    const std::string plates = resolveRelativeTo(labels.path, labels.plates);
    const PlateSequence seq(plates, labels.firstFrame, labels.lastFrame);
    const Shot shot = makeShot(labels, plates, seq.size());
    const Centres c = pretrackShot(shot, [&](int f) { return seq.readWorking(f); }, PretrackParams{});
    std::ifstream in(dir / "truth.json");
    const nlohmann::json truth = nlohmann::json::parse(in);
    int leg = -1;
    for (int j = 0; j < shot.rig.numParts(); ++j)
        if (shot.rig.parts()[size_t(j)].name == "right_leg_outlines") leg = j;
    ASSERT_GE(leg, 0);
    int within5 = 0, frames = 0;
    for (const auto& t : truth.at("per_frame")) {
        const auto it = c.frames.find(t.at("frame").get<int>());
        if (it == c.frames.end()) continue;  // a key
        const auto& xy = t.at("part_centers").at("right_leg_outlines");
        within5 += dist(it->second[size_t(leg)].xy, {xy.at(0).get<double>(), xy.at(1).get<double>()}) <= 5.0;
        ++frames;
    }
    EXPECT_EQ(frames, 14);
    EXPECT_GE(within5, 12) << "of " << frames;
}

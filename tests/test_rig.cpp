#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "support.hpp"

using namespace cv::ccap;

namespace {
void expectInputError(const std::function<void()>& fn, const std::string& fragment) {
    try {
        fn();
        FAIL() << "expected InputError containing '" << fragment << "'";
    } catch (const InputError& e) {
        EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
        EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << "message must be one line";
    }
}
}  // namespace

TEST(Rig, SegmentsCountSharedEdgesOnce) {
    const Rig rig = ccap_test::twoPartRig();
    // body: 0-1 1-2 2-3 3-0; arm: 1-4 4-2 and 2-1 (shared with body).
    ASSERT_EQ(rig.segments().size(), 6u);
    int shared = 0;
    for (const auto& s : rig.segments()) shared += s.parts.size() == 2 ? 1 : 0;
    EXPECT_EQ(shared, 1);
    EXPECT_EQ(rig.segments()[1].a, 1);
    EXPECT_EQ(rig.segments()[1].b, 2);
    EXPECT_EQ(rig.segments()[1].parts, (std::vector<int>{0, 1}));
}

TEST(Rig, CurvatureNeighboursFollowTheFirstPartContainingThePoint) {
    const Rig rig = ccap_test::twoPartRig();
    const auto& n = rig.curvatureNeighbours();
    EXPECT_EQ(n[0], (std::array<int, 2>{3, 1}));
    EXPECT_EQ(n[1], (std::array<int, 2>{0, 2}));  // joint: from "body", listed first
    EXPECT_EQ(n[2], (std::array<int, 2>{1, 3}));
    EXPECT_EQ(n[4], (std::array<int, 2>{1, 2}));  // only in "arm"
}

TEST(Rig, RefusesBadTopology) {
    expectInputError([] { Rig({"a", "b"}, {{"p", {0, 1}}}); }, "at least 3");
    expectInputError([] { Rig({"a", "b", "c"}, {{"p", {0, 1, 1}}}); }, "repeats");
    expectInputError([] { Rig({"a", "b", "c"}, {{"p", {0, 1, 3}}}); }, "out of range");
    expectInputError([] { Rig({"a", "b", "c"}, {{"p", {0, 1, -1}}}); }, "/parts/0/points/2");
    expectInputError([] { Rig({"a", "b", "c", "d"}, {{"p", {0, 1, 2}}}); }, "belongs to no part");
    expectInputError([] { Rig({"a", "b", "c"}, {{"p", {0, 1, 2}}, {"p", {2, 1, 0}}}); }, "used twice");
}

TEST(Rig, RefusesBadPositions) {
    const Rig rig = ccap_test::twoPartRig();
    Positions xy = ccap_test::twoPartPositions();
    EXPECT_NO_THROW(rig.validatePositions(xy, "f", "/positions/1"));
    Positions shortList(xy.begin(), xy.end() - 1);
    expectInputError([&] { rig.validatePositions(shortList, "f", "w"); }, "has 4 positions");
    Positions nan = xy;
    nan[2].x = std::numeric_limits<double>::quiet_NaN();
    expectInputError([&] { rig.validatePositions(nan, "f", "w"); }, "non-finite");
    Positions inf = xy;
    inf[3].y = std::numeric_limits<double>::infinity();
    expectInputError([&] { rig.validatePositions(inf, "f", "w"); }, "point 3 (bl)");
    Positions flat = xy;
    flat[4] = (flat[1] + flat[2]) * 0.5;  // the arm triangle collapses onto its base
    expectInputError([&] { rig.validatePositions(flat, "f", "w"); }, "zero area");
    Positions bowtie = xy;
    std::swap(bowtie[2], bowtie[3]);  // body becomes a bow tie (made asymmetric so its area is not zero)
    bowtie[3].x += 10;
    expectInputError([&] { rig.validatePositions(bowtie, "f", "w"); }, "intersects itself");
}

TEST(Rig, PolygonGeometry) {
    const std::vector<cv::Point2d> square = {{0, 0}, {4, 0}, {4, 3}, {0, 3}};
    EXPECT_DOUBLE_EQ(signedArea(square), 12.0);
    const std::vector<cv::Point2d> reversed(square.rbegin(), square.rend());
    EXPECT_DOUBLE_EQ(signedArea(reversed), -12.0);
    EXPECT_EQ(vertexMean(square), cv::Point2d(2, 1.5));
    EXPECT_FALSE(selfIntersects(square));
    EXPECT_TRUE(selfIntersects({{0, 0}, {4, 3}, {4, 0}, {0, 3}}));
    // A non-convex (L-shaped) polygon is fine.
    EXPECT_FALSE(selfIntersects({{0, 0}, {4, 0}, {4, 1}, {1, 1}, {1, 4}, {0, 4}}));
}

#include <gtest/gtest.h>

#include "support.hpp"

using namespace cv::ccap;

namespace {
RigLabels labels(std::vector<int> keys, int first = 1, int last = 9) {
    RigLabels l;
    l.rig = ccap_test::twoPartRig();
    l.path = "rig.json";
    l.plates = "p.####.png";
    l.firstFrame = first;
    l.lastFrame = last;
    l.keys = std::move(keys);
    l.positions[l.keys.front()] = ccap_test::twoPartPositions();
    return l;
}

std::string errorOf(const RigLabels& l) {
    try {
        makeShot(l, "/abs/p.####.png", {100, 100});
    } catch (const InputError& e) {
        return e.what();
    }
    return "";
}
}  // namespace

TEST(Shot, SubsequencesAreDelimitedByKeys) {
    RigLabels l = labels({1, 4, 9});
    const Shot shot = makeShot(l, "/abs/p.####.png", {100, 100});
    const auto subs = shot.subsequences();
    ASSERT_EQ(subs.size(), 2u);
    EXPECT_EQ(subs[0].firstKey, 1);
    EXPECT_EQ(subs[0].lastKey, 4);
    EXPECT_EQ(subs[1].firstKey, 4);
    EXPECT_EQ(subs[1].lastKey, 9);
    EXPECT_EQ(shot.subsequenceOf(4).index, 1);
    EXPECT_EQ(shot.subsequenceOf(3).index, 0);
    EXPECT_EQ(shot.subsequenceOf(9).index, 1);
    EXPECT_TRUE(subs[1].isIntermediate(5));
    EXPECT_FALSE(subs[1].isIntermediate(9));
}

TEST(Shot, MissingKeyCopiesThePreviousKey) {
    RigLabels l = labels({1, 4, 9});
    l.positions[9] = ccap_test::twoPartPositions(10, 0);
    const Shot shot = makeShot(l, "/abs/p.####.png", {100, 100});
    EXPECT_EQ(shot.keyPositions.at(4), shot.keyPositions.at(1));
    EXPECT_EQ(shot.keyPositions.at(9)[0], cv::Point2d(40, 30));
}

TEST(Shot, InterpolatesLinearlyBetweenKeys) {
    RigLabels l = labels({1, 9});
    l.positions[9] = ccap_test::twoPartPositions(16, -8);
    const Shot shot = makeShot(l, "/abs/p.####.png", {100, 100});
    const Positions mid = shot.interpolate(5);
    EXPECT_NEAR(mid[0].x, 38, 1e-12);
    EXPECT_NEAR(mid[0].y, 26, 1e-12);
    EXPECT_EQ(shot.interpolate(9), shot.keyPositions.at(9));
}

TEST(Shot, RefusesBadKeys) {
    EXPECT_NE(errorOf(labels({1, 12})).find("outside the frame range"), std::string::npos);
    EXPECT_NE(errorOf(labels({2, 9})).find("must include the first frame 1"), std::string::npos);
    EXPECT_NE(errorOf(labels({1, 8})).find("must include the last frame 9"), std::string::npos);
    EXPECT_NE(errorOf(labels({1, 5, 5, 9})).find("sorted and distinct"), std::string::npos);
    EXPECT_NE(errorOf(labels({1})).find("at least two key frames"), std::string::npos);
    RigLabels noFirst = labels({1, 9});
    noFirst.positions.clear();
    noFirst.positions[9] = ccap_test::twoPartPositions();
    EXPECT_NE(errorOf(noFirst).find("first key frame 1 has no positions"), std::string::npos);
    RigLabels notKey = labels({1, 9});
    notKey.positions[5] = ccap_test::twoPartPositions();
    EXPECT_NE(errorOf(notKey).find("/positions/5"), std::string::npos);
    RigLabels wrongCount = labels({1, 9});
    wrongCount.positions[9] = Positions(3, cv::Point2d(1, 1));
    EXPECT_NE(errorOf(wrongCount).find("has 3 positions"), std::string::npos);
}

TEST(Shot, LayersAreOptionalAndAKeyLeftOutTakesTheKeyBefore) {
    EXPECT_TRUE(makeShot(labels({1, 4, 9}), "/abs/p.####.png", {100, 100}).keyLayers.empty());
    RigLabels l = labels({1, 4, 9});
    l.layers[1] = {0, 1};
    l.layers[9] = {1, 0};
    const Shot shot = makeShot(l, "/abs/p.####.png", {100, 100});
    ASSERT_EQ(shot.keyLayers.size(), 3u);
    EXPECT_EQ(shot.keyLayers.at(4), (std::vector<int>{0, 1}));
    EXPECT_EQ(shot.keyLayers.at(9), (std::vector<int>{1, 0}));
}

TEST(Shot, RefusesBadLayers) {
    RigLabels wrongCount = labels({1, 9});
    wrongCount.layers[1] = {0, 1, 2};
    const std::string count = errorOf(wrongCount);
    EXPECT_NE(count.find("/layers/1"), std::string::npos) << count;
    EXPECT_NE(count.find("has 3 layers; the rig has 2 parts"), std::string::npos) << count;
    RigLabels notKey = labels({1, 9});
    notKey.layers[1] = {0, 1};
    notKey.layers[5] = {0, 1};
    EXPECT_NE(errorOf(notKey).find("/layers/5"), std::string::npos);
    RigLabels noFirst = labels({1, 9});
    noFirst.layers[9] = {0, 1};
    EXPECT_NE(errorOf(noFirst).find("first key frame 1 has no layers"), std::string::npos);
}

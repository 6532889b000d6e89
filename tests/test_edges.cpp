#include <gtest/gtest.h>

#include <cmath>

#include <opencv2/ccap/edges.hpp>
#include <opencv2/ccap/error.hpp>
#include <opencv2/imgproc.hpp>

#include "support.hpp"

using namespace cv::ccap;

namespace {
cv::Mat bruteL1(const cv::Mat& edges) {
    cv::Mat d(edges.size(), CV_32F);
    for (int y = 0; y < edges.rows; ++y)
        for (int x = 0; x < edges.cols; ++x) {
            int best = edges.cols + edges.rows;
            for (int v = 0; v < edges.rows; ++v)
                for (int u = 0; u < edges.cols; ++u)
                    if (edges.at<uchar>(v, u)) best = std::min(best, std::abs(u - x) + std::abs(v - y));
            d.at<float>(y, x) = float(best);
        }
    return d;
}
}  // namespace

TEST(Edges, L1FieldEqualsHandComputed) {
    // Edge pixels at (1, 1) and (4, 2) of a 6x4 image.
    cv::Mat e = cv::Mat::zeros(4, 6, CV_8U);
    e.at<uchar>(1, 1) = 255;
    e.at<uchar>(2, 4) = 255;
    const float expected[4][6] = {{2, 1, 2, 3, 2, 3},
                                  {1, 0, 1, 2, 1, 2},
                                  {2, 1, 2, 1, 0, 1},
                                  {3, 2, 3, 2, 1, 2}};
    const cv::Mat d = l1DistanceField(e);
    ASSERT_EQ(d.type(), CV_32FC1);
    for (int y = 0; y < 4; ++y)
        for (int x = 0; x < 6; ++x) EXPECT_EQ(d.at<float>(y, x), expected[y][x]) << x << "," << y;
}

TEST(Edges, L1FieldIsExactCityBlockOnRandomEdges) {
    cv::RNG rng(7);
    for (int trial = 0; trial < 3; ++trial) {
        cv::Mat e = cv::Mat::zeros(37, 53, CV_8U);
        for (int i = 0; i < 5 + trial * 10; ++i) e.at<uchar>(rng.uniform(0, 37), rng.uniform(0, 53)) = 255;
        cv::line(e, {3, 30}, {40, 5}, cv::Scalar(255));  // a diagonal line: where chamfer L2 masks would differ
        EXPECT_EQ(cv::norm(l1DistanceField(e), bruteL1(e), cv::NORM_INF), 0.0);
    }
}

TEST(Edges, NoEdgeGivesFarCornerDistance) {
    const cv::Mat d = l1DistanceField(cv::Mat::zeros(10, 20, CV_8U));
    EXPECT_EQ(cv::norm(d - 28.0, cv::NORM_INF), 0.0);
}

TEST(Edges, PaperDistanceEq12) {
    cv::Mat e = cv::Mat::zeros(5, 5, CV_8U);
    e.at<uchar>(2, 2) = 255;
    const cv::Mat d = l1DistanceField(e);
    // On pixels it is D itself.
    for (int y = 0; y < 5; ++y)
        for (int x = 0; x < 5; ++x) EXPECT_DOUBLE_EQ(paperDistance(d, x, y), d.at<float>(y, x));
    // (2.25, 2.5): min{D(2,2)+.25+.5, D(3,2)+.75+.5, D(2,3)+.25+.5, D(3,3)+.75+.5} = 0.75.
    EXPECT_DOUBLE_EQ(paperDistance(d, 2.25, 2.5), 0.75);
    // (0.5, 0.5): D(0,0)=4, D(1,0)=3, D(0,1)=3, D(1,1)=2 -> min{5, 4, 4, 3} = 3.
    EXPECT_DOUBLE_EQ(paperDistance(d, 0.5, 0.5), 3.0);
    // Outside: clamped to the border plus the penalty per pixel outside.
    EXPECT_DOUBLE_EQ(paperDistance(d, -2.0, 2.0, 1.0), d.at<float>(2, 0) + 2.0);
    EXPECT_DOUBLE_EQ(paperDistance(d, 2.0, 7.5, 3.0), d.at<float>(4, 2) + 3.0 * 3.5);
    // Right and bottom borders use the last column and row.
    EXPECT_DOUBLE_EQ(paperDistance(d, 4.0, 4.0), d.at<float>(4, 4));
    // One-pixel-wide fields work.
    const cv::Mat col = l1DistanceField(cv::Mat(4, 1, CV_8U, cv::Scalar(255)));
    EXPECT_DOUBLE_EQ(paperDistance(col, 0.0, 1.5), 0.5);  // half a pixel from the nearest pixel centre
}

TEST(Edges, CannyFindsInkOutlineWithEveryPrefilter) {
    cv::Mat img(120, 160, CV_8UC3, cv::Scalar(230, 235, 240));
    std::vector<cv::Point> poly{{40, 30}, {120, 35}, {110, 90}, {50, 85}};
    cv::fillPoly(img, std::vector<std::vector<cv::Point>>{poly}, cv::Scalar(60, 140, 220));
    cv::polylines(img, std::vector<std::vector<cv::Point>>{poly}, true, cv::Scalar(20, 20, 20), 2);
    for (Prefilter p : {Prefilter::MeanShift, Prefilter::MeanShiftPyramid, Prefilter::Bilateral, Prefilter::None}) {
        EXPECT_EQ(parsePrefilter(prefilterName(p)), p);
        EdgeParams ep;
        ep.prefilter = p;
        const cv::Mat edges = detectEdges(img, ep);
        ASSERT_EQ(edges.type(), CV_8UC1);
        const cv::Mat d = l1DistanceField(edges);
        // The outline is found: every vertex is within 3 px of an edge; the far corner and the
        // middle of the fill are not on edges.
        for (const auto& v : poly) EXPECT_LE(d.at<float>(v.y, v.x), 3.0f) << prefilterName(p);
        EXPECT_GT(d.at<float>(5, 5), 10.0f) << prefilterName(p);
        EXPECT_GT(d.at<float>(60, 80), 10.0f) << prefilterName(p);
    }
    EXPECT_THROW(parsePrefilter("median"), InputError);
}

TEST(Edges, DistanceFieldFileRoundTripAndChecks) {
    ccap_test::ScratchDir dir("edges_io");
    cv::Mat e = cv::Mat::zeros(30, 40, CV_8U);
    cv::rectangle(e, {5, 5}, {30, 20}, cv::Scalar(255));
    const cv::Mat d = l1DistanceField(e);
    EXPECT_EQ(distanceFieldPath(dir.path(), 7), dir / "distance.0007.exr");
    EXPECT_EQ(edgeMapPath(dir.path(), 1012), dir / "edges.1012.png");
    ImageMetadata meta = edgeParamsMetadata(EdgeParams{});
    meta["ccap:plate"] = "plates/shot.0007.png";
    writeDistanceField(distanceFieldPath(dir.path(), 7), d, meta);
    const cv::Mat back = readDistanceField(distanceFieldPath(dir.path(), 7), d.size());
    EXPECT_EQ(cv::norm(back, d, cv::NORM_INF), 0.0);
    std::vector<std::string> names;
    ImageMetadata got;
    readImageFloat(distanceFieldPath(dir.path(), 7), &names, &got);
    EXPECT_EQ(names, std::vector<std::string>{"D"});
    EXPECT_EQ(got["ccap:plate"], "plates/shot.0007.png");
    EXPECT_EQ(got["ccap:prefilter"], "meanshift");
    EXPECT_EQ(got["ccap:distance"], "L1");

    EXPECT_THROW(readDistanceField(distanceFieldPath(dir.path(), 8), d.size()), InputError);  // missing
    EXPECT_THROW(readDistanceField(distanceFieldPath(dir.path(), 7), {41, 30}), InputError); // wrong size
    cv::Mat three(30, 40, CV_32FC3, cv::Scalar(1, 2, 3));
    writeImageAtomic(dir / "three.exr", three);
    EXPECT_THROW(readDistanceField(dir / "three.exr", {40, 30}), InputError);
}

// A drawn toy character for the pretrack tests: flat-coloured, striped parts with ink outlines.
#ifndef CCAP_TESTS_SUPPORT_PRETRACK_HPP
#define CCAP_TESTS_SUPPORT_PRETRACK_HPP

#include <cmath>
#include <vector>

#include <opencv2/ccap.hpp>
#include <opencv2/imgproc.hpp>

namespace ccap_test {

//! Body (quad 0-1-2-3), arm (quad 1-4-5-2 sharing the body's right edge), head (triangle 0-6-1).
inline cv::ccap::Rig toyRig() {
    return cv::ccap::Rig({"b0", "b1", "b2", "b3", "hand_top", "hand_bottom", "head_top"},
                         {{"body", {0, 1, 2, 3}}, {"arm", {1, 4, 5, 2}}, {"head", {0, 6, 1}}}, "toy");
}

//! Toy positions with the body's top-left corner at @p at and the arm raised by @p armLift px.
inline cv::ccap::Positions toyPositions(cv::Point2d at, double armLift = 0) {
    const cv::Point2d o = at;
    return {o,
            o + cv::Point2d(40, 0),
            o + cv::Point2d(44, 50),
            o + cv::Point2d(-4, 52),
            o + cv::Point2d(80, 8 - armLift),
            o + cv::Point2d(78, 26 - armLift),
            o + cv::Point2d(20, -30)};
}

//! Paper with a soft pattern (so the background is not flat), then the parts in rig order.
inline cv::Mat drawToy(cv::Size size, const cv::ccap::Rig& rig, const cv::ccap::Positions& xy) {
    cv::Mat img(size, CV_8UC3);
    for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x) {
            const double v = 200 + 20 * std::sin(x * 0.05) * std::cos(y * 0.07);
            img.at<cv::Vec3b>(y, x) = cv::Vec3b(cv::saturate_cast<uchar>(v), cv::saturate_cast<uchar>(v + 10),
                                                cv::saturate_cast<uchar>(v + 20));
        }
    const cv::Scalar fills[] = {{60, 140, 220}, {200, 120, 60}, {90, 200, 120}, {150, 60, 160}};
    for (int j = 0; j < rig.numParts(); ++j) {
        std::vector<cv::Point> pts;
        for (const auto& p : cv::ccap::partPolygon(rig.parts()[size_t(j)], xy))
            pts.emplace_back(int(std::lround(p.x * 16)), int(std::lround(p.y * 16)));
        const std::vector<std::vector<cv::Point>> polys{pts};
        cv::Mat partMask = cv::Mat::zeros(size, CV_8U);
        cv::fillPoly(partMask, polys, cv::Scalar(255), cv::LINE_8, 4);
        cv::Mat fill(size, CV_8UC3, fills[j % 4]);
        // Stripes fixed to the part (they move with it) so the fill has texture.
        const cv::Point2d c = cv::ccap::vertexMean(cv::ccap::partPolygon(rig.parts()[size_t(j)], xy));
        for (int y = 0; y < size.height; ++y)
            for (int x = 0; x < size.width; ++x)
                if (int(std::floor((x - c.x + 1000.25) / 6.0)) % 2 == 0) fill.at<cv::Vec3b>(y, x) *= 0.75;
        fill.copyTo(img, partMask);
        cv::polylines(img, polys, true, cv::Scalar(25, 25, 25), 2, cv::LINE_AA, 4);
    }
    return img;
}

//! A shot of the toy (keys first and last) without files: for pretrackShot with an in-memory loader.
inline cv::ccap::Shot toyShot(cv::Size size, int first, int last, const cv::ccap::Positions& a, const cv::ccap::Positions& b) {
    cv::ccap::Shot s;
    s.rig = toyRig();
    s.firstFrame = first;
    s.lastFrame = last;
    s.keys = {first, last};
    s.keyPositions[first] = a;
    s.keyPositions[last] = b;
    s.imageSize = size;
    return s;
}

}  // namespace ccap_test

#endif

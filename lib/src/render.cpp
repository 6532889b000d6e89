#include <opencv2/ccap/render.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <opencv2/imgproc.hpp>

namespace cv {
namespace ccap {

namespace {
// cv::line and friends take fixed-point coordinates; 4 fractional bits keep sub-pixel placement.
constexpr int kShift = 4;
constexpr double kScale = 1 << kShift;
cv::Point fixedPoint(cv::Point2d p) {
    return {static_cast<int>(std::lround(p.x * kScale)), static_cast<int>(std::lround(p.y * kScale))};
}
int thickness(double width) { return std::max(1, static_cast<int>(std::lround(width))); }
}  // namespace

cv::Scalar partColour(int index) {
    // Golden-angle hue steps keep neighbouring indices far apart on the colour wheel.
    const double hue = std::fmod(index * 137.50776405, 360.0);
    cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(hue / 2.0, 200 + (index % 2) * 55, 255));
    cv::Mat bgr;
    cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
    const cv::Vec3b c = bgr.at<cv::Vec3b>(0, 0);
    return cv::Scalar(c[0], c[1], c[2]);
}

double styleLineWidth(const cv::Mat& canvas, const OverlayStyle& style) {
    return style.lineWidth > 0 ? style.lineWidth : std::max(1.0, canvas.rows / 270.0);
}

double styleFontScale(const cv::Mat& canvas, const OverlayStyle& style) {
    return style.fontScale > 0 ? style.fontScale : std::max(0.35, canvas.rows / 1080.0 * 0.9);
}

void drawPolyline(cv::Mat& canvas, const std::vector<cv::Point2d>& pts, bool closed, const cv::Scalar& colour,
                  double width) {
    if (pts.size() < 2) return;
    std::vector<cv::Point> fixed;
    fixed.reserve(pts.size());
    for (const auto& p : pts) fixed.push_back(fixedPoint(p));
    cv::polylines(canvas, fixed, closed, colour, thickness(width), cv::LINE_AA, kShift);
}

void drawMarker(cv::Mat& canvas, cv::Point2d at, Marker marker, const cv::Scalar& colour, double size, double width) {
    const int t = thickness(width);
    const cv::Point c = fixedPoint(at);
    const int r = static_cast<int>(std::lround(size * kScale));
    switch (marker) {
        case Marker::Dot: cv::circle(canvas, c, r, colour, cv::FILLED, cv::LINE_AA, kShift); break;
        case Marker::Circle: cv::circle(canvas, c, r, colour, t, cv::LINE_AA, kShift); break;
        case Marker::Cross:
            cv::line(canvas, c + cv::Point(-r, -r), c + cv::Point(r, r), colour, t, cv::LINE_AA, kShift);
            cv::line(canvas, c + cv::Point(-r, r), c + cv::Point(r, -r), colour, t, cv::LINE_AA, kShift);
            break;
        case Marker::Square:
            cv::rectangle(canvas, c + cv::Point(-r, -r), c + cv::Point(r, r), colour, t, cv::LINE_AA, kShift);
            break;
        case Marker::Diamond: {
            std::vector<cv::Point> d = {c + cv::Point(0, -r), c + cv::Point(r, 0), c + cv::Point(0, r), c + cv::Point(-r, 0)};
            cv::polylines(canvas, d, true, colour, t, cv::LINE_AA, kShift);
            break;
        }
    }
}

void drawLabel(cv::Mat& canvas, const std::string& text, cv::Point2d at, const cv::Scalar& colour, double scale) {
    const cv::Point org(static_cast<int>(std::lround(at.x)), static_cast<int>(std::lround(at.y)));
    const int t = std::max(1, static_cast<int>(std::lround(scale * 1.6)));
    cv::putText(canvas, text, org, cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(0, 0, 0), t + 2, cv::LINE_AA);
    cv::putText(canvas, text, org, cv::FONT_HERSHEY_SIMPLEX, scale, colour, t, cv::LINE_AA);
}

void drawTitle(cv::Mat& canvas, const std::string& text) {
    const double scale = styleFontScale(canvas, {}) * 1.1;
    int baseline = 0;
    const cv::Size size = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &baseline);
    const int h = size.height + baseline + 8;
    cv::Mat band = canvas(cv::Rect(0, 0, canvas.cols, std::min(h, canvas.rows)));
    band *= 0.35;
    drawLabel(canvas, text, cv::Point2d(6, size.height + 4), cv::Scalar(255, 255, 255), scale);
}

void drawRig(cv::Mat& canvas, const Rig& rig, const Positions& xy, const OverlayStyle& style) {
    const double w = styleLineWidth(canvas, style);
    const double font = styleFontScale(canvas, style);
    for (int p = 0; p < rig.numParts(); ++p)
        drawPolyline(canvas, partPolygon(rig.parts()[p], xy), true, partColour(p), w);
    for (int i = 0; i < rig.numPoints(); ++i) {
        drawMarker(canvas, xy[i], Marker::Dot, cv::Scalar(255, 255, 255), w * 1.5, w);
        if (style.pointIndices)
            drawLabel(canvas, std::to_string(i), xy[i] + cv::Point2d(w * 2, -w * 2), cv::Scalar(255, 255, 255), font * 0.8);
    }
    if (style.partNames)
        for (int p = 0; p < rig.numParts(); ++p) {
            const cv::Point2d c = vertexMean(partPolygon(rig.parts()[p], xy));
            drawLabel(canvas, rig.parts()[p].name, c, partColour(p), font);
        }
}

cv::Mat contactSheet(const std::vector<cv::Mat>& images, const std::vector<std::string>& captions, int columns,
                     int thumbWidth) {
    CV_Assert(!images.empty() && columns > 0 && thumbWidth > 0);
    const cv::Size src = images.front().size();
    const int thumbHeight = std::max(1, static_cast<int>(std::lround(double(thumbWidth) * src.height / src.width)));
    const int captionHeight = 22, gap = 4;
    const int cols = std::min(columns, static_cast<int>(images.size()));
    const int rows = static_cast<int>((images.size() + cols - 1) / cols);
    cv::Mat sheet(rows * (thumbHeight + captionHeight + gap) + gap, cols * (thumbWidth + gap) + gap, CV_8UC3,
                  cv::Scalar(40, 40, 40));
    for (size_t i = 0; i < images.size(); ++i) {
        const int r = static_cast<int>(i) / cols, c = static_cast<int>(i) % cols;
        const int x = gap + c * (thumbWidth + gap), y = gap + r * (thumbHeight + captionHeight + gap);
        cv::Mat thumb, colour = images[i];
        if (colour.channels() == 1) cv::cvtColor(colour, colour, cv::COLOR_GRAY2BGR);
        cv::resize(colour, thumb, cv::Size(thumbWidth, thumbHeight), 0, 0, cv::INTER_AREA);
        thumb.copyTo(sheet(cv::Rect(x, y, thumbWidth, thumbHeight)));
        if (i < captions.size())
            drawLabel(sheet, captions[i], cv::Point2d(x + 2, y + thumbHeight + captionHeight - 6), cv::Scalar(255, 255, 255),
                      0.45);
    }
    return sheet;
}

std::string framePngPath(const std::string& dir, const std::string& stem, int frame) {
    char name[64];
    std::snprintf(name, sizeof name, "%s.%04d.png", stem.c_str(), frame);
    return (dir.empty() ? std::string() : dir + "/") + name;
}

}  // namespace ccap
}  // namespace cv

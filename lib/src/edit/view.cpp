// The editor's viewport: zoom and pan over the plate, between a status line and the timeline.
#include <opencv2/ccap/edit.hpp>

#include <algorithm>

#include <opencv2/imgproc.hpp>

namespace cv {
namespace ccap {

EditView::EditView(cv::Size plate, cv::Size canvas) : plate_(plate), canvas_(canvas) { fit(); }

cv::Rect EditView::plateArea() const {
    return {0, kStatusHeight, canvas_.width, std::max(1, canvas_.height - kStatusHeight - kTimelineHeight)};
}

cv::Rect EditView::timelineArea() const {
    return {0, canvas_.height - kTimelineHeight, canvas_.width, kTimelineHeight};
}

void EditView::fit() {
    const cv::Rect area = plateArea();
    zoom_ = std::min(static_cast<double>(area.width) / plate_.width, static_cast<double>(area.height) / plate_.height);
    // Pixel centres at integers: image x maps to offset + zoom * (x + 0.5) - 0.5 on screen.
    offset_ = {(area.width - zoom_ * plate_.width) / 2.0, (area.height - zoom_ * plate_.height) / 2.0};
}

void EditView::zoomAt(cv::Point2d screen, double factor) {
    const cv::Point2d image = toImage(screen);
    zoom_ = std::clamp(zoom_ * factor, 0.05, 64.0);
    const cv::Point2d moved = toScreen(image);
    offset_ += screen - moved;
}

void EditView::pan(cv::Point2d screenDelta) { offset_ += screenDelta; }

cv::Point2d EditView::toImage(cv::Point2d screen) const {
    const cv::Rect area = plateArea();
    return {(screen.x - area.x - offset_.x + 0.5) / zoom_ - 0.5, (screen.y - area.y - offset_.y + 0.5) / zoom_ - 0.5};
}

cv::Point2d EditView::toScreen(cv::Point2d image) const {
    const cv::Rect area = plateArea();
    return {area.x + offset_.x + zoom_ * (image.x + 0.5) - 0.5, area.y + offset_.y + zoom_ * (image.y + 0.5) - 0.5};
}

int EditView::shrinkLevel() const {
    int level = 0;
    while (zoom_ * (1 << (level + 1)) <= 1.0 && level < 6) ++level;
    return level;
}

cv::Mat EditView::viewOf(const cv::Mat& image, double imageScale) const {
    if (imageScale == 1.0 && shrinkLevel() > 0) {
        // Shrinking a lot: area averaging first so the view does not alias (callers that draw often
        // keep the shrunk plates: EditController does).
        const double s = 1.0 / (1 << shrinkLevel());
        cv::Mat small;
        cv::resize(image, small, cv::Size(), s, s, cv::INTER_AREA);
        return viewOf(small, s);
    }
    const cv::Rect area = plateArea();
    // One warp of the visible region: a 4K plate costs the window's pixels, not the plate's. Pixel
    // centres compose: plate x = (xs + 0.5) / imageScale - 0.5 for a pixel xs of @p image.
    const double z = zoom_ / imageScale;
    const cv::Matx23d m(z, 0, offset_.x + 0.5 * z - 0.5, 0, z, offset_.y + 0.5 * z - 0.5);
    cv::Mat out;
    const int interpolation = zoom_ >= 2 ? cv::INTER_NEAREST : cv::INTER_LINEAR;
    cv::warpAffine(image, out, m, area.size(), interpolation, cv::BORDER_CONSTANT, cv::Scalar(32, 32, 32));
    return out;
}

}  // namespace ccap
}  // namespace cv

// A float image read by pixel or by ceres' Catmull-Rom bicubic that may hold only a window of
// itself (the samplers of energy.hpp and flow.hpp). Private to lib/src/.
#ifndef CCAP_SRC_WINDOWED_GRID_HPP
#define CCAP_SRC_WINDOWED_GRID_HPP

#include <algorithm>
#include <cmath>
#include <functional>
#include <memory>
#include <mutex>

#include <ceres/cubic_interpolation.h>
#include <opencv2/core.hpp>

namespace cv {
namespace ccap {
namespace detail {

/** N-channel float pixels, all of an image or only a window of it. A read that needs a pixel outside
the window (after the border clamping the whole image would apply) builds the whole image once,
with the function given, and reads that: every read returns exactly what the whole image gives,
while reads that stay inside the window cost only the window's memory. */
template <int N>
class WindowedGrid {
public:
    using Grid = ceres::Grid2D<float, N>;
    using Cubic = ceres::BiCubicInterpolator<Grid>;

    //! All of @p image (CV_32FC(N)).
    explicit WindowedGrid(const cv::Mat& image) : WindowedGrid(image, cv::Rect(0, 0, image.cols, image.rows), {}) {}

    /** Only @p window (clipped to the image) of @p image; @p whole must return @p image again (the
    same values), and is called at most once, when a read first leaves the window. */
    WindowedGrid(const cv::Mat& image, cv::Rect window, std::function<cv::Mat()> whole)
        : rows_(image.rows), cols_(image.cols), window_(window & cv::Rect(0, 0, image.cols, image.rows)) {
        CV_Assert(image.type() == CV_MAKETYPE(CV_32F, N) && image.cols >= 2 && image.rows >= 2);
        if (window_.width < 2 || window_.height < 2) window_ = cv::Rect(0, 0, cols_, rows_);
        const bool all = window_ == cv::Rect(0, 0, cols_, rows_);
        // A window is copied out, so the image it came from can be released.
        data_ = all ? (image.isContinuous() ? image : image.clone()) : image(window_).clone();
        if (!all) rebuild_ = std::move(whole);
        CV_Assert(all || rebuild_);
        grid_ = std::make_unique<Grid>(data_.ptr<float>(), window_.y, window_.y + window_.height, window_.x,
                                       window_.x + window_.width);
        cubic_ = std::make_unique<Cubic>(*grid_);
    }

    int rows() const { return rows_; }
    int cols() const { return cols_; }
    //! Whether only the window is held (the whole image has not been needed).
    bool windowOnly() const {
        std::lock_guard<std::mutex> lock(mutex_);
        return rebuild_ && !whole_;
    }

    //! BiCubicInterpolator::Evaluate at row @p r, column @p c of the whole image.
    void cubic(double r, double c, double* f, double* dfdr, double* dfdc) const {
        // The interpolator reads rows floor(r) - 1 .. floor(r) + 2 and the same columns.
        const double n = std::floor(r), m = std::floor(c);
        (covers(n - 1, n + 2, m - 1, m + 2) ? *this : whole()).cubic_->Evaluate(r, c, f, dfdr, dfdc);
    }

    //! The grid that holds pixels x0..x1, y0..y1 (in the image): this one or the whole image's.
    const WindowedGrid& holding(int x0, int x1, int y0, int y1) const {
        return covers(y0, y1, x0, x1) ? *this : whole();
    }
    //! Pixel (@p x, @p y) of the image, channel @p k; only for pixels holding() said this grid holds.
    float at(int x, int y, int k = 0) const { return data_.ptr<float>(y - window_.y)[(x - window_.x) * N + k]; }

    //! The whole image (built if only the window is held).
    const cv::Mat& image() const { return whole().data_; }

private:
    //! Whether rows r0..r1 and columns c0..c1, clamped to the image as Grid2D clamps, lie in the window.
    bool covers(double r0, double r1, double c0, double c1) const {
        return std::max(r0, 0.0) >= window_.y && std::min(r1, rows_ - 1.0) <= window_.y + window_.height - 1.0 &&
               std::max(c0, 0.0) >= window_.x && std::min(c1, cols_ - 1.0) <= window_.x + window_.width - 1.0;
    }

    const WindowedGrid& whole() const {
        if (!rebuild_) return *this;
        std::lock_guard<std::mutex> lock(mutex_);
        if (!whole_) {
            auto w = std::make_unique<WindowedGrid>(rebuild_());
            CV_Assert(w->rows_ == rows_ && w->cols_ == cols_);
            whole_ = std::move(w);
        }
        return *whole_;
    }

    int rows_ = 0, cols_ = 0;
    cv::Rect window_;
    cv::Mat data_;  // the window's pixels, continuous
    std::unique_ptr<Grid> grid_;
    std::unique_ptr<Cubic> cubic_;
    std::function<cv::Mat()> rebuild_;  // empty: the window is the whole image
    mutable std::mutex mutex_;
    mutable std::unique_ptr<WindowedGrid> whole_;
};

}  // namespace detail
}  // namespace ccap
}  // namespace cv

#endif

// Dense optical flow between neighbouring plates: evidence for the solve's flow term (not in the paper).
#ifndef OPENCV_CCAP_FLOW_HPP
#define OPENCV_CCAP_FLOW_HPP

#include <functional>
#include <memory>

#include <opencv2/core.hpp>

namespace cv {
namespace ccap {

/** @brief Dense flow from @p from to @p to (CV_8UC3 BGR or CV_8UC1, same size): CV_32FC2, per pixel
the displacement in px that carries it onto @p to. cv::DISOpticalFlow (PRESET_MEDIUM, grey) without
spatial propagation: its propagation runs inside stripes whose number follows the thread count, and
ccap's results must not depend on -j. The flow is made on pyramid level @p finestLevel (0: the one
denseFlowFinestLevel gives for the plate's height) and scaled up bilinearly (DIS's finest scale). */
cv::Mat denseFlow(const cv::Mat& from, const cv::Mat& to, int finestLevel = 0);

/** @brief DIS's finest pyramid level for plates of @p rows lines: the preset's level 1 up to 763 lines (so
every plate of 540 lines or fewer gets the flow it always had), level 2 above. At level 2 a 1080p field
costs a fifth of level 1's (0.049 against 0.273 s on this machine), a 4K field 0.13 against 0.64 s. */
int denseFlowFinestLevel(int rows);

/** @brief A flow field read at real coordinates (pixel centres at integers) with Catmull-Rom bicubic
interpolation and its derivatives (ceres::BiCubicInterpolator); outside, the border is repeated.
Copies share the field. */
class FlowSampler {
public:
    FlowSampler() = default;
    //! @param flow CV_32FC2.
    explicit FlowSampler(const cv::Mat& flow);
    /** @brief The same holding only @p keep of @p flow: a read that needs a pixel outside it calls
    @p whole once (it must return @p flow again) and reads that, so every read is the whole field's. */
    FlowSampler(const cv::Mat& flow, const cv::Rect& keep, std::function<cv::Mat()> whole);
    /** @brief The displacement at (x, y); with @p jacobian, also d(u, v)/d(x, y) row-major
    (du/dx, du/dy, dv/dx, dv/dy). */
    cv::Vec2d operator()(double x, double y, double* jacobian = nullptr) const;
    bool empty() const { return !impl_; }
    //! Whether only the window given to the constructor is held.
    bool windowOnly() const;
    struct Impl;

private:
    std::shared_ptr<const Impl> impl_;
};

}  // namespace ccap
}  // namespace cv

#endif

// Dense flow between plates (OpenCV's DIS) and its sampler for the solve's flow term.
#include <opencv2/ccap/flow.hpp>

#include <ceres/cubic_interpolation.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "solver/flow_tracks.hpp"
#include "windowed_grid.hpp"

namespace cv {
namespace ccap {

namespace detail {

cv::Mat greyPlate(const cv::Mat& m) {
    if (m.channels() == 1) return m;
    cv::Mat g;
    cv::cvtColor(m, g, cv::COLOR_BGR2GRAY);
    return g;
}

}  // namespace detail

int denseFlowFinestLevel(int rows) {
    // Level 2 from 764 lines, the geometric mean of 540 and 1080: the level nearest 270 lines, as the preset's
    // level 1 is at 540. Never coarser: on the speed benchmark's 4K shot level 3 cost 8.5 % of the mean point
    // error, level 2 2.5 % (docs/benchmarks.md).
    constexpr int kLevelTwoFrom = 764;
    return rows >= kLevelTwoFrom ? 2 : 1;
}

cv::Mat denseFlow(const cv::Mat& from, const cv::Mat& to, int finestLevel) {
    CV_Assert(finestLevel >= 0);
    CV_Assert(!from.empty() && from.size() == to.size() && from.type() == to.type());
    cv::Ptr<cv::DISOpticalFlow> dis = cv::DISOpticalFlow::create(cv::DISOpticalFlow::PRESET_MEDIUM);
    dis->setUseSpatialPropagation(false);
    dis->setFinestScale(finestLevel > 0 ? finestLevel : denseFlowFinestLevel(from.rows));
    cv::Mat flow;
    dis->calc(detail::greyPlate(from), detail::greyPlate(to), flow);
    return flow;
}

struct FlowSampler::Impl {
    detail::WindowedGrid<2> grid;
    template <class... Args>
    explicit Impl(Args&&... args) : grid(std::forward<Args>(args)...) {}
};

FlowSampler::FlowSampler(const cv::Mat& flow) {
    CV_Assert(flow.type() == CV_32FC2 && flow.cols >= 2 && flow.rows >= 2);
    impl_ = std::make_shared<Impl>(flow);
}

FlowSampler::FlowSampler(const cv::Mat& flow, const cv::Rect& keep, std::function<cv::Mat()> whole) {
    CV_Assert(flow.type() == CV_32FC2 && flow.cols >= 2 && flow.rows >= 2);
    impl_ = std::make_shared<Impl>(flow, keep, std::move(whole));
}

bool FlowSampler::windowOnly() const { return impl_ && impl_->grid.windowOnly(); }

cv::Vec2d FlowSampler::operator()(double x, double y, double* jacobian) const {
    CV_Assert(impl_);
    double f[2], dr[2], dc[2];
    impl_->grid.cubic(y, x, f, dr, dc);
    if (jacobian) {
        jacobian[0] = dc[0];
        jacobian[1] = dr[0];
        jacobian[2] = dc[1];
        jacobian[3] = dr[1];
    }
    return {f[0], f[1]};
}

}  // namespace ccap
}  // namespace cv

// Independent tasks of the solve run on OpenCV's threads.
#ifndef CCAP_SRC_SOLVER_TASKS_HPP
#define CCAP_SRC_SOLVER_TASKS_HPP

#include <opencv2/core/utility.hpp>

namespace cv {
namespace ccap {
namespace detail {

/** Runs @p task(i) for i in [0, @p n), one task per stripe of cv::parallel_for_; each task must write
only its own slots, so the results do not depend on the thread count. A single task runs right here:
OpenCV runs any parallel_for_ started inside another one serially, a one-element one included, so the
work inside the task (a lone subsequence's evidence, a DIS flow) would lose the threads. */
template <class Task>
void runTasks(int n, const Task& task) {
    if (n == 1) {
        task(0);
        return;
    }
    cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& r) {
        for (int i = r.start; i < r.end; ++i) task(i);
    }, n);
}

}  // namespace detail
}  // namespace ccap
}  // namespace cv

#endif

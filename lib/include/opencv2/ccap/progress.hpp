// Progress reporting from long library calls; tools turn it into "frame i/N, ETA" on stderr.
#ifndef OPENCV_CCAP_PROGRESS_HPP
#define OPENCV_CCAP_PROGRESS_HPP

#include <functional>
#include <string>

namespace cv {
namespace ccap {

/** Called after each unit of work (may be called from worker threads, the callee serialises).
@param done units finished so far, @param total units in all, @param what e.g. "frame 1004". */
using ProgressFn = std::function<void(int done, int total, const std::string& what)>;

}  // namespace ccap
}  // namespace cv

#endif

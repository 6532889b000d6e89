// Private: the one rounding of numbers written to ccap's JSON files (stable text across platforms and runs).
#ifndef CCAP_SRC_UTIL_ROUND_HPP
#define CCAP_SRC_UTIL_ROUND_HPP

#include <cmath>

#include <opencv2/core/types.hpp>

namespace cv {
namespace ccap {
namespace detail {

//! To 3 decimals (colour differences, confidences, positions written to CENTERS.json, SNAPPED.json, truth).
inline double round3(double v) { return std::round(v * 1000.0) / 1000.0; }
//! To 6 decimals.
inline double round6(double v) { return std::round(v * 1e6) / 1e6; }
inline cv::Point2d round3(cv::Point2d p) { return {round3(p.x), round3(p.y)}; }

}  // namespace detail
}  // namespace ccap
}  // namespace cv

#endif

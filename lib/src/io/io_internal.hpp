// Private to lib/src/io: what the readers and writers of several formats share.
#ifndef CCAP_SRC_IO_INTERNAL_HPP
#define CCAP_SRC_IO_INTERNAL_HPP

#include <map>
#include <string>
#include <vector>

#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/shot.hpp>

namespace cv {
namespace ccap {
namespace detail {

//! RIG.json / SHOT.json "layers": {"frame": [layer per part]}.
Json layersToJson(const std::map<int, std::vector<int>>& layers);
Rig rigFromJson(const Json& doc, const std::string& file);
//! Writes the rig's "points" and "parts" into @p doc.
void rigToJson(const Rig& rig, Json& doc);
//! The fields RIG.json and SHOT.json share; rig and positions only when @p withLabels.
RigLabels labelsFromJson(const Json& doc, const std::string& path, bool withLabels);

//! A position (a pin, a centre) more than this many plate widths (heights) off the plate on any side is a typo or a
//! broken script, never a position.
constexpr double kPlateSizes = 4;
//! InputError(@p file, @p where) when @p xy lies more than kPlateSizes plate sizes off the @p plate.
void requireNearPlate(cv::Point2d xy, cv::Size plate, const std::string& file, const std::string& where);

}  // namespace detail
}  // namespace ccap
}  // namespace cv

#endif

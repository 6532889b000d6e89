// Control points, parts and segments of a character (paper section 2.1).
#ifndef OPENCV_CCAP_RIG_HPP
#define OPENCV_CCAP_RIG_HPP

#include <array>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace cv {
namespace ccap {

using Positions = std::vector<cv::Point2d>;  //!< one position per control point

//! A part of the character: a closed polygon of control-point indices in drawing order.
//! Limits against hostile input (docs/formats.md): points and parts of a rig, points of a part.
constexpr int kMaxRigPoints = 10000;
constexpr int kMaxRigParts = 1000;

struct Part {
    std::string name;
    std::vector<int> points;
};

//! A polygon edge between two control points. Edges shared by two parts appear once.
struct Segment {
    int a = 0, b = 0;          //!< point indices, in the drawing order of the first part using it
    std::vector<int> parts;    //!< parts whose polygon contains this edge (1 on the outline, 2 at a seam)
};

/** @brief The topology of a character: points, parts, segments, curvature neighbours.

Constructing a Rig validates it (throws InputError naming @p file). Derived structure is
computed once:
- segments(): every polygon edge once, in order of first appearance (part order, then drawing order);
- curvatureNeighbours(): for each point the pair a_j(1), a_j(2) of the paper's Eq. 4. Rule: the
  point's predecessor and successor in the first part (in file order) that contains it. At a
  joint the first part is the one the user listed first, which keeps the choice stable when parts
  are appended.
*/
class Rig {
public:
    Rig() = default;
    Rig(std::vector<std::string> pointNames, std::vector<Part> parts, const std::string& file = "rig");

    int numPoints() const { return static_cast<int>(pointNames_.size()); }
    int numParts() const { return static_cast<int>(parts_.size()); }
    const std::vector<std::string>& pointNames() const { return pointNames_; }
    const std::vector<Part>& parts() const { return parts_; }
    const std::vector<Segment>& segments() const { return segments_; }
    const std::vector<std::array<int, 2>>& curvatureNeighbours() const { return neighbours_; }
    //! Index of the part with this name, or -1.
    int partIndex(const std::string& name) const;
    //! Point label for messages: "point 3 (elbow_top)".
    std::string pointLabel(int point) const;

    /** @brief Checks positions for this rig: count, finite values, every part polygon with
    non-zero area and not self-intersecting. Throws InputError(file, where, ...). */
    void validatePositions(const Positions& xy, const std::string& file, const std::string& where) const;

private:
    std::vector<std::string> pointNames_;
    std::vector<Part> parts_;
    std::vector<Segment> segments_;
    std::vector<std::array<int, 2>> neighbours_;
};

//! The polygon of a part at the given positions.
std::vector<cv::Point2d> partPolygon(const Part& part, const Positions& xy);
//! Signed shoelace area (positive when counter-clockwise in x-right y-up, i.e. clockwise on screen).
double signedArea(const std::vector<cv::Point2d>& polygon);
//! Mean of the vertices (the paper's part centre).
cv::Point2d vertexMean(const std::vector<cv::Point2d>& polygon);
//! True when two non-adjacent edges of the closed polygon cross or touch.
bool selfIntersects(const std::vector<cv::Point2d>& polygon);

}  // namespace ccap
}  // namespace cv

#endif

// SVG in and out: part outlines per frame for Inkscape and compositors, and key-frame labels
// drawn in Inkscape imported as a rig (ccap-label --from-svg).
//
// Coordinates: ccap puts pixel centres at integer coordinates; SVG (like most drawing programs)
// puts pixel corners there, pixel (i, j) covering [i, i+1] x [j, j+1]. So an SVG coordinate is
// the ccap coordinate + 0.5, on writing and on reading. With the plate placed at (0, 0) at its
// pixel size (as the written files do), both line up exactly in Inkscape.
#ifndef OPENCV_CCAP_SVG_HPP
#define OPENCV_CCAP_SVG_HPP

#include <string>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/shot.hpp>

namespace cv {
namespace ccap {

//! A closed shape read from an SVG file, in ccap pixel coordinates (transforms applied).
struct SvgShape {
    std::string id;                      //!< the element's id (may be empty)
    std::string label;                   //!< its inkscape:label, if any
    std::vector<cv::Point2d> vertices;   //!< closing vertex not repeated
};

/** @brief Reads the shapes of an SVG file: <polygon>, <polyline>, <rect> and <path> (M, L, H,
V, Z absolute and relative; of curves C, S, Q, T and arcs A only the end points are taken as
vertices). transform attributes (matrix, translate, scale, rotate, skewX, skewY) of the element
and its <g> ancestors are applied, and the root viewBox is mapped to the root width/height when
both are given in px (or unitless); otherwise user units are taken as pixels. Shapes inside
<defs>, <clipPath>, <mask>, <symbol>, <pattern>, <marker> are ignored. A path with more than one
subpath is refused. XML is parsed by a small built-in reader (elements, attributes, entities,
comments, CDATA, doctype); errors are InputError naming the file and the line. */
std::vector<SvgShape> readSvgShapes(const std::string& path);
//! The same on SVG text (@p file names it in errors).
std::vector<SvgShape> parseSvgShapes(const std::string& text, const std::string& file);

/** @brief Builds key-frame labels from one SVG per key frame (sorted by frame).

The first SVG defines the topology: each shape with an id becomes a part (document order, named
by the id), and vertices of different parts closer than @p mergeTolerance px become one shared
control point (its position the mean of the vertices). Later SVGs must hold the same ids with the
same vertex counts (same start vertex and direction); in every SVG each copy of a shared point
must lie within @p mergeTolerance of its first copy. Points are named "<part>.<vertex>" after
their first occurrence. The result's plates is empty and its frame range spans the given keys:
the caller fills them in. Throws InputError naming the file and the id. With @p layersFromOrder,
each key's layers (RigLabels::layers) are the parts' document order in its SVG (SVG paints later
shapes over earlier ones: later is nearer). */
RigLabels rigFromSvg(const std::vector<std::pair<int, std::string>>& keyFrameSvgs, double mergeTolerance = 2.0,
                     bool layersFromOrder = false);

//! What an SVG written by ccap looks like.
struct SvgWriteOptions {
    std::string plateHref;            //!< plate image referenced under the shapes (relative to the SVG), or empty
    std::vector<cv::Scalar> colours;  //!< per shape (BGR); empty: render.hpp part colours
    double fillOpacity = 0.25;
    double strokeWidth = 1.0;
    std::string title;                //!< <title> of the document, e.g. "frame 1004"
};

/** @brief An SVG document of size @p size (width, height and viewBox in pixels) with one closed
<path> per outline, id = @p ids[i] (XML-escaped), in a layer "parts" above an optional locked
layer "plate" holding the plate image. Loadable in Inkscape; readSvgShapes reads it back. */
std::string svgDocument(const std::vector<std::string>& ids, const std::vector<std::vector<cv::Point2d>>& outlines,
                        cv::Size size, const SvgWriteOptions& options = {});
//! Writes svgDocument atomically.
void writeSvgFile(const std::string& path, const std::vector<std::string>& ids,
                  const std::vector<std::vector<cv::Point2d>>& outlines, cv::Size size,
                  const SvgWriteOptions& options = {});

}  // namespace ccap
}  // namespace cv

#endif

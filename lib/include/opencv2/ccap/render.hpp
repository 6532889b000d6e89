// Pictures of results: overlays on plates, contact sheets. Each stage composes these primitives.
#ifndef OPENCV_CCAP_RENDER_HPP
#define OPENCV_CCAP_RENDER_HPP

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/rig.hpp>

namespace cv {
namespace ccap {

//! A distinct, stable colour (BGR) for part @p index.
cv::Scalar partColour(int index);

struct OverlayStyle {
    double lineWidth = 0;     //!< 0: scale with image height (2 px at 540 lines)
    double fontScale = 0;     //!< 0: scale with image height
    bool pointIndices = true; //!< label control points with their index
    bool partNames = true;    //!< write part names at the part centres
};

//! Draws every part polygon of @p xy in its part colour (anti-aliased, sub-pixel).
void drawRig(cv::Mat& canvas, const Rig& rig, const Positions& xy, const OverlayStyle& style = {});
//! Draws an open or closed polyline with sub-pixel precision.
void drawPolyline(cv::Mat& canvas, const std::vector<cv::Point2d>& pts, bool closed, const cv::Scalar& colour,
                  double width);
//! Marker kinds for points: centres, pins, flagged items.
enum class Marker { Dot, Cross, Circle, Square, Diamond };
void drawMarker(cv::Mat& canvas, cv::Point2d at, Marker marker, const cv::Scalar& colour, double size,
                double width);
//! Text with a dark outline so it reads on any plate.
void drawLabel(cv::Mat& canvas, const std::string& text, cv::Point2d at, const cv::Scalar& colour, double scale);
//! A title bar across the top (frame number, stage, legend).
void drawTitle(cv::Mat& canvas, const std::string& text);
//! Line width and font scale resolved for this canvas.
double styleLineWidth(const cv::Mat& canvas, const OverlayStyle& style);
double styleFontScale(const cv::Mat& canvas, const OverlayStyle& style);

/** @brief Tiles images (all the same size) into one sheet, @p columns wide, each scaled to
@p thumbWidth pixels, with its caption under it. */
cv::Mat contactSheet(const std::vector<cv::Mat>& images, const std::vector<std::string>& captions,
                     int columns = 4, int thumbWidth = 320);

//! DIR/STEM.FRAME.png (frame padded to 4 digits), e.g. overlay.1004.png.
std::string framePngPath(const std::string& dir, const std::string& stem, int frame);

}  // namespace ccap
}  // namespace cv

#endif

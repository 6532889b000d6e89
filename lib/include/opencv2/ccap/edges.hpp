// Prefilter, Canny edges and the L1 distance field D_i of a frame (paper 2.2.1, Eqs. 7, 11, 12).
#ifndef OPENCV_CCAP_EDGES_HPP
#define OPENCV_CCAP_EDGES_HPP

#include <string>

#include <opencv2/core.hpp>

#include <opencv2/ccap/progress.hpp>
#include <opencv2/ccap/sequence.hpp>

namespace cv {
namespace ccap {

//! Noise filter applied before Canny.
enum class Prefilter {
    MeanShift,         //!< the paper's: pyrMeanShiftFiltering at full resolution
    MeanShiftPyramid,  //!< mean shift on a half-resolution pyramid level, upsampled
    Bilateral,         //!< cv::bilateralFilter
    None               //!< clean digital plates
};
std::string prefilterName(Prefilter p);
//! Parses "meanshift", "meanshift-pyramid", "bilateral", "none"; throws InputError otherwise.
Prefilter parsePrefilter(const std::string& name);

struct EdgeParams {
    Prefilter prefilter = Prefilter::MeanShift;  //!< default set by the pretrack issue's measurements
    double spatialRadius = 8.0;   //!< mean shift sp (full-resolution pixels; halved for MeanShiftPyramid)
    double colorRadius = 16.0;    //!< mean shift sr
    int meanShiftLevels = 1;      //!< pyrMeanShiftFiltering maxLevel
    int bilateralDiameter = 7;    //!< cv::bilateralFilter d
    double bilateralSigmaColor = 32.0;
    double bilateralSigmaSpace = 4.0;
    double cannyLow = 50.0;
    double cannyHigh = 150.0;
    int cannyAperture = 3;
};

//! Prefiltered frame (CV_8UC3) for the chosen filter.
cv::Mat prefilterFrame(const cv::Mat& bgr, const EdgeParams& params);
//! Canny edge map (CV_8U, 255 on edges) of a working image, prefilter included.
cv::Mat detectEdges(const cv::Mat& bgr, const EdgeParams& params);
//! Manhattan (L1) distance from each pixel to the nearest non-zero pixel of @p edges (CV_32F).
//! An image with no edge pixel gives the distance to the far image corner everywhere
//! (the constant (W - 1) + (H - 1), the largest L1 distance inside the image).
cv::Mat l1DistanceField(const cv::Mat& edges);

//! Parameters as image metadata ("ccap:prefilter", "ccap:canny_low", ...), values as text.
ImageMetadata edgeParamsMetadata(const EdgeParams& params);

//! DIR/distance.FRAME.exr (frame zero-padded to 4 digits).
std::string distanceFieldPath(const std::string& dir, int frame);
//! DIR/edges.FRAME.png
std::string edgeMapPath(const std::string& dir, int frame);
//! Writes one float one-channel EXR ("D") with metadata naming the plate and the parameters.
void writeDistanceField(const std::string& path, const cv::Mat& field, const ImageMetadata& metadata);
/** @brief The distance fields D_i of every frame of @p plates into @p fieldsDir (distanceFieldPath), one
frame per task (cv::parallel_for_); with @p writeEdges also the edge maps (edgeMapPath). Each file's metadata
names its plate relative to the fields folder, so the same shot elsewhere gives the same bytes. */
void writeDistanceFields(const PlateSequence& plates, const EdgeParams& params, const std::string& fieldsDir,
                         bool writeEdges, const ProgressFn& progress = {});
//! Reads a distance field; InputError if missing, not one channel, or not of @p expectedSize.
cv::Mat readDistanceField(const std::string& path, cv::Size expectedSize);
/** @brief Reads the fields of frames @p first..@p last in @p fieldsDir (readDistanceField, in parallel) and
throws the first bad frame's InputError, so that a tool refuses a bad field before a long run starts. */
void checkDistanceFields(const std::string& fieldsDir, cv::Size expectedSize, int first, int last);

/** @brief The paper's continuous extension of D (Eqs. 11, 12): the minimum over the 4 surrounding
pixels of D plus the L1 distance to that pixel. Coordinates outside the image are clamped to the
border and pay @p outsidePenalty per pixel outside (finite, documented in docs/formats.md).

Precisely: xc = clamp(x, 0, W-1), yc = clamp(y, 0, H-1); x^I = floor(xc) but at most W-2 (so the
right neighbour exists; W = 1 uses column 0 twice), x^F = xc - x^I in [0, 1]; the same for y; the
result is Eq. 12 at (xc, yc) plus outsidePenalty * (|x - xc| + |y - yc|). On integer coordinates
inside the image it equals D there (D is 1-Lipschitz in L1). */
double paperDistance(const cv::Mat& field, double x, double y, double outsidePenalty = 1.0);

}  // namespace ccap
}  // namespace cv

#endif

// Prefilter, Canny edges and the L1 distance field D_i of a frame (paper 2.2.1, Eqs. 7, 11, 12).
#ifndef OPENCV_CCAP_EDGES_HPP
#define OPENCV_CCAP_EDGES_HPP

#include <string>

#include <opencv2/core.hpp>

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
    double spatialRadius = 8.0;   //!< mean shift sp
    double colorRadius = 16.0;    //!< mean shift sr
    int meanShiftLevels = 1;      //!< pyrMeanShiftFiltering maxLevel
    double cannyLow = 50.0;
    double cannyHigh = 150.0;
    int cannyAperture = 3;
};

//! Prefiltered frame (CV_8UC3) for the chosen filter.
cv::Mat prefilterFrame(const cv::Mat& bgr, const EdgeParams& params);
//! Canny edge map (CV_8U, 255 on edges) of a working image, prefilter included.
cv::Mat detectEdges(const cv::Mat& bgr, const EdgeParams& params);
//! Manhattan (L1) distance from each pixel to the nearest non-zero pixel of @p edges (CV_32F).
//! An image with no edge pixel gives the distance to the far image corner everywhere.
cv::Mat l1DistanceField(const cv::Mat& edges);

//! DIR/distance.FRAME.exr (frame zero-padded to 4 digits).
std::string distanceFieldPath(const std::string& dir, int frame);
//! DIR/edges.FRAME.png
std::string edgeMapPath(const std::string& dir, int frame);
//! Writes one float one-channel EXR ("D") with metadata naming the plate and the parameters.
void writeDistanceField(const std::string& path, const cv::Mat& field, const ImageMetadata& metadata);
//! Reads a distance field; InputError if missing, not one channel, or not of @p expectedSize.
cv::Mat readDistanceField(const std::string& path, cv::Size expectedSize);

/** @brief The paper's continuous extension of D (Eqs. 11, 12): the minimum over the 4 surrounding
pixels of D plus the L1 distance to that pixel. Coordinates outside the image are clamped to the
border and pay @p outsidePenalty per pixel outside (finite, documented in docs/formats.md). */
double paperDistance(const cv::Mat& field, double x, double y, double outsidePenalty = 1.0);

}  // namespace ccap
}  // namespace cv

#endif

// The space-time energy of the paper (section 2.2.1, Eqs. 1-9, 11, 12): its weights and what its terms
// read (distance fields, images, key-frame samples). The residual functors and their Ceres cost
// functions are the library's own (lib/src/energy_terms.hpp).
#ifndef OPENCV_CCAP_ENERGY_HPP
#define OPENCV_CCAP_ENERGY_HPP

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/rig.hpp>

namespace cv {
namespace ccap {

/** @brief Relative weights of Eq. 1. Defaults are the paper's (section 3): wL=8, wC=9, wA=3, wV=4,
wE=4, wR=32. A residual r of a term with weight w is built as sqrt(w) * (paper summand), so that
sum r^2 is exactly w * E_term. */
struct EnergyWeights {
    double length = 8, curvature = 9, area = 3, velocity = 4, edge = 4, region = 32;
};

//! How the distance field D_i is read between pixel centres.
enum class FieldInterpolation {
    Paper,     //!< the paper's continuous extension, Eqs. 11 and 12 (piecewise linear, slopes +-1)
    Bilinear,  //!< bilinear between the 4 surrounding pixels
    Bicubic    //!< Catmull-Rom bicubic (ceres::BiCubicInterpolator), C1
};
std::string interpolationName(FieldInterpolation f);
//! Parses "paper", "bilinear", "bicubic"; throws InputError(file "option", "--interpolation") otherwise.
FieldInterpolation parseInterpolation(const std::string& name);

/** @brief A distance field D_i read at real coordinates, with derivatives.

Pixel centres are at integer coordinates. Outside [0, W-1] x [0, H-1] the point is clamped to the
border and pays @p outsidePenalty per pixel of L1 distance outside (finite, and its slope pulls the
point back in), the same rule as edges.hpp paperDistance(). Copies share the field (cheap). */
class DistanceSampler {
public:
    DistanceSampler() = default;
    //! @param field CV_32FC1 (converted if another depth), at least 2x2.
    DistanceSampler(const cv::Mat& field, FieldInterpolation interpolation, double outsidePenalty = 1.0);
    /** @brief The same sampler holding only @p keep of @p field (the memory of a blurred 4K field per
    frame): a read that needs a pixel outside it calls @p whole once, which must return @p field
    again, and reads that. Every read returns exactly what the sampler of the whole field returns. */
    DistanceSampler(const cv::Mat& field, FieldInterpolation interpolation, double outsidePenalty, const cv::Rect& keep,
                    std::function<cv::Mat()> whole);

    //! D(x, y); dx, dy receive the partial derivatives when not null.
    double operator()(double x, double y, double* dx = nullptr, double* dy = nullptr) const;

    bool empty() const { return !impl_; }
    cv::Size size() const;
    FieldInterpolation interpolation() const { return interpolation_; }
    //! The whole field (built if only a window is held).
    const cv::Mat& field() const;
    //! Whether only the window given to the constructor is held (no read has needed more).
    bool windowOnly() const;

private:
    struct Impl;
    std::shared_ptr<const Impl> impl_;
    FieldInterpolation interpolation_ = FieldInterpolation::Paper;
    double outsidePenalty_ = 1.0;
};

/** @brief Parameters t_k in [0, 1] of the t samples on a segment (Eq. 7): t uniformly spaced points
including both end points, t_k = k / (t - 1) for k = 0..t-1 (t >= 2). */
double segmentSampleParameter(int k, int t);

//! f_Segdist of Eq. 7 for the segment a-b on a field.
double segmentDistance(const DistanceSampler& field, cv::Point2d a, cv::Point2d b, int t);

/** @brief A colour image (CV_32FC3, values 0..1) read at real coordinates with Catmull-Rom bicubic
interpolation (ceres::BiCubicInterpolator); outside the image the border is repeated. Used by the
appearance term of ccap's improved mode (not in the paper). Copies share the image. */
class ImageSampler {
public:
    ImageSampler() = default;
    //! @param image CV_8UC3 (scaled to 0..1) or CV_32FC3.
    explicit ImageSampler(const cv::Mat& image);
    //! The same holding only @p keep of @p image, as DistanceSampler's window (@p whole returns @p image).
    ImageSampler(const cv::Mat& image, const cv::Rect& keep, std::function<cv::Mat()> whole);
    cv::Vec3d operator()(double x, double y) const;
    bool empty() const { return !impl_; }
    //! The whole image (built if only a window is held).
    const cv::Mat& image() const;
    //! Whether only the window given to the constructor is held.
    bool windowOnly() const;
    struct Impl;
    const std::shared_ptr<const Impl>& impl() const { return impl_; }

private:
    std::shared_ptr<const Impl> impl_;
};

/** @brief Pixels of one part on a key frame, for the appearance term. Each sample p is written in
the affine coordinates of the key polygon (weights m with p = sum_i m_i v_i, sum m_i = 1, the least-
squares affine map of paper Algorithm 1 step 1), so on another frame it lands at sum_i m_i c_i. */
struct AppearanceSamples {
    std::vector<cv::Point2d> points;           //!< on the key frame
    std::vector<std::vector<double>> weights;  //!< per sample, one weight per polygon vertex
    std::vector<cv::Vec3f> colours;            //!< reference colour per sample (0..1)
};

/** @brief Chooses up to @p maxSamples pixels inside the key polygon where the key image has
contrast (ink, colour boundaries, texture: flat fill says nothing about position), spread evenly,
and records their colours. */
AppearanceSamples appearanceSamples(const cv::Mat& keyImage, const std::vector<cv::Point2d>& keyPolygon,
                                    int maxSamples);
//! The same samples with colours re-read from @p keyImage (e.g. a blurred copy for a coarse stage).
AppearanceSamples recolour(const AppearanceSamples& samples, const ImageSampler& keyImage);

/** @brief How much each of the @p samples edge samples of the chord a-b lies on a drawn line of a key
frame, from that key's distance field: 1 within @p near px of an edge, 0 beyond @p far, linear
between. Why: the edge term pulls every chord sample onto an edge, but a drawn outline may bulge far
from the chord between two control points (a bumpy bezier, a part whose chord crosses its own fill);
a sample that sits off the line on the keys has no edge to find on the frames between either. */
std::vector<double> keyLineWeights(const DistanceSampler& keyField, cv::Point2d a, cv::Point2d b, int samples,
                                   double near, double far);

}  // namespace ccap
}  // namespace cv

#endif

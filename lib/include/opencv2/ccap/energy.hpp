// The space-time energy of the paper (section 2.2.1, Eqs. 1-9, 11, 12): one residual per summand.
#ifndef OPENCV_CCAP_ENERGY_HPP
#define OPENCV_CCAP_ENERGY_HPP

#include <cmath>
#include <memory>
#include <string>

#include <opencv2/core.hpp>

#include <opencv2/ccap/flow.hpp>

#include <opencv2/ccap/rig.hpp>

// Ceres stays out of the public include graph: the factories below return Ceres objects that only
// code linking Ceres itself (the solver, the tests) ever dereferences.
namespace ceres {
class CostFunction;
}

namespace cv {
namespace ccap {

/** @brief Relative weights of Eq. 1. Defaults are the paper's (section 3): wL=8, wC=9, wA=3, wV=4,
wE=4, wR=32. A residual r of a term with weight w is built as sqrt(w) * (paper summand), so that
sum r^2 is exactly w * E_term. */
struct EnergyWeights {
    double length = 8, curvature = 9, area = 3, velocity = 4, edge = 4, region = 32;
};

/* Residual functors, Ceres style: templated operator() over double or ceres::Jet, each point a
2-vector parameter block. `scale` multiplies the residual (sqrt of the term weight). They use only
+, -, *, / and sqrt, so the header needs no Ceres include. */

//! Eq. 2 summand: |s_i(j)| - |s_{i+1}(j)|. Blocks: a_i, b_i, a_{i+1}, b_{i+1}. One residual.
struct LengthResidual {
    double scale = 1;
    template <typename T>
    bool operator()(const T* a0, const T* b0, const T* a1, const T* b1, T* r) const {
        r[0] = T(scale) * (length(a0, b0) - length(a1, b1));
        return true;
    }
    template <typename T>
    static T length(const T* a, const T* b) {
        using std::sqrt;
        const T dx = b[0] - a[0], dy = b[1] - a[1];
        // The tiny constant keeps the derivative finite for a zero-length segment (value unchanged).
        return sqrt(dx * dx + dy * dy + T(1e-24));
    }
};

//! Eq. 4: f_C(c) = (c_{a1} - c) - (c - c_{a2}).
template <typename T>
inline void discreteCurvature(const T* c, const T* n1, const T* n2, T* f) {
    for (int k = 0; k < 2; ++k) f[k] = (n1[k] - c[k]) - (c[k] - n2[k]);
}

//! Eq. 3 summand: f_C(c_i(j)) - f_C(c_{i+1}(j)). Blocks: c_i, a1_i, a2_i, c_{i+1}, a1_{i+1}, a2_{i+1}.
//! Two residuals (the vector whose squared norm Eq. 3 sums).
struct CurvatureResidual {
    double scale = 1;
    template <typename T>
    bool operator()(const T* c0, const T* n10, const T* n20, const T* c1, const T* n11, const T* n21,
                    T* r) const {
        T f0[2], f1[2];
        discreteCurvature(c0, n10, n20, f0);
        discreteCurvature(c1, n11, n21, f1);
        r[0] = T(scale) * (f0[0] - f1[0]);
        r[1] = T(scale) * (f0[1] - f1[1]);
        return true;
    }
};

/** @brief Rotation-invariant variant of Eq. 3 (ccap's improved mode): f_C of Eq. 4 expressed in the frame
of the chord u = c_{a1} - c_{a2}, i.e. (f.u, f x u) / |u|. The paper's f_C is a screen-space vector, so
a part that merely rotates pays for it; this one only pays for bending. Same blocks as CurvatureResidual. */
struct LocalCurvatureResidual {
    double scale = 1;
    template <typename T>
    static void local(const T* c, const T* n1, const T* n2, T* g) {
        using std::sqrt;
        T f[2];
        discreteCurvature(c, n1, n2, f);
        const T ux = n1[0] - n2[0], uy = n1[1] - n2[1];
        const T inv = T(1) / sqrt(ux * ux + uy * uy + T(1e-12));
        g[0] = (f[0] * ux + f[1] * uy) * inv;
        g[1] = (f[0] * uy - f[1] * ux) * inv;
    }
    template <typename T>
    bool operator()(const T* c0, const T* n10, const T* n20, const T* c1, const T* n11, const T* n21,
                    T* r) const {
        T g0[2], g1[2];
        local(c0, n10, n20, g0);
        local(c1, n11, n21, g1);
        r[0] = T(scale) * (g0[0] - g1[0]);
        r[1] = T(scale) * (g0[1] - g1[1]);
        return true;
    }
};

//! Shoelace signed area of n vertices given as n 2-vector blocks (same sign convention as signedArea()).
template <typename T>
inline T shoelaceArea(T const* const* v, int n) {
    T twice(0);
    for (int i = 0; i < n; ++i) {
        const T* a = v[i];
        const T* b = v[(i + 1) % n];
        twice += a[0] * b[1] - b[0] * a[1];
    }
    return T(0.5) * twice;
}

/** @brief Eq. 5 summand: f_S(p_i(j)) - f_S(p_{i+1}(j)) with f_S the signed shoelace area (a part never
turns over, so the signed difference equals the difference of areas and stays smooth).
Blocks: the n vertices on frame i, then the same n on frame i+1 (dynamic). One residual. */
struct AreaResidual {
    int n = 0;
    double scale = 1;
    template <typename T>
    bool operator()(T const* const* v, T* r) const {
        r[0] = T(scale) * (shoelaceArea(v, n) - shoelaceArea(v + n, n));
        return true;
    }
};

//! Eq. 6 summand: (c_{i+1} - c_i) - (c_{i+2} - c_{i+1}). Blocks: c_i, c_{i+1}, c_{i+2}. Two residuals.
struct VelocityResidual {
    double scale = 1;
    template <typename T>
    bool operator()(const T* c0, const T* c1, const T* c2, T* r) const {
        for (int k = 0; k < 2; ++k) r[k] = T(scale) * ((c1[k] - c0[k]) - (c2[k] - c1[k]));
        return true;
    }
};

/** @brief Eq. 9 summand: p_ci(j) - p*_ci(j), the part centre (mean of its n vertices) minus the
pretracked centre. Blocks: the n vertices (dynamic). Two residuals. */
struct RegionResidual {
    int n = 0;
    double scale = 1;
    double cx = 0, cy = 0;  //!< the target centre (CENTERS.json)
    template <typename T>
    bool operator()(T const* const* v, T* r) const {
        T sx(0), sy(0);
        for (int i = 0; i < n; ++i) {
            sx += v[i][0];
            sy += v[i][1];
        }
        const T inv(1.0 / n);
        r[0] = T(scale) * (sx * inv - T(cx));
        r[1] = T(scale) * (sy * inv - T(cy));
        return true;
    }
};

/** @brief ccap's shape term (not in the paper): a vertex minus the affine image of the same vertex on
a key frame, u = (x, y) in that key polygon's normalised coordinates (centred on its vertex mean,
divided by its RMS radius). Blocks: the vertex (2), the part's 2x3 affine map of this frame
[a0 a1 a2; a3 a4 a5] (6). Two residuals. A cel part moves nearly as an affine copy of its key drawing
(turn, squash, stretch); this pins a vertex's place ALONG the contour, which the edge term cannot. */
struct ShapeResidual {
    double scale = 1;
    double ux = 0, uy = 0;
    template <typename T>
    bool operator()(const T* c, const T* a, T* r) const {
        r[0] = T(scale) * (c[0] - (a[0] * T(ux) + a[1] * T(uy) + a[2]));
        r[1] = T(scale) * (c[1] - (a[3] * T(ux) + a[4] * T(uy) + a[5]));
        return true;
    }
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

    //! D(x, y); dx, dy receive the partial derivatives when not null.
    double operator()(double x, double y, double* dx = nullptr, double* dy = nullptr) const;

    bool empty() const { return !impl_; }
    cv::Size size() const;
    FieldInterpolation interpolation() const { return interpolation_; }
    const cv::Mat& field() const;

private:
    struct Impl;
    std::shared_ptr<const Impl> impl_;
    FieldInterpolation interpolation_ = FieldInterpolation::Paper;
    double outsidePenalty_ = 1.0;
};

/** @brief Parameters t_k in [0, 1] of the t samples on a segment (Eq. 7): t uniformly spaced points
including both end points, t_k = k / (t - 1) for k = 0..t-1 (t >= 2). */
double segmentSampleParameter(int k, int t);

//! How Eq. 7 and 8 turn one segment into residuals.
enum class EdgeResidualKind {
    SegmentSum,  //!< the paper's: one residual f_Segdist = sum_k D(x_k, y_k), squared by the solver
    PerSample    //!< one residual per sample, D(x_k, y_k) (what a robust loss needs)
};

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
    cv::Vec3d operator()(double x, double y) const;
    bool empty() const { return !impl_; }
    const cv::Mat& image() const;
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

// Cost-function factories (ownership passes to the caller, normally a ceres::Problem). `weight` is
// the term weight w; residuals are scaled by sqrt(w).
ceres::CostFunction* createLengthCost(double weight);
ceres::CostFunction* createCurvatureCost(double weight);
//! LocalCurvatureResidual (rotation-invariant curvature change).
ceres::CostFunction* createLocalCurvatureCost(double weight);
ceres::CostFunction* createAreaCost(int numVertices, double weight);
ceres::CostFunction* createVelocityCost(double weight);
ceres::CostFunction* createRegionCost(int numVertices, cv::Point2d target, double weight);
//! ShapeResidual of the key vertex at normalised coordinates @p keyNormalised.
ceres::CostFunction* createShapeCost(cv::Point2d keyNormalised, double weight);
/** @brief Edge term of one segment (Eqs. 7, 8) with analytic derivatives: the field lookup has no
closed form autodiff could see through. Blocks: a, b (2 each). Residuals: 1 (SegmentSum) or t.
@p sampleWeights (empty, or one per sample) multiplies each sample's residual: 0 leaves a sample
out (the improved mode's samples that lie off every line on the keys, see keyLineWeights). */
ceres::CostFunction* createEdgeCost(const DistanceSampler& field, int samples, EdgeResidualKind kind,
                                    double weight, std::vector<double> sampleWeights = {});

/** @brief How much each of the @p samples edge samples of the chord a-b lies on a drawn line of a key
frame, from that key's distance field: 1 within @p near px of an edge, 0 beyond @p far, linear
between. Why: the edge term pulls every chord sample onto an edge, but a drawn outline may bulge far
from the chord between two control points (a bumpy bezier, a part whose chord crosses its own fill);
a sample that sits off the line on the keys has no edge to find on the frames between either. */
std::vector<double> keyLineWeights(const DistanceSampler& keyField, cv::Point2d a, cv::Point2d b, int samples,
                                   double near, double far);
/** @brief Flow term of one point from frame f to its neighbour g (improved mode, not in the paper):
r = sqrt(w) (c_g - c_f - u(c_f)), u the dense flow from f to g read where the point is on f. It ties
consecutive frames, not a point to a tracked position, so flow errors do not accumulate: the keys
anchor both ends. Blocks: c_f, c_g (2 each). Residuals: 2. */
ceres::CostFunction* createFlowCost(const FlowSampler& flow, double weight);

/** @brief Appearance term of one part on one frame (improved mode): for every sample, the colour of
@p image at sum_i m_i c_i minus the key colour, per channel, passed through a*tanh(r/a) with a =
@p robustScale so that occluded or changed pixels cost at most a bounded amount. Blocks: the part's
vertices on this frame (dynamic). Residuals: 3 per sample. */
ceres::CostFunction* createAppearanceCost(const ImageSampler& image, const AppearanceSamples& samples,
                                          double robustScale, double weight);

}  // namespace ccap
}  // namespace cv

#endif

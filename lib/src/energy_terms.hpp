// The energy's residuals, one functor per summand of Eqs. 1-9 (Ceres style), and the cost functions the
// solve adds to its problems (lib/src/solver/problem.cpp). Private: Ceres is not part of the public API.
#ifndef CCAP_SRC_ENERGY_TERMS_HPP
#define CCAP_SRC_ENERGY_TERMS_HPP

#include <cmath>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/energy.hpp>
#include <opencv2/ccap/flow.hpp>

// Create() returns Ceres objects that only code linking Ceres (the solver, the tests) dereferences.
namespace ceres {
class CostFunction;
}

namespace cv {
namespace ccap {

/* Residual functors, Ceres style: templated operator() over double or ceres::Jet, each point a
2-vector parameter block. `scale` multiplies the residual (sqrt of the term weight). They use only
+, -, *, / and sqrt, so the header needs no Ceres include. Each has a static Create(weight, ...), as
Ceres' examples do (SnavelyReprojectionError::Create): the cost function of term weight w, residuals
scaled by sqrt(w), ownership passed to the caller (normally a ceres::Problem). */

//! Eq. 2 summand: |s_i(j)| - |s_{i+1}(j)|. Blocks: a_i, b_i, a_{i+1}, b_{i+1}. One residual.
struct LengthResidual {
    double scale = 1;
    //! The cost of term weight @p weight (residual scaled by sqrt(w)); ownership passes to the caller.
    static ceres::CostFunction* Create(double weight);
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
    static ceres::CostFunction* Create(double weight);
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
    static ceres::CostFunction* Create(double weight);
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
    static ceres::CostFunction* Create(int numVertices, double weight);
    template <typename T>
    bool operator()(T const* const* v, T* r) const {
        r[0] = T(scale) * (shoelaceArea(v, n) - shoelaceArea(v + n, n));
        return true;
    }
};

//! Eq. 6 summand: (c_{i+1} - c_i) - (c_{i+2} - c_{i+1}). Blocks: c_i, c_{i+1}, c_{i+2}. Two residuals.
struct VelocityResidual {
    double scale = 1;
    static ceres::CostFunction* Create(double weight);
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
    static ceres::CostFunction* Create(int numVertices, cv::Point2d target, double weight);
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

/** @brief ccap's track term (not in the paper): a point c minus its tracked position t, scaled by
q / (q + z^2), q = |c - t|^2. Blocks: c (2). Two residuals. The squared norm grows as |c - t|^6 / z^4
inside the dead zone z and as |c - t|^2 beyond it, so a track's pixel of drift does not pull a point
off the ink the edge term found, while a part the image terms lost is pulled back to where the track
holds it. Rational in c, so it is smooth at c = t (no square root). */
struct TrackResidual {
    double scale = 1;
    double tx = 0, ty = 0;
    double zone2 = 1;  //!< z^2 (px^2)
    double a00 = 1, a01 = 0, a10 = 0, a11 = 1;  //!< the offset's metric A (row-major): r measures A (c - t)
    /** Pulling a point to @p target with dead zone @p zone (px; 0: a plain squared distance, RegionResidual's).
    @p metric: the offset is measured as metric x offset (the identity: plainly; a smaller gain along a line
    than across it, trackMetric: a track's slide along a smooth outline pulls less). */
    static ceres::CostFunction* Create(cv::Point2d target, double zone, double weight,
                                       const cv::Matx22d& metric = cv::Matx22d::eye());
    template <typename T>
    bool operator()(const T* c, T* r) const {
        const T ex = c[0] - T(tx), ey = c[1] - T(ty);
        const T dx = T(a00) * ex + T(a01) * ey, dy = T(a10) * ex + T(a11) * ey;
        const T q = dx * dx + dy * dy;
        const T k = T(scale) * q / (q + T(zone2));
        r[0] = k * dx;
        r[1] = k * dy;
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
    //! The key vertex at normalised coordinates @p keyNormalised.
    static ceres::CostFunction* Create(cv::Point2d keyNormalised, double weight);
    template <typename T>
    bool operator()(const T* c, const T* a, T* r) const {
        r[0] = T(scale) * (c[0] - (a[0] * T(ux) + a[1] * T(uy) + a[2]));
        r[1] = T(scale) * (c[1] - (a[3] * T(ux) + a[4] * T(uy) + a[5]));
        return true;
    }
};

//! How Eq. 7 and 8 turn one segment into residuals.
enum class EdgeResidualKind {
    SegmentSum,  //!< the paper's: one residual f_Segdist = sum_k D(x_k, y_k), squared by the solver
    PerSample    //!< one residual per sample, D(x_k, y_k) (what a robust loss needs)
};

/* The terms without a closed form autodiff could see through: their Create() builds an analytic
ceres::CostFunction defined in energy.cpp. */

/** @brief Edge term of one segment (Eqs. 7, 8) with analytic derivatives: the field lookup has no
closed form autodiff could see through. Blocks: a, b (2 each). Residuals: 1 (SegmentSum) or t.
@p sampleWeights (empty, or one per sample) multiplies each sample's residual: 0 leaves a sample
out (the improved mode's samples that lie off every line on the keys, see keyLineWeights). */
struct EdgeResidual {
    static ceres::CostFunction* Create(const DistanceSampler& field, int samples, EdgeResidualKind kind, double weight,
                                       std::vector<double> sampleWeights = {});
};

/** @brief Flow term of one point from frame f to its neighbour g (improved mode, not in the paper):
r = sqrt(w) (c_g - c_f - u(c_f)), u the dense flow from f to g read where the point is on f. It ties
consecutive frames, not a point to a tracked position, so flow errors do not accumulate: the keys
anchor both ends. Blocks: c_f, c_g (2 each). Residuals: 2. */
struct FlowResidual {
    static ceres::CostFunction* Create(const FlowSampler& flow, double weight);
};

/** @brief Appearance term of one part on one frame (improved mode): for every sample, the colour of
@p image at sum_i m_i c_i minus the key colour, per channel, passed through a*tanh(r/a) with a =
@p robustScale so that occluded or changed pixels cost at most a bounded amount. Blocks: the part's
vertices on this frame (dynamic). Residuals: 3 per sample. */
struct AppearanceResidual {
    static ceres::CostFunction* Create(const ImageSampler& image, const AppearanceSamples& samples, double robustScale,
                                       double weight);
};

}  // namespace ccap
}  // namespace cv

#endif

// The energy terms as Ceres cost functions (paper Eqs. 1-9, 11, 12).
#include <opencv2/ccap/energy.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

#include <ceres/autodiff_cost_function.h>
#include <ceres/cost_function.h>
#include <ceres/cubic_interpolation.h>
#include <ceres/dynamic_autodiff_cost_function.h>
#include <ceres/sized_cost_function.h>

#include <opencv2/imgproc.hpp>

#include <opencv2/ccap/error.hpp>

#include "energy_terms.hpp"
#include "windowed_grid.hpp"

namespace cv {
namespace ccap {

namespace {
cv::Mat asFloat(const cv::Mat& m) {
    if (m.depth() == CV_32F) return m;
    cv::Mat f;
    m.convertTo(f, CV_32F);
    return f;
}
//! @p whole's image as floats, for a WindowedGrid.
std::function<cv::Mat()> floatWhole(std::function<cv::Mat()> whole) {
    return [whole = std::move(whole)] { return asFloat(whole()); };
}
}  // namespace

struct DistanceSampler::Impl {
    detail::WindowedGrid<1> grid;
    int w = 0, h = 0;
    template <class... Args>
    explicit Impl(Args&&... args) : grid(std::forward<Args>(args)...), w(grid.cols()), h(grid.rows()) {}
};

DistanceSampler::DistanceSampler(const cv::Mat& field, FieldInterpolation interpolation, double outsidePenalty)
    : interpolation_(interpolation), outsidePenalty_(outsidePenalty) {
    CV_Assert(field.channels() == 1 && field.cols >= 2 && field.rows >= 2);
    impl_ = std::make_shared<Impl>(asFloat(field));
}

DistanceSampler::DistanceSampler(const cv::Mat& field, FieldInterpolation interpolation, double outsidePenalty,
                                 const cv::Rect& keep, std::function<cv::Mat()> whole)
    : interpolation_(interpolation), outsidePenalty_(outsidePenalty) {
    CV_Assert(field.channels() == 1 && field.cols >= 2 && field.rows >= 2);
    impl_ = std::make_shared<Impl>(asFloat(field), keep, floatWhole(std::move(whole)));
}

cv::Size DistanceSampler::size() const { return impl_ ? cv::Size(impl_->w, impl_->h) : cv::Size(); }

const cv::Mat& DistanceSampler::field() const {
    static const cv::Mat empty;
    return impl_ ? impl_->grid.image() : empty;
}

bool DistanceSampler::windowOnly() const { return impl_ && impl_->grid.windowOnly(); }

namespace {
// Clamps v into [0, hi] and returns the signed overshoot (v - clamped).
double clampAxis(double v, double hi, double& clamped) {
    clamped = std::min(std::max(v, 0.0), hi);
    return v - clamped;
}
double sign(double v) { return v > 0 ? 1.0 : (v < 0 ? -1.0 : 0.0); }
}  // namespace

double DistanceSampler::operator()(double x, double y, double* dx, double* dy) const {
    CV_Assert(impl_);
    const Impl& m = *impl_;
    double xc, yc;
    const double ox = clampAxis(x, m.w - 1, xc);
    const double oy = clampAxis(y, m.h - 1, yc);
    const double outside = outsidePenalty_ * (std::abs(ox) + std::abs(oy));
    double value = 0, gx = 0, gy = 0;  // inside part and its derivatives wrt the clamped point

    if (interpolation_ == FieldInterpolation::Bicubic) {
        m.grid.cubic(yc, xc, &value, &gy, &gx);
    } else {
        // The cell whose lower corner is (xi, yi); the last column / row uses the cell before it.
        const int xi = std::min(static_cast<int>(std::floor(xc)), m.w - 2);
        const int yi = std::min(static_cast<int>(std::floor(yc)), m.h - 2);
        const double xf = xc - xi, yf = yc - yi;
        const detail::WindowedGrid<1>& g = m.grid.holding(xi, xi + 1, yi, yi + 1);
        const double d00 = g.at(xi, yi), d10 = g.at(xi + 1, yi), d01 = g.at(xi, yi + 1), d11 = g.at(xi + 1, yi + 1);
        if (interpolation_ == FieldInterpolation::Paper) {
            // Eq. 12: the nearest of the four corners plus the L1 distance to it. Ties keep the
            // first candidate, so the derivative is a fixed one-sided choice.
            const double cand[4] = {d00 + xf + yf, d10 + 1 - xf + yf, d01 + xf + 1 - yf, d11 + 2 - xf - yf};
            const double sx[4] = {1, -1, 1, -1}, sy[4] = {1, 1, -1, -1};
            int best = 0;
            for (int k = 1; k < 4; ++k)
                if (cand[k] < cand[best]) best = k;
            value = cand[best];
            gx = sx[best];
            gy = sy[best];
        } else {
            value = (1 - yf) * ((1 - xf) * d00 + xf * d10) + yf * ((1 - xf) * d01 + xf * d11);
            gx = (1 - yf) * (d10 - d00) + yf * (d11 - d01);
            gy = (1 - xf) * (d01 - d00) + xf * (d11 - d10);
        }
    }
    // A clamped axis does not move the inside part; the overshoot pays the penalty slope.
    if (dx) *dx = (ox != 0 ? 0.0 : gx) + outsidePenalty_ * sign(ox);
    if (dy) *dy = (oy != 0 ? 0.0 : gy) + outsidePenalty_ * sign(oy);
    return value + outside;
}

double segmentSampleParameter(int k, int t) {
    CV_Assert(t >= 2 && k >= 0 && k < t);
    return static_cast<double>(k) / static_cast<double>(t - 1);
}

double segmentDistance(const DistanceSampler& field, cv::Point2d a, cv::Point2d b, int t) {
    double sum = 0;
    for (int k = 0; k < t; ++k) {
        const double s = segmentSampleParameter(k, t);
        const cv::Point2d p = a * (1 - s) + b * s;
        sum += field(p.x, p.y);
    }
    return sum;
}

std::vector<double> keyLineWeights(const DistanceSampler& keyField, cv::Point2d a, cv::Point2d b, int samples,
                                   double near, double far) {
    CV_Assert(samples >= 2 && far > near);
    std::vector<double> w(static_cast<size_t>(samples));
    for (int k = 0; k < samples; ++k) {
        const double s = segmentSampleParameter(k, samples);
        const cv::Point2d p = a * (1 - s) + b * s;
        w[static_cast<size_t>(k)] = std::clamp((far - keyField(p.x, p.y)) / (far - near), 0.0, 1.0);
    }
    return w;
}

namespace {

class EdgeCost final : public ceres::CostFunction {
public:
    EdgeCost(DistanceSampler field, int samples, EdgeResidualKind kind, double scale, std::vector<double> sampleWeights)
        : field_(std::move(field)), t_(samples), kind_(kind), scale_(scale), sampleWeights_(std::move(sampleWeights)) {
        CV_Assert(samples >= 2);
        CV_Assert(sampleWeights_.empty() || static_cast<int>(sampleWeights_.size()) == samples);
        set_num_residuals(kind == EdgeResidualKind::SegmentSum ? 1 : samples);
        mutable_parameter_block_sizes()->push_back(2);
        mutable_parameter_block_sizes()->push_back(2);
    }

    bool Evaluate(double const* const* p, double* r, double** J) const override {
        const double* a = p[0];
        const double* b = p[1];
        const bool sum = kind_ == EdgeResidualKind::SegmentSum;
        const int nr = num_residuals();
        std::fill(r, r + nr, 0.0);
        if (J) {
            for (int i = 0; i < 2; ++i)
                if (J[i]) std::fill(J[i], J[i] + 2 * nr, 0.0);
        }
        for (int k = 0; k < t_; ++k) {
            const double scale = sampleWeights_.empty() ? scale_ : scale_ * sampleWeights_[static_cast<size_t>(k)];
            if (scale == 0) continue;
            const double s = segmentSampleParameter(k, t_);
            double gx = 0, gy = 0;
            const double d = field_((1 - s) * a[0] + s * b[0], (1 - s) * a[1] + s * b[1], &gx, &gy);
            const int row = sum ? 0 : k;
            r[row] += scale * d;
            if (J) {
                const double wa = scale * (1 - s), wb = scale * s;
                if (J[0]) {
                    J[0][2 * row] += wa * gx;
                    J[0][2 * row + 1] += wa * gy;
                }
                if (J[1]) {
                    J[1][2 * row] += wb * gx;
                    J[1][2 * row + 1] += wb * gy;
                }
            }
        }
        return true;
    }

private:
    DistanceSampler field_;
    int t_;
    EdgeResidualKind kind_;
    double scale_;
    std::vector<double> sampleWeights_;  // per sample multiplier of scale_; empty: all 1
};

}  // namespace

struct ImageSampler::Impl {
    detail::WindowedGrid<3> grid;
    template <class... Args>
    explicit Impl(Args&&... args) : grid(std::forward<Args>(args)...) {}
};

namespace {
cv::Mat unitFloats(const cv::Mat& image) {
    cv::Mat f;
    if (image.depth() == CV_8U)
        image.convertTo(f, CV_32F, 1.0 / 255.0);
    else
        image.convertTo(f, CV_32F);
    return f;
}
}  // namespace

ImageSampler::ImageSampler(const cv::Mat& image) {
    CV_Assert(image.channels() == 3 && image.cols >= 2 && image.rows >= 2);
    impl_ = std::make_shared<Impl>(unitFloats(image));
}

ImageSampler::ImageSampler(const cv::Mat& image, const cv::Rect& keep, std::function<cv::Mat()> whole) {
    CV_Assert(image.channels() == 3 && image.cols >= 2 && image.rows >= 2);
    // The window is copied out of a float image, so no whole copy is made for it.
    impl_ = std::make_shared<Impl>(image.depth() == CV_32F ? image : unitFloats(image), keep,
                                   [whole = std::move(whole)] { return unitFloats(whole()); });
}

cv::Vec3d ImageSampler::operator()(double x, double y) const {
    CV_Assert(impl_);
    double f[3];
    impl_->grid.cubic(y, x, f, nullptr, nullptr);
    return {f[0], f[1], f[2]};
}

bool ImageSampler::windowOnly() const { return impl_ && impl_->grid.windowOnly(); }

const cv::Mat& ImageSampler::image() const {
    static const cv::Mat empty;
    return impl_ ? impl_->grid.image() : empty;
}

namespace {
//! Least-squares affine coordinates of points in a polygon: rows of Bh^T (Bh Bh^T)^-1.
cv::Mat affineCoordinates(const std::vector<cv::Point2d>& poly) {
    const int n = static_cast<int>(poly.size());
    cv::Mat bh(3, n, CV_64F);
    for (int i = 0; i < n; ++i) {
        bh.at<double>(0, i) = poly[static_cast<size_t>(i)].x;
        bh.at<double>(1, i) = poly[static_cast<size_t>(i)].y;
        bh.at<double>(2, i) = 1.0;
    }
    cv::Mat gram = bh * bh.t();
    return bh.t() * gram.inv(cv::DECOMP_SVD);  // n x 3
}
}  // namespace

AppearanceSamples appearanceSamples(const cv::Mat& keyImage, const std::vector<cv::Point2d>& keyPolygon,
                                    int maxSamples) {
    CV_Assert(keyImage.channels() == 3 && keyPolygon.size() >= 3 && maxSamples > 0);
    AppearanceSamples out;
    const ImageSampler sampler(keyImage);
    cv::Mat grey;
    cv::cvtColor(sampler.image(), grey, cv::COLOR_BGR2GRAY);
    cv::Mat gx, gy, mag;
    cv::Sobel(grey, gx, CV_32F, 1, 0, 3);
    cv::Sobel(grey, gy, CV_32F, 0, 1, 3);
    cv::magnitude(gx, gy, mag);
    // Inside the polygon only: what lies outside moves with another part or the background.
    cv::Mat mask = cv::Mat::zeros(keyImage.size(), CV_8U);
    std::vector<cv::Point> pts;
    for (const auto& p : keyPolygon) pts.emplace_back(cvRound(p.x * 16), cvRound(p.y * 16));
    cv::fillPoly(mask, std::vector<std::vector<cv::Point>>{pts}, cv::Scalar(255), cv::LINE_8, 4);
    std::vector<cv::Point> candidates;
    for (int y = 0; y < mask.rows; ++y)
        for (int x = 0; x < mask.cols; ++x)
            if (mask.at<uchar>(y, x) && mag.at<float>(y, x) > 0.05f) candidates.emplace_back(x, y);
    if (candidates.empty()) return out;
    // Evenly spread: every k-th candidate in raster order.
    const size_t step = std::max<size_t>(1, (candidates.size() + static_cast<size_t>(maxSamples) - 1) /
                                                static_cast<size_t>(maxSamples));
    const cv::Mat m = affineCoordinates(keyPolygon);
    const int n = static_cast<int>(keyPolygon.size());
    for (size_t i = 0; i < candidates.size(); i += step) {
        const cv::Point2d p(candidates[i].x, candidates[i].y);
        std::vector<double> w(static_cast<size_t>(n));
        for (int v = 0; v < n; ++v)
            w[static_cast<size_t>(v)] = m.at<double>(v, 0) * p.x + m.at<double>(v, 1) * p.y + m.at<double>(v, 2);
        out.points.push_back(p);
        out.weights.push_back(std::move(w));
        const cv::Vec3d c = sampler(p.x, p.y);
        out.colours.emplace_back(static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2]));
    }
    return out;
}

AppearanceSamples recolour(const AppearanceSamples& samples, const ImageSampler& keyImage) {
    AppearanceSamples out = samples;
    for (size_t i = 0; i < out.points.size(); ++i) {
        const cv::Vec3d c = keyImage(out.points[i].x, out.points[i].y);
        out.colours[i] = cv::Vec3f(static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2]));
    }
    return out;
}

namespace {
// Analytic: one bicubic lookup (value and gradient) per sample, chained through the affine weights.
class AppearanceCost final : public ceres::CostFunction {
public:
    AppearanceCost(std::shared_ptr<const ImageSampler::Impl> image, const AppearanceSamples& s, double scale,
                   double robust)
        : image_(std::move(image)), n_(static_cast<int>(s.weights.front().size())), scale_(scale), robust_(robust) {
        for (const auto& w : s.weights) weights_.insert(weights_.end(), w.begin(), w.end());
        for (const auto& c : s.colours) colours_.insert(colours_.end(), {c[0], c[1], c[2]});
        set_num_residuals(static_cast<int>(s.points.size()) * 3);
        for (int i = 0; i < n_; ++i) mutable_parameter_block_sizes()->push_back(2);
    }

    bool Evaluate(double const* const* v, double* r, double** J) const override {
        const size_t ns = colours_.size() / 3, n = static_cast<size_t>(n_);
        for (size_t s = 0; s < ns; ++s) {
            const double* w = &weights_[s * n];
            double x = 0, y = 0;
            for (size_t i = 0; i < n; ++i) {
                x += w[i] * v[i][0];
                y += w[i] * v[i][1];
            }
            double c[3], dy[3], dx[3];
            image_->grid.cubic(y, x, c, dy, dx);
            for (size_t k = 0; k < 3; ++k) {
                const size_t row = s * 3 + k;
                const double e = c[k] - colours_[row];
                double value = e, slope = 1;
                if (robust_ > 0) {
                    const double t = std::tanh(e / robust_);
                    value = robust_ * t;
                    slope = 1 - t * t;
                }
                r[row] = scale_ * value;
                if (!J) continue;
                const double gx = scale_ * slope * dx[k], gy = scale_ * slope * dy[k];
                for (size_t i = 0; i < n; ++i)
                    if (J[i]) {
                        J[i][row * 2] = gx * w[i];
                        J[i][row * 2 + 1] = gy * w[i];
                    }
            }
        }
        return true;
    }

private:
    std::shared_ptr<const ImageSampler::Impl> image_;
    int n_;
    std::vector<double> weights_, colours_;
    double scale_, robust_;
};

class FlowCost final : public ceres::SizedCostFunction<2, 2, 2> {
public:
    FlowCost(FlowSampler flow, double scale) : flow_(std::move(flow)), scale_(scale) {}

    bool Evaluate(double const* const* p, double* r, double** J) const override {
        const double* from = p[0];
        const double* to = p[1];
        double d[4];
        const cv::Vec2d u = flow_(from[0], from[1], d);
        r[0] = scale_ * (to[0] - from[0] - u[0]);
        r[1] = scale_ * (to[1] - from[1] - u[1]);
        if (J) {
            if (J[0]) {
                J[0][0] = -scale_ * (1 + d[0]);
                J[0][1] = -scale_ * d[1];
                J[0][2] = -scale_ * d[2];
                J[0][3] = -scale_ * (1 + d[3]);
            }
            if (J[1]) {
                J[1][0] = scale_;
                J[1][1] = 0;
                J[1][2] = 0;
                J[1][3] = scale_;
            }
        }
        return true;
    }

private:
    FlowSampler flow_;
    double scale_;
};
}  // namespace

ceres::CostFunction* FlowResidual::Create(const FlowSampler& flow, double weight) {
    CV_Assert(!flow.empty());
    return new FlowCost(flow, std::sqrt(weight));
}

ceres::CostFunction* AppearanceResidual::Create(const ImageSampler& image, const AppearanceSamples& samples,
                                                double robustScale, double weight) {
    CV_Assert(!image.empty() && !samples.points.empty());
    return new AppearanceCost(image.impl(), samples, std::sqrt(weight), robustScale);
}

ceres::CostFunction* LengthResidual::Create(double weight) {
    return new ceres::AutoDiffCostFunction<LengthResidual, 1, 2, 2, 2, 2>(new LengthResidual{std::sqrt(weight)});
}

ceres::CostFunction* CurvatureResidual::Create(double weight) {
    return new ceres::AutoDiffCostFunction<CurvatureResidual, 2, 2, 2, 2, 2, 2, 2>(
        new CurvatureResidual{std::sqrt(weight)});
}

ceres::CostFunction* LocalCurvatureResidual::Create(double weight) {
    return new ceres::AutoDiffCostFunction<LocalCurvatureResidual, 2, 2, 2, 2, 2, 2, 2>(
        new LocalCurvatureResidual{std::sqrt(weight)});
}

ceres::CostFunction* AreaResidual::Create(int numVertices, double weight) {
    CV_Assert(numVertices >= 3);
    auto* f = new ceres::DynamicAutoDiffCostFunction<AreaResidual, 4>(new AreaResidual{numVertices, std::sqrt(weight)});
    for (int i = 0; i < 2 * numVertices; ++i) f->AddParameterBlock(2);
    f->SetNumResiduals(1);
    return f;
}

ceres::CostFunction* VelocityResidual::Create(double weight) {
    return new ceres::AutoDiffCostFunction<VelocityResidual, 2, 2, 2, 2>(new VelocityResidual{std::sqrt(weight)});
}

ceres::CostFunction* TrackResidual::Create(cv::Point2d target, double zone, double weight, const cv::Matx22d& metric) {
    if (zone <= 0 && metric == cv::Matx22d::eye()) return RegionResidual::Create(1, target, weight);
    // zone 0 with a metric: the dead-zone factor q / (q + 0) is 1 (but 0/0 at the target: a tiny zone).
    const double zone2 = zone > 0 ? zone * zone : 1e-12;
    return new ceres::AutoDiffCostFunction<TrackResidual, 2, 2>(new TrackResidual{
        std::sqrt(weight), target.x, target.y, zone2, metric(0, 0), metric(0, 1), metric(1, 0), metric(1, 1)});
}

ceres::CostFunction* RegionResidual::Create(int numVertices, cv::Point2d target, double weight) {
    CV_Assert(numVertices >= 1);
    auto* f = new ceres::DynamicAutoDiffCostFunction<RegionResidual, 4>(
        new RegionResidual{numVertices, std::sqrt(weight), target.x, target.y});
    for (int i = 0; i < numVertices; ++i) f->AddParameterBlock(2);
    f->SetNumResiduals(2);
    return f;
}

ceres::CostFunction* ShapeResidual::Create(cv::Point2d keyNormalised, double weight) {
    return new ceres::AutoDiffCostFunction<ShapeResidual, 2, 2, 6>(
        new ShapeResidual{std::sqrt(weight), keyNormalised.x, keyNormalised.y});
}

ceres::CostFunction* EdgeResidual::Create(const DistanceSampler& field, int samples, EdgeResidualKind kind,
                                          double weight, std::vector<double> sampleWeights) {
    CV_Assert(!field.empty());
    return new EdgeCost(field, samples, kind, std::sqrt(weight), std::move(sampleWeights));
}

}  // namespace ccap
}  // namespace cv

// The space-time problem of one subsequence: building it from a stage's terms, one LM stage on it.
#include "solver/problem.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>

#include <ceres/ceres.h>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include <opencv2/ccap/pretrack.hpp>

namespace cv {
namespace ccap {
namespace detail {

namespace {

//! A key polygon in normalised coordinates: centred on its vertex mean, divided by its RMS radius
//! (keeps the shape term's affine parameters of comparable scale).
std::vector<cv::Point2d> normalisedShape(const Positions& key, const std::vector<int>& points) {
    cv::Point2d mean(0, 0);
    for (int p : points) mean += key[static_cast<size_t>(p)];
    mean *= 1.0 / static_cast<double>(points.size());
    double r2 = 0;
    for (int p : points) {
        const cv::Point2d d = key[static_cast<size_t>(p)] - mean;
        r2 += d.dot(d);
    }
    const double radius = std::max(1e-6, std::sqrt(r2 / static_cast<double>(points.size())));
    std::vector<cv::Point2d> out;
    for (int p : points) out.push_back((key[static_cast<size_t>(p)] - mean) / radius);
    return out;
}

}  // namespace

BuiltProblem buildProblem(const Shot& shot, const Subsequence& sub, Blocks& blocks, const Centres* centres,
                          const std::set<std::pair<int, int>>& pinned, const TermConfig& cfg, Window win) {
    const Rig& rig = shot.rig;
    BuiltProblem bp;
    ceres::Problem::Options po;
    bp.problem = std::make_unique<ceres::Problem>(po);
    ceres::Problem& pr = *bp.problem;
    auto variable = [&](int f) { return f >= win.varLo && f <= win.varHi && sub.isIntermediate(f); };
    for (int f = win.lo; f <= win.hi; ++f) {
        if (variable(f)) ++bp.variableFrames;
        for (int p = 0; p < rig.numPoints(); ++p) {
            pr.AddParameterBlock(blocks.at(f, p), 2);
            bp.frameOf.emplace_back(blocks.at(f, p), f);
            // Keys are not variables (paper 2.2.2); pins are hard constraints (2.2.3).
            if (!variable(f) || pinned.count({f, p})) pr.SetParameterBlockConstant(blocks.at(f, p));
        }
    }
    const auto& segs = rig.segments();
    const auto& nb = rig.curvatureNeighbours();
    const EnergyWeights& w = cfg.weights;
    if (cfg.temporal) {
        for (int f = win.lo; f < win.hi; ++f) {
            const int g = f + 1;
            if (w.length > 0)
                for (const Segment& s : segs)
                    bp.ids[kLength].push_back(pr.AddResidualBlock(LengthResidual::Create(w.length), nullptr, blocks.at(f, s.a),
                                                                  blocks.at(f, s.b), blocks.at(g, s.a), blocks.at(g, s.b)));
            if (w.curvature > 0)
                for (int p = 0; p < rig.numPoints(); ++p)
                    bp.ids[kCurvature].push_back(pr.AddResidualBlock(
                        cfg.localCurvature ? LocalCurvatureResidual::Create(w.curvature) : CurvatureResidual::Create(w.curvature),
                        nullptr, blocks.at(f, p), blocks.at(f, nb[p][0]), blocks.at(f, nb[p][1]), blocks.at(g, p),
                        blocks.at(g, nb[p][0]), blocks.at(g, nb[p][1])));
            if (w.area > 0)
                for (const Part& part : rig.parts()) {
                    std::vector<double*> v;
                    for (int p : part.points) v.push_back(blocks.at(f, p));
                    for (int p : part.points) v.push_back(blocks.at(g, p));
                    bp.ids[kArea].push_back(
                        pr.AddResidualBlock(AreaResidual::Create(static_cast<int>(part.points.size()), w.area), nullptr, v));
                }
        }
        // Cartoon motion has impacts (a landing stops a fall within a frame): a robust loss lets a
        // point accelerate hard where the images say so instead of smoothing the impact away.
        auto velocityLoss = [&]() -> ceres::LossFunction* {
            return cfg.velocityLoss > 0 ? new ceres::HuberLoss(std::sqrt(w.velocity) * cfg.velocityLoss) : nullptr;
        };
        // Flow between neighbouring frames, both directions; a pair with no variable adds nothing.
        if (cfg.flowWeight > 0 && cfg.flowForward && cfg.flowBackward)
            for (int f = win.lo; f < win.hi; ++f) {
                if (!variable(f) && !variable(f + 1)) continue;
                ceres::LossFunction* loss =
                    cfg.flowLoss > 0 ? new ceres::CauchyLoss(std::sqrt(cfg.flowWeight) * cfg.flowLoss) : nullptr;
                const FlowSampler& fwd = cfg.flowForward->at(f);
                const FlowSampler& bwd = cfg.flowBackward->at(f);
                for (int p = 0; p < rig.numPoints(); ++p) {
                    const double weight = cfg.flowWeight * (cfg.flowTrust ? (*cfg.flowTrust)[static_cast<size_t>(p)] : 1.0);
                    if (weight < 1e-3 * cfg.flowWeight) continue;
                    pr.AddResidualBlock(FlowResidual::Create(fwd, weight), loss, blocks.at(f, p), blocks.at(f + 1, p));
                    pr.AddResidualBlock(FlowResidual::Create(bwd, weight), loss, blocks.at(f + 1, p), blocks.at(f, p));
                }
            }
        if (w.velocity > 0)
            for (int f = win.lo; f + 2 <= win.hi; ++f)
                for (int p = 0; p < rig.numPoints(); ++p)
                    bp.ids[kVelocity].push_back(pr.AddResidualBlock(VelocityResidual::Create(w.velocity), velocityLoss(),
                                                                    blocks.at(f, p), blocks.at(f + 1, p),
                                                                    blocks.at(f + 2, p)));
    }
    // Spatial terms: intermediate frames only (Eqs. 8 and 9 run i = 2..N_f-1).
    for (int f = std::max(win.varLo, sub.firstKey + 1); f <= std::min(win.varHi, sub.lastKey - 1); ++f) {
        if (cfg.edge && w.edge > 0 && cfg.fields) {
            const DistanceSampler& field = cfg.fields->at(f);
            const bool perSample = cfg.edgeKind == EdgeResidualKind::PerSample;
            // Per-sample residuals carry weight w*t so a uniform offset costs what the paper's sum does.
            const double weight = perSample ? w.edge * cfg.samples : w.edge;
            ceres::LossFunction* loss =
                cfg.edgeLoss > 0 ? new ceres::HuberLoss(std::sqrt(weight) * cfg.edgeLoss) : nullptr;
            // Samples off the keys' lines are left out, blended in time between the two keys.
            const double s = static_cast<double>(f - sub.firstKey) / (sub.lastKey - sub.firstKey);
            for (size_t i = 0; i < segs.size(); ++i) {
                std::vector<double> sampleWeights;
                if (cfg.keyLine[0] && cfg.keyLine[1]) {
                    const std::vector<double>& w0 = (*cfg.keyLine[0])[i];
                    const std::vector<double>& w1 = (*cfg.keyLine[1])[i];
                    double total = 0;
                    for (size_t k = 0; k < w0.size(); ++k) {
                        sampleWeights.push_back((1 - s) * w0[k] + s * w1[k]);
                        total += sampleWeights.back();
                    }
                    if (total <= 0) continue;
                }
                bp.ids[kEdge].push_back(
                    pr.AddResidualBlock(EdgeResidual::Create(field, cfg.samples, cfg.edgeKind, weight, std::move(sampleWeights)),
                                        loss, blocks.at(f, segs[i].a), blocks.at(f, segs[i].b)));
            }
        }
        if (cfg.region && w.region > 0 && centres) {
            auto it = centres->frames.find(f);
            if (it != centres->frames.end())
                for (int j = 0; j < rig.numParts() && j < static_cast<int>(it->second.size()); ++j) {
                    const PartCentre& c = it->second[static_cast<size_t>(j)];
                    // A centre a person edited is trusted fully: full weight and no robust loss (it is
                    // the person's answer, not an outlier to discount however far the part must move).
                    const bool edited = isEdited(c);
                    double trust = cfg.confidence && !edited ? std::clamp(c.confidence, 0.0, 1.0) : 1.0;
                    if (cfg.regionTrust && !edited) trust *= cfg.regionTrust->at(f)[static_cast<size_t>(j)];
                    const double weight = w.region * trust;
                    if (weight <= 0) continue;
                    const Part& part = rig.parts()[static_cast<size_t>(j)];
                    std::vector<double*> v;
                    for (int p : part.points) v.push_back(blocks.at(f, p));
                    ceres::LossFunction* loss =
                        cfg.regionLoss > 0 && !edited ? new ceres::CauchyLoss(std::sqrt(weight) * cfg.regionLoss) : nullptr;
                    bp.ids[kRegion].push_back(pr.AddResidualBlock(
                        RegionResidual::Create(static_cast<int>(part.points.size()), c.xy, weight), loss, v));
                }
        }
        if (cfg.trackTargets && cfg.trackWeight > 0) {
            const Positions& target = cfg.trackTargets->xy.at(f);
            const std::vector<double>& trust = cfg.trackTargets->trust.at(f);
            for (int p = 0; p < rig.numPoints(); ++p) {
                const double weight = cfg.trackWeight * trust[static_cast<size_t>(p)];
                if (weight < 1e-3 * cfg.trackWeight || pinned.count({f, p})) continue;
                ceres::LossFunction* loss =
                    cfg.trackLoss > 0 ? new ceres::CauchyLoss(std::sqrt(weight) * cfg.trackLoss) : nullptr;
                const cv::Matx22d metric = cfg.trackTargets->metric.empty()
                                               ? cv::Matx22d::eye()
                                               : cfg.trackTargets->metric.at(f)[static_cast<size_t>(p)];
                const double zone = cfg.trackZoneBySpread ? trackZoneFor(*cfg.trackTargets, f, p, cfg.trackZone) : cfg.trackZone;
                pr.AddResidualBlock(TrackResidual::Create(target[static_cast<size_t>(p)], zone, weight, metric), loss,
                                    blocks.at(f, p));
            }
        }
        const ShapeRefs& sh = cfg.shape;
        if (sh.weight > 0) {
            // Every part of the frame as an affine copy of each key's polygon (weighted by closeness
            // in time); the maps are nuisance variables started at the least-squares fit.
            const double s = static_cast<double>(f - sub.firstKey) / (sub.lastKey - sub.firstKey);
            const bool both = sh.first && sh.last;
            const std::pair<int, double> refs[2] = {{sub.firstKey, sh.first ? (both ? 1 - s : 1.0) : 0.0},
                                                    {sub.lastKey, sh.last ? (both ? s : 1.0) : 0.0}};
            for (const auto& [key, share] : refs) {
                if (share <= 0) continue;
                const Positions& keyXY = shot.keyPositions.at(key);
                const double weight = sh.weight * share;
                ceres::LossFunction* loss = nullptr;  // one per key and frame, shared (the problem owns it)
                for (const Part& part : rig.parts()) {
                    if (part.points.size() < 4) continue;  // three points are always an affine copy
                    if (!loss && sh.loss > 0) loss = new ceres::HuberLoss(std::sqrt(weight) * sh.loss);
                    const std::vector<cv::Point2d> u = normalisedShape(keyXY, part.points);
                    std::vector<cv::Point2d> now;
                    for (int p : part.points) now.push_back(blocks.xy(f, p));
                    bp.affine.emplace_back(new double[6]);
                    double* a = bp.affine.back().get();
                    const cv::Matx23d start = fitAffine(u, now);  // Algorithm 1's least-squares map
                    std::copy(start.val, start.val + 6, a);
                    pr.AddParameterBlock(a, 6);
                    bp.frameOf.emplace_back(a, f);
                    for (size_t i = 0; i < part.points.size(); ++i)
                        pr.AddResidualBlock(ShapeResidual::Create(u[i], weight), loss, blocks.at(f, part.points[i]), a);
                }
            }
        }
        const AppearanceRefs& ap = cfg.appearance;
        if (ap.images && ap.weight > 0) {
            const double s = static_cast<double>(f - sub.firstKey) / (sub.lastKey - sub.firstKey);
            const std::pair<const std::vector<AppearanceSamples>*, double> refs[2] = {{ap.first, 1 - s}, {ap.last, s}};
            for (const auto& [ref, share] : refs) {
                if (!ref || share <= 0) continue;
                for (int j = 0; j < rig.numParts(); ++j) {
                    const AppearanceSamples& smp = (*ref)[static_cast<size_t>(j)];
                    if (smp.points.empty()) continue;
                    std::vector<double*> v;
                    for (int p : rig.parts()[static_cast<size_t>(j)].points) v.push_back(blocks.at(f, p));
                    // Per part, the weight is spread over its samples: a big part does not outvote the rest.
                    const double weight = ap.weight * share * 100.0 / static_cast<double>(smp.points.size());
                    pr.AddResidualBlock(AppearanceResidual::Create(ap.images->at(f), smp, ap.robust, weight), nullptr, v);
                }
            }
        }
    }
    return bp;
}

BuiltProblem buildProblem(const Shot& shot, const Subsequence& sub, Blocks& blocks, const Centres* centres,
                          const std::set<std::pair<int, int>>& pinned, const TermConfig& cfg) {
    return buildProblem(shot, sub, blocks, centres, pinned, cfg,
                        Window{sub.firstKey, sub.lastKey, sub.firstKey + 1, sub.lastKey - 1});
}

TermEnergies termEnergies(BuiltProblem& bp, const EnergyWeights& w) {
    TermEnergies e;
    double* out[kNumTerms] = {&e.length, &e.curvature, &e.area, &e.velocity, &e.edge, &e.region};
    const double weight[kNumTerms] = {w.length, w.curvature, w.area, w.velocity, w.edge, w.region};
    for (int t = 0; t < kNumTerms; ++t) {
        if (bp.ids[t].empty() || weight[t] <= 0) continue;
        ceres::Problem::EvaluateOptions eo;
        eo.residual_blocks = bp.ids[t];
        eo.apply_loss_function = false;
        double cost = 0;
        bp.problem->Evaluate(eo, &cost, nullptr, nullptr, nullptr);
        *out[t] = 2.0 * cost / weight[t];
    }
    e.total = w.length * e.length + w.curvature * e.curvature + w.area * e.area + w.velocity * e.velocity +
              w.edge * e.edge + w.region * e.region;
    return e;
}

namespace {

/* The elimination order of a long problem. Minimum degree alone (what Ceres orders Eigen's Cholesky
by) eliminates a part over every frame at once, which couples its neighbours over the whole shot:
the factor fills as frames^2 (docs/solve.md: 8-13 ms per solve at 14 moving frames, 1.95 s
at 198). Groups of a few frames in time order, minimum degree within each (CHOLMOD's
constrained AMD; Eigen's path in Ceres 2.1 ignores groups), keep the factor a band in time: linear. */
constexpr int kFramesPerEliminationGroup = 8;

std::shared_ptr<ceres::ParameterBlockOrdering> timeOrdering(const BuiltProblem& bp) {
    auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
    const int first = bp.frameOf.empty() ? 0 : bp.frameOf.front().second;  // the window's first frame's points come first
    for (const auto& [block, f] : bp.frameOf) ordering->AddElementToGroup(block, (f - first) / kFramesPerEliminationGroup);
    return ordering;
}

}  // namespace

bool usesSuiteSparse(const SolveOptions& o, int variableFrames) {
    if (!ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)) return false;
    return o.backend == SparseBackend::SuiteSparse ||
           (o.backend == SparseBackend::Auto && variableFrames > kAutoEigenMaxFrames);
}

StageReport runStage(BuiltProblem& bp, const SolveOptions& o, const std::string& name) {
    ceres::Solver::Options so;
    so.minimizer_type = ceres::TRUST_REGION;
    so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
    so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    if (usesSuiteSparse(o, bp.variableFrames)) {
        so.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
        so.linear_solver_ordering = timeOrdering(bp);
    } else {
        so.sparse_linear_algebra_library_type = ceres::EIGEN_SPARSE;
    }
    so.num_threads = 1;  // determinism: parallelism is across subsequences
    so.max_num_iterations = o.maxIterations;
    so.function_tolerance = o.functionTolerance;
    so.parameter_tolerance = o.parameterTolerance;
    so.gradient_tolerance = o.gradientTolerance;
    so.logging_type = ceres::SILENT;
    so.minimizer_progress_to_stdout = false;
    ceres::Solver::Summary sum;
    ceres::Solve(so, bp.problem.get(), &sum);
    StageReport r;
    r.name = name;
    r.iterations = sum.num_successful_steps + sum.num_unsuccessful_steps;
    r.termination = ceres::TerminationTypeToString(sum.termination_type);
    r.initialCost = sum.initial_cost;
    r.finalCost = sum.final_cost;
    return r;
}

std::string sigmaName(double s) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", s);
    return buf;
}

namespace {

/** @p src in floats times @p unit, blurred by @p sigma (0: not blurred), at full size but with values
only inside @p window (empty: the whole image): the samplers copy out just their window, the other pixels are never read. Only
the window and the kernel's reach around it are converted and blurred; OpenCV's filters read the
pixels around an ROI, so the values are the whole image's blur bit for bit, at a fraction of the cost
and memory. Not for kernels under 7 taps (sigma < 0.75): OpenCV's 5-tap path rounds differently by
position, so those blur the whole image. */
cv::Mat floatsInWindow(const cv::Mat& src, double unit, double sigma, const cv::Rect& window) {
    const cv::Rect image(0, 0, src.cols, src.rows);
    const cv::Rect inside = window & image;
    const int taps = sigma > 0 ? (cvRound(sigma * 4 * 2 + 1) | 1) : 1;  // GaussianBlur's kernel size for floats
    cv::Mat out;
    if (inside.width < 2 || inside.height < 2 || inside == image || (sigma > 0 && taps < 7)) {
        src.convertTo(out, CV_32F, unit);
        if (sigma > 0) cv::GaussianBlur(out, out, cv::Size(), sigma, sigma, cv::BORDER_REPLICATE);
        return out;
    }
    const int reach = taps / 2;
    const cv::Rect patch =
        cv::Rect(inside.x - reach, inside.y - reach, inside.width + 2 * reach, inside.height + 2 * reach) & image;
    cv::Mat floats;
    src(patch).convertTo(floats, CV_32F, unit);
    out.create(src.size(), CV_MAKETYPE(CV_32F, src.channels()));
    cv::Mat dst = out(inside);
    const cv::Mat from = floats(inside - patch.tl());
    if (sigma > 0)
        cv::GaussianBlur(from, dst, cv::Size(), sigma, sigma, cv::BORDER_REPLICATE);
    else
        from.copyTo(dst);
    return out;
}

//! floatsInWindow's values over the whole image, made anew by each call (a sampler's rebuild).
std::function<cv::Mat()> wholeFloats(const cv::Mat& src, double unit, double sigma) {
    return [src, unit, sigma] { return floatsInWindow(src, unit, sigma, cv::Rect()); };
}

}  // namespace

const std::map<int, DistanceSampler>& StageData::fields(double sigma, FieldInterpolation sharp) {
    auto key = std::make_pair(sigma, static_cast<int>(sharp));
    auto it = fieldCache_.find(key);
    if (it != fieldCache_.end()) return it->second;
    std::map<int, DistanceSampler>& out = fieldCache_[key];
    std::vector<std::pair<int, cv::Mat>> frames(fields_.begin(), fields_.end());
    std::vector<DistanceSampler> made(frames.size());
    // Frame by frame in parallel (each writes its own slot).
    cv::parallel_for_(cv::Range(0, static_cast<int>(frames.size())), [&](const cv::Range& r) {
        for (int i = r.start; i < r.end; ++i) {
            const cv::Mat& d = frames[static_cast<size_t>(i)].second;
            if (sigma <= 0) {
                made[static_cast<size_t>(i)] = DistanceSampler(d, sharp, penalty_);  // shares the field: a window would be a copy
                continue;
            }
            made[static_cast<size_t>(i)] = DistanceSampler(floatsInWindow(d, 1.0, sigma, window_), FieldInterpolation::Bilinear,
                                                           penalty_, window_, wholeFloats(d, 1.0, sigma));
        }
    });
    for (size_t i = 0; i < frames.size(); ++i) out[frames[i].first] = std::move(made[i]);
    return out;
}

const std::map<int, ImageSampler>& StageData::images(double sigma) {
    auto it = imageCache_.find(sigma);
    if (it != imageCache_.end()) return it->second;
    std::map<int, ImageSampler>& out = imageCache_[sigma];
    std::vector<int> frames;
    for (const auto& kv : fields_) frames.push_back(kv.first);
    std::vector<ImageSampler> made(frames.size());
    cv::parallel_for_(cv::Range(0, static_cast<int>(frames.size())), [&](const cv::Range& r) {
        for (int i = r.start; i < r.end; ++i) {
            const cv::Mat& plate = plates_.at(frames[static_cast<size_t>(i)]);
            made[static_cast<size_t>(i)] =
                ImageSampler(floatsInWindow(plate, 1.0 / 255.0, sigma, window_), window_, wholeFloats(plate, 1.0 / 255.0, sigma));
        }
    });
    for (size_t i = 0; i < frames.size(); ++i) out[frames[i]] = std::move(made[i]);
    return out;
}

ImageSampler StageData::image(double sigma, int f) const {
    const std::function<cv::Mat()> blurred = wholeFloats(plates_.at(f), 1.0 / 255.0, sigma);
    const cv::Mat b = blurred();
    return ImageSampler(b, cv::Rect(0, 0, b.cols, b.rows), blurred);  // the whole as its window: not copied
}


Blocks startBlocks(const SolveInputs& in, const Subsequence& sub, bool& fromInit) {
    const Shot& shot = *in.shot;
    const int np = shot.rig.numPoints();
    Blocks blocks(sub.firstKey, sub.numFrames(), np);
    for (int f = sub.firstKey; f <= sub.lastKey; ++f) {
        const Positions start = shot.interpolate(f);
        for (int p = 0; p < np; ++p) blocks.set(f, p, start[static_cast<size_t>(p)]);
    }
    fromInit = false;
    if (in.init)
        for (int f = sub.firstKey + 1; f < sub.lastKey; ++f) {
            auto it = in.init->frames.find(f);
            if (it == in.init->frames.end()) continue;
            for (int p = 0; p < np; ++p) blocks.set(f, p, it->second.xy[static_cast<size_t>(p)]);
            fromInit = true;
        }
    return blocks;
}

std::set<std::pair<int, int>> placePins(const SolveInputs& in, const Subsequence& sub, Blocks& blocks) {
    std::set<std::pair<int, int>> pinned;
    for (const Pin& pin : in.pins) {
        if (!sub.isIntermediate(pin.frame)) continue;  // solveShot checked the pins once
        pinned.insert({pin.frame, pin.point});
        blocks.set(pin.frame, pin.point, pin.xy);
    }
    return pinned;
}

}  // namespace detail
}  // namespace ccap
}  // namespace cv

// The space-time problem of one subsequence in Ceres, its staged solve, and SOLVED.json.
#include <opencv2/ccap/solver.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <memory>
#include <set>

#include <ceres/ceres.h>
#include <opencv2/imgproc.hpp>

#include <opencv2/ccap/error.hpp>

#include "flow_tracks.hpp"
#include "solve_internal.hpp"

namespace cv {
namespace ccap {

namespace {

enum Term { kLength, kCurvature, kArea, kVelocity, kEdge, kRegion, kNumTerms };

//! Point positions of one subsequence, one 2-vector parameter block per (frame, point).
struct Blocks {
    int first = 0, numFrames = 0, numPoints = 0;
    std::vector<double> data;
    Blocks(int firstFrame, int frames, int points)
        : first(firstFrame), numFrames(frames), numPoints(points), data(static_cast<size_t>(frames * points * 2)) {}
    double* at(int frame, int point) { return &data[static_cast<size_t>(((frame - first) * numPoints + point) * 2)]; }
    const double* at(int frame, int point) const {
        return &data[static_cast<size_t>(((frame - first) * numPoints + point) * 2)];
    }
    cv::Point2d xy(int frame, int point) const {
        const double* p = at(frame, point);
        return {p[0], p[1]};
    }
    void set(int frame, int point, cv::Point2d v) {
        double* p = at(frame, point);
        p[0] = v.x;
        p[1] = v.y;
    }
};

//! Frames of one Ceres problem: [lo, hi] hold parameter blocks (temporal terms run over them);
//! intermediate frames in [varLo, varHi] are variables and carry the spatial terms.
struct Window {
    int lo = 0, hi = 0, varLo = 0, varHi = 0;
};

//! Appearance references of one stage: per part, the samples of the first and the last key.
struct AppearanceRefs {
    const std::map<int, ImageSampler>* images = nullptr;  // frame -> plate (blurred for the stage)
    const std::vector<AppearanceSamples>* first = nullptr;
    const std::vector<AppearanceSamples>* last = nullptr;
    double weight = 0, robust = 0;
};

//! Shape references of one stage: which keys' polygons a frame's parts are affine copies of.
struct ShapeRefs {
    double weight = 0, loss = 0;  // per vertex; Huber scale in px (0: none)
    bool first = true, last = true;
};

//! What one Ceres problem holds (one stage).
struct TermConfig {
    bool temporal = true, edge = true, region = true;
    EnergyWeights weights;
    int samples = 5;
    EdgeResidualKind edgeKind = EdgeResidualKind::SegmentSum;
    const std::map<int, DistanceSampler>* fields = nullptr;  // intermediate frame -> field
    double edgeLoss = 0, regionLoss = 0, velocityLoss = 0;    // robust scales in residual units (px), 0: none
    bool confidence = false;
    bool localCurvature = false;
    AppearanceRefs appearance;
    ShapeRefs shape;
    //! Per segment, the edge-sample weights on the first and the last key (keyLineWeights); empty: all 1.
    const std::vector<std::vector<double>>* keyLine[2] = {nullptr, nullptr};
    //! Dense flow by frame f: from f to f + 1 (forward) and from f + 1 to f (backward); null: no flow term.
    const std::map<int, FlowSampler>* flowForward = nullptr;
    const std::map<int, FlowSampler>* flowBackward = nullptr;
    double flowWeight = 0, flowLoss = 0;
    const std::vector<double>* flowTrust = nullptr;  //!< per point, factor on flowWeight (loopTrust); null: 1
    //! Per intermediate frame, a factor per part on the region weight (flowCheckedTrust); null: 1.
    const std::map<int, std::vector<double>>* regionTrust = nullptr;
};

struct BuiltProblem {
    std::unique_ptr<ceres::Problem> problem;
    std::vector<ceres::ResidualBlockId> ids[kNumTerms];
    std::vector<std::unique_ptr<double[]>> affine;  // the shape term's nuisance 2x3 maps (stable addresses)
};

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

BuiltProblem buildProblem(const Shot& shot, const Subsequence& sub, Blocks& blocks, const Centers* centers,
                          const std::set<std::pair<int, int>>& pinned, const TermConfig& cfg, Window win) {
    const Rig& rig = shot.rig;
    BuiltProblem bp;
    ceres::Problem::Options po;
    bp.problem = std::make_unique<ceres::Problem>(po);
    ceres::Problem& pr = *bp.problem;
    auto variable = [&](int f) { return f >= win.varLo && f <= win.varHi && sub.isIntermediate(f); };
    for (int f = win.lo; f <= win.hi; ++f)
        for (int p = 0; p < rig.numPoints(); ++p) {
            pr.AddParameterBlock(blocks.at(f, p), 2);
            // Keys are not variables (paper 2.2.2); pins are hard constraints (2.2.3).
            if (!variable(f) || pinned.count({f, p})) pr.SetParameterBlockConstant(blocks.at(f, p));
        }
    const auto& segs = rig.segments();
    const auto& nb = rig.curvatureNeighbours();
    const EnergyWeights& w = cfg.weights;
    if (cfg.temporal) {
        for (int f = win.lo; f < win.hi; ++f) {
            const int g = f + 1;
            if (w.length > 0)
                for (const Segment& s : segs)
                    bp.ids[kLength].push_back(pr.AddResidualBlock(createLengthCost(w.length), nullptr, blocks.at(f, s.a),
                                                                  blocks.at(f, s.b), blocks.at(g, s.a), blocks.at(g, s.b)));
            if (w.curvature > 0)
                for (int p = 0; p < rig.numPoints(); ++p)
                    bp.ids[kCurvature].push_back(pr.AddResidualBlock(
                        cfg.localCurvature ? createLocalCurvatureCost(w.curvature) : createCurvatureCost(w.curvature),
                        nullptr, blocks.at(f, p), blocks.at(f, nb[p][0]), blocks.at(f, nb[p][1]), blocks.at(g, p),
                        blocks.at(g, nb[p][0]), blocks.at(g, nb[p][1])));
            if (w.area > 0)
                for (const Part& part : rig.parts()) {
                    std::vector<double*> v;
                    for (int p : part.points) v.push_back(blocks.at(f, p));
                    for (int p : part.points) v.push_back(blocks.at(g, p));
                    bp.ids[kArea].push_back(
                        pr.AddResidualBlock(createAreaCost(static_cast<int>(part.points.size()), w.area), nullptr, v));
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
                    pr.AddResidualBlock(createFlowCost(fwd, weight), loss, blocks.at(f, p), blocks.at(f + 1, p));
                    pr.AddResidualBlock(createFlowCost(bwd, weight), loss, blocks.at(f + 1, p), blocks.at(f, p));
                }
            }
        if (w.velocity > 0)
            for (int f = win.lo; f + 2 <= win.hi; ++f)
                for (int p = 0; p < rig.numPoints(); ++p)
                    bp.ids[kVelocity].push_back(pr.AddResidualBlock(createVelocityCost(w.velocity), velocityLoss(),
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
                    pr.AddResidualBlock(createEdgeCost(field, cfg.samples, cfg.edgeKind, weight, std::move(sampleWeights)),
                                        loss, blocks.at(f, segs[i].a), blocks.at(f, segs[i].b)));
            }
        }
        if (cfg.region && w.region > 0 && centers) {
            auto it = centers->frames.find(f);
            if (it != centers->frames.end())
                for (int j = 0; j < rig.numParts() && j < static_cast<int>(it->second.size()); ++j) {
                    const PartCenter& c = it->second[static_cast<size_t>(j)];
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
                        createRegionCost(static_cast<int>(part.points.size()), c.xy, weight), loss, v));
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
                    for (size_t i = 0; i < part.points.size(); ++i)
                        pr.AddResidualBlock(createShapeCost(u[i], weight), loss, blocks.at(f, part.points[i]), a);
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
                    pr.AddResidualBlock(createAppearanceCost(ap.images->at(f), smp, ap.robust, weight), nullptr, v);
                }
            }
        }
    }
    return bp;
}

BuiltProblem buildProblem(const Shot& shot, const Subsequence& sub, Blocks& blocks, const Centers* centers,
                          const std::set<std::pair<int, int>>& pinned, const TermConfig& cfg) {
    return buildProblem(shot, sub, blocks, centers, pinned, cfg,
                        Window{sub.firstKey, sub.lastKey, sub.firstKey + 1, sub.lastKey - 1});
}

//! Unweighted, loss-free sum of squares per term (the paper's E_term), and the weighted total.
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

StageReport runStage(BuiltProblem& bp, const SolveOptions& o, const std::string& name) {
    ceres::Solver::Options so;
    so.minimizer_type = ceres::TRUST_REGION;
    so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
    so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    so.sparse_linear_algebra_library_type =
        o.backend == SparseBackend::SuiteSparse && ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)
            ? ceres::SUITE_SPARSE
            : ceres::EIGEN_SPARSE;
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

/** Region-term trust from the flow (improved mode): where the two flow tracks of a part agree and
the flow carries the part from key to key (its points' loop trust), a pretracked centre far from the
tracks' time-blended centre is more likely a look-alike than the part, so its weight falls as
(tolerance / distance)^2 beyond the tolerance, which grows with the tracks' disagreement; a flow that
lost the part cannot overrule the pretrack. */
std::map<int, std::vector<double>> flowCheckedTrust(const Shot& shot, const Subsequence& sub, const Centers& centers,
                                                    const detail::Tracks track[2], const std::vector<double>& pointTrust, double minTolerance,
                                                    double spreadFactor) {
    std::map<int, std::vector<double>> out;
    const Rig& rig = shot.rig;
    for (int f = sub.firstKey + 1; f < sub.lastKey; ++f) {
        const double s = static_cast<double>(f - sub.firstKey) / (sub.lastKey - sub.firstKey);
        std::vector<double>& trust = out[f];
        trust.assign(static_cast<size_t>(rig.numParts()), 1.0);
        auto it = centers.frames.find(f);
        if (it == centers.frames.end()) continue;
        for (int j = 0; j < rig.numParts() && j < static_cast<int>(it->second.size()); ++j) {
            const Part& part = rig.parts()[static_cast<size_t>(j)];
            cv::Point2d centre(0, 0);
            double spread = 0;
            for (int p : part.points) {
                const cv::Point2d a = track[0].at(f)[static_cast<size_t>(p)], b = track[1].at(f)[static_cast<size_t>(p)];
                centre += a * (1 - s) + b * s;
                spread += cv::norm(a - b);
            }
            const double n = static_cast<double>(part.points.size());
            centre *= 1.0 / n;
            const double tolerance = std::max(minTolerance, spreadFactor * spread / n);
            double verified = 0;  // the tracks' own trust over the part (loopTrust)
            for (int p : part.points) verified += pointTrust[static_cast<size_t>(p)] / n;
            const double d = cv::norm(it->second[static_cast<size_t>(j)].xy - centre);
            if (d > tolerance) trust[static_cast<size_t>(j)] = 1 - verified * (1 - (tolerance / d) * (tolerance / d));
        }
    }
    return out;
}

//! Blurred copies of the fields and plates of a subsequence, made once per sigma.
class StageData {
public:
    StageData(const std::map<int, cv::Mat>& fields, const std::map<int, cv::Mat>& plates, double outsidePenalty)
        : fields_(fields), plates_(plates), penalty_(outsidePenalty) {}

    const std::map<int, DistanceSampler>& fields(double sigma, FieldInterpolation sharp) {
        auto key = std::make_pair(sigma, static_cast<int>(sharp));
        auto it = fieldCache_.find(key);
        if (it != fieldCache_.end()) return it->second;
        std::map<int, DistanceSampler>& out = fieldCache_[key];
        for (const auto& [f, d] : fields_) {
            if (sigma <= 0) {
                out[f] = DistanceSampler(d, sharp, penalty_);
            } else {
                cv::Mat b;
                cv::GaussianBlur(d, b, cv::Size(), sigma, sigma, cv::BORDER_REPLICATE);
                out[f] = DistanceSampler(b, FieldInterpolation::Bilinear, penalty_);
            }
        }
        return out;
    }
    const std::map<int, ImageSampler>& images(double sigma) {
        auto it = imageCache_.find(sigma);
        if (it != imageCache_.end()) return it->second;
        std::map<int, ImageSampler>& out = imageCache_[sigma];
        for (const auto& [f, img] : plates_) {
            cv::Mat b;
            img.convertTo(b, CV_32F, 1.0 / 255.0);
            if (sigma > 0) cv::GaussianBlur(b, b, cv::Size(), sigma, sigma, cv::BORDER_REPLICATE);
            out[f] = ImageSampler(b);
        }
        return out;
    }

private:
    const std::map<int, cv::Mat>& fields_;
    const std::map<int, cv::Mat>& plates_;
    double penalty_;
    std::map<std::pair<double, int>, std::map<int, DistanceSampler>> fieldCache_;
    std::map<double, std::map<int, ImageSampler>> imageCache_;
};

//! The start of a subsequence: the keys' interpolation, or the last solution with --init (fromInit).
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

//! The pins on the subsequence's intermediate frames, placed in @p blocks (hard constraints, 2.2.3).
std::set<std::pair<int, int>> placePins(const SolveInputs& in, const Subsequence& sub, Blocks& blocks) {
    std::set<std::pair<int, int>> pinned;
    for (const Pin& pin : in.pins) {
        if (!sub.isIntermediate(pin.frame)) continue;  // solveShot checked the pins once
        pinned.insert({pin.frame, pin.point});
        blocks.set(pin.frame, pin.point, pin.xy);
    }
    return pinned;
}

}  // namespace

namespace detail {

/** Everything of one subsequence that depends only on the shot, its fields and plates and the options
(not on centres, pins or init): built once, in the order solveSubsequence always built it. Holds
pointers into itself (StageData), so it is neither copied nor moved. */
class SubsequenceEvidence {
public:
    SubsequenceEvidence(const Shot& shot, const Subsequence& s, const FieldLoader& fieldLoader,
                        const FieldLoader& plateLoader, const SolveOptions& o)
        : sub(s), improved(o.mode == EnergyMode::Improved), useAppearance(improved && plateLoader && o.appearanceWeight > 0),
          useFlow(improved && plateLoader && o.flowWeight > 0),
          scale(shot.imageSize.height > 0 ? shot.imageSize.height / 540.0 : 1.0), data(fields, plates, o.outsidePenalty) {
        for (int f = sub.firstKey + 1; f < sub.lastKey; ++f) fields[f] = fieldLoader(f);
        if (useAppearance || useFlow)
            for (int f = sub.firstKey; f <= sub.lastKey; ++f) plates[f] = plateLoader(f);
        if (!improved || sub.numFrames() < 3) return;  // only the improved solve reads the rest
        if (useFlow) {
            for (int f = sub.firstKey; f < sub.lastKey; ++f) {
                flowForward[f] = FlowSampler(denseFlow(plates.at(f), plates.at(f + 1)));
                flowBackward[f] = FlowSampler(denseFlow(plates.at(f + 1), plates.at(f)));
            }
            track[0] = denseFlowTrack(shot, sub, flowForward, 0);
            track[1] = denseFlowTrack(shot, sub, flowBackward, 1);
            const double tolerance = o.flowLoopTolerance * scale;
            flowTrust = loopTrust(shot, sub, track, tolerance);
            if (o.lucasKanadeTracks) {
                // The flow start, the centre check and the evidence read, per point, the better-closing
                // tracks of the two trackers; the flow term keeps the dense flow's own trust.
                const Tracks lk[2] = {lucasKanadeTrack(shot, sub, plates, 0, scale),
                                      lucasKanadeTrack(shot, sub, plates, 1, scale)};
                takeBetterClosingTracks(shot, sub, track, lk);
            }
            trackTrust = loopTrust(shot, sub, track, tolerance);
        }
        if (o.edgeFromKeys)
            for (int k = 0; k < 2; ++k) {
                const int key = k == 0 ? sub.firstKey : sub.lastKey;
                const DistanceSampler keyField(fieldLoader(key), FieldInterpolation::Paper, o.outsidePenalty);
                const Positions& xy = shot.keyPositions.at(key);
                for (const Segment& seg : shot.rig.segments())
                    keyLine[k].push_back(keyLineWeights(keyField, xy[static_cast<size_t>(seg.a)], xy[static_cast<size_t>(seg.b)],
                                                        o.edgeSamples, o.keyLineNear * scale, o.keyLineFar * scale));
            }
        // Appearance samples of every part on both keys (their colours re-read per blur level in refsFor).
        if (useAppearance)
            for (int k = 0; k < 2; ++k) {
                const int key = k == 0 ? sub.firstKey : sub.lastKey;
                for (const Part& part : shot.rig.parts())
                    keySamples[k].push_back(
                        appearanceSamples(plates.at(key), partPolygon(part, shot.keyPositions.at(key)), o.appearanceSamples));
            }
    }
    SubsequenceEvidence(const SubsequenceEvidence&) = delete;
    SubsequenceEvidence& operator=(const SubsequenceEvidence&) = delete;

    //! Key @p k's (0 first, 1 last) appearance samples with the colours of its plate blurred by @p sigma.
    const std::vector<AppearanceSamples>& colouredSamples(int k, double sigma) {
        auto it = coloured[k].find(sigma);
        if (it != coloured[k].end()) return it->second;
        const ImageSampler& image = data.images(sigma).at(k == 0 ? sub.firstKey : sub.lastKey);
        std::vector<AppearanceSamples>& out = coloured[k][sigma];
        for (const auto& smp : keySamples[k]) out.push_back(recolour(smp, image));
        return out;
    }

    const Subsequence sub;
    const bool improved, useAppearance, useFlow;
    const double scale;  // lengths in the options are at 540 lines
    std::map<int, cv::Mat> fields, plates;  // intermediate frames' fields; every frame's plate (appearance, flow)
    StageData data;                         // their blurred copies, made on first use per sigma
    std::map<int, FlowSampler> flowForward, flowBackward;
    Tracks track[2];                    // per point the better-closing of the dense flow's and LK's tracks
    std::vector<double> flowTrust;      // the dense flow's loop trust (the flow term)
    std::vector<double> trackTrust;     // the loop trust of track (the centre check, the evidence)
    std::vector<std::vector<double>> keyLine[2];
    std::vector<AppearanceSamples> keySamples[2];
    std::map<double, std::vector<AppearanceSamples>> coloured[2];  // keySamples' colours per blur level
};

std::shared_ptr<SubsequenceEvidence> buildSubsequenceEvidence(const Shot& shot, const Subsequence& sub,
                                                              const FieldLoader& fields, const FieldLoader& plates,
                                                              const SolveOptions& options) {
    return std::make_shared<SubsequenceEvidence>(shot, sub, fields, plates, options);
}

void warmForResolve(SubsequenceEvidence& ev, const SolveOptions& o) {
    ev.data.fields(0, FieldInterpolation::Paper);  // the reported (paper) energy's
    if (!ev.improved || ev.sub.numFrames() < 3) {
        ev.data.fields(0, o.interpolation);
        return;
    }
    // A re-solve from init runs the finest space-time stage only (ImprovedSolve::run).
    const double sigma = (o.blurSigmas.empty() ? 0.0 : o.blurSigmas.back()) * ev.scale;
    ev.data.fields(sigma, o.interpolation);
    if (ev.useAppearance)
        for (int k = 0; k < 2; ++k) ev.colouredSamples(k, sigma);
}

}  // namespace detail

namespace {

/** The improved mode's solve of one subsequence (docs/solve.md, items 1-13): on the image evidence
(flow, key lines, key colours; SubsequenceEvidence), the starts (centres, sequential, flow) and the
space-time stages from each, and the start with the lowest judged cost is kept. Holds pointers into
itself (the TermConfig), so it is neither copied nor moved. */
class ImprovedSolve {
public:
    /** @p window and @p stageOptions: of the space-time stages (a local re-solve, detail::LocalSolve, moves
    fewer frames with fewer iterations; else the whole subsequence and @p o). */
    ImprovedSolve(const SolveInputs& in, const Subsequence& sub, const SolveOptions& o, detail::SubsequenceEvidence& ev,
                  const std::set<std::pair<int, int>>& pinned, const TermConfig& paperCfg, Window window,
                  const SolveOptions& stageOptions)
        : in_(in), shot_(*in.shot), sub_(sub), o_(o), ev_(ev), data_(ev.data), pinned_(pinned),
          useAppearance_(ev.useAppearance), useFlow_(ev.useFlow), scale_(ev.scale), window_(window),
          stageOptions_(stageOptions) {
        base_ = paperCfg;
        base_.edgeKind = EdgeResidualKind::PerSample;
        base_.edgeLoss = o.edgeLossScale * scale_;
        base_.regionLoss = o.regionLossScale * scale_;
        base_.velocityLoss = o.velocityLossScale * scale_;
        base_.confidence = o.confidenceWeights;
        base_.localCurvature = o.localCurvature;
        base_.weights.velocity = o.improvedVelocityWeight;
        base_.weights.region = o.improvedRegionWeight;
        base_.shape.weight = o.shapeWeight;
        base_.shape.loss = o.shapeLossScale * scale_;
        if (useFlow_) {
            base_.flowForward = &ev_.flowForward;
            base_.flowBackward = &ev_.flowBackward;
            base_.flowWeight = o_.flowWeight;
            base_.flowLoss = o_.flowLossScale * scale_;
            base_.flowTrust = &ev_.flowTrust;
            // The centres may change between re-solves (SolveSession): their trust is not evidence.
            if (in_.centers && o_.flowCheckCentres) {
                regionTrust_ = flowCheckedTrust(shot_, sub_, *in_.centers, ev_.track, ev_.trackTrust,
                                                o_.flowCheckTolerance * scale_, 2.0);
                base_.regionTrust = &regionTrust_;
            }
        }
        if (o.edgeFromKeys)
            for (int k = 0; k < 2; ++k) base_.keyLine[k] = &ev_.keyLine[k];
    }
    ImprovedSolve(const ImprovedSolve&) = delete;
    ImprovedSolve& operator=(const ImprovedSolve&) = delete;

    /** Per intermediate frame and part, the evidence at the solution @p blocks: the edge share uses the
    unblurred field and the key-line weights of item 10 (all 1 without them), on a line = within 2 px
    (fully) to 5 px (not at all) at 540 lines; the flow distance is given where the part's points'
    mean loop trust is at least one half. */
    std::map<int, std::vector<PartEvidence>> evidence(const Blocks& blocks) {
        const Rig& rig = shot_.rig;
        const double near = 2.0 * scale_, far = 5.0 * scale_;
        std::map<std::pair<int, int>, size_t> segmentIndex;
        for (size_t i = 0; i < rig.segments().size(); ++i) {
            const Segment& seg = rig.segments()[i];
            segmentIndex[{std::min(seg.a, seg.b), std::max(seg.a, seg.b)}] = i;
        }
        const std::map<int, DistanceSampler>& sharp = data_.fields(0, FieldInterpolation::Paper);
        std::map<int, std::vector<PartEvidence>> out;
        for (int f = sub_.firstKey + 1; f < sub_.lastKey; ++f) {
            const double s = static_cast<double>(f - sub_.firstKey) / (sub_.lastKey - sub_.firstKey);
            const std::vector<PartCenter>* centres = nullptr;
            if (in_.centers) {
                auto it = in_.centers->frames.find(f);
                if (it != in_.centers->frames.end()) centres = &it->second;
            }
            for (int j = 0; j < rig.numParts(); ++j) {
                const std::vector<int>& pts = rig.parts()[static_cast<size_t>(j)].points;
                const double n = static_cast<double>(pts.size());
                PartEvidence e;
                double onLine = 0, total = 0;
                cv::Point2d mean(0, 0), flowMean(0, 0);
                double trust = 0;
                for (size_t i = 0; i < pts.size(); ++i) {
                    const int a = pts[i], b = pts[(i + 1) % pts.size()];
                    const cv::Point2d pa = blocks.xy(f, a), pb = blocks.xy(f, b);
                    mean += pa * (1.0 / n);
                    const std::vector<double> here = keyLineWeights(sharp.at(f), pa, pb, o_.edgeSamples, near, far);
                    const size_t seg = segmentIndex.at({std::min(a, b), std::max(a, b)});
                    for (size_t k = 0; k < here.size(); ++k) {
                        const double w = base_.keyLine[0] ? (1 - s) * (*base_.keyLine[0])[seg][k] + s * (*base_.keyLine[1])[seg][k] : 1.0;
                        onLine += w * here[k];
                        total += w;
                    }
                    if (useFlow_) {
                        flowMean += flowBlend(f, a) * (1.0 / n);
                        trust += ev_.trackTrust[static_cast<size_t>(a)] / n;
                    }
                }
                e.edge = total > 0 ? onLine / total : 1.0;
                if (useFlow_ && trust >= 0.5) e.flow = cv::norm(mean - flowMean);
                if (centres && j < static_cast<int>(centres->size())) e.centre = cv::norm(mean - (*centres)[static_cast<size_t>(j)].xy);
                e.flagged = e.edge < o_.flagEdgeShare || e.centre > o_.flagCentreDistance * scale_;
                out[f].push_back(e);
            }
        }
        return out;
    }

    void run(Blocks& blocks, bool fromInit, std::vector<StageReport>& stages) {
        if (o_.centreStart && !fromInit && in_.centers) {
            TermConfig cfg = base_;
            cfg.edge = false;
            BuiltProblem bp = buildProblem(shot_, sub_, blocks, in_.centers, pinned_, cfg);
            stages.push_back(runStage(bp, o_, "centres"));
        }
        const Blocks centreStart = blocks;
        const bool multiStart = o_.sequentialStart && !fromInit && sub_.numFrames() >= 3;
        if (multiStart) stages.push_back(sequentialStart(blocks));
        // A re-solve from --init starts where the last ended: only the fine stage.
        sigmas_ = fromInit ? std::vector<double>{o_.blurSigmas.empty() ? 0.0 : o_.blurSigmas.back()} : o_.blurSigmas;
        if (sigmas_.empty()) sigmas_.push_back(0.0);
        std::vector<Start> starts;
        starts.push_back({"sequential", blocks, {}, 0});
        if (multiStart) {
            // The centre-driven start too (the sequential start can lose a fast part that the centres
            // place well), and the flow tracks blended in time (they hold a part the centres lost).
            starts.push_back({"centres", centreStart, {}, 0});
            if (useFlow_ && o_.flowStart) starts.push_back({"flow", flowStart(blocks), {}, 0});
        }
        size_t best = 0;
        for (size_t i = 0; i < starts.size(); ++i) {
            starts[i].cost = spaceTime(starts[i].blocks, starts[i].stages);
            if (starts[i].cost < starts[best].cost) best = i;  // ties keep the earlier start
        }
        if (multiStart) {
            StageReport pick;
            pick.name = "start: " + starts[best].name;
            pick.termination = "CONVERGENCE";
            stages.push_back(pick);
        }
        blocks = starts[best].blocks;
        for (const auto& st : starts[best].stages) stages.push_back(st);
    }

private:
    struct Start {
        std::string name;
        Blocks blocks;
        std::vector<StageReport> stages;
        double cost = 0;
    };

    AppearanceRefs refsFor(double sigma, bool first, bool last) {
        AppearanceRefs r;
        if (!useAppearance_) return r;
        r.images = &data_.images(sigma);
        r.weight = o_.appearanceWeight;
        r.robust = o_.appearanceRobust;
        r.first = first ? &ev_.colouredSamples(0, sigma) : nullptr;
        r.last = last ? &ev_.colouredSamples(1, sigma) : nullptr;
        return r;
    }

    /** Sequential start: track frame by frame from each key (small steps stay in the right basin), then
    blend the two passes by distance to their key. */
    StageReport sequentialStart(Blocks& blocks) {
        const int np = shot_.rig.numPoints();
        const Blocks start = blocks;
        Blocks pass[2] = {blocks, blocks};
        int iterations = 0;
        for (int dir = 0; dir < 2; ++dir) {
            Blocks& b = pass[dir];
            const int step = dir == 0 ? 1 : -1;
            const int from = dir == 0 ? sub_.firstKey : sub_.lastKey;
            for (int f = from + step; sub_.isIntermediate(f); f += step) {
                // Start from the previous frame moved by the interpolation's per-frame step.
                for (int p = 0; p < np; ++p)
                    if (!pinned_.count({f, p})) b.set(f, p, b.xy(f - step, p) + (start.xy(f, p) - start.xy(f - step, p)));
                const int lo = dir == 0 ? std::max(sub_.firstKey, f - 2) : f;
                const int hi = dir == 0 ? f : std::min(sub_.lastKey, f + 2);
                for (double sigma : o_.sequentialSigmas) {
                    TermConfig cfg = base_;
                    cfg.fields = &data_.fields(sigma * scale_, o_.interpolation);
                    cfg.appearance = refsFor(sigma * scale_, dir == 0, dir == 1);
                    if (cfg.appearance.images) cfg.appearance.weight *= 2;  // one key only
                    cfg.shape.first = dir == 0;
                    cfg.shape.last = dir == 1;
                    BuiltProblem bp = buildProblem(shot_, sub_, b, in_.centers, pinned_, cfg, Window{lo, hi, f, f});
                    SolveOptions so = o_;
                    so.maxIterations = std::min(o_.maxIterations, o_.sequentialMaxIterations);
                    iterations += runStage(bp, so, "").iterations;
                }
            }
        }
        blendPasses(pass, blocks);
        StageReport st;
        st.name = "sequential";
        st.iterations = iterations;
        st.termination = "CONVERGENCE";
        return st;
    }

    /** The two sequential passes blended into @p blocks: by distance to each pass's key, and per part by
    how well each pass still matches its key's appearance (a pass that lost a part, e.g. behind
    another, gives way to the other). */
    void blendPasses(const Blocks pass[2], Blocks& blocks) {
        const Rig& rig = shot_.rig;
        const int np = rig.numPoints();
        const double fine = (o_.sequentialSigmas.empty() ? 0.0 : o_.sequentialSigmas.back()) * scale_;
        for (int f = sub_.firstKey + 1; f < sub_.lastKey; ++f) {
            const double s = static_cast<double>(f - sub_.firstKey) / (sub_.lastKey - sub_.firstKey);
            std::vector<double> wsum(static_cast<size_t>(np), 0.0), wf(static_cast<size_t>(np), 0.0);
            for (int j = 0; j < rig.numParts(); ++j) {
                double share[2] = {1 - s, s};
                if (useAppearance_) {
                    const AppearanceRefs refs = refsFor(fine, true, true);
                    for (int d = 0; d < 2; ++d) {
                        const AppearanceSamples& smp = (*(d == 0 ? refs.first : refs.last))[static_cast<size_t>(j)];
                        if (smp.points.empty()) continue;
                        std::unique_ptr<ceres::CostFunction> c(
                            createAppearanceCost(refs.images->at(f), smp, o_.appearanceRobust, 1.0));
                        std::vector<const double*> v;
                        for (int p : rig.parts()[static_cast<size_t>(j)].points) v.push_back(pass[d].at(f, p));
                        std::vector<double> r(static_cast<size_t>(c->num_residuals()));
                        c->Evaluate(v.data(), r.data(), nullptr);
                        double e = 0;
                        for (double x : r) e += x * x;
                        e /= static_cast<double>(r.size());
                        share[d] /= e + 1e-4;
                    }
                }
                const double total = share[0] + share[1];
                for (int p : rig.parts()[static_cast<size_t>(j)].points) {
                    wf[static_cast<size_t>(p)] += share[0] / total;
                    wsum[static_cast<size_t>(p)] += 1;
                }
            }
            for (int p = 0; p < np; ++p) {
                if (pinned_.count({f, p})) continue;
                const double a = wsum[static_cast<size_t>(p)] > 0 ? wf[static_cast<size_t>(p)] / wsum[static_cast<size_t>(p)] : 1 - s;
                blocks.set(f, p, pass[0].xy(f, p) * a + pass[1].xy(f, p) * (1 - a));
            }
        }
    }

    //! The two flow tracks blended in time: (1 - s) forward + s backward; pins stay.
    Blocks flowStart(const Blocks& like) const {
        Blocks b = like;
        for (int f = sub_.firstKey + 1; f < sub_.lastKey; ++f)
            for (int p = 0; p < shot_.rig.numPoints(); ++p)
                if (!pinned_.count({f, p})) b.set(f, p, flowBlend(f, p));
        return b;
    }

    //! Point @p p on frame @p f as the two flow tracks put it, blended by the frame's place between the keys.
    cv::Point2d flowBlend(int f, int p) const {
        const double s = static_cast<double>(f - sub_.firstKey) / (sub_.lastKey - sub_.firstKey);
        return ev_.track[0].at(f)[static_cast<size_t>(p)] * (1 - s) + ev_.track[1].at(f)[static_cast<size_t>(p)] * s;
    }

    //! The space-time solve from one start; returns the cost the starts are compared by.
    double spaceTime(Blocks& b, std::vector<StageReport>& stages) {
        double pickCost = 0;
        for (double sigma : sigmas_) {
            TermConfig cfg = base_;
            cfg.fields = &data_.fields(sigma * scale_, o_.interpolation);
            cfg.appearance = refsFor(sigma * scale_, true, true);
            BuiltProblem bp = buildProblem(shot_, sub_, b, in_.centers, pinned_, cfg, window_);
            stages.push_back(runStage(bp, stageOptions_, sigma > 0 ? "edge sigma " + sigmaName(sigma) : "edge"));
            pickCost = stages.back().finalCost;
            // The starts differ where the centres and the images disagree, so the centres cannot be
            // the judge: their (robustified) share of the final cost is left out of the comparison.
            if (o_.pickWithoutCentres && !bp.ids[kRegion].empty()) {
                ceres::Problem::EvaluateOptions eo;
                eo.residual_blocks = bp.ids[kRegion];
                double centresCost = 0;
                bp.problem->Evaluate(eo, &centresCost, nullptr, nullptr, nullptr);
                pickCost -= centresCost;
            }
        }
        return pickCost;
    }

    const SolveInputs& in_;
    const Shot& shot_;
    const Subsequence& sub_;
    const SolveOptions& o_;
    detail::SubsequenceEvidence& ev_;
    StageData& data_;
    const std::set<std::pair<int, int>>& pinned_;
    const bool useAppearance_, useFlow_;
    const double scale_;  // lengths in the options are at 540 lines
    const Window window_;
    const SolveOptions& stageOptions_;
    TermConfig base_;
    std::vector<double> sigmas_;
    std::map<int, std::vector<double>> regionTrust_;
};

}  // namespace

namespace detail {

SubResult solveSubsequence(const SolveInputs& in, const SolveOptions& o, SubsequenceEvidence& ev, const LocalSolve* local) {
    const auto t0 = std::chrono::steady_clock::now();
    const Shot& shot = *in.shot;
    const Subsequence& sub = ev.sub;
    const int np = shot.rig.numPoints();
    bool fromInit = false;
    Blocks blocks = startBlocks(in, sub, fromInit);
    const std::set<std::pair<int, int>> pinned = placePins(in, sub, blocks);

    SubResult res;
    SubsequenceReport& rep = res.report;
    rep.index = sub.index;
    rep.firstKey = sub.firstKey;
    rep.lastKey = sub.lastKey;
    rep.pins = static_cast<int>(pinned.size());
    StageData& data = ev.data;
    const bool improved = ev.improved;

    TermConfig paperCfg;
    paperCfg.weights = o.weights;
    paperCfg.samples = o.edgeSamples;
    paperCfg.fields = &data.fields(0, FieldInterpolation::Paper);
    auto evaluate = [&]() {
        BuiltProblem bp = buildProblem(shot, sub, blocks, in.centers, pinned, paperCfg);
        return termEnergies(bp, o.weights);
    };
    rep.before = evaluate();

    Window window{sub.firstKey, sub.lastKey, sub.firstKey + 1, sub.lastKey - 1};
    SolveOptions stageOptions = o;
    if (local) {
        // Frames outside [first, last] stay where init put them; two more each side hold the
        // temporal terms (velocity reaches two frames) of the frames that move.
        window.varLo = std::max(window.varLo, local->first);
        window.varHi = std::min(window.varHi, local->last);
        window.lo = std::max(sub.firstKey, window.varLo - 2);
        window.hi = std::min(sub.lastKey, window.varHi + 2);
        stageOptions.maxIterations = std::min(o.maxIterations, local->maxIterations);
        stageOptions.functionTolerance = std::max(o.functionTolerance, local->functionTolerance);
    }
    if (sub.numFrames() >= 3 && window.varLo <= window.varHi && !improved) {
        TermConfig cfg = paperCfg;
        cfg.fields = &data.fields(0, o.interpolation);
        BuiltProblem bp = buildProblem(shot, sub, blocks, in.centers, pinned, cfg, window);
        rep.stages.push_back(runStage(bp, stageOptions, "paper"));
    } else if (sub.numFrames() >= 3 && window.varLo <= window.varHi) {
        ImprovedSolve solve(in, sub, o, ev, pinned, paperCfg, window, stageOptions);
        solve.run(blocks, fromInit, rep.stages);
        for (auto& [f, e] : solve.evidence(blocks)) res.frames[f].evidence = std::move(e);
    }
    for (const StageReport& s : rep.stages) rep.iterations += s.iterations;
    rep.termination = rep.stages.empty() ? "NO_INTERMEDIATE_FRAMES" : rep.stages.back().termination;
    rep.after = evaluate();

    for (int f = sub.firstKey; f <= sub.lastKey; ++f) {
        SolvedFrame& sf = res.frames[f];
        sf.xy.resize(static_cast<size_t>(np));
        sf.state.resize(static_cast<size_t>(np));
        for (int p = 0; p < np; ++p) {
            sf.xy[static_cast<size_t>(p)] = blocks.xy(f, p);
            sf.state[static_cast<size_t>(p)] =
                !sub.isIntermediate(f) ? PointState::Key : (pinned.count({f, p}) ? PointState::Pin : PointState::Solved);
        }
    }
    rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return res;
}

std::vector<Subsequence> checkedSubsequences(const SolveInputs& in, const SolveOptions& options) {
    CV_Assert(in.shot && in.fields);
    options.validate();
    const Shot& shot = *in.shot;
    std::vector<Subsequence> subs = shot.subsequences();
    if (options.subsequence >= 0) {
        require(options.subsequence < static_cast<int>(subs.size()), "option", "--subsequence",
                "subsequence " + std::to_string(options.subsequence) + " does not exist (the shot has " +
                    std::to_string(subs.size()) + ")");
        subs = {subs[static_cast<size_t>(options.subsequence)]};
    }
    require(options.edgeSamples >= 2, "option", "--samples", "needs at least 2 samples per segment");
    for (const Pin& pin : in.pins) {
        require(pin.point >= 0 && pin.point < shot.rig.numPoints(), "pins", "/pins",
                "unknown point " + std::to_string(pin.point));
        require(pin.frame >= shot.firstFrame && pin.frame <= shot.lastFrame && !shot.isKey(pin.frame), "pins", "/pins",
                "frame " + std::to_string(pin.frame) + " is not an intermediate frame");
    }
    // In-memory inputs get the checks readPinsFile / readSolvedFile(path, shot) make on files, once.
    if (in.init)
        for (const auto& [f, sf] : in.init->frames)
            require(static_cast<int>(sf.xy.size()) == shot.rig.numPoints(), in.initFile, "/frames/" + std::to_string(f) + "/xy",
                    "has " + std::to_string(sf.xy.size()) + " points, the shot has " + std::to_string(shot.rig.numPoints()));
    return subs;
}

Solved joinSubsequences(std::vector<SubResult>& results, const SolveOptions& options) {
    Solved out;
    out.options = options.toJson();
    for (SubResult& r : results) {
        // A key shared by two subsequences is written once (its positions are the same).
        for (auto& [f, sf] : r.frames) out.frames[f] = sf;
        out.subsequences.push_back(r.report);
    }
    return out;
}

}  // namespace detail

std::string solveFailure(const Solved& solved) {
    for (const auto& r : solved.subsequences)
        for (const auto& st : r.stages)
            if (st.termination == "FAILURE")
                return "subsequence " + std::to_string(r.index) + " (" + std::to_string(r.firstKey) + ".." +
                       std::to_string(r.lastKey) + "): Levenberg-Marquardt failed in stage '" + st.name + "'";
    for (const auto& [f, sf] : solved.frames)
        for (const auto& p : sf.xy)
            if (!std::isfinite(p.x) || !std::isfinite(p.y))
                return "frame " + std::to_string(f) + ": the solve gave a non-finite position";
    return "";
}

TermEnergies evaluatePaperEnergy(const Shot& shot, const Subsequence& sub, const std::map<int, Positions>& frames,
                                 const Centers* centers, const FieldLoader& fields, const SolveOptions& options) {
    Blocks blocks(sub.firstKey, sub.numFrames(), shot.rig.numPoints());
    for (int f = sub.firstKey; f <= sub.lastKey; ++f) {
        const Positions& xy = frames.at(f);
        CV_Assert(static_cast<int>(xy.size()) == shot.rig.numPoints());
        for (int p = 0; p < shot.rig.numPoints(); ++p) blocks.set(f, p, xy[static_cast<size_t>(p)]);
    }
    std::map<int, DistanceSampler> paperFields;
    for (int f = sub.firstKey + 1; f < sub.lastKey; ++f)
        paperFields[f] = DistanceSampler(fields(f), FieldInterpolation::Paper, options.outsidePenalty);
    TermConfig cfg;
    cfg.weights = options.weights;
    cfg.samples = options.edgeSamples;
    cfg.fields = &paperFields;
    BuiltProblem bp = buildProblem(shot, sub, blocks, centers, {}, cfg);
    return termEnergies(bp, options.weights);
}

Solved solveShot(const SolveInputs& in, const SolveOptions& options, const ProgressFn& progress) {
    const std::vector<Subsequence> subs = detail::checkedSubsequences(in, options);
    std::vector<detail::SubResult> results(subs.size());
    std::vector<std::exception_ptr> errors(subs.size());
    std::atomic<int> done{0};
    const int total = static_cast<int>(subs.size());
    cv::parallel_for_(cv::Range(0, total), [&](const cv::Range& r) {
        for (int i = r.start; i < r.end; ++i) {
            try {
                // The same evidence a SolveSession keeps, built and dropped here.
                const auto t0 = std::chrono::steady_clock::now();
                const auto evidence = detail::buildSubsequenceEvidence(*in.shot, subs[static_cast<size_t>(i)], in.fields,
                                                                       in.plates, options);
                detail::SubResult& res = results[static_cast<size_t>(i)];
                res = detail::solveSubsequence(in, options, *evidence);
                res.report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            } catch (...) {
                errors[static_cast<size_t>(i)] = std::current_exception();
                continue;  // a failed solve reports nothing: the error is the one line on stderr
            }
            const int d = ++done;
            if (progress) progress(d, total, "subsequence " + std::to_string(subs[static_cast<size_t>(i)].index));
        }
    }, total);
    for (auto& e : errors)
        if (e) std::rethrow_exception(e);

    return detail::joinSubsequences(results, options);
}

}  // namespace ccap
}  // namespace cv

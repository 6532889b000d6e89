// The improved mode's solve of one subsequence (docs/solve.md, items 1-14): the starts, the
// space-time stages from each, the pick, and the evidence per part and frame.
#include "solver/improved.hpp"

#include <algorithm>
#include <cmath>

#include <ceres/ceres.h>

#include <opencv2/ccap/edges.hpp>
#include "solver/evidence.hpp"
#include "solver/tasks.hpp"

namespace cv {
namespace ccap {
namespace detail {

namespace {

/** Region-term trust from the flow (improved mode): where the two flow tracks of a part agree and
the flow carries the part from key to key (its points' loop trust), a pretracked centre far from the
tracks' time-blended centre is more likely a look-alike than the part, so its weight falls as
(tolerance / distance)^2 beyond the tolerance, which grows with the tracks' disagreement; a flow that
lost the part cannot overrule the pretrack. */
std::map<int, std::vector<double>> flowCheckedTrust(const Shot& shot, const Subsequence& sub, const Centres& centres,
                                                    const detail::Tracks track[2], const std::vector<double>& pointTrust, double minTolerance,
                                                    double spreadFactor) {
    std::map<int, std::vector<double>> out;
    const Rig& rig = shot.rig;
    for (int f = sub.firstKey + 1; f < sub.lastKey; ++f) {
        const double s = static_cast<double>(f - sub.firstKey) / (sub.lastKey - sub.firstKey);
        std::vector<double>& trust = out[f];
        trust.assign(static_cast<size_t>(rig.numParts()), 1.0);
        auto it = centres.frames.find(f);
        if (it == centres.frames.end()) continue;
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
        base_.shape.weight = o.shapeWeight;
        base_.shape.loss = o.shapeLossScale * scale_;
        if (useFlow_) {
            base_.flowForward = &ev_.flowForward;
            base_.flowBackward = &ev_.flowBackward;
            base_.flowWeight = o_.flowWeight;
            base_.flowLoss = o_.flowLossScale * scale_;
            base_.flowTrust = &ev_.flowTrust;
            if (o_.trackWeight > 0 && !ev_.trackTargets.xy.empty()) {
                base_.trackTargets = &ev_.trackTargets;
                base_.trackWeight = o_.trackWeight;
                base_.trackLoss = o_.trackLossScale * scale_;
                base_.trackZone = o_.trackDeadZone * scale_;
                base_.trackZoneBySpread = o_.trackZoneBySpread;
            }
            // The centres may change between re-solves (SolveSession): their trust is not evidence.
            if (in_.centres && o_.flowCheckCentres) {
                regionTrust_ = flowCheckedTrust(shot_, sub_, *in_.centres, ev_.track, ev_.trackTrust,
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
            const std::vector<PartCentre>* centres = nullptr;
            if (in_.centres) {
                auto it = in_.centres->frames.find(f);
                if (it != in_.centres->frames.end()) centres = &it->second;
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
        if (base_.trackTargets) {
            // A pin or an edited centre off a track says the track went wrong before it (correctedTargets).
            std::vector<TrackCorrection> corrections;
            for (const auto& [f, p] : pinned_) corrections.push_back({f, {p}, blocks.xy(f, p)});
            if (in_.centres)
                for (const auto& [f, centres] : in_.centres->frames)
                    for (size_t j = 0; j < centres.size() && j < shot_.rig.parts().size(); ++j)
                        if (isEdited(centres[j])) corrections.push_back({f, shot_.rig.parts()[j].points, centres[j].xy});
            if (!corrections.empty()) {
                correctedTargets_ = correctedTargets(sub_, ev_.trackTargets, corrections, o_.trackDeadZone * scale_);
                base_.trackTargets = &correctedTargets_;
            }
        }
        if (o_.centreStart && !fromInit && in_.centres) {
            TermConfig cfg = base_;
            cfg.edge = false;
            BuiltProblem bp = buildProblem(shot_, sub_, blocks, in_.centres, pinned_, cfg);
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
        // The starts are independent solves: in parallel, on evidence made beforehand (its caches fill
        // on first use), each writing only its own Start.
        for (double sigma : sigmas_) warm(sigma * scale_);
        runTasks(static_cast<int>(starts.size()), [&](int i) {
            Start& st = starts[static_cast<size_t>(i)];
            st.cost = spaceTime(st.blocks, st.stages);
        });
        size_t best = 0;
        for (size_t i = 1; i < starts.size(); ++i)
            if (starts[i].cost < starts[best].cost) best = i;  // ties keep the earlier start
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

    //! Makes what the stages at blur @p sigma (px) read, so that stages running in parallel only read it.
    void warm(double sigma) {
        data_.fields(sigma, o_.interpolation);
        refsFor(sigma, true, true);
    }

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
        const Blocks start = blocks;
        Blocks pass[2] = {blocks, blocks};
        int iterations[2] = {0, 0};
        for (double sigma : o_.sequentialSigmas) warm(sigma * scale_);
        // The two passes are independent: in parallel, each writing only its own pass.
        runTasks(2, [&](int dir) { iterations[dir] = sequentialPass(dir, start, pass[dir]); });
        blendPasses(pass, blocks);
        StageReport st;
        st.name = "sequential";
        st.iterations = iterations[0] + iterations[1];
        st.termination = "CONVERGENCE";
        return st;
    }

    //! One sequential pass from key @p dir (0 first, 1 last) into @p b; returns its LM iterations.
    int sequentialPass(int dir, const Blocks& start, Blocks& b) {
        const int np = shot_.rig.numPoints();
        const int step = dir == 0 ? 1 : -1;
        const int from = dir == 0 ? sub_.firstKey : sub_.lastKey;
        int iterations = 0;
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
                BuiltProblem bp = buildProblem(shot_, sub_, b, in_.centres, pinned_, cfg, Window{lo, hi, f, f});
                SolveOptions so = o_;
                so.maxIterations = std::min(o_.maxIterations, o_.sequentialMaxIterations);
                iterations += runStage(bp, so, "").iterations;
            }
        }
        return iterations;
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
                            AppearanceResidual::Create(refs.images->at(f), smp, o_.appearanceRobust, 1.0));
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
            BuiltProblem bp = buildProblem(shot_, sub_, b, in_.centres, pinned_, cfg, window_);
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
    TrackTargets correctedTargets_;  // the track term's targets where pins and edited centres end a track's trust
};

}  // namespace

std::map<int, std::vector<PartEvidence>> solveImproved(const SolveInputs& in, const Subsequence& sub,
                                                       const SolveOptions& o, SubsequenceEvidence& ev,
                                                       const std::set<std::pair<int, int>>& pinned,
                                                       const TermConfig& paperCfg, Window window,
                                                       const SolveOptions& stageOptions, Blocks& blocks, bool fromInit,
                                                       std::vector<StageReport>& stages) {
    ImprovedSolve solve(in, sub, o, ev, pinned, paperCfg, window, stageOptions);
    solve.run(blocks, fromInit, stages);
    return solve.evidence(blocks);
}

}  // namespace detail
}  // namespace ccap
}  // namespace cv

// The space-time problem of one subsequence in Ceres (paper 2.2.2): the point blocks, which terms a
// stage holds, building the problem and running one Levenberg-Marquardt stage on it (as Ceres'
// examples split BuildOptimizationProblem and SolveOptimizationProblem). Private to lib/src/solver/.
#ifndef CCAP_SRC_SOLVER_PROBLEM_HPP
#define CCAP_SRC_SOLVER_PROBLEM_HPP

#include <map>
#include <memory>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <ceres/problem.h>
#include <opencv2/core.hpp>

#include <opencv2/ccap/energy.hpp>
#include <opencv2/ccap/flow.hpp>
#include <opencv2/ccap/solver.hpp>

#include "energy_terms.hpp"
#include "solver/flow_tracks.hpp"

namespace cv {
namespace ccap {
namespace detail {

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
    //! Per intermediate frame, where the Lucas-Kanade tracks that held put each point (roundTripTargets),
    //! a pull of trackWeight x trust each (Cauchy scale trackLoss px); null: no track term.
    const TrackTargets* trackTargets = nullptr;
    double trackWeight = 0, trackLoss = 0, trackZone = 0;  // trackZone: TrackResidual's dead zone (px)
    bool trackZoneBySpread = false;  // the zone shrinks where both tracks held and agree (trackZoneFor)
};

struct BuiltProblem {
    std::unique_ptr<ceres::Problem> problem;
    std::vector<ceres::ResidualBlockId> ids[kNumTerms];
    std::vector<std::unique_ptr<double[]>> affine;  // the shape term's nuisance 2x3 maps (stable addresses)
    std::vector<std::pair<double*, int>> frameOf;   // every parameter block and its frame (elimination order)
    int variableFrames = 0;                         // frames with points that move
};

/** The problem of @p cfg's terms over @p win's frames of @p blocks (the paper's E, Eqs. 1-9, and the
improved mode's terms); pinned points and key frames are constant blocks. */
BuiltProblem buildProblem(const Shot& shot, const Subsequence& sub, Blocks& blocks, const Centres* centres,
                          const std::set<std::pair<int, int>>& pinned, const TermConfig& cfg, Window win);
//! The same over the whole subsequence.
BuiltProblem buildProblem(const Shot& shot, const Subsequence& sub, Blocks& blocks, const Centres* centres,
                          const std::set<std::pair<int, int>>& pinned, const TermConfig& cfg);

//! Unweighted, loss-free sum of squares per term (the paper's E_term), and the weighted total.
TermEnergies termEnergies(BuiltProblem& bp, const EnergyWeights& w);

/** SparseBackend::Auto's crossing: stages moving more frames than this use CHOLMOD in time order,
shorter ones Eigen's Cholesky (faster on small problems; docs/solve.md has the measurements). */
constexpr int kAutoEigenMaxFrames = 48;
//! Whether a stage moving @p variableFrames frames factorises with SuiteSparse (else Eigen).
bool usesSuiteSparse(const SolveOptions& o, int variableFrames);
//! One Levenberg-Marquardt run on @p bp (one thread: parallelism is across subsequences), named @p name.
StageReport runStage(BuiltProblem& bp, const SolveOptions& o, const std::string& name);

//! A blur sigma as stage names print it ("4", "0.5").
std::string sigmaName(double s);

/** Blurred copies of the fields and plates of a subsequence, made once per sigma. Each holds only the
window set by keepOnly (a 4K plate in floats is 100 MB per sigma) and rebuilds the whole copy if a
read leaves it, so the stages read the same values as from whole copies. */
class StageData {
public:
    StageData(const std::map<int, cv::Mat>& fields, const std::map<int, cv::Mat>& plates, double outsidePenalty)
        : fields_(fields), plates_(plates), penalty_(outsidePenalty) {}

    //! The window (in image pixels) the blurred copies made from now on hold; empty: all.
    void keepOnly(const cv::Rect& window) { window_ = window; }

    //! The intermediate frames' fields blurred by @p sigma (px; 0: unblurred, read with @p sharp).
    const std::map<int, DistanceSampler>& fields(double sigma, FieldInterpolation sharp);
    //! The intermediate frames' plates in 0..1 floats, blurred by @p sigma (px; 0: not blurred).
    const std::map<int, ImageSampler>& images(double sigma);
    /** Frame @p f's plate so, made anew on each call: the terms read no key's plate, only the key's
    samples are recoloured from it, once per sigma (SubsequenceEvidence::colouredSamples). */
    ImageSampler image(double sigma, int f) const;

private:
    const std::map<int, cv::Mat>& fields_;
    const std::map<int, cv::Mat>& plates_;
    double penalty_;
    cv::Rect window_;
    std::map<std::pair<double, int>, std::map<int, DistanceSampler>> fieldCache_;
    std::map<double, std::map<int, ImageSampler>> imageCache_;
};

//! The start of a subsequence: the keys' interpolation, or the last solution with --init (fromInit).
Blocks startBlocks(const SolveInputs& in, const Subsequence& sub, bool& fromInit);

//! The pins on the subsequence's intermediate frames, placed in @p blocks (hard constraints, 2.2.3).
std::set<std::pair<int, int>> placePins(const SolveInputs& in, const Subsequence& sub, Blocks& blocks);

}  // namespace detail
}  // namespace ccap
}  // namespace cv

#endif

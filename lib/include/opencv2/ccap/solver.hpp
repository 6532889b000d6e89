// Builds and solves the space-time energy with Ceres: fixed keys, pins, init (paper 2.2.2, 2.2.3).
#ifndef OPENCV_CCAP_SOLVER_HPP
#define OPENCV_CCAP_SOLVER_HPP

#include <functional>
#include <map>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/energy.hpp>
#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/pretrack.hpp>
#include <opencv2/ccap/progress.hpp>
#include <opencv2/ccap/shot.hpp>

namespace cv {
namespace ccap {

enum class PointState { Key, Pin, Solved };
std::string pointStateName(PointState s);

//! SOLVED.json, version 1.
/** How well one part's solution is supported on one intermediate frame (improved mode), so a person
or a script can see where the result is a guess. Lengths in px. */
struct PartEvidence {
    double edge = 1;    //!< share of the part's outline samples that lie on a line on this frame (0..1; samples off the keys' lines left out)
    double centre = -1; //!< distance from the part's vertex mean to its centre in CENTERS.json; -1: no centres
    double flow = -1;   //!< distance from the part's vertex mean to where the flow tracks put it; -1: the flow is not trusted for this part
    bool flagged = false;  //!< worth a look: edge below SolveOptions::flagEdgeShare or centre beyond flagCentreDistance
};
struct SolvedFrame {
    Positions xy;
    std::vector<PointState> state;
    std::vector<PartEvidence> evidence;  //!< per part on intermediate frames of an improved solve; else empty
};
//! The paper's energy terms (Eqs. 2-9), unweighted; total = sum of weight * term (Eq. 1).
struct TermEnergies {
    double length = 0, curvature = 0, area = 0, velocity = 0, edge = 0, region = 0;
    double total = 0;  //!< weighted sum
};
//! One Levenberg-Marquardt run of a (multi-stage) solve.
struct StageReport {
    std::string name;       //!< e.g. "paper", "centres", "edge sigma 4"
    int iterations = 0;
    std::string termination;
    double initialCost = 0, finalCost = 0;  //!< Ceres cost (1/2 sum of squared, robustified residuals)
};
struct SubsequenceReport {
    int index = 0, firstKey = 0, lastKey = 0;
    TermEnergies before, after;  //!< always the paper's energy (Eq. 1), whatever the mode
    int iterations = 0;          //!< summed over stages
    std::string termination;     //!< of the last stage
    double seconds = 0;          //!< wall time; NOT written to SOLVED.json (see docs/formats/solved.md)
    std::vector<StageReport> stages;
    int pins = 0;                //!< pins applied in this subsequence
};
struct Solved {
    std::string shotPath, centresPath, fieldsDir, pinsPath, initPath;  //!< absolute; empty if unused
    Json options;                            //!< the solve options, for the record
    std::map<int, SolvedFrame> frames;       //!< every frame of the solved subsequences
    std::vector<SubsequenceReport> subsequences;
    Slice slice;                             //!< present in a --subsequence slice (docs/farm.md)
};
constexpr int kSolvedVersion = 1;
//! Reads without checking against a shot (still schema-validated).
Solved readSolvedFile(const std::string& path);
/** @brief Reads and checks against @p shot: at least one frame, every frame inside the shot with one finite
position per rig point, and no frame missing between the first and the last. */
Solved readSolvedFile(const std::string& path, const Shot& shot);
void writeSolvedFile(const std::string& path, const Solved& solved);
Json solvedToJson(const Solved& solved, const std::string& solvedPath);
//! Wall times per subsequence for the sidecar SOLVED.timing.json (kept out of SOLVED.json so that
//! re-runs are byte-identical).
Json solvedTimingJson(const Solved& solved);
//! PATH without ".json" + ".timing.json".
std::string timingSidecarPath(const std::string& solvedPath);

//! Which energy is minimised.
enum class EnergyMode {
    Paper,    //!< exactly Eqs. 1-9, 11, 12: one LM run from the linear interpolation (or --init)
    Improved  //!< ccap's default: centre-driven start, coarse-to-fine edge, robust losses (docs/solve.md)
};
std::string energyModeName(EnergyMode m);
//! "paper" or "improved"; InputError(file "option", "--energy") otherwise.
EnergyMode parseEnergyMode(const std::string& name);

/** @brief Ceres sparse back end for the normal equations. Auto: Eigen's Cholesky for stages of up
to 48 moving frames, SuiteSparse's CHOLMOD with the frames eliminated in time order above (docs/solve.md). */
enum class SparseBackend { EigenSparse, SuiteSparse, Auto };

/** @brief Options of the solve. Defaults are ccap's improved mode; paperOptions() gives the paper. */
struct SolveOptions {
    EnergyMode mode = EnergyMode::Improved;
    //! wL, wC, wA, wV, wE, wR of Eq. 1. Improved mode: wV 1 (true limb swings accelerate) and wR 64 (before the
    //! confidence factor); paperOptions(): the paper's (8, 9, 3, 4, 4, 32).
    EnergyWeights weights{8, 9, 3, 1, 4, 64};
    int edgeSamples = 5;             //!< t of Eq. 7 (paper: 3 to 10 equivalent)
    FieldInterpolation interpolation = FieldInterpolation::Paper;  //!< for the final edge stage
    double outsidePenalty = 1.0;     //!< distance-field slope outside the image, per pixel
    int maxIterations = 200;         //!< per LM run
    double functionTolerance = 1e-7;
    double parameterTolerance = 1e-8;
    double gradientTolerance = 1e-10;
    SparseBackend backend = SparseBackend::Auto;  //!< results do not depend on threads either way

    // Improved mode only (ignored in paper mode). Lengths are in pixels at 540 image lines and scale
    // with the plate height.
    bool centreStart = true;         //!< stage 0: temporal + region terms only, to follow the centres
    std::vector<double> blurSigmas = {4.0, 1.0};  //!< space-time stages, coarse to fine (0: the field itself)
    double edgeLossScale = 4.0;      //!< Huber scale on each edge sample (px); 0: no robust loss
    double regionLossScale = 8.0;    //!< Cauchy scale on the centre offset (px); 0: none
    bool confidenceWeights = true;   //!< multiply the region weight by each centre's confidence (edited: 1)
    bool localCurvature = true;      //!< rotation-invariant curvature term instead of Eq. 3's screen-space one
    double velocityLossScale = 6.0;  //!< Huber scale on each point's acceleration (px/frame^2); 0: none
    bool sequentialStart = true;     //!< track frame by frame from both keys before the space-time solve
    std::vector<double> sequentialSigmas = {8.0, 4.0, 2.0};  //!< blur levels of each sequential step
    int sequentialMaxIterations = 25;  //!< LM iterations per frame and blur level in the sequential start
    double appearanceWeight = 1000.0;  //!< appearance term (key-frame colours warped by each part's affine map); 0: off
    double appearanceRobust = 0.15;  //!< a of a*tanh(r/a) per colour channel (0..1 units)
    int appearanceSamples = 60;      //!< pixels per part and key
    double shapeWeight = 20.0;       //!< per vertex: distance to the best affine copy of its key polygon; 0: off
    double shapeLossScale = 2.0;     //!< Huber scale of the shape term (px); 0: none
    double flowWeight = 50.0;        //!< flow term per point and frame pair, each direction (dense flow between plates); 0: off
    double flowLossScale = 2.0;      //!< Cauchy scale of the flow term (px); 0: none
    double flowLoopTolerance = 5.0;  //!< a point's flow weight is exp(-(miss / this)^2), miss: how far the flow carries it off the other key (px)
    //! DIS's finest pyramid level for the dense flow; 0: by the plate height (cv::ccap::denseFlowFinestLevel:
    //! 1 up to 763 lines, 2 above, a fifth of the cost at 1080p); 1: the preset's at every size
    int flowFinestLevel = 0;
    bool flowCheckCentres = true;    //!< with the flow term: discount a centre far from where both flow tracks put its part
    double flowCheckTolerance = 8.0; //!< ... at least this far (px; more where the two tracks disagree)
    bool flowStart = true;           //!< with the flow term: a third start, the two flow tracks blended in time
    //! with the flow term: per point, Lucas-Kanade's tracks instead of the dense flow's where their key-to-key
    //! loop closes better (for the flow start, the centre check and the evidence)
    bool lucasKanadeTracks = true;
    //! with the flow term: per point and frame, a pull towards where the Lucas-Kanade tracks put it, times
    //! how far they held there (round trip, dense-flow agreement, key look, seen on the key; roundTripTargets),
    //! measured along the local line by trackMetric; a pin off a track ends its trust (docs/solve.md item 15); 0: off.
    double trackWeight = 100.0;
    double trackLossScale = 8.0;      //!< Cauchy scale of the track term (px); 0: none
    double trackDeadZone = 3.0;       //!< within about this of its track a point is barely pulled (px; TrackResidual); 0: none
    //! ... shrinking to the spread of its two tracks where both held (detail::trackZoneFor); false: always trackDeadZone
    bool trackZoneBySpread = true;
    double trackRoundTripTolerance = 2.0;  //!< a track's trust is exp(-(miss / this)^2), miss: its largest LK round-trip miss so far (px)
    double trackAgreeTolerance = 8.0; //!< ... times exp(-(d / this)^2), d: how far the dense flow's track of the same direction is (px); 0: off
    //! ... times how much of the point its key shows (a point hidden behind another part on the key is
    //! tracked as its occluder; detail::seenOnKey); false: not checked
    bool trackSeenOnKey = true;
    //! Along a smooth outline a track's offset counts by min(1, (l2 / l1) / this), the structure tensor's
    //! eigenvalue ratio in LK's window (detail::trackMetric: LK slides along such lines); 0: in full
    double trackAlongRatio = 0.25;
    double trackLookTolerance = 20.0; //!< ... times exp(-(g / this)^2), g: mean colour difference per channel (0..255) of its square and the key's; 0: off
    double trackLookSide = 9.0;       //!< ... that square's side (px)
    bool pickWithoutCentres = true;  //!< starts compared by their final energy less the centres' (region) term
    double flagCentreDistance = 8.0; //!< a part this far from its centre in CENTERS.json is flagged (px)
    double flagEdgeShare = 0.7;      //!< ... and one with less of its outline on a line than this
    bool edgeFromKeys = true;        //!< edge samples weighted by how much they lie on a line on the keys
    double keyLineNear = 2.0;        //!< a key's chord sample within this of an edge counts fully (px)
    double keyLineFar = 5.0;         //!< ... and beyond this not at all (px)

    int subsequence = -1;            //!< solve only this subsequence index (-1: all)

    //! The options as SOLVED.json records them ("options", camelCase names; improved-mode fields in improved mode).
    Json toJson() const;
    /** @brief Takes every field @p j holds, by the names toJson() writes; InputError(@p file, @p at + "/name") on a
    wrong type or a value out of range. */
    void read(const Json& j, const std::string& file, const std::string& at = "");
    //! One field by its SOLVED.json name from text (lists comma-separated); InputError("option", "--set") otherwise.
    void set(const std::string& name, const std::string& value);
    //! Checks what no single field can (e.g. keyLineFar > keyLineNear); InputError("option", FIELD, why).
    void validate() const;
};
//! The paper's method exactly: its weights, Eq. 12 field, one residual per segment, no robust loss.
SolveOptions paperOptions();

//! Distance field D_i of a frame (CV_32FC1, plate size). Called from worker threads.
using FieldLoader = std::function<cv::Mat(int frame)>;

//! What a solve reads. Pointers must outlive the call; centres may lack frames (no region term there).
struct SolveInputs {
    const Shot* shot = nullptr;
    const Centres* centres = nullptr;
    FieldLoader fields;
    FieldLoader plates;            //!< plates as CV_8UC3 BGR (for the appearance term); may be empty
    std::vector<Pin> pins;
    const Solved* init = nullptr;  //!< start from these positions where it has them (re-solve)
    std::string initFile = "init"; //!< for error messages
};

/** @brief Solves every subsequence (or options.subsequence) independently, in parallel over
subsequences (cv::parallel_for_), each Ceres problem single-threaded: the result does not depend on
the thread count. Paths in the result are left empty for the caller to fill. */
Solved solveShot(const SolveInputs& inputs, const SolveOptions& options, const ProgressFn& progress = {});

/** @brief What makes a solve no result: "" when none, else one line naming the subsequence whose
Levenberg-Marquardt stage failed, or the frame with a non-finite position. The tools, the Python module
and ccap-edit refuse to write or show such a solve. */
std::string solveFailure(const Solved& solved);

/** @brief The paper's energy (Eq. 1, Eq. 12 field) of a subsequence at the given positions (@p frames must hold
every frame of it), as SOLVED.json reports it: t and, in paper mode, the weights from @p options; in improved
mode the paper's weights (8, 9, 3, 4, 4, 32), so both modes are reported on one scale. Pins do not change it. */
TermEnergies evaluatePaperEnergy(const Shot& shot, const Subsequence& sub, const std::map<int, Positions>& frames,
                                 const Centres* centres, const FieldLoader& fields, const SolveOptions& options);

}  // namespace ccap
}  // namespace cv

#endif

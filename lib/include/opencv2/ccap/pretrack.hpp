// Rough part centres: affine colouring (Algorithm 1) and the centre search (paper 2.2.1).
#ifndef OPENCV_CCAP_PRETRACK_HPP
#define OPENCV_CCAP_PRETRACK_HPP

#include <functional>
#include <map>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/progress.hpp>
#include <opencv2/ccap/shot.hpp>

namespace cv {
namespace ccap {

//! The rough centre of one part on one intermediate frame (CENTERS.json).
struct PartCentre {
    cv::Point2d xy;              //!< the centre the solve uses (the pretracked one unless a person moved it)
    cv::Point2d pretracked;      //!< what ccap-pretrack found; xy != pretracked means a person edited it
    double colourDifference = 0;  //!< RMS colour difference (8-bit BGR units) over the part's pixels at the found position
    int fromKey = 0;             //!< key frame whose affine colouring won
    double confidence = 1;       //!< 0..1
    bool flagged = false;        //!< a person should look at it
    bool edited = false;         //!< set by a person or detected (xy != pretracked)
};

//! CENTERS.json, version 1.
struct Centres {
    std::string shotPath;                          //!< absolute, the SHOT.json it was made from
    std::string fieldsDir;                         //!< absolute, the distance fields
    std::string mode;                              //!< search mode name
    Json parameters;                               //!< pretrack parameters, for the record
    std::vector<std::string> partNames;            //!< rig part names, in rig order (checked on read)
    std::map<int, std::vector<PartCentre>> frames; //!< intermediate frame -> one centre per part
    Slice slice;                                   //!< present in a --subsequence slice (docs/farm.md)
};
constexpr int kCentresVersion = 1;
Centres readCentresFile(const std::string& path, const Shot& shot);
//! Reads without checking against a shot (still schema-validated).
Centres readCentresFile(const std::string& path);
void writeCentresFile(const std::string& path, const Centres& centres);
//! The document writeCentresFile writes to @p path (paths inside relative to its folder).
Json centresToJson(const Centres& centres, const std::string& path);

// The names before the British spelling, kept so that code written against them still builds (with a warning).
using Centers [[deprecated("use Centres")]] = Centres;
using PartCenter [[deprecated("use PartCentre")]] = PartCentre;
[[deprecated("use kCentresVersion")]] constexpr int kCentersVersion = kCentresVersion;
[[deprecated("use readCentresFile")]] inline Centres readCentersFile(const std::string& path, const Shot& shot) { return readCentresFile(path, shot); }
[[deprecated("use readCentresFile")]] inline Centres readCentersFile(const std::string& path) { return readCentresFile(path); }
[[deprecated("use writeCentresFile")]] inline void writeCentersFile(const std::string& path, const Centres& c) { writeCentresFile(path, c); }
[[deprecated("use centresToJson")]] inline Json centersToJson(const Centres& c, const std::string& path) { return centresToJson(c, path); }

//! True when a person changed this centre: the flag is set or xy differs from pretracked.
bool isEdited(const PartCentre& c);

/** @brief Carries edits from @p previous into @p fresh: every centre of @p previous that isEdited()
keeps its xy (and is marked edited) when the same frame and part exist in @p fresh; pretracked,
confidence and the rest come from the fresh run. Returns the number of centres kept. */
int keepEdits(Centres& fresh, const Centres& previous);

// ---------------------------------------------------------------------------------------------
// Algorithm 1 and the masked search.

//! Least-squares 2x3 affine T with T * [from; 1] ~ to (Algorithm 1, step 1). Needs >= 3 points.
cv::Matx23d fitAffine(const std::vector<cv::Point2d>& from, const std::vector<cv::Point2d>& to);

//! A polygon coloured from a source image: the template of the centre search.
struct ColouredPolygon {
    cv::Mat image;       //!< CV_8UC3, the polygon's bounding box (pixels outside the mask are 0)
    cv::Mat mask;        //!< CV_8U, 255 inside the polygon
    cv::Mat direct;      //!< CV_8U, 255 where the colour came from the source (step 2), 0 where filled (step 3)
    cv::Point origin;    //!< image coordinates of image(0, 0)
    cv::Point2d centre;  //!< vertex mean of the polygon (paper's centre), image coordinates
    int pixels = 0;      //!< pixels inside the mask
    cv::Mat weight;      //!< CV_32F matching weight per pixel (mask / 255, or heavier along the outline)
    double weightSum = 0;//!< sum of squared weights: the cost normaliser
    cv::Mat doubted;     //!< CV_8U, 255 where the source colour is in doubt (sourceDoubt); empty when none was given
};

/** @brief Algorithm 1: colours @p target from @p source. T is fitted from the target polygon to the
source polygon; each target pixel p takes the source colour at T p (bilinear) when T p lies inside
the source polygon and inside the image; the remaining pixels take the colour of the nearest
coloured pixel (cv::distanceTransform with DIST_LABEL_PIXEL). Both polygons have the same vertex
count.

Beyond the paper (improved mode): @p ring > 0 grows both polygons by that many pixels, so the template
holds the whole ink outline, and pixels within @p ring of the outline get weight @p edgeWeight in
the search instead of 1. Where @p sourceDoubt (CV_8U, the size of @p source) is non-zero at T p, the weight
is multiplied by @p doubtWeight (improved mode: pixels covered by other parts on the key). ring = 0 and
no doubt is Algorithm 1 exactly. */
ColouredPolygon affineColour(const cv::Mat& source, const std::vector<cv::Point2d>& sourcePolygon,
                             const std::vector<cv::Point2d>& targetPolygon, int ring = 0, double edgeWeight = 1.0,
                             const cv::Mat& sourceDoubt = cv::Mat(), double doubtWeight = 1.0);

//! One position tried by the search.
struct Match {
    cv::Point2d centre;     //!< where the template's centre goes (sub-pixel)
    double cost = 0;        //!< mean squared colour difference per pixel (sum over B, G, R)
    bool atBorder = false;  //!< the minimum lies on the border of the search window
};

//! Best position of @p templ within +-radius of @p around (sub-pixel by a parabola through the minimum).
Match searchCentre(const cv::Mat& frame, const ColouredPolygon& templ, cv::Point2d around, int radius);

// ---------------------------------------------------------------------------------------------
// The pretrack of a whole shot.

/** The centre search. The files and ccap-pretrack --mode spell Improved "robust" (CENTERS.json "mode"), as
they always have; the code calls it Improved, as the solve does (EnergyMode::Improved). */
enum class SearchMode {
    Paper,    //!< the paper: one window around the linearly interpolated centre, better of two keys
    Improved  //!< ccap's: propagation from each key with prediction, pyramid, rig order, reconciliation
};
//! "paper" or "robust" (the file and command-line name of Improved).
std::string searchModeName(SearchMode m);
//! "paper", "robust" (or "improved"); InputError otherwise.
SearchMode parseSearchMode(const std::string& name);

struct PretrackParams {
    SearchMode mode = SearchMode::Improved;
    /** Search window side in pixels (paper: 100 x 100). 0: the paper's 100 px scaled with the plate
    height, taken as 480 lines for the paper's footage (112 px at 540 lines, 225 at 1080). */
    int window = 0;
    // Improved mode.
    int pyramidLevels = -1;         //!< coarse levels above full resolution; -1: so the coarse height is >= 120 px
    double coarseRadius = 0.25;     //!< coarse search radius as a fraction of the plate height
    double priorSigma = 0.08;       //!< spread of the motion prior as a fraction of the plate height
    double priorWeight = 0.25;      //!< weight of the motion prior against the normalised colour cost
    int candidates = 4;             //!< candidates kept per frame and direction for the reconciliation
    /** Also this many per frame and direction, each the best coarse pose at least half the part's smaller box
    side from every one refined: for the reconciliation only, never the track's pick. */
    int elsewhereCandidates = 1;
    double angleStep = 8.0;         //!< degrees between the turns tried at the coarse level
    double angleRange = 72.0;       //!< a limb is tried turned up to this many degrees from its predicted turn
    double rootAngleRange = 30.0;   //!< the same for parts without a parent (the torso)
    double angleSigma = 20.0;       //!< degrees: spread of the turn prior and scale of the turn acceleration
    double angleWeight = 0.15;      //!< weight of the turn prior
    bool rigidInterpolation = true; //!< parts start from shape-keeping, not linear, interpolation between the keys
    double squashRange = 0.2;       //!< a root is tried squashed by up to exp(+-this) along the vertical (area kept); 0: off
    double squashStep = 0.1;        //!< log-squash step of that fan
    double squashSigma = 0.1;       //!< log-squash spread of the squash prior and scale of its acceleration
    double squashWeight = 0.03;     //!< weight of the squash prior
    double jointSigma = 0.02;       //!< scale (fraction of plate height) of the Cauchy penalty on a limb's gap from its parent's joint
    double jointWeight = 0.2;       //!< weight of that penalty (limbs stay attached)
    double jointSlack = 0.02;       //!< a limb may sit this far (fraction of plate height) from its parent's joint
    double ring = 0.006;            //!< outline ring of the templates, fraction of plate height (3 px at 540 lines)
    double edgeWeight = 2.0;        //!< weight of the outline band against the fill
    //! Reconciliation: a key's colour cost counts (1 + this x the frame's distance from it, 0 at the key, 1 at the other).
    double farKeyHandicap = 1.0;
    /** Template pixels another part covers on the key they are coloured from take the other key's colour
    where that key sees them (fillDoubted: a far arm hidden on one key and not the other is matched whole). */
    bool fuseKeys = true;
    /** Reconciliation: Lucas-Kanade point tracks (the solve's) carry each part's points from the first key and from
    the last; where the two put its vertex mean within flowAgreeTolerance x H of each other and every point of it is
    seen on both keys (seenOnKey >= 0.5), they are two independent witnesses: their time blend's pose is a candidate
    and every candidate pays flowAgreeWeight x (1 - exp(-(r / 0.01 H)^2)), r its centre's distance from the blend's.
    Flat-colour drawings are where point tracks hold a part the pose search loses to a look-alike. */
    bool flowCandidates = true;
    double flowAgreeTolerance = 0.006;  //!< fraction of the plate height (3.2 px at 540 lines)
    double flowAgreeWeight = 2.0;       //!< in units of the part's typical colour cost (the unary's scale)
    double accelerationSigma = 0.03;//!< acceleration scale of the reconciliation, fraction of plate height
    double accelerationWeight = 0.025;//!< weight of the (Cauchy) acceleration penalty in the reconciliation
    /** Reconciliation: the centre written is the mean of the chosen pose's centre and those of the candidates
    within softPickRadius of it (of the same squash), each weighted by exp(-(cost of the best path through it - the best path's) / this);
    0: the chosen pose's alone. The children still hang from the chosen pose. */
    double softPick = 0.03;
    double softPickRadius = 0.02;   //!< fraction of the plate height
    double agreeTolerance = 0.006;  //!< forward and backward agree within this fraction of the plate height
    double truncate = 60;           //!< reconciliation: a pixel's colour difference counts up to this (8-bit units per channel); 0: off
    double doubtWeight = 0.0;       //!< template weight of pixels another part covers on the key (coveredOnKey: their colour is that part's); 1: off
    /** When the shot gives layers (SHOT.json "layers": the depth order a person knows), the reconciliation's
    colour cost counts a template pixel under a part in front of this one (by those layers) as this per-channel
    difference (the truncation is 60: hidden costs less than a full mismatch), and with layeredTracks so do the
    tracks; 0: off. No effect on shots without layers. */
    double layeredHiddenDiff = 45.0;
    //! With layers, the forward and backward tracks count hidden pixels as layeredHiddenDiff too (false: only the reconciliation).
    bool layeredTracks = true;
    /** With layers, parts are placed (tracked and reconciled) nearest first, a parent still before its limbs, so a
    part is searched with the parts in front of it already settled (the near forearm before the thigh it covers);
    false: the rig's breadth-first order, as without layers. */
    bool frontFirst = true;
    /** Each chosen centre is finally aligned to the frame by a full affine map of its template
    (cv::findTransformECC), moving it at most this fraction of the plate height; 0: off. */
    double alignShift = 0.02;
    double alignSizeFraction = 0.15; //!< ... and at most this fraction of the part's size (square root of its area)
    double parentDoubt = 0.3;       //!< a limb's confidence times 1 - parentDoubt * (1 - its parent's confidence)
    /** Weight of the children's evidence: a part with limbs hanging from it is scored also by how well
    its best-matching child fits when hung from its joint (a sleeve that looks like the torso has a
    hand that does not). 0: off. */
    double childWeight = 0.8;
    double childTurnRange = 96.0;   //!< degrees: a child is tried this far either side of its parent's turn
    double childTurnStep = 12.0;    //!< degrees between those turns
    double flagBelow = -1;          //!< centres with confidence below this are flagged; < 0: 0.7 in paper mode, 0.5 in improved
    /** Improved mode: plates taller than this many lines are searched reduced by the smallest power of two
    that brings them to at most this (block means, cv::INTER_AREA), and the centres mapped back; 0: at full
    resolution always. The search's costs grow with the pixels while its centres are rough evidence for
    the solve (docs/pretrack.md, "Searching tall plates reduced"). */
    int searchLines = 1080;

    //! flagBelow, or the mode's default when it is negative.
    double flagThreshold() const;

    //! Window side in pixels for plates of this size.
    int windowFor(cv::Size imageSize) const;
    //! The parameters as CENTERS.json records them ("parameters"); improved-mode ones only in that mode.
    Json write() const;
    /** @brief Takes every parameter @p j (a CENTERS.json "parameters" object) holds: the inverse of write().
    InputError(@p file, "/name") on a wrong type or value. */
    void read(const Json& j, const std::string& file);
    /** @brief Sets one parameter by its CENTERS.json name (e.g. "child_weight", "0.3"; booleans take
    true/false). InputError(file "option", field "--set") for an unknown name or a bad value. */
    void set(const std::string& name, const std::string& value);
};

//! A frame source: the working image (CV_8UC3) of a frame. Must be safe to call from threads.
using FrameLoader = std::function<cv::Mat(int frame)>;

/** @brief The power of two the improved search reduces plates of @p rows lines by (PretrackParams::searchLines;
1: none, always 1 in paper mode). */
int searchReduction(int rows, const PretrackParams& params);

/** @brief Centres for every intermediate frame of the shot (Centres::frames; the path fields are left
empty). Subsequences and search directions run in parallel with cv::parallel_for_; the result does
not depend on the thread count. @p subsequence >= 0: only that subsequence's frames, exactly the
centres the whole shot gets there (a farm slice, docs/farm.md); InputError("option", "--subsequence")
when the shot has no such subsequence. */
Centres pretrackShot(const Shot& shot, const FrameLoader& frames, const PretrackParams& params,
                     const ProgressFn& progress = {}, int subsequence = -1);

}  // namespace ccap
}  // namespace cv

#endif

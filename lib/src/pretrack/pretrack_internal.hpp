// Private to the library (and its tests): the pretrack's tuning constants, the building blocks of improved mode
// beyond the paper, and the helpers the files of lib/src/pretrack share. Not installed.
#ifndef CCAP_SRC_PRETRACK_INTERNAL_HPP
#define CCAP_SRC_PRETRACK_INTERNAL_HPP

#include <array>
#include <functional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/pretrack.hpp>
#include <opencv2/ccap/shot.hpp>

namespace cv {
namespace ccap {

/** @brief Improved mode, beyond the paper: the pixels of @p templ whose colour is in doubt (its `doubted`) take
@p other's colour and weight where @p other is not in doubt. Both are colourings of the same target polygon
with the same ring (from the two key frames): a part half hidden on one key and seen whole on the other is
matched whole. Returns the number of pixels taken. */
int fillDoubted(ColouredPolygon& templ, const ColouredPolygon& other);


/** @brief Where each part is covered by another on a key frame: pixels of its polygon that another
polygon overlaps and whose colour is nearer that part's fill than its own (fill: the per-channel
median of the pixels only the part covers, dark ink left out). A part with no such pixels of its
own is taken as covered wherever another overlaps it. Two parts of one colour (fills closer than
kDistinctFill, a sleeve and its shirt) are told apart by the ink instead: a part at least half inside the
other, whose outline is inked along less than kHiddenOutlineInk of where it runs inside the other (and
the other's less so inside it), is behind it there. One CV_8U mask (255 = covered) per polygon,
the size of @p key (CV_8UC3). Improved mode weights these template pixels by doubtWeight. */
std::vector<cv::Mat> coveredOnKey(const cv::Mat& key, const std::vector<std::vector<cv::Point2d>>& polygons);

//! Fills closer than this (8-bit BGR distance) are one colour to depthOnKey and coveredOnKey (a sleeve and its shirt).
constexpr double kDistinctFill = 20.0;
//! coveredOnKey: between parts of one colour, a part whose outline is inked along less than this share of where
//! it runs inside the other is behind the other.
constexpr double kHiddenOutlineInk = 0.3;
//! ... when at least this share of it lies inside the other (a seam at a joint is left to the colours).
constexpr double kHiddenOverlap = 0.5;

/** @brief Depth order of the parts on a key, [j][k]: 1 when k is in front of j, -1 when behind, 0 when their
polygons do not overlap (a shared seam is no overlap) or the overlap cannot tell (fills of one colour, no
colour dominating). In the overlap, the fill (as coveredOnKey) that at least twice as many pixels are nearer
to, and at least 30 % of them, is in front; a part with no fill of its own is behind. Antisymmetric. */
std::vector<std::vector<int>> depthOnKey(const cv::Mat& key, const std::vector<std::vector<cv::Point2d>>& polygons);


/** @brief Masked SSD map (cv::matchTemplate TM_SQDIFF with mask) of @p templ placed with its centre
at every integer offset (dx, dy), |dx|, |dy| <= radius, from @p around (rounded). cost(r + dy, r + dx)
is the mean squared colour difference per pixel. Parts of the frame outside the image are
replicated from the border. */
cv::Mat matchCostMap(const cv::Mat& frame, const ColouredPolygon& templ, cv::Point around, int radius);

/** @brief matchCostMap where the frame pixels under @p hidden (CV_8U, the frame's size; empty: none) are hidden
by a part in front: a template pixel landing on one costs @p hiddenCost (squared colour difference, summed
over B, G, R) instead of its own difference. Same as matchCostMap where nothing is hidden. */
cv::Mat matchCostMapHidden(const cv::Mat& frame, const ColouredPolygon& templ, cv::Point around, int radius,
                           const cv::Mat& hidden, double hiddenCost);


//! Cost of @p templ with its centre at @p centre (rounded to the nearest pixel).
double matchCost(const cv::Mat& frame, const ColouredPolygon& templ, cv::Point2d centre);

/** @brief Final alignment of a found centre (improved mode, beyond the paper): @p templ, placed with its centre
at @p centre, aligned to @p frame by a full affine map (cv::findTransformECC, masked to the template's
weighted pixels), so squash, shear and sub-pixel shifts the pose search cannot express move the centre
too. Returns the template centre's image under that map, or @p centre when the alignment fails, folds the
template, moves the centre more than @p maxShift pixels or does not lower the weighted colour difference. */
cv::Point2d alignCentre(const cv::Mat& frame, const ColouredPolygon& templ, cv::Point2d centre, double maxShift);


/** @brief The order in which improved mode places parts and the parent of each: breadth first over
parts sharing control points, starting from the part with the largest key-frame area. parent[j] is
-1 for a root. */
void rigOrder(const Shot& shot, std::vector<int>& order, std::vector<int>& parent);

namespace detail {

/** A CV_8U mask held only over the box of its non-zero pixels: improved mode keeps one per part, key and pyramid level
(the pixels other parts cover on the key), which at full frame size is 8 MB each at 4K. The box starts at even
coordinates, so that a lookup through cv::remap (INTER_NEAREST rounds half to even) at a shifted coordinate lands on
the same pixel as on the full mask; with no non-zero pixel it is one zero pixel. */
struct MaskCrop {
    cv::Mat mask;
    cv::Point origin;  //!< full-mask coordinates of mask(0, 0)
    cv::Size fullSize;
    bool empty() const { return mask.empty(); }
    static MaskCrop of(const cv::Mat& full);
    //! The full mask back (tests).
    cv::Mat full() const;
};

/** affineColour with the source's doubt as a MaskCrop of a mask the size of @p source (empty: no doubt); the same
template, byte for byte, as affineColour with the full mask. */
ColouredPolygon affineColourCropped(const cv::Mat& source, const std::vector<cv::Point2d>& sourcePolygon,
                                    const std::vector<cv::Point2d>& targetPolygon, int ring, double edgeWeight,
                                    const MaskCrop& sourceDoubt, double doubtWeight);

//! Fills a polygon (image coordinates) into an 8-bit mask whose (0,0) is at @p origin.
void fillPolygon(cv::Mat& mask, const std::vector<cv::Point2d>& poly, cv::Point origin);

cv::Rect polygonBox(const std::vector<cv::Point2d>& poly);

//! Dark pixels of a BGR image: the ink lines, which belong to no part's fill.
cv::Mat inkMask(const cv::Mat& bgr);

//! A region of @p img that may extend past its borders (replicated).
cv::Mat regionReplicated(const cv::Mat& img, cv::Rect r);

//! Integer shift that puts a template centred at @p centre nearest to @p around.
cv::Point shiftFor(cv::Point2d centre, cv::Point2d around);

cv::Point shiftFor(const ColouredPolygon& t, cv::Point2d around);

cv::Mat costMapAtShift(const cv::Mat& frame, const ColouredPolygon& t, cv::Point s0, int radius);

/** costMapAtShift where the frame pixels under @p occluded (CV_8U, the frame's size) are hidden by a part in
front: a template pixel landing there costs @p hiddenCost instead of its colour difference. The masked SSD
expanded into four correlations (OpenCV has no frame-side mask); unmasked regions take the plain path. */
cv::Mat costMapOccluded(const cv::Mat& frame, const ColouredPolygon& t, cv::Point s0, int radius, const cv::Mat& occluded,
                        double hiddenCost);

//! Sub-pixel offset of the minimum of three samples (parabola), in [-0.5, 0.5].
double parabola(double a, double b, double c);

Match bestOf(const cv::Mat& cost, cv::Point2d firstCentre);

/** matchCost with each pixel's squared difference capped at @p cap (another part in front costs no more than
that); pixels under @p occluded (CV_8U, the frame's size; may be empty) cost min(@p hiddenCost, cap). */
double truncatedCost(const cv::Mat& frame, const ColouredPolygon& t, cv::Point2d centre, double cap,
                     const cv::Mat& occluded = cv::Mat(), double hiddenCost = 0);

using Polygon = std::vector<cv::Point2d>;

//! Pixel-centre convention across pyramid levels.
cv::Point2d toLevel(cv::Point2d p, int level);

cv::Point2d fromLevel(cv::Point2d p, int level);

Polygon polyToLevel(const Polygon& poly, int level);

Polygon lerpPolygon(const Polygon& a, const Polygon& b, double t);

/** Shape-keeping interpolation (improved mode): the key polygons' shapes are blended after turning the last
onto the first, and the blend is turned by the fraction t of the turn between the keys, about the
linearly interpolated vertex mean. A limb that swings between the keys keeps its length; linear
vertex interpolation shrinks it by cos(turn / 2) at mid-way. */
Polygon rigidLerpPolygon(const Polygon& a, const Polygon& b, double t);

//! Everything known about one subsequence while it is being tracked.
struct SubseqData {
    Subsequence sub;
    std::vector<cv::Mat> frames;                 // index f - firstKey
    std::vector<std::vector<cv::Mat>> pyramids;  // [frame][level], level 0 = full resolution
    std::vector<Polygon> keyPolyA, keyPolyB;     // per part
    std::vector<std::vector<Polygon>> interp;    // [frame][part]
    // Full-resolution templates coloured from each key: [frame][part][0 first key / 1 last key].
    std::vector<std::vector<std::array<ColouredPolygon, 2>>> templ;
    // Improved mode: where other parts cover each part on each key, [0 first / 1 last key][part][level].
    std::array<std::vector<std::vector<MaskCrop>>, 2> doubt;
    // Improved mode: [0 first / 1 last key][part j][part k] is true when k is in front of j (frontOfParts).
    std::array<std::vector<std::vector<bool>>, 2> front;
    // Per-channel difference a hidden template pixel costs in the reconciliation: layeredHiddenDiff when both
    // keys have layers (Shot::keyLayers); 0: hidden pixels cost their own.
    double reconcileHiddenDiff = 0;
    // The same for the tracks: the reconciliation's with layeredTracks, else 0.
    double trackHiddenDiff = 0;
    // Improved mode: the order parts are tracked and settled in (a parent always before its limbs).
    std::vector<int> placeOrder;
    // Improved mode with flowCandidates, [frame][part]: the part's polygon where the two point tracks from the keys,
    // blended in time, carry it; empty where the tracks disagree, the part is hidden on a key or it leaves the frame.
    std::vector<std::vector<Polygon>> flowPolys;
};

//! A part's placement: its interpolated polygon turned by theta about its vertex mean, which goes to c.
struct Pose {
    cv::Point2d c;
    double theta = 0;
    // The character's squash and stretch: scale squash along the direction axis, 1 / squash across it.
    double squash = 1;
    double axis = CV_PI / 2;
};

//! @p v turned by theta, then scaled by squash along axis and by 1 / squash across it (area kept).
cv::Point2d turnSquash(cv::Point2d v, double theta, double squash, double axis);

Polygon posed(const Polygon& P, double theta, cv::Point2d c, double squash = 1.0, double axis = CV_PI / 2);

bool sameSquash(const Pose& a, const Pose& b);

/** The pose (no squash) that best carries @p P onto @p Q, vertex for vertex: the turn of least squares about
the vertex means and the centre at @p Q's vertex mean. */
Pose poseOnto(const Polygon& P, const Polygon& Q);

struct Candidate {
    Pose pose;
    double cost = 0;  // full-resolution colour cost under the track's key
};

//! What one direction's track found for one part on one frame.
struct TrackStep {
    Pose pick;
    double pickCost = 0;
    std::vector<Candidate> candidates;
};

struct PartTrack {
    std::vector<TrackStep> steps;  // index f - firstKey (keys unused)
    double costScale = -1;         // typical mismatch of this part (median of its first coarse map)
};

//! The rig's structure as the improved search uses it.
struct RigInfo {
    std::vector<int> order, parent;
    std::vector<std::vector<int>> jointChild, jointParent;  // polygon vertex indices of the shared points
};

cv::Point2d meanOf(const Polygon& P, const std::vector<int>& idx);

int autoLevels(const PretrackParams& p, cv::Size size);

//! Coarse level for a part whose template has @p minDim pixels across at full resolution.
int partLevel(int maxLevels, double minDim);

//! Local minima of @p total (sorted, at least @p sep apart), at most @p k.
std::vector<cv::Point> localMinima(const cv::Mat& total, int k, int sep);

double priorPenalty(cv::Point2d p, const std::vector<cv::Point2d>& hyps, double sigma, double weight);

double anglePenalty(double theta, double predicted, const PretrackParams& p);

double squashPenalty(double squash, const PretrackParams& p);

//! Penalty on a limb's centre @p c lying @p gap pixels from where its parent's joint puts it (Cauchy: limbs stay attached).
double gapPenalty(double gap, double H, const PretrackParams& p);

/** Where the parent's settled pose on frame @p fi puts the centre of limb @p j at @p child's turn and squash
(the shared points of the two polygons coincide). False for a root or an unsettled parent. */
bool hangCentre(const SubseqData& d, const RigInfo& rig, const std::vector<std::vector<Pose>>& settled, int j, int fi,
                const Pose& child, cv::Point2d& out);

/** Who is in front of whom on each key, [key][j][k]: measured on that key (depthOnKey), else on the other key
(depth order seldom changes between keys), else a limb's parent's relation (a far arm is behind the torso
down to the hand). */
std::array<std::vector<std::vector<bool>>, 2> frontOfParts(std::array<std::vector<std::vector<int>>, 2> rel,
                                                           const RigInfo& rig);

/** The rig's parts, parents before their limbs, and among the parts whose parent is placed the nearest first
(largest sum of the two keys' layers; ties keep the rig's order): a part behind another is then tracked with
that one already settled over it (the near arm over the near thigh, both before the far leg). */
std::vector<int> frontFirstOrder(const RigInfo& rig, const std::vector<int>& layersA, const std::vector<int>& layersB);

/** Frame pixels (pyramid @p level) hidden from part @p j on frame @p fi: the settled polygons of the parts in
front of it on key @p side. Empty when there are none. */
cv::Mat hiddenMask(const SubseqData& d, const std::vector<std::vector<Pose>>& settled, int j, int fi, int side,
                   int level);

//! What a template pixel on a part in front costs (squared difference summed over B, G, R); 0: the option is off.
double hiddenCostOf(double hiddenDiff);

//! A part's typical mismatch: the median of a wide cost map (most offsets miss), at least 25.
double typicalMismatch(const cv::Mat& cost);

int ringPx(const PretrackParams& p, double H, int level);

/** Part @p j's template for @p target (full-resolution polygon) on pyramid @p level, coloured from key @p side
(0 first, 1 last). With fuseKeys, pixels another part covers on that key take the other key's colour and
weight where that key sees them. */
ColouredPolygon keyTemplate(const SubseqData& d, int side, int j, int level, const Polygon& target, int ring,
                            const PretrackParams& params);

/** Templates of one part on one frame, pyramid level and ring, by key side and pose: a template depends on the turn and
squash only (the centre just shifts it), and the poses searched share them (the coarse minima of one turn refined
at full resolution, candidates of both tracks in the reconciliation). Each is made once by keyTemplate; a Mat copy is
shallow, so a hit costs nothing. Exact comparison: only poses with bit-identical parameters share a template. */
class TemplateMemo {
public:
    TemplateMemo(const SubseqData& d, int j, int fi, int level, int ring, const PretrackParams& params)
        : d_(d), j_(j), level_(level), ring_(ring), params_(params), target_(d.interp[size_t(fi)][size_t(j)]),
          centre_(vertexMean(target_)) {}
    //! keyTemplate(d, side, j, level, posed(target, theta, its vertex mean, squash, axis), ring, params).
    ColouredPolygon get(int side, double theta, double squash = 1.0, double axis = CV_PI / 2) {
        for (const Entry& e : entries_)
            if (e.side == side && e.theta == theta && e.squash == squash && e.axis == axis) return e.templ;
        entries_.push_back({side, theta, squash, axis,
                            keyTemplate(d_, side, j_, level_, posed(target_, theta, centre_, squash, axis), ring_, params_)});
        return entries_.back().templ;
    }
    size_t size() const { return entries_.size(); }

private:
    struct Entry {
        int side;
        double theta, squash, axis;
        ColouredPolygon templ;
    };
    const SubseqData& d_;
    int j_, level_, ring_;
    const PretrackParams& params_;
    const Polygon& target_;
    cv::Point2d centre_;
    std::vector<Entry> entries_;
};

//! The weighted pixels of a template, packed for leastCostNear.
struct PackedTemplate {
    struct Px {
        int x, y;
        float w2;
        int blue, green, red;
    };
    std::vector<Px> px;
    cv::Point origin;
    cv::Size size;
    cv::Point2d centre;
    double norm = 1;
};

PackedTemplate pack(const ColouredPolygon& t);

/** Least cost of @p t with its centre within @p r pixels (each axis) of @p centre, or @p cap if none is
lower. Direct sums with early exit: the templates here are a few dozen pixels and the window a few
pixels across, where matchTemplate's set-up costs more than the arithmetic, and most offsets are
abandoned after a few pixels once one good offset is known. */
double leastCostNear(const cv::Mat& frame, const PackedTemplate& t, cv::Point2d centre, int r, double cap);

// Coarse candidates of a root scored by its children: a root has hundreds (turns x squashes x minima)
// and five children; its best 32 hold the ones that matter, at ~1.5x the pretrack time of no children.
constexpr int kRootChildJudged = 32;

//! An elsewhere candidate lies at least this share of the part's smaller box side from every refined one.
constexpr double kElsewhereShare = 0.5;

//! One child of a part, coloured from one key at a fan of turns, ready to be hung from the part's candidate poses.
struct ChildProbe {
    int level = 0;
    int radius = 1;                // search slack at the probe's level
    std::vector<int> jointParent;  // the parent's polygon vertices at the joint
    cv::Point2d jointRel;          // the child's joint minus its vertex mean (interpolated polygon)
    std::vector<double> turns;
    std::vector<PackedTemplate> templ;
    double scale = 25;             // typical mismatch of the child on this frame
};

//! Probes for the children of part @p j on frame @p fi, coloured from key @p side (0 first, 1 last), turns around @p aroundTurn.
std::vector<ChildProbe> childProbes(const SubseqData& d, const RigInfo& rig, const PretrackParams& params, int levels,
                                    int j, int fi, int side, double aroundTurn, double extraRange = 0);

/** The children's evidence for part @p j at pose @p pose on frame @p fi: each child hung from the
pose's joint at the best of its turns, its normalised cost capped at 1 (a hidden child says nothing),
averaged over the children and weighted. */
double childEvidence(const SubseqData& d, const std::vector<ChildProbe>& probes, int j, int fi, const Pose& pose,
                     const PretrackParams& params);

RigInfo rigInfo(const Shot& shot);

/** One direction of the improved search: frame by frame away from a key, parts in rig order. Each part
is tried at a fan of angles around its predicted turn; a limb is hung from the joint its parent was
found at, every part is also searched coarse to fine around its position predictions (own velocity,
the parent's motion, standing still, the linear interpolation), all under a bounded motion prior. The
templates are coloured from key @p side (0 first, 1 last), usually the one the track starts from. */
void trackDirection(const SubseqData& d, int dir, int side, const PretrackParams& params, const RigInfo& rig, int levels,
                    int only, const std::vector<std::vector<Pose>>& settled, std::vector<PartTrack>& tracks);

struct Reconciled {
    cv::Point2d centre;   // the chosen pose's: the children hang from it
    cv::Point2d written;  // the centre written (softPick: the mean of the chosen pose and its close rivals)
    double theta = 0;
    double squash = 1, axis = CV_PI / 2;
    double cost = 0;
    int fromKey = 0;
    double confidence = 0;
};

/** Picks one candidate pose per frame for one part: unary colour cost (better of the two keys'
colourings at that pose, each weighted up with the frame's distance from its key) plus penalties on
the acceleration of the centre and of the turn, along the path from the first key's centre to the
last key's, solved exactly by dynamic programming over pairs of consecutive candidates. */
std::vector<Reconciled> reconcile(const SubseqData& d, int j, const PartTrack& fw, const PartTrack& bw,
                                  const PretrackParams& params, const RigInfo& rig, int levels,
                                  const std::vector<std::vector<Pose>>& settled,
                                  const std::vector<std::vector<Reconciled>>& done);

//! Paper mode on one frame and part: window around the interpolated centre, better of two keys.
Reconciled paperSearch(const SubseqData& d, int fi, int j, int radius);

/** Paper mode on a whole subsequence: paperSearch on every intermediate frame (in parallel, @p report per frame),
then each centre's confidence times exp(-max(0, cost / the part's median cost - 1.5)). */
void searchPaper(const SubseqData& d, const PretrackParams& params, std::vector<std::vector<Reconciled>>& result,
                 const std::function<void(int frames, const std::string& what)>& report);

}  // namespace detail
}  // namespace ccap
}  // namespace cv

#endif

// Edge snapping: each segment becomes the minimum-cost path along the drawn line (paper 2.3,
// after Mortensen and Barrett 1995), then per-part outlines, mattes and SNAPPED.json.
#ifndef OPENCV_CCAP_SNAP_HPP
#define OPENCV_CCAP_SNAP_HPP

#include <array>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/mattes.hpp>
#include <opencv2/ccap/progress.hpp>
#include <opencv2/ccap/rig.hpp>

namespace cv {
namespace ccap {

/** Weights of Eq. 13, l(p,q) = wZ fZ(q) + wG fG(q) + wD fD(p,q). The paper prints wZ=wG=0.43,
wD=0.14 and attributes them to Mortensen and Barrett, whose paper gives wZ=wD=0.43, wG=0.14. */
enum class SnapWeights {
    Paper,             //!< wZ=0.43, wG=0.43, wD=0.14 (Zhou and Xiao 2010, section 2.3)
    MortensenBarrett,  //!< wZ=0.43, wG=0.14, wD=0.43 (Mortensen and Barrett 1995)
};
std::string snapWeightsName(SnapWeights w);
//! Parses "paper" or "mb"; throws InputError otherwise.
SnapWeights parseSnapWeights(const std::string& name);

/** What the features fZ, fG, fD of Eq. 13 are computed on. */
enum class SnapFeature {
    /** Mortensen and Barrett's step-edge features: fZ Laplacian zero crossings, fG gradient
    magnitude, fD smoothness of the gradient direction. On an ink line the path follows one of
    the line's two sides. */
    Edge,
    /** The same equation on the dark ridge of the ink line: fZ is 0 on the ridge centreline
    (non-maximum suppressed Hessian ridge strength), fG is 1 - ridge strength / its maximum, fD
    uses the ridge direction. The path follows the centre of the line. */
    Ridge,
};
std::string snapFeatureName(SnapFeature f);
SnapFeature parseSnapFeature(const std::string& name);  //!< "edge" or "ridge"

/** Which contour of the ink line the final path follows. Left and Right are the two sides of
the line (half-depth crossings) seen walking from a to b (screen coordinates, y down). */
enum class SnapSide { Centre, Left, Right };
std::string snapSideName(SnapSide s);
SnapSide parseSnapSide(const std::string& name);  //!< "centre", "left", "right"

/** How a segment's path is searched. */
enum class SnapEngine {
    Band,   //!< "band": ccap's banded Dijkstra over a capsule around the chord (default)
    OpenCV  //!< "opencv": cv::segmentation::IntelligentScissorsMB on an ROI crop (the library's own features; the reference)
};
std::string snapEngineName(SnapEngine e);
SnapEngine parseSnapEngine(const std::string& name);  //!< "band" or "opencv"

/** Parameters of segment snapping. The defaults are the measured best on synthetic shots with
exact drawn curves (docs/snap.md). */
struct SnapParams {
    SnapFeature feature = SnapFeature::Ridge;
    SnapWeights weights = SnapWeights::Paper;
    SnapEngine engine = SnapEngine::Band;
    double lineWidth = 0;      //!< ink line width in px; 0: 3 px per 540 lines of image height
    double bandPx = 6;         //!< band half-width = bandPx + bandRel * chord length, at most bandMaxPx
    double bandRel = 0.25;
    double bandMaxPx = 80;
    bool subpixel = true;      //!< refine each path vertex across the line (half-depth crossings)
    SnapSide side = SnapSide::Centre;
    /** Fallback to the chord when the path goes further from the chord than this share of the
    band half-width (it found a wrong edge, or was held back only by the band). */
    double maxDeviation = 0.75;
    double minContrast = 0.06; //!< an ink line is at least this much darker than its surround (grey 0..1)
    double minSupport = 0.5;   //!< share of the path on an ink line below which it falls back

    //! InputError naming the option (--band, --max-deviation) unless the values make a band to search in.
    void validate() const;
    //! The parameters as SNAPPED.json records them ("options", camelCase names).
    Json write() const;
    //! Takes every parameter @p j holds: the inverse of write(). InputError(@p file, "/name") on a bad value.
    void read(const Json& j, const std::string& file);
};

//! The snapped form of one segment.
struct SegmentSnap {
    std::vector<cv::Point2d> path;  //!< from a to b; first and last vertex are exactly a and b
    std::vector<cv::Point2d> left, right;  //!< the ink line's two edges (half-depth crossings), same vertex count; not stored in SNAPPED.json
    bool fallback = false;          //!< the path is the chord
    std::string reason;             //!< why it fell back (empty otherwise)
    double deviation = 0;           //!< largest distance of the search path from the chord, px
    double support = 0;             //!< share of the path lying on an ink line
};

/** @brief Snaps segments of one image. Create with create(); thread-safe (const). */
class Snapper {
public:
    virtual ~Snapper() = default;
    //! Throws InputError on an unknown engine or a non-positive band.
    static cv::Ptr<Snapper> create(const SnapParams& params = {});
    virtual const SnapParams& params() const = 0;
    /** @brief Snaps the segment a-b on @p grey (CV_32F in [0, 1], see snapGrey). Endpoints are
    kept exactly; a segment shorter than 2 px or leaving the image is its chord. */
    virtual SegmentSnap snap(const cv::Mat& grey, cv::Point2d a, cv::Point2d b) const = 0;
};

//! Grey working image for snapping: CV_32F in [0, 1] from 8U/16U/32F grey, BGR or BGRA.
cv::Mat snapGrey(const cv::Mat& image);
//! The line width the snapper uses for an image of this height (params.lineWidth or the default).
double snapLineWidth(const SnapParams& params, int imageHeight);

//! One frame's snapped curves: per segment (Rig::segments() order) and per part.
struct SnappedFrame {
    std::vector<SegmentSnap> segments;
    std::vector<std::vector<cv::Point2d>> outlines;  //!< per part, closed (last vertex not repeated)
};

/** Which contour of the ink line a part's outline follows: the line's centre (the segment
paths), or its edge away from the part (Outer: the matte includes the ink) or towards it (Inner). */
enum class OutlineSide { Centre, Outer, Inner };
std::string outlineSideName(OutlineSide s);
OutlineSide parseOutlineSide(const std::string& name);  //!< "centre", "outer", "inner"

/** @brief The closed outline of part @p part: its segments' paths concatenated in the part's
drawing order, each reversed where the segment runs against it. Outer and Inner take each
segment's left or right edge, whichever lies outside (inside) the part; the part's orientation
comes from @p xy (or from the segment endpoints when null). */
std::vector<cv::Point2d> partOutline(const Rig& rig, int part, const std::vector<SegmentSnap>& segments,
                                     OutlineSide side = OutlineSide::Centre, const Positions* xy = nullptr);

//! Snaps every segment of a frame and builds the part outlines.
SnappedFrame snapFrame(const Snapper& snapper, const cv::Mat& grey, const Rig& rig, const Positions& xy,
                       OutlineSide side = OutlineSide::Centre);


/** @brief The overlay of a frame: on the plate (BGR 8-bit), the solved polygon thin and grey, each
snapped segment in its part's colour, fallbacks red with a cross, control points, a title. */
cv::Mat snapOverlay(const cv::Mat& plate, const Rig& rig, const Positions& xy, const SnappedFrame& frame,
                    const std::string& title);

//! SNAPPED.json, version 1 (docs/formats/snapped.md).
struct Snapped {
    std::string solvedPath, shotPath, plates;  //!< absolute (relative in the file)
    cv::Size imageSize;
    Json options;                              //!< the snap options, for the record
    std::vector<std::string> partNames;        //!< rig order
    std::vector<std::array<int, 2>> segments;  //!< point indices a, b of Rig::segments()
    std::map<int, SnappedFrame> frames;
    std::string mattes, svg, overlay;          //!< absolute output patterns/folders; empty if not written
    Slice slice;                               //!< present in a --subsequence / --frames slice (docs/farm.md)
};
constexpr int kSnappedVersion = 1;
Json snappedToJson(const Snapped& snapped, const std::string& path);
void writeSnappedFile(const std::string& path, const Snapped& snapped);
Snapped readSnappedFile(const std::string& path);

/** @brief Snaps many frames in parallel (cv::parallel_for_); results are per-frame slots, so
the output does not depend on the thread count. @p loadImage returns a frame's image (anything
snapGrey takes, e.g. the plate's working image) and may be called from worker threads;
@p perFrame (optional) is called from the worker with each finished frame and its image (to write
mattes, SVG, overlays). The exception of the lowest failing frame is rethrown after all frames
finish. */
std::map<int, SnappedFrame> snapFrames(const Snapper& snapper, const Rig& rig,
                                       const std::map<int, Positions>& positions,
                                       const std::function<cv::Mat(int)>& loadImage,
                                       const std::function<void(int, const SnappedFrame&, const cv::Mat&)>& perFrame = {},
                                       const ProgressFn& progress = {},
                                       OutlineSide side = OutlineSide::Centre);

class PlateSequence;

/** @brief What the snap stage writes beside SNAPPED.json for each frame (ccap-snap's --mattes, --svg,
--overlay): an empty folder is not written. */
struct SnapOutputs {
    std::string mattes, svg, overlay;  //!< folders: matte.FFFF.exr, snapped.FFFF.svg, snap.FFFF.png
    std::string source;                //!< the SNAPPED.json the mattes name (ccap:source); needed with mattes
    int supersample = 4;               //!< samples per pixel side of the mattes (1..16)
    bool holdout = true;               //!< mattes held out by the parts' depth order (Shot layers)
    bool cryptomatte = true;           //!< Cryptomatte channels in the mattes (6 ranks)
};

//! DIR/STEM.FRAME.EXT (frame padded to 4 digits), e.g. mattes/matte.1004.exr.
std::string frameFilePath(const std::string& dir, const std::string& stem, int frame, const std::string& ext);

/** @brief The per-frame writer ccap-snap gives snapFrames as its perFrame: frame f's matte EXR
(writeMatteFile, with its frame, source, holdout and channel metadata), its SVG outlines over the plate
(writeSvgFile, the plate linked relative to the SVG folder) and its overlay (snapOverlay), each written
atomically. Safe to call from snapFrames' workers. @p shot, @p plates and @p positions must outlive it. */
std::function<void(int, const SnappedFrame&, const cv::Mat&)> snapOutputWriter(const Shot& shot,
                                                                               const PlateSequence& plates,
                                                                               const std::map<int, Positions>& positions,
                                                                               const SnapOutputs& outputs);

/** @brief Fills what SNAPPED.json records of the snap itself: the options (@p params, the outline side and
@p outputs' matte settings), the part names and segments of @p rig, and the output patterns. */
void recordSnapOutputs(Snapped& snapped, const Rig& rig, const SnapParams& params, OutlineSide side,
                       const SnapOutputs& outputs);

}  // namespace ccap
}  // namespace cv

#endif

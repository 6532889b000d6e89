// Synthetic cel-cartoon shots with exact ground truth: for the tests, the benchmark and the sample shot.
#ifndef OPENCV_CCAP_SYNTH_HPP
#define OPENCV_CCAP_SYNTH_HPP

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/progress.hpp>
#include <opencv2/ccap/rig.hpp>
#include <opencv2/ccap/shot.hpp>

namespace cv {
namespace ccap {

/** @brief What the generator draws. Sizes are given at 540 lines and scale with @ref height.

Defaults make a 960x540, 12-frame shot of a walking human on plain paper, keys first and last,
about 67 control points, per-frame point motion of roughly 10-25 px. See docs/synth.md. */
struct SynthParams {
    int width = 960;
    int height = 540;
    int frames = 12;
    int firstFrame = 1001;
    uint64_t seed = 1;
    std::string character = "human";  //!< "human" (10 parts) or "quadruped" (11 parts)
    std::string motion = "auto";      //!< human: "walk", "jump", "dance"; quadruped: "gallop"; "auto": walk / gallop
    double speed = 1.0;               //!< scales distance travelled and swing amplitudes per frame
    std::vector<int> keys;            //!< key frames (absolute numbers); empty: first and last
    bool middleKey = false;           //!< with empty keys: also the middle frame
    int detail = 1;                   //!< control-point density: 0 coarse, 1 default, 2 and 3 large
    double characterScale = 1.0;      //!< character size relative to the default (~300 px tall at 540 lines)
    double clutter = 0.0;             //!< 0 plain paper .. 1 busy painted background with inked shapes
    double grain = 0.0;               //!< scan grain, standard deviation in 8-bit levels
    double blur = 0.0;                //!< scan blur, Gaussian sigma in px at 540 lines
    double paperTint = 0.0;           //!< 0..1 yellowing of the paper (multiplies the whole frame)
    int jpegQuality = 0;              //!< 0 off, else a JPEG encode/decode at this quality (1..100)
    double inkWidth = 0.0;            //!< widest ink line in px; 0: 3 px at 540 lines
    double bulge = 1.0;               //!< scale of each segment's bulge away from its chord
    double squash = 1.0;              //!< scale of squash and stretch
    double shading = 0.0;             //!< 0 flat fills; up to 1: cel shadows (uninked colour edges inside parts)
    std::string preset;               //!< the preset these came from, "" if none (recorded only)
};

//! Names of the presets: easy, fast, occlusion, clutter, noisy, nonhuman, large, sample.
std::vector<std::string> synthPresetNames();
/** @brief Parameters of a named preset (InputError naming "preset" for an unknown name). Presets set
the motion, character and degradations; size, frames, seed and keys keep their defaults. */
SynthParams synthPreset(const std::string& name);
//! Checks ranges and names (InputError("synth", FIELD, ...)).
void validateSynthParams(const SynthParams& params);
Json synthParamsToJson(const SynthParams& params);
SynthParams synthParamsFromJson(const Json& j);

//! The truth of one frame. Per-segment vectors follow Rig::segments() order.
struct GroundTruthFrame {
    int frame = 0;
    Positions points;                               //!< true control-point positions
    std::vector<cv::Point2d> centres;               //!< per part: vertex mean of its polygon
    std::vector<int> drawOrder;                     //!< part indices, back to front
    std::vector<std::array<cv::Point2d, 4>> bezier; //!< per segment: the cubic Bezier of the drawn line, a to b
    std::vector<std::vector<cv::Point2d>> curves;   //!< per segment: the ink line's centre, from a to b, <= 1 px apart
    std::vector<std::string> visible;               //!< per segment: '1' / '0' per curve sample (not hidden by a later part)
    std::vector<double> bulge;                      //!< per segment: signed offset of the curve middle from the chord, px
    std::vector<double> inkWidth;                   //!< per segment: widest ink width, px
};

//! The truth of a synthetic shot (groundtruth.json, version 1, docs/formats/groundtruth.md).
struct GroundTruth {
    Rig rig;
    std::string plates;    //!< plate pattern, relative to the groundtruth.json folder (absolute after read)
    std::string rigFile;   //!< the RIG.json written beside it (relative, absolute after read)
    int firstFrame = 0, lastFrame = 0;
    std::vector<int> keys;
    cv::Size imageSize;
    Json generator;        //!< the SynthParams that made it, plus derived values
    std::vector<GroundTruthFrame> frames;  //!< firstFrame..lastFrame
    std::string path;      //!< file it was read from, if any

    //! The frame's truth; std::out_of_range outside the shot.
    const GroundTruthFrame& at(int frame) const;
};

constexpr int kGroundTruthVersion = 1;
//! Reads and validates groundtruth.json (schema, version, rig, counts per frame).
GroundTruth readGroundTruthFile(const std::string& path);
Json groundTruthToJson(const GroundTruth& truth, const std::string& path);
void writeGroundTruthFile(const std::string& path, const GroundTruth& truth);

/** @brief A synthetic scene: the character, its motion and the painted background. Frames are
independent of each other (each a pure function of the parameters and the frame number), so
rendering them in any order or on any thread gives the same pixels. */
class SynthScene {
public:
    explicit SynthScene(const SynthParams& params);
    ~SynthScene();
    SynthScene(SynthScene&&) noexcept;
    SynthScene& operator=(SynthScene&&) noexcept;

    const SynthParams& params() const;
    const Rig& rig() const;
    int firstFrame() const;
    int lastFrame() const;
    std::vector<int> keys() const;
    //! Motion amplitude actually used (1, or less when a swing had to be damped to keep every part polygon valid).
    double amplitude() const;
    //! Positions of the control points at a frame (cheap: no drawing).
    Positions positions(int frame) const;
    //! The truth of a frame (curves, visibility, draw order).
    GroundTruthFrame truth(int frame) const;
    //! The plate (CV_8UC3 BGR), degradations applied; fills @p truth if given.
    cv::Mat render(int frame, GroundTruthFrame* truth = nullptr) const;
    //! The clean background (CV_8UC3), before scan degradations.
    const cv::Mat& background() const;

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

//! A whole shot in memory.
struct SynthShot {
    SynthParams params;
    Rig rig;
    std::vector<cv::Mat> plates;  //!< CV_8UC3 BGR, firstFrame..lastFrame
    GroundTruth truth;            //!< plates / rigFile set to what writeSynthShot writes

    int firstFrame() const { return truth.firstFrame; }
    int lastFrame() const { return truth.lastFrame; }
    //! The RIG.json content: key positions are the true positions at the keys.
    RigLabels labels() const;
};

//! Generates every frame (parallel over frames, deterministic). InputError on bad parameters.
SynthShot generateShot(const SynthParams& params, const ProgressFn& progress = {});
//! One frame without building a whole shot (tests).
cv::Mat renderSynthFrame(const SynthParams& params, int frame, GroundTruthFrame* truth = nullptr);

struct SynthWriteOptions {
    std::string format = "png";       //!< "png" (8-bit sRGB) or "exr" (32-bit float, scene-linear)
    std::string plateStem = "plates/shot";  //!< plates go to DIR/STEM.####.EXT
};

/** @brief Writes DIR/plates/shot.####.png (or .exr), DIR/rig.json and DIR/groundtruth.json. */
void writeSynthShot(const SynthShot& shot, const std::string& dir, const SynthWriteOptions& options = {},
                    const ProgressFn& progress = {});

//! How much a shot moves, and how badly linear interpolation between its keys does.
struct MotionStats {
    int points = 0;               //!< control points per frame
    int intermediatePoints = 0;   //!< points x intermediate frames (the paper's Table 1 denominator)
    double meanStep = 0, medianStep = 0, p95Step = 0, maxStep = 0;  //!< |p(f+1) - p(f)|, px
    double linearMean = 0, linearMax = 0;  //!< error of linear interpolation between keys, intermediate frames, px
    double curveMeanOffset = 0;   //!< mean distance of the drawn curves from their chords, px
};
MotionStats motionStats(const GroundTruth& truth);

//! Distance (px) from @p p to the true drawn curve of @p segment (point to polyline).
double distanceToTrueCurve(const GroundTruthFrame& truth, int segment, cv::Point2d p);

//! How far a result curve lies from the true drawn curve of one segment.
struct CurveError {
    double mean = 0;    //!< mean distance over the result's length, px
    double max = 0;     //!< largest distance, px
    double within = 0;  //!< share of the result's length within the tolerance, 0..1
    double length = 0;  //!< length of the result curve, px
};
/** @brief Contour error of a result polyline (e.g. a snapped segment) against the truth: the result is
resampled every 0.25 px along its length and each sample's distance to the true curve is taken. */
CurveError curveError(const GroundTruthFrame& truth, int segment, const std::vector<cv::Point2d>& result,
                      double tolerance = 1.0);

}  // namespace ccap
}  // namespace cv

#endif

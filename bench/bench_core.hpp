// What the benchmark measures and the baselines it compares against (bench/, not the library):
// the truth a result is scored against and the error statistics, the point-tracker and dense-flow
// baselines, and a child-process runner with wall time and peak memory.
#ifndef CCAP_BENCH_CORE_HPP
#define CCAP_BENCH_CORE_HPP

#include <cstdint>
#include <ctime>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/rig.hpp>
#include <opencv2/ccap/shot.hpp>
#include <opencv2/ccap/synth.hpp>

namespace ccap_bench {

using cv::ccap::Positions;

// ------------------------------------------------------------------------------------------------
// Metrics

//! Mean, median, 95th percentile (nearest rank) and maximum of a sample; all 0 for an empty one.
struct ErrorStats {
    int count = 0;
    double mean = 0, median = 0, p95 = 0, max = 0;
};
ErrorStats errorStats(std::vector<double> values);

// ------------------------------------------------------------------------------------------------
// Truth: what a shot's result is scored against. The synthetic generator's groundtruth.json, a
// hand-labelled truth_frames.json (points on some intermediate frames) and a Lottie truth.json
// (points, centres, curves and draw order on every frame) all fill the same struct; the scores
// use what it has.

struct TruthFrame {
    Positions points;                              //!< one per rig point
    std::vector<cv::Point2d> centres;              //!< per part (mean of its points), or empty: not known
    /** Per segment in Rig::segments() order, the true curve from a to b; empty vector: no curves known.
    An empty curve: that segment is not scored on this frame (not inked, or hidden). */
    std::vector<std::vector<cv::Point2d>> curves;
    std::vector<int> drawOrder;                    //!< part indices back to front, or empty: not known
};

struct BenchTruth {
    std::string kind;   //!< "synthetic", "labelled" (truth_frames.json) or "lottie" (truth.json)
    std::string path;   //!< the file it was read from
    cv::ccap::Rig rig;
    std::string plates; //!< absolute plate pattern
    int firstFrame = 0, lastFrame = 0;
    std::vector<int> keys;
    cv::Size imageSize;
    std::map<int, TruthFrame> frames;  //!< the frames the truth knows (keys included when it has them)

    //! The frame's truth; std::out_of_range when the truth does not know it.
    const TruthFrame& at(int frame) const { return frames.at(frame); }
    bool has(int frame) const { return frames.count(frame) > 0; }
    bool isKey(int frame) const;
    bool hasCentres() const;  //!< every scored frame has centres
    bool hasCurves() const;   //!< every scored frame has curves
};

//! The synthetic generator's truth (every frame: points, centres, every curve scored, draw order).
BenchTruth truthFromSynthetic(const cv::ccap::GroundTruth& truth);

/** @brief Reads truth_frames.json (`{"frames": {"1008": [[x, y], ...]}}`, one point per rig point, on
intermediate frames only). @p shot gives the rig, frames, keys, plates and size. Bad content is an
InputError naming the file and the JSON pointer. */
BenchTruth readLabelledTruth(const std::string& path, const cv::ccap::Shot& shot);

//! Share of a segment's curve that must be visible for the contour error to score it (Lottie truth).
constexpr double kVisibleShare = 0.5;

/** @brief Reads a Lottie truth.json (format `cartoon-contour-lottie/1`, shared/realmotion/README.md)
against the shot's rig: point names, parts (by name, same points), segments, keys and size must agree;
every frame of the shot must be there. Curves are kept for segments that are `inked` and at least
kVisibleShare visible on that frame; the others are left empty (not scored). */
BenchTruth readLottieTruth(const std::string& path, const cv::ccap::Shot& shot);

/** @brief RIG.json layers from a draw order: layer of part p = its position in @p drawOrder (back to
front), so later-drawn parts are nearer. @p drawOrder must hold every part index once. */
std::vector<int> layersFromDrawOrder(const std::vector<int>& drawOrder, int numParts);
//! Layers of every key frame whose truth has a draw order (empty when none has).
std::map<int, std::vector<int>> keyLayersFromTruth(const BenchTruth& truth);

/** @brief Generator seeds for a fresh draw, one per kind: a pure function of @p base and the kind's
index, never below 1000 (the tuning seeds 1-5 and the bench seeds 101-107 cannot come out). */
std::vector<uint64_t> freshSeeds(uint64_t base, size_t kinds);
//! The date as a number, YYYYMMDD (UTC), the default base of freshSeeds.
uint64_t dateSeed(std::time_t t);

// ------------------------------------------------------------------------------------------------
// Metrics against the truth

//! The scored frames: those the truth knows strictly inside the shot that are not keys.
std::vector<int> intermediateFrames(const BenchTruth& truth);

//! Per-point distance to the truth on the scored frames present in @p result (frame-major order).
std::vector<double> pointErrors(const BenchTruth& truth, const std::map<int, Positions>& result);

struct CentreStats {
    int count = 0;
    double mean = 0, median = 0, max = 0;
    double within = 0;  //!< share of centres within the tolerance (0..1)
};
//! Centre error on the scored frames present in both @p centres (one per part) and the truth's centres.
CentreStats centreStats(const BenchTruth& truth, const std::map<int, std::vector<cv::Point2d>>& centres,
                        double tolerance = 5.0);

/** @brief Distance of a point to an open polyline (segments between consecutive vertices). A single
vertex is a point; an empty polyline gives +inf. */
double distanceToPolyline(cv::Point2d p, const std::vector<cv::Point2d>& polyline);

//! Length-weighted distance of one curve to another: what "contour error" averages.
struct CurveDistance {
    double length = 0;        //!< arc length of the measured curve, px
    double weightedSum = 0;   //!< integral of the distance along it (px * px)
    double withinLength = 0;  //!< length of it lying within the tolerance of the reference
    double max = 0;           //!< largest sampled distance
};
/** @brief Samples @p curve at most @p step px apart along its arc length (midpoint rule) and measures
each sample's distance to @p reference. */
CurveDistance curveDistance(const std::vector<cv::Point2d>& curve, const std::vector<cv::Point2d>& reference,
                            double tolerance = 1.0, double step = 0.25);

struct ContourStats {
    double mean = 0;       //!< length-weighted mean distance from result curves to the true drawn curves, px
    double within = 0;     //!< share of result curve length within the tolerance (0..1)
    double max = 0;
    double length = 0;     //!< total result curve length measured
    int segments = 0;
};
/** @brief Contour error over the scored frames: each segment's result curve (from @p curves, per
frame per segment in Rig::segments() order) against the same segment's true drawn curve, where the
truth has one (segments with an empty true curve are skipped). */
ContourStats contourStats(const BenchTruth& truth,
                          const std::map<int, std::vector<std::vector<cv::Point2d>>>& curves,
                          double tolerance = 1.0);
//! The polygon itself as curves (each segment its chord), for unsnapped results.
std::map<int, std::vector<std::vector<cv::Point2d>>> chordCurves(const cv::ccap::Rig& rig,
                                                                 const std::map<int, Positions>& result);

//! Least-squares exponent b of y = a x^b over pairs with x, y > 0 (0 if fewer than two).
double fitPowerExponent(const std::vector<double>& x, const std::vector<double>& y);

//! Median (0 for an empty sample).
double median(std::vector<double> v);

// ------------------------------------------------------------------------------------------------
// Baselines: what a user would pick instead of ccap. Each returns positions for every frame of
// every subsequence (keys exactly as labelled).

//! Grey frames (CV_8U) by frame number, loaded on demand.
using GreyLoader = std::function<cv::Mat(int frame)>;

//! Linear interpolation between the enclosing keys.
std::map<int, Positions> linearBaseline(const cv::ccap::Shot& shot);

struct LkParams {
    int window = 0;     //!< LK window side; 0: 31 px at 540 lines, odd, scaled with the plate height
    int levels = -1;    //!< pyramid levels; -1: 3 at 540 lines, +1 per doubling
};
/** @brief cv::calcOpticalFlowPyrLK: each subsequence's points tracked frame to frame forward from
its first key and backward from its last, blended linearly in time (weight of the forward track
1 at the first key, 0 at the last). A point LK loses keeps its last position. */
std::map<int, Positions> lkBaseline(const cv::ccap::Shot& shot, const GreyLoader& grey, const LkParams& params = {});

/** @brief cv::DISOpticalFlow (PRESET_MEDIUM) dense flow between consecutive frames, points moved by
the bilinearly sampled flow, forward and backward blended as lkBaseline. */
std::map<int, Positions> disBaseline(const cv::ccap::Shot& shot, const GreyLoader& grey);

// ------------------------------------------------------------------------------------------------
// Report

//! A markdown report cut at its "## " headings: (heading line, text); the first is the preamble ("", ...).
std::vector<std::pair<std::string, std::string>> reportSections(const std::string& markdown);

/** @brief The report of a partial run merged into the previous one: @p fresh's preamble, then for each
heading prefix of @p order (the report's section order) @p fresh's sections with that heading when it
has any, else @p previous's. Sections matching no prefix come last, @p previous's first. */
std::string mergeReports(const std::string& previous, const std::string& fresh, const std::vector<std::string>& order);

// ------------------------------------------------------------------------------------------------
// Child processes

struct RunResult {
    int exitCode = -1;      //!< exit status, or 128 + signal when killed
    bool signalled = false;
    double seconds = 0;     //!< wall clock
    double peakMiB = 0;     //!< ru_maxrss of the child (wait4), MiB
    std::string log;        //!< file holding its stdout and stderr
    std::string command;    //!< for the record
};
/** @brief Runs argv[0] with the arguments, stdout and stderr appended to @p logFile, and waits.
Peak memory is that child's own (wait4), not the maximum over all children. */
RunResult runProcess(const std::vector<std::string>& argv, const std::string& logFile);
//! Last line of a log file (the tools print their one-line error last).
std::string lastLine(const std::string& file);

}  // namespace ccap_bench

#endif

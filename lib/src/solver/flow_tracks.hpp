// Point tracks through a subsequence, by the dense flow and by Lucas-Kanade, and how far to trust them
// (the improved solve's flow start, centre check and evidence; lib/src/solver/evidence.cpp).
#ifndef CCAP_SRC_FLOW_TRACKS_HPP
#define CCAP_SRC_FLOW_TRACKS_HPP

#include <map>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/flow.hpp>
#include <opencv2/ccap/shot.hpp>

namespace cv {
namespace ccap {
namespace detail {

//! @p m as one grey channel: CV_8UC1 as it is, BGR converted (both trackers and the dense flow run on grey).
cv::Mat greyPlate(const cv::Mat& m);

//! Every point on every frame of a subsequence (keys included): frame -> positions.
using Tracks = std::map<int, Positions>;

/** Every point carried frame to frame by the dense flow from the first key forwards (dir 0) or from the
last key backwards (dir 1), as a flow tracker would; the key it starts from exactly as labelled.
@p flow by frame f: forward f -> f + 1 (dir 0), backward f + 1 -> f (dir 1). */
Tracks denseFlowTrack(const Shot& shot, const Subsequence& sub, const std::map<int, FlowSampler>& flow, int dir);

/** One step of OpenCV's pyramidal Lucas-Kanade: @p xy on grey plate @p from carried onto grey plate @p to
(window side @p window, @p levels pyramid levels); a point LK loses stays where it was. */
Positions lucasKanadeStep(const cv::Mat& from, const cv::Mat& to, const Positions& xy, int window, int levels);
//! LK's window at plate height scale x 540 lines: 31 px at 540, odd, scaled with the height.
int lucasKanadeWindow(double scale);
//! LK's pyramid levels: 3 at 540 lines and below, one more per doubling of the height.
int lucasKanadeLevels(double scale);

/** The same by OpenCV's pyramidal Lucas-Kanade on the plates (CV_8UC3 BGR or CV_8UC1), window 31 px and
3 levels at 540 lines (more above), as the benchmark's LK baseline; a point LK loses stays where it was. */
Tracks lucasKanadeTrack(const Shot& shot, const Subsequence& sub, const std::map<int, cv::Mat>& plates, int dir,
                        double scale);

//! Point @p p's loop miss: the larger of how far each track lands from the point's label on the other key.
double loopMiss(const Shot& shot, const Subsequence& sub, const Tracks track[2], size_t p);

/** Per point, exp(-(loopMiss / tolerance)^2): where a tracker loses a point (large motion, occlusion,
clutter, grain) it gets no say. */
std::vector<double> loopTrust(const Shot& shot, const Subsequence& sub, const Tracks track[2], double tolerance);

/** Per point, @p other's two tracks replace @p track's where their loop miss is smaller (ties keep
@p track): no truth is needed to tell which tracker held a point, only the keys. Returns how many
points were replaced. */
int takeBetterClosingTracks(const Shot& shot, const Subsequence& sub, Tracks track[2], const Tracks other[2]);

/** Per frame of an LK track from lucasKanadeTrack (direction @p dir), per point, the largest round-trip
miss of its steps from its key to that frame: each step carried back by LK lands this far from where
it started (Kalal et al.'s forward-backward error). A step LK got wrong rarely comes back, so the miss
says on which frames a track still holds, where the key-to-key loop miss only says whether all held;
once lost, a track stays lost (the maximum). The key: 0. */
std::map<int, std::vector<double>> lucasKanadeRoundTrip(const Subsequence& sub, const std::map<int, cv::Mat>& plates,
                                                        const Tracks& track, int dir, double scale);

//! Per intermediate frame, a target position per point and how far to trust it (0..1).
struct TrackTargets {
    std::map<int, Positions> xy;
    std::map<int, std::vector<double>> trust;
    std::map<int, Positions> each[2];                  //!< the two tracks (forward, backward) they blend
    std::map<int, std::vector<double>> eachTrust[2];   //!< and each one's trust t_d
    //! Per frame and point, how to measure an offset from the target (TrackResidual's metric); empty: plainly.
    std::map<int, std::vector<cv::Matx22d>> metric;
    std::map<int, std::vector<cv::Matx22d>> eachMetric[2];  //!< each track's (trackMetric), blended as xy
};

/** Per frame of a track (direction @p dir), per point, a metric for the offset from it: the structure
tensor of the grey plate in a window of side @p window around it, J = l1 n n' + l2 t t' (l1 >= l2), gives
A = n n' + sqrt(a) t t', a = min(1, (l2 / l1) / @p ratio): across a line a track is measured in full, along
a smooth outline (where Lucas-Kanade slides: the aperture problem) by a. Flat windows (no gradient): the
identity. The key's: the identity. */
std::map<int, std::vector<cv::Matx22d>> trackMetric(const Subsequence& sub, const std::map<int, cv::Mat>& plates,
                                                    const Tracks& track, int dir, int window, double ratio);

/** The dead zone of @p point's track pull on @p frame: @p zone (px) where either track failed, shrinking to
the two tracks' spread as both hold, zone (1 - b (1 - min(1, spread / zone))) with b = min(t_0, t_1). Two
tracks from opposite keys that agree to a fraction of a pixel are a precise target; one alone may drift. */
double trackZoneFor(const TrackTargets& targets, int frame, int point, double zone);

//! TrackTargets' xy, trust and (when each track has one) metric from its two tracks (roundTripTargets' blend).
void blendTargets(const Subsequence& sub, TrackTargets& targets);

//! A person's correction on one frame: the mean of @p points belongs at @p at (a pin: one point; an edited centre: a part's).
struct TrackCorrection {
    int frame = 0;
    std::vector<int> points;
    cv::Point2d at;
};

/** @p targets where a person's corrections say a track went wrong: a correction farther than @p tolerance
from where track d puts its points' mean on its frame f ends that track's trust for those points from f
on (d 0: f and later, d 1: f and earlier); a track is lost before the frame a person had to correct. */
TrackTargets correctedTargets(const Subsequence& sub, const TrackTargets& targets,
                              const std::vector<TrackCorrection>& corrections, double tolerance);

/** The two LK tracks of a subsequence blended per point and frame by their round-trip trust
t_d = exp(-(miss_d / @p tolerance)^2) and the frame's place s between the keys: weights (1 - s) t_0 and
s t_1; the target's trust is max(t_0, t_1) (one track that held is enough; none: 0, the time blend).
Optional factors of t_d: agreement with @p other's track of the same direction, the key look (keyLookMiss),
and @p seen[d][p], how much of point p the key track d starts from shows (seenOnKey); @p metric: each
track's trackMetric, blended into the targets' metric. */
TrackTargets roundTripTargets(const Subsequence& sub, const Tracks track[2],
                              const std::map<int, std::vector<double>> miss[2], double tolerance,
                              const Tracks* other = nullptr, double agreeTolerance = 0,
                              const std::map<int, std::vector<double>>* look = nullptr, double lookTolerance = 0,
                              const std::vector<double>* seen = nullptr,
                              const std::map<int, std::vector<cv::Matx22d>>* metric = nullptr);

/** Per point, how much of it key @p key shows: 1 minus the share of the pixels within @p radius of it and
inside a part it belongs to that another part covers there (coveredOnKey, the keys' own depth order), the
least over its parts (a shoulder behind the torso is still the torso's seen outline). A point hidden on
its key is tracked as whatever hides it: the occluder's motion, not its own. @p plate: the key's, CV_8UC3
or CV_8UC1. */
std::vector<double> seenOnKey(const Shot& shot, int key, const cv::Mat& plate, double radius);
//! seenOnKey's radius for the solve's and the pretrack's tracks, px at 540 lines: about a line's width either side.
constexpr double kSeenOnKeyRadius = 3;

/** Per frame of a track (direction @p dir), per point, the mean absolute difference per channel (0..255)
of the plates' colours in a square of side @p side around it and around the point on the key the track
starts from: a track that followed an occluder or slid onto another part lands on pixels that look
unlike the key's (in colour: parts of one grey can differ in hue). */
std::map<int, std::vector<double>> keyLookMiss(const Subsequence& sub, const std::map<int, cv::Mat>& plates,
                                               const Tracks& track, int dir, int side);

}  // namespace detail
}  // namespace ccap
}  // namespace cv

#endif

// Point tracks through a subsequence, by the dense flow and by Lucas-Kanade, and how far to trust them
// (the improved solve's flow start, centre check and evidence; lib/src/solver/evidence.cpp).
#ifndef CCAP_SRC_FLOW_TRACKS_HPP
#define CCAP_SRC_FLOW_TRACKS_HPP

#include <map>
#include <vector>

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

}  // namespace detail
}  // namespace ccap
}  // namespace cv

#endif

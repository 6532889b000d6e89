// The evidence of one subsequence: fields, plates, dense flow, the flow and LK tracks, key lines, key colours.
#include "solver/evidence.hpp"

#include <algorithm>
#include <cmath>

#include <opencv2/ccap/edges.hpp>
#include <opencv2/core/utility.hpp>

#include "solver/solve_internal.hpp"
#include "solver/tasks.hpp"

namespace cv {
namespace ccap {
namespace detail {

namespace {

//! Margin of readWindow, px at 540 lines: how far the stages' points may stray out of it cheaply.
constexpr double kWindowMargin = 64;

/** What OpenCV's DIS (PRESET_MEDIUM) holds while it makes one flow field, per pixel, its output
included (measured: 458 MiB at 3840x2160, 116 MiB at 1920x1080), and what the flow fields being made
at once may hold: at 1080p two or more run in parallel, at 4K one at a time (DIS then uses the
threads inside itself, about 1.2x on two, where two at once would add 458 MiB to the solve's peak). */
constexpr double kFlowBytesPerPixel = 58;
constexpr double kFlowMemoryBudget = 512.0 * 1024 * 1024;

//! The box of the keys' points and of @p track's (empty: none), grown by @p margin, in the image.
cv::Rect readWindow(const Shot& shot, const Subsequence& sub, const Tracks track[2], double margin) {
    cv::Point2d lo(HUGE_VAL, HUGE_VAL), hi(-HUGE_VAL, -HUGE_VAL);
    auto add = [&](const Positions& xy) {
        for (const cv::Point2d& p : xy) {
            if (!std::isfinite(p.x) || !std::isfinite(p.y)) continue;
            lo = {std::min(lo.x, p.x), std::min(lo.y, p.y)};
            hi = {std::max(hi.x, p.x), std::max(hi.y, p.y)};
        }
    };
    add(shot.keyPositions.at(sub.firstKey));
    add(shot.keyPositions.at(sub.lastKey));
    for (int d = 0; d < 2; ++d)
        for (const auto& [f, xy] : track[d]) add(xy);
    if (lo.x > hi.x) return {};
    const cv::Rect image(cv::Point(0, 0), shot.imageSize);
    // Clamped to the image first: a lost track may be anywhere.
    const double w = image.width, h = image.height;
    lo = {std::clamp(lo.x - margin, 0.0, w), std::clamp(lo.y - margin, 0.0, h)};
    hi = {std::clamp(hi.x + margin, 0.0, w), std::clamp(hi.y + margin, 0.0, h)};
    return cv::Rect(cv::Point(cvFloor(lo.x), cvFloor(lo.y)), cv::Point(cvCeil(hi.x) + 1, cvCeil(hi.y) + 1)) & image;
}

}  // namespace

SubsequenceEvidence::SubsequenceEvidence(const Shot& shot, const Subsequence& s, const FieldLoader& fieldLoader,
                                         const FieldLoader& plateLoader, const SolveOptions& o)
    : sub(s), improved(o.mode == EnergyMode::Improved), useAppearance(improved && plateLoader && o.appearanceWeight > 0),
      useFlow(improved && plateLoader && o.flowWeight > 0),
      scale(shot.imageSize.height > 0 ? shot.imageSize.height / 540.0 : 1.0), data(fields, plates, o.outsidePenalty) {
    {
        // Decoded in parallel (the loaders read files), kept in frame order.
        const bool readPlates = useAppearance || useFlow;
        const int n = sub.numFrames();
        std::vector<cv::Mat> field(static_cast<size_t>(n)), plate(static_cast<size_t>(n));
        cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& r) {
            for (int i = r.start; i < r.end; ++i) {
                const int f = sub.firstKey + i;
                if (sub.isIntermediate(f)) field[static_cast<size_t>(i)] = fieldLoader(f);
                if (readPlates) plate[static_cast<size_t>(i)] = plateLoader(f);
            }
        });
        for (int i = 0; i < n; ++i) {
            if (sub.isIntermediate(sub.firstKey + i)) fields[sub.firstKey + i] = field[static_cast<size_t>(i)];
            if (readPlates) plates[sub.firstKey + i] = plate[static_cast<size_t>(i)];
        }
    }
    if (!improved || sub.numFrames() < 3) return;  // only the improved solve reads the rest
    const double margin = kWindowMargin * scale;
    Tracks lk[2];
    if (useFlow) {
        // Both trackers, the round trip and the metric run on grey: converted once per frame here, not in
        // each (greyPlate leaves a grey plate as it is); freed with this constructor.
        std::map<int, cv::Mat> grey;
        for (const auto& [f, plate] : plates) grey[f] = greyPlate(plate);
        // LK first: its tracks tell the dense flow's window (a 4K flow field is 66 MB per pair and direction).
        // The directions, frame pairs and other per-direction work below run in parallel: each task
        // writes only its own slot, so the evidence is the same for any thread count.
        if (o.lucasKanadeTracks || o.trackWeight > 0)
            runTasks(2, [&](int d) { lk[d] = lucasKanadeTrack(shot, sub, grey, d, scale); });
        const cv::Rect flowWindow = readWindow(shot, sub, lk, margin);
        const int pairs = sub.lastKey - sub.firstKey;
        // Each field is cut to its window as soon as it is made: the whole fields are never all held.
        // The rebuilds (a read outside the window, rare) convert again rather than keep the grey plates.
        std::vector<FlowSampler> flows(2 * static_cast<size_t>(pairs));  // [pair * 2 + 0 forward, + 1 backward]
        auto makeFlow = [&](int i) {
            const int f = sub.firstKey + i / 2, a = i % 2 == 0 ? f : f + 1, b = i % 2 == 0 ? f + 1 : f;
            const cv::Mat from = plates.at(a), to = plates.at(b);
            const int level = o.flowFinestLevel;
            flows[static_cast<size_t>(i)] = FlowSampler(denseFlow(grey.at(a), grey.at(b), level), flowWindow,
                                                        [from, to, level] { return denseFlow(from, to, level); });
        };
        const double flowBytes = std::max(1.0, kFlowBytesPerPixel * shot.imageSize.area());
        const int inFlight = std::min(cv::getNumThreads(), std::max(1, static_cast<int>(kFlowMemoryBudget / flowBytes)));
        // One at a time (4K) runs outside a parallel loop, so DIS itself may use the threads.
        for (int first = 0; first < 2 * pairs; first += inFlight)
            runTasks(std::min(inFlight, 2 * pairs - first), [&](int k) { makeFlow(first + k); });
        for (int f = sub.firstKey; f < sub.lastKey; ++f) {
            const size_t i = 2 * static_cast<size_t>(f - sub.firstKey);
            flowForward[f] = std::move(flows[i]);
            flowBackward[f] = std::move(flows[i + 1]);
        }
        track[0] = denseFlowTrack(shot, sub, flowForward, 0);
        track[1] = denseFlowTrack(shot, sub, flowBackward, 1);
        const double tolerance = o.flowLoopTolerance * scale;
        flowTrust = loopTrust(shot, sub, track, tolerance);
        if (o.trackWeight > 0) {
            // The track term: where each LK track still holds, judged against the dense flow's own
            // tracks (before the per-point choice below replaces them).
            std::map<int, std::vector<double>> miss[2], look[2];
            std::vector<double> seen[2];
            std::map<int, std::vector<cv::Matx22d>> metric[2];
            const int side = static_cast<int>(std::lround(o.trackLookSide * scale)) | 1;
            runTasks(2, [&](int d) {
                miss[d] = lucasKanadeRoundTrip(sub, grey, lk[d], d, scale);
                look[d] = keyLookMiss(sub, plates, lk[d], d, side);
                const int key = d == 0 ? sub.firstKey : sub.lastKey;
                seen[d] = o.trackSeenOnKey ? seenOnKey(shot, key, plates.at(key), kSeenOnKeyRadius * scale)
                                           : std::vector<double>(shot.keyPositions.at(key).size(), 1.0);
                if (o.trackAlongRatio > 0)
                    metric[d] = trackMetric(sub, grey, lk[d], d, lucasKanadeWindow(scale), o.trackAlongRatio);
            });
            trackTargets = roundTripTargets(sub, lk, miss, o.trackRoundTripTolerance * scale, track,
                                            o.trackAgreeTolerance * scale, look, o.trackLookTolerance, seen,
                                            o.trackAlongRatio > 0 ? metric : nullptr);
        }
        // The flow start, the centre check and the evidence read, per point, the better-closing
        // tracks of the two trackers; the flow term keeps the dense flow's own trust.
        if (o.lucasKanadeTracks) takeBetterClosingTracks(shot, sub, track, lk);
        trackTrust = loopTrust(shot, sub, track, tolerance);
    }
    // The stages read near the points: their blurred fields and plates keep only the keys' and the
    // tracks' box with a margin (the LK tracks' too: the track term pulls towards them), and rebuild the
    // whole if a read leaves it.
    data.keepOnly(readWindow(shot, sub, track, margin) | readWindow(shot, sub, lk, margin));
    if (o.edgeFromKeys)
        for (int k = 0; k < 2; ++k) {
            const int key = k == 0 ? sub.firstKey : sub.lastKey;
            const DistanceSampler keyField(fieldLoader(key), FieldInterpolation::Paper, o.outsidePenalty);
            const Positions& xy = shot.keyPositions.at(key);
            for (const Segment& seg : shot.rig.segments())
                keyLine[k].push_back(keyLineWeights(keyField, xy[static_cast<size_t>(seg.a)], xy[static_cast<size_t>(seg.b)],
                                                    o.edgeSamples, o.keyLineNear * scale, o.keyLineFar * scale));
        }
    // Appearance samples of every part on both keys (their colours re-read per blur level in refsFor).
    if (useAppearance)
        for (int k = 0; k < 2; ++k) {
            const int key = k == 0 ? sub.firstKey : sub.lastKey;
            for (const Part& part : shot.rig.parts())
                keySamples[k].push_back(
                    appearanceSamples(plates.at(key), partPolygon(part, shot.keyPositions.at(key)), o.appearanceSamples));
        }
}

const std::vector<AppearanceSamples>& SubsequenceEvidence::colouredSamples(int k, double sigma) {
    auto it = coloured[k].find(sigma);
    if (it != coloured[k].end()) return it->second;
    const ImageSampler image = data.image(sigma, k == 0 ? sub.firstKey : sub.lastKey);
    std::vector<AppearanceSamples>& out = coloured[k][sigma];
    for (const auto& smp : keySamples[k]) out.push_back(recolour(smp, image));
    return out;
}

std::shared_ptr<SubsequenceEvidence> buildSubsequenceEvidence(const Shot& shot, const Subsequence& sub,
                                                              const FieldLoader& fields, const FieldLoader& plates,
                                                              const SolveOptions& options) {
    return std::make_shared<SubsequenceEvidence>(shot, sub, fields, plates, options);
}

void warmForResolve(SubsequenceEvidence& ev, const SolveOptions& o) {
    ev.data.fields(0, FieldInterpolation::Paper);  // the reported (paper) energy's
    if (!ev.improved || ev.sub.numFrames() < 3) {
        ev.data.fields(0, o.interpolation);
        return;
    }
    // A re-solve from init runs the finest space-time stage only (ImprovedSolve::run).
    const double sigma = (o.blurSigmas.empty() ? 0.0 : o.blurSigmas.back()) * ev.scale;
    ev.data.fields(sigma, o.interpolation);
    if (ev.useAppearance)
        for (int k = 0; k < 2; ++k) ev.colouredSamples(k, sigma);
}

}  // namespace detail
}  // namespace ccap
}  // namespace cv

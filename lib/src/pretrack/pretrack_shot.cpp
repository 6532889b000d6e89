// The pretrack of a whole shot: every subsequence, paper or improved mode, into CENTERS.json's centres.
#include <opencv2/ccap/pretrack.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <mutex>
#include <vector>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include <opencv2/ccap/error.hpp>

#include "pretrack/pretrack_internal.hpp"
#include "solver/flow_tracks.hpp"
#include "util/round.hpp"

namespace cv {
namespace ccap {

using namespace detail;

namespace {

//! One subsequence's frames, pyramids (@p levels coarse levels in improved mode), key polygons, interpolated polygons
//! and the paper's templates (Algorithm 1 from each key).
SubseqData loadSubsequence(const Shot& shot, const Subsequence& sub, const FrameLoader& frames, const PretrackParams& params,
                           int& levels) {
    const int n = sub.numFrames();
    const int np = shot.rig.numParts();
    SubseqData d;
    d.sub = sub;
    d.frames.resize(size_t(n));
    cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& r) {
        for (int i = r.start; i < r.end; ++i) d.frames[size_t(i)] = frames(sub.firstKey + i);
    });
    const cv::Size size = d.frames[0].size();
    levels = params.mode == SearchMode::Improved ? autoLevels(params, size) : 0;
    const Positions& pa = shot.keyPositions.at(sub.firstKey);
    const Positions& pb = shot.keyPositions.at(sub.lastKey);
    for (int j = 0; j < np; ++j) {
        d.keyPolyA.push_back(partPolygon(shot.rig.parts()[size_t(j)], pa));
        d.keyPolyB.push_back(partPolygon(shot.rig.parts()[size_t(j)], pb));
    }
    d.interp.resize(size_t(n));
    d.templ.resize(size_t(n));
    d.pyramids.resize(size_t(n));
    cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& r) {
        for (int i = r.start; i < r.end; ++i) {
            auto& pyr = d.pyramids[size_t(i)];
            pyr.push_back(d.frames[size_t(i)]);
            for (int l = 1; l <= levels; ++l) {
                cv::Mat down;
                cv::pyrDown(pyr.back(), down);
                pyr.push_back(down);
            }
            if (i == 0 || i == n - 1) continue;
            const double t = double(i) / double(n - 1);
            d.interp[size_t(i)].resize(size_t(np));
            d.templ[size_t(i)].resize(size_t(np));
            for (int j = 0; j < np; ++j) {
                // Shape-keeping for every part (docs/pretrack.md: once measured worse for the parts limbs hang
                // from, better for them too since the children's evidence and the covered-on-key weights).
                d.interp[size_t(i)][size_t(j)] = params.mode == SearchMode::Improved && params.rigidInterpolation
                                                     ? rigidLerpPolygon(d.keyPolyA[size_t(j)], d.keyPolyB[size_t(j)], t)
                                                     : lerpPolygon(d.keyPolyA[size_t(j)], d.keyPolyB[size_t(j)], t);
                d.templ[size_t(i)][size_t(j)][0] = affineColour(d.frames[0], d.keyPolyA[size_t(j)], d.interp[size_t(i)][size_t(j)]);
                d.templ[size_t(i)][size_t(j)][1] = affineColour(d.frames[size_t(n - 1)], d.keyPolyB[size_t(j)], d.interp[size_t(i)][size_t(j)]);
            }
        }
    });
    return d;
}

//! Improved mode: where other parts cover each part on each key, who is in front of whom, and the order the parts
//! are placed in.
void measureKeys(SubseqData& d, const Shot& shot, const PretrackParams& params, const RigInfo& rig) {
    const int n = d.sub.numFrames();
    const int np = shot.rig.numParts();
    std::array<std::vector<std::vector<int>>, 2> depth;
    // The layers a person gave order the parts; where they say nothing (equal), the keys are measured.
    const auto layersA = shot.keyLayers.find(d.sub.firstKey), layersB = shot.keyLayers.find(d.sub.lastKey);
    const bool layered = layersA != shot.keyLayers.end() && layersB != shot.keyLayers.end();
    d.reconcileHiddenDiff = layered ? params.layeredHiddenDiff : 0.0;
    d.trackHiddenDiff = params.layeredTracks ? d.reconcileHiddenDiff : 0.0;
    const bool usesDepth = d.reconcileHiddenDiff > 0;
    for (int k = 0; k < 2; ++k) {
        const auto& pyr = d.pyramids[k == 0 ? 0 : size_t(n - 1)];
        const std::vector<cv::Mat> covered = coveredOnKey(pyr[0], k == 0 ? d.keyPolyA : d.keyPolyB);
        auto& dk = d.doubt[size_t(k)];
        dk.assign(size_t(np), std::vector<MaskCrop>(pyr.size()));
        for (int j = 0; j < np; ++j)
            for (size_t l = 0; l < pyr.size(); ++l) {
                // Each level is resized from the full-resolution mask, then cropped (resizing a crop would round
                // differently).
                cv::Mat level;
                if (l == 0) level = covered[size_t(j)];
                else cv::resize(covered[size_t(j)], level, pyr[l].size(), 0, 0, cv::INTER_NEAREST);
                dk[size_t(j)][l] = MaskCrop::of(level);
            }
        if (usesDepth) depth[size_t(k)] = depthOnKey(pyr[0], k == 0 ? d.keyPolyA : d.keyPolyB);
    }
    if (usesDepth && layered)
        for (int k = 0; k < 2; ++k) {
            const std::vector<int>& layer = (k == 0 ? layersA : layersB)->second;
            for (size_t a = 0; a < size_t(np); ++a)
                for (size_t b = 0; b < size_t(np); ++b)
                    if (layer[a] != layer[b]) depth[size_t(k)][a][b] = layer[b] > layer[a] ? 1 : -1;
        }
    if (usesDepth) d.front = frontOfParts(depth, rig);
    d.placeOrder = usesDepth && layered && params.frontFirst ? frontFirstOrder(rig, layersA->second, layersB->second) : rig.order;
    if (usesDepth && std::getenv("CCAP_PRETRACK_DEBUG"))
        for (int k = 0; k < 2; ++k)
            for (int j = 0; j < np; ++j) {
                std::fprintf(stderr, "front key %d part %d:", k, j);
                for (int o = 0; o < np; ++o)
                    if (d.front[size_t(k)][size_t(j)][size_t(o)]) std::fprintf(stderr, " %d", o);
                std::fprintf(stderr, "\n");
            }
}

//! A part whose points are all at least this much seen on both keys (seenOnKey) is tracked by its points.
constexpr double kFlowSeen = 0.5;

/** Improved mode with flowCandidates: per intermediate frame and part, the part's polygon where Lucas-Kanade (the
solve's point tracker, detail::lucasKanadeTrack) carries its points from the first key and from the last key, the two
blended by the frame's place between the keys; kept where the two put the part's vertex mean within
flowAgreeTolerance x H of each other, every point of it is seen on both keys and the blend's mean is in the frame. */
void trackPartsByFlow(SubseqData& d, const Shot& shot, const PretrackParams& params) {
    const Subsequence& sub = d.sub;
    const int n = sub.numFrames();
    std::map<int, cv::Mat> grey;
    for (int i = 0; i < n; ++i) grey[sub.firstKey + i] = greyPlate(d.frames[size_t(i)]);
    const double scale = d.frames[0].rows / 540.0;
    std::array<Tracks, 2> lk;
    cv::parallel_for_(cv::Range(0, 2), [&](const cv::Range& r) {
        for (int k = r.start; k < r.end; ++k) lk[size_t(k)] = lucasKanadeTrack(shot, sub, grey, k, scale);
    });
    // A point another part hides on a key is tracked as that part (the solve's seen-on-key check, radius 3 px at 540 lines).
    const std::array<std::vector<double>, 2> seen = {
        seenOnKey(shot, sub.firstKey, d.frames.front(), kSeenOnKeyRadius * scale),
        seenOnKey(shot, sub.lastKey, d.frames.back(), kSeenOnKeyRadius * scale)};
    const double tolerance = params.flowAgreeTolerance * d.frames[0].rows;
    const cv::Rect2d frame(0, 0, d.frames[0].cols, d.frames[0].rows);
    const size_t np = shot.rig.parts().size();
    d.flowPolys.assign(size_t(n), std::vector<Polygon>(np));
    for (int i = 1; i < n - 1; ++i) {
        const int f = sub.firstKey + i;
        const double s = double(i) / double(n - 1);
        const Positions& a = lk[0].at(f);
        const Positions& b = lk[1].at(f);
        Positions blend(a.size());
        for (size_t p = 0; p < a.size(); ++p) blend[p] = (1 - s) * a[p] + s * b[p];
        for (size_t j = 0; j < np; ++j) {
            const Part& part = shot.rig.parts()[j];
            const bool hidden = std::any_of(part.points.begin(), part.points.end(), [&](int p) {
                return std::min(seen[0][size_t(p)], seen[1][size_t(p)]) < kFlowSeen;
            });
            if (hidden || cv::norm(vertexMean(partPolygon(part, a)) - vertexMean(partPolygon(part, b))) > tolerance) continue;
            Polygon q = partPolygon(part, blend);
            if (frame.contains(vertexMean(q))) d.flowPolys[size_t(i)][j] = std::move(q);
        }
    }
}

//! Improved mode: every part tracked from both keys and reconciled before its children, which then hang from where
//! it settled; the centres written are aligned last. Fills result[frame][part] for the intermediate frames.
void searchImproved(const SubseqData& d, const PretrackParams& params, const RigInfo& rig, int levels,
                    std::vector<std::vector<Reconciled>>& result) {
    const Subsequence& sub = d.sub;
    const int n = sub.numFrames();
    const int np = int(rig.order.size());
    // Parts in placeOrder (the rig's, or nearest first with layers); each is tracked from both keys and
    // reconciled before its children, which then hang from where it settled.
    std::vector<std::vector<Reconciled>> perPart(static_cast<size_t>(np));
    std::vector<std::vector<Pose>> settled(static_cast<size_t>(np));
    for (int j : d.placeOrder) {
        // Forward and backward, each with its own key's templates.
        std::array<std::vector<PartTrack>, 2> tracks;
        cv::parallel_for_(cv::Range(0, 2), [&](const cv::Range& r) {
            for (int k = r.start; k < r.end; ++k)
                trackDirection(d, k == 0 ? 1 : -1, k, params, rig, levels, j, settled, tracks[size_t(k)]);
        });
        perPart[size_t(j)] = reconcile(d, j, tracks[0][size_t(j)], tracks[1][size_t(j)], params, rig, levels, settled, perPart);
        auto& sp = settled[size_t(j)];
        sp.resize(size_t(n));
        sp[0] = {vertexMean(d.keyPolyA[size_t(j)]), 0.0};
        sp[size_t(n - 1)] = {vertexMean(d.keyPolyB[size_t(j)]), 0.0};
        for (int i = 1; i < n - 1; ++i) {
            const Reconciled& rc = perPart[size_t(j)][size_t(i)];
            sp[size_t(i)] = {rc.centre, rc.theta, rc.squash, rc.axis};
        }
    }
    // Every part is placed: the centres written take over from the chosen poses (softPick).
    for (auto& part : perPart)
        for (Reconciled& rc : part) rc.centre = rc.written;
    // The centres written are aligned last: the limbs hung from the unaligned poses (aligning before
    // placing the children was measured: the children's tracks changed, for the worse on three kinds).
    if (params.alignShift > 0) {
        const double H = d.frames[0].rows;
        const int ring = std::max(0, int(std::lround(params.ring * H)));
        cv::parallel_for_(cv::Range(1, n - 1), [&](const cv::Range& r) {
            for (int i = r.start; i < r.end; ++i)
                for (int j = 0; j < np; ++j) {
                    Reconciled& rc = perPart[size_t(j)][size_t(i)];
                    const int side = rc.fromKey == sub.firstKey ? 0 : 1;
                    const Polygon& target = d.interp[size_t(i)][size_t(j)];
                    const ColouredPolygon t =
                        keyTemplate(d, side, j, 0, posed(target, rc.theta, vertexMean(target), rc.squash, rc.axis), ring, params);
                    // A centre moves at most a fraction of the part's own size (its area's square root) too.
                    const double partSize = std::sqrt(std::abs(cv::contourArea(std::vector<cv::Point2f>(target.begin(), target.end()))));
                    rc.centre = alignCentre(d.frames[size_t(i)], t, rc.centre,
                                            std::min(params.alignShift * H, params.alignSizeFraction * partSize));
                }
        });
    }
    for (int i = 1; i < n - 1; ++i)
        for (int j = 0; j < np; ++j) result[size_t(i)][size_t(j)] = perPart[size_t(j)][size_t(i)];
}

//! The centres of one subsequence's intermediate frames as CENTERS.json holds them.
void collectCentres(const Subsequence& sub, const std::vector<std::vector<Reconciled>>& result, const PretrackParams& params,
                    Centres& out) {
    const int n = sub.numFrames();
    for (int i = 1; i < n - 1; ++i) {
        const size_t np = result[size_t(i)].size();
        std::vector<PartCentre> pcs(np);
        for (size_t j = 0; j < np; ++j) {
            const Reconciled& r = result[size_t(i)][j];
            PartCentre& pc = pcs[j];
            pc.xy = pc.pretracked = cv::Point2d(round6(r.centre.x), round6(r.centre.y));
            pc.colourDifference = std::sqrt(std::max(0.0, r.cost));
            pc.fromKey = r.fromKey;
            pc.confidence = std::min(1.0, std::max(0.0, r.confidence));
            pc.flagged = pc.confidence < params.flagThreshold();
        }
        out.frames[sub.firstKey + i] = std::move(pcs);
    }
}

//! pretrackShot at the plates' own size.
Centres pretrackAtSize(const Shot& shot, const FrameLoader& frames, const PretrackParams& params,
                       const ProgressFn& progress, int subsequence) {
    Centres out;
    out.mode = searchModeName(params.mode);
    out.parameters = params.write();
    for (const auto& p : shot.rig.parts()) out.partNames.push_back(p.name);

    const int np = shot.rig.numParts();
    const RigInfo rig = rigInfo(shot);
    auto subs = shot.subsequences();
    if (subsequence >= 0) {
        require(subsequence < static_cast<int>(subs.size()), "option", "--subsequence",
                "subsequence " + std::to_string(subsequence) + " does not exist (the shot has " + std::to_string(subs.size()) + ")");
        subs = {subs[static_cast<size_t>(subsequence)]};
    }
    int totalFrames = 0;
    for (const auto& s : subs) totalFrames += std::max(0, s.numFrames() - 2);
    int done = 0;
    std::mutex progressMutex;
    auto report = [&](int frames_, const std::string& what) {
        if (!progress) return;
        std::lock_guard<std::mutex> lock(progressMutex);
        done += frames_;
        progress(done, totalFrames, what);
    };

    for (const auto& sub : subs) {
        const int n = sub.numFrames();
        if (n <= 2) continue;
        int levels = 0;
        SubseqData d = loadSubsequence(shot, sub, frames, params, levels);
        std::vector<std::vector<Reconciled>> result(static_cast<size_t>(n), std::vector<Reconciled>(size_t(np)));
        if (params.mode == SearchMode::Paper) {
            searchPaper(d, params, result, report);
        } else {
            measureKeys(d, shot, params, rig);
            if (params.flowCandidates) trackPartsByFlow(d, shot, params);
            searchImproved(d, params, rig, levels, result);
            report(n - 2, "keys " + std::to_string(sub.firstKey) + "-" + std::to_string(sub.lastKey));
        }
        collectCentres(sub, result, params, out);
    }
    return out;
}

// Block means of f x f pixels: pixel x' of the reduced plate covers f x' .. f x' + f - 1, so its centre is
// f x' + (f - 1) / 2 on the plate. The plate is first padded to a multiple of f by repeating its border.
cv::Point2d fromReduced(cv::Point2d p, int f) { return p * double(f) + cv::Point2d(0.5 * (f - 1), 0.5 * (f - 1)); }
cv::Point2d toReduced(cv::Point2d p, int f) { return (p - cv::Point2d(0.5 * (f - 1), 0.5 * (f - 1))) * (1.0 / f); }

cv::Mat reducePlate(const cv::Mat& plate, int f) {
    cv::Mat padded = plate;
    const int right = (f - plate.cols % f) % f, bottom = (f - plate.rows % f) % f;
    if (right || bottom) cv::copyMakeBorder(plate, padded, 0, bottom, 0, right, cv::BORDER_REPLICATE);
    cv::Mat out;
    cv::resize(padded, out, cv::Size(padded.cols / f, padded.rows / f), 0, 0, cv::INTER_AREA);
    return out;
}

}  // namespace

int searchReduction(int rows, const PretrackParams& params) {
    if (params.mode != SearchMode::Improved || params.searchLines <= 0) return 1;
    int f = 1;
    while ((rows + f - 1) / f > params.searchLines) f *= 2;
    return f;
}

Centres pretrackShot(const Shot& shot, const FrameLoader& frames, const PretrackParams& params,
                     const ProgressFn& progress, int subsequence) {
    const int f = searchReduction(shot.imageSize.height, params);
    if (f == 1) return pretrackAtSize(shot, frames, params, progress, subsequence);
    Shot reduced = shot;
    reduced.imageSize = cv::Size((shot.imageSize.width + f - 1) / f, (shot.imageSize.height + f - 1) / f);
    for (auto& [frame, xy] : reduced.keyPositions)
        for (cv::Point2d& p : xy) p = toReduced(p, f);
    // Every improved-mode size is a fraction of the plate height (the paper's window, in px, is paper mode's).
    const FrameLoader reducedFrames = [&frames, f](int frame) { return reducePlate(frames(frame), f); };
    Centres out = pretrackAtSize(reduced, reducedFrames, params, progress, subsequence);
    for (auto& [frame, centres] : out.frames)
        for (PartCentre& c : centres) {
            const cv::Point2d p = fromReduced(c.xy, f);
            c.xy = c.pretracked = cv::Point2d(round6(p.x), round6(p.y));
        }
    return out;
}

}  // namespace ccap
}  // namespace cv

// Improved mode, beyond the paper: one direction's track from a key frame (docs/pretrack.md).
#include <opencv2/ccap/pretrack.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include <opencv2/ccap/error.hpp>

#include "pretrack/pretrack_internal.hpp"

namespace cv {
namespace ccap {

using namespace detail;

namespace {

//! Where a part is expected on the next frame of a track, and the turns and squashes to try there.
struct Prediction {
    cv::Point2d interpC;                              // the interpolated polygon's vertex mean
    double thetaPred = 0;                             // predicted turn
    std::vector<cv::Point2d> hyps;                    // position predictions the motion prior pulls towards
    int parent = -1;                                  // the part a limb hangs from (-1: a root)
    cv::Point2d joint, jointRel;                      // the parent's joint now; the limb's joint from its vertex mean
    std::vector<std::pair<double, double>> squashes;  // (squash, axis) to try
};

/** The prediction for part @p j on frame @p fi, the track's step @p s from its key: own velocity and turn rate (the
interpolation's on the first step), standing still, the interpolation, the parent's motion and its joint. */
Prediction predict(const SubseqData& d, const PretrackParams& params, const RigInfo& rig,
                   const std::vector<std::vector<Pose>>& settled, const std::vector<std::vector<Pose>>& pose, int j, int fi,
                   int dir, int s) {
    const int prev = fi - dir;
    const double H = d.frames[0].rows;
    const Polygon& target = d.interp[size_t(fi)][size_t(j)];
    const cv::Point2d interpC = vertexMean(target);
    const Pose last = pose[size_t(j)][size_t(prev)];
    cv::Point2d vel;
    double omega = 0;
    if (s >= 2) {
        vel = last.c - pose[size_t(j)][size_t(prev - dir)].c;
        omega = last.theta - pose[size_t(j)][size_t(prev - dir)].theta;
    } else {
        vel = interpC - last.c;  // no measured velocity yet: the interpolation's
    }
    const double thetaPred = last.theta + 0.7 * omega;
    std::vector<cv::Point2d> hyps{last.c + vel, last.c, interpC};
    const int pj = rig.parent[size_t(j)];
    cv::Point2d joint, jointRel;
    // A limb takes its parent's squash (squash and stretch deforms the whole character); a root tries a fan.
    std::vector<std::pair<double, double>> squashes{{1.0, CV_PI / 2}};
    if (pj >= 0) {
        // The parent as reconciled from both keys when it is settled, else as this track found it.
        const auto& pp = settled[size_t(pj)].empty() ? pose[size_t(pj)] : settled[size_t(pj)];
        const cv::Point2d pm = pp[size_t(fi)].c - pp[size_t(prev)].c;
        hyps.push_back(last.c + pm);
        const Polygon parentNow =
            posed(d.interp[size_t(fi)][size_t(pj)], pp[size_t(fi)].theta, pp[size_t(fi)].c, pp[size_t(fi)].squash, pp[size_t(fi)].axis);
        joint = meanOf(parentNow, rig.jointParent[size_t(j)]);
        jointRel = meanOf(target, rig.jointChild[size_t(j)]) - interpC;
        // ... or none (a limb is not always squashed with the body).
        if (pp[size_t(fi)].squash != 1.0) squashes.insert(squashes.begin(), {pp[size_t(fi)].squash, pp[size_t(fi)].axis});
    } else if (params.squashRange > 0 && params.squashStep > 0) {
        // Squash and stretch against the ground (vertical), stretch along the motion.
        const int S = int(std::lround(params.squashRange / params.squashStep));
        for (int k = 1; k <= S; ++k) {
            squashes.push_back({std::exp(k * params.squashStep), CV_PI / 2});
            squashes.push_back({std::exp(-k * params.squashStep), CV_PI / 2});
        }
        const double speed = std::hypot(vel.x, vel.y);
        const double motionAxis = std::atan2(vel.y, vel.x);
        if (speed > 0.01 * H && std::abs(std::sin(motionAxis)) < 0.97)
            for (int k = 1; k <= S; ++k) squashes.push_back({std::exp(k * params.squashStep), motionAxis});
    }
    return {interpC, thetaPred, hyps, pj, joint, jointRel, squashes};
}

}  // namespace

namespace detail {

void trackDirection(const SubseqData& d, int dir, int side, const PretrackParams& params, const RigInfo& rig, int levels,
                    int only, const std::vector<std::vector<Pose>>& settled, std::vector<PartTrack>& tracks) {
    const int n = d.sub.numFrames();
    const int np = int(rig.order.size());
    const int keyIdx = dir > 0 ? 0 : n - 1;
    const std::vector<Polygon>& keyPoly = dir > 0 ? d.keyPolyA : d.keyPolyB;
    const double H = d.frames[0].rows;
    const double sigma = params.priorSigma * H;
    const double step = params.angleStep * CV_PI / 180.0;
    auto ringAt = [&](int level) { return ringPx(params, H, level); };
    tracks.assign(size_t(np), PartTrack{});
    std::vector<std::vector<Pose>> pose(static_cast<size_t>(np), std::vector<Pose>(static_cast<size_t>(n)));
    for (int j = 0; j < np; ++j) {
        tracks[size_t(j)].steps.resize(size_t(n));
        pose[size_t(j)][size_t(keyIdx)] = {vertexMean(keyPoly[size_t(j)]), 0.0};
    }
    for (int s = 1; s < n - 1; ++s) {
        const int fi = keyIdx + dir * s;
        const cv::Mat& frame = d.frames[size_t(fi)];
        for (int j : rig.order) {
            if (only >= 0 && j != only) continue;
            const Polygon& target = d.interp[size_t(fi)][size_t(j)];
            const Prediction pr = predict(d, params, rig, settled, pose, j, fi, dir, s);
            const cv::Point2d& interpC = pr.interpC;
            const double thetaPred = pr.thetaPred;
            std::vector<cv::Point2d> hyps = pr.hyps;
            const int pj = pr.parent;
            const cv::Point2d joint = pr.joint, jointRel = pr.jointRel;
            const std::vector<std::pair<double, double>>& squashes = pr.squashes;
            auto hungAt = [&](double theta, const std::pair<double, double>& sq) {
                return joint - turnSquash(jointRel, theta, sq.first, sq.second);
            };
            if (pj >= 0) hyps.push_back(hungAt(thetaPred, squashes[0]));
            double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
            for (const auto& h : hyps) x0 = std::min(x0, h.x), y0 = std::min(y0, h.y), x1 = std::max(x1, h.x), y1 = std::max(y1, h.y);
            const cv::Point2d mid((x0 + x1) / 2, (y0 + y1) / 2);
            const double radiusFull = params.coarseRadius * H + std::max(x1 - x0, y1 - y0) / 2;
            const cv::Rect box = polygonBox(target);
            const int level = partLevel(levels, std::min(box.width, box.height));
            const double range = (pj >= 0 ? params.angleRange : params.rootAngleRange) * CV_PI / 180.0;
            const int K = int(std::lround(range / step));
            PartTrack& tr = tracks[size_t(j)];
            // Templates from one key (both keys' within one track: measured worse, docs/pretrack.md).
            // Pixels hidden by parts already placed in front of this one (by the track's key's depth order).
            const double hiddenCost = hiddenCostOf(d.trackHiddenDiff);
            const cv::Mat hiddenL = hiddenCost > 0 ? hiddenMask(d, settled, j, fi, side, level) : cv::Mat();
            const cv::Mat hidden0 = level == 0 ? hiddenL : hiddenCost > 0 ? hiddenMask(d, settled, j, fi, side, 0) : cv::Mat();

            struct Coarse {
                double total;
                Pose pose;
            };
            std::vector<Coarse> coarse;
            for (const auto& sq : squashes)
            for (int k = -K; k <= K; ++k) {
                const double a = thetaPred + k * step;
                const ColouredPolygon T =
                    keyTemplate(d, side, j, level, posed(target, a, interpC, sq.first, sq.second), ringAt(level), params);
                const cv::Point2d hung = pj >= 0 ? hungAt(a, sq) : cv::Point2d();
                auto scan = [&](cv::Point2d aroundFull, double radius, int keep) {
                    const int rL = std::max(1, int(std::ceil(radius / double(1 << level))));
                    const cv::Point s0 = shiftFor(T, toLevel(aroundFull, level));
                    const cv::Mat cost = costMapOccluded(d.pyramids[size_t(fi)][size_t(level)], T, s0, rL, hiddenL, hiddenCost);
                    const cv::Point2d first = T.centre + cv::Point2d(s0) - cv::Point2d(rL, rL);
                    if (tr.costScale < 0) tr.costScale = typicalMismatch(cost);
                    const double ap = anglePenalty(a, thetaPred, params) + squashPenalty(sq.first, params);
                    cv::Mat total(cost.size(), CV_32F);
                    for (int y = 0; y < cost.rows; ++y)
                        for (int x = 0; x < cost.cols; ++x) {
                            const cv::Point2d pf = fromLevel(first + cv::Point2d(x, y), level);
                            total.at<float>(y, x) = float(cost.at<float>(y, x) / tr.costScale +
                                                          priorPenalty(pf, hyps, sigma, params.priorWeight) + ap +
                                                          (pj >= 0 ? gapPenalty(cv::norm(pf - hung), H, params) : 0.0));
                        }
                    const int sep = std::max(2, std::min(T.image.cols, T.image.rows) / 3);
                    for (const cv::Point& m : localMinima(total, keep, sep))
                        coarse.push_back({double(total.at<float>(m.y, m.x)), {fromLevel(first + cv::Point2d(m), level), a, sq.first, sq.second}});
                };
                // Free search around the position predictions: every angle for a root, the predicted one for a limb.
                if (pj < 0 || k == 0) scan(mid, radiusFull, k == 0 ? std::max(1, params.candidates) : 1);
                // A limb hangs from its parent's joint, give or take a little.
                if (pj >= 0) scan(hungAt(a, sq), params.jointSlack * H, 1);
            }
            std::stable_sort(coarse.begin(), coarse.end(), [](const Coarse& x, const Coarse& y) { return x.total < y.total; });
            // A part with limbs of its own is also judged by them: every coarse candidate of a limb (one per turn),
            // the best few of a root (its fan of squashes gives hundreds); the rest count as if no child fitted.
            const std::vector<ChildProbe> probes = childProbes(d, rig, params, levels, j, fi, side, thetaPred);
            if (!probes.empty()) {
                const size_t judged = pj >= 0 ? coarse.size() : std::min(coarse.size(), size_t(kRootChildJudged));
                for (size_t i = 0; i < coarse.size(); ++i)
                    coarse[i].total += i < judged ? childEvidence(d, probes, j, fi, coarse[i].pose, params) : params.childWeight;
                std::stable_sort(coarse.begin(), coarse.end(), [](const Coarse& x, const Coarse& y) { return x.total < y.total; });
            }
            // Refine the best distinct ones at full resolution, angle included.
            TrackStep& st = tr.steps[size_t(fi)];
            double bestTotal = std::numeric_limits<double>::infinity();
            const double sepPx = std::max(2.0, 0.25 * std::min(box.width, box.height));
            // Refines one coarse pose (a few turns, +-2^L + 1 px) into a candidate; mayPick: it may become the track's pick.
            TemplateMemo fullRes(d, j, fi, 0, ringAt(0), params);
            auto refine = [&](const Coarse& cc, bool mayPick) {
                Candidate best;
                best.cost = std::numeric_limits<double>::infinity();
                for (double da : {-step / 3, 0.0, step / 3}) {
                    const double a = cc.pose.theta + da;
                    const ColouredPolygon T = fullRes.get(side, a, cc.pose.squash, cc.pose.axis);
                    const int r0 = (1 << level) + 1;
                    const cv::Point s0 = shiftFor(T, cc.pose.c);
                    const Match r = bestOf(costMapOccluded(frame, T, s0, r0, hidden0, hiddenCost),
                                           T.centre + cv::Point2d(s0) - cv::Point2d(r0, r0));
                    if (r.cost < best.cost) best = {{r.centre, a, cc.pose.squash, cc.pose.axis}, r.cost};
                }
                st.candidates.push_back(best);
                if (!mayPick) return;
                double t = best.cost / tr.costScale + priorPenalty(best.pose.c, hyps, sigma, params.priorWeight) +
                           anglePenalty(best.pose.theta, thetaPred, params) + squashPenalty(best.pose.squash, params);
                if (pj >= 0)
                    t += gapPenalty(cv::norm(best.pose.c - (joint - turnSquash(jointRel, best.pose.theta, best.pose.squash,
                                                                                 best.pose.axis))), H, params);
                t += childEvidence(d, probes, j, fi, best.pose, params);
                if (t < bestTotal) {
                    bestTotal = t;
                    st.pick = best.pose;
                    st.pickCost = best.cost;
                }
            };
            for (const Coarse& cc : coarse) {
                if (int(st.candidates.size()) >= std::max(1, params.candidates)) break;
                bool dup = false;
                for (const auto& o : st.candidates)
                    if (cv::norm(o.pose.c - cc.pose.c) < sepPx && std::abs(o.pose.theta - cc.pose.theta) < 1.5 * step &&
                        sameSquash(o.pose, cc.pose))
                        dup = true;
                if (!dup) refine(cc, true);
            }
            // A few more, each the best coarse pose well away from every one refined so far: the reconciliation
            // then also sees a limb swung far from its predicted turn, whose cost the turn prior and a child
            // matching elsewhere had ranked below poses crowding one place. Not the track's pick (measured: worse).
            const double farPx = std::max(4.0, kElsewhereShare * std::min(box.width, box.height));
            for (int k = 0; k < params.elsewhereCandidates; ++k) {
                const size_t refined = st.candidates.size();
                for (const Coarse& cc : coarse) {
                    bool near = false;
                    for (size_t i = 0; i < refined && !near; ++i) near = cv::norm(st.candidates[i].pose.c - cc.pose.c) < farPx;
                    if (!near) {
                        refine(cc, false);
                        break;
                    }
                }
            }
            pose[size_t(j)][size_t(fi)] = st.pick;
        }
    }
}

}  // namespace detail

}  // namespace ccap
}  // namespace cv

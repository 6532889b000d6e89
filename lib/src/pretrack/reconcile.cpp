// Improved mode, beyond the paper: the reconciliation of the two directions' candidates by dynamic programming.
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

//! Spread (fraction of the plate height) of the well around the agreeing point tracks' centre.
constexpr double kFlowAgreeSigma = 0.01;

//! One candidate pose of the part on one frame: its colour costs under each key's colouring and its unary cost.
struct Node {
    Pose p;
    double unary = 0, costA = 0, costB = 0;
};
using Nodes = std::vector<std::vector<Node>>;          // [frame][candidate]
using PairCosts = std::vector<std::vector<std::vector<double>>>;  // [frame][node at frame - 1][node at frame]

/** The candidates of both directions' tracks on every frame and the pose of the agreeing point tracks' polygon
(flowPolys; near duplicates merged; the keys hold their own centre),
each scored: the better of the two keys' colourings (each weighted up with the frame's distance from its key), the
children's evidence and the gap from the parent's joint. */
Nodes scoredCandidates(const SubseqData& d, int j, const PartTrack& fw, const PartTrack& bw, const PretrackParams& params,
                       const RigInfo& rig, int levels, const std::vector<std::vector<Pose>>& settled) {
    const int n = d.sub.numFrames();
    const double H = d.frames[0].rows;
    const double scale = std::max(25.0, 0.5 * (fw.costScale + bw.costScale));
    Nodes nodes(static_cast<size_t>(n));
    nodes[0].push_back({{vertexMean(d.keyPolyA[size_t(j)]), 0.0}, 0, 0, 0});
    nodes[size_t(n - 1)].push_back({{vertexMean(d.keyPolyB[size_t(j)]), 0.0}, 0, 0, 0});
    // Frames are scored independently (each writes only its own nodes): in parallel, the same nodes for any -j.
    cv::parallel_for_(cv::Range(1, n - 1), [&](const cv::Range& range) {
        for (int fi = range.start; fi < range.end; ++fi) {
            std::vector<Pose> cs;
            auto add = [&](const Pose& p) {
                for (const auto& o : cs)
                    if (std::abs(o.c.x - p.c.x) < 1.0 && std::abs(o.c.y - p.c.y) < 1.0 && std::abs(o.theta - p.theta) < 0.02 &&
                        sameSquash(o, p))
                        return;
                cs.push_back(p);
            };
            add(fw.steps[size_t(fi)].pick);
            add(bw.steps[size_t(fi)].pick);
            for (const auto& c : fw.steps[size_t(fi)].candidates) add(c.pose);
            for (const auto& c : bw.steps[size_t(fi)].candidates) add(c.pose);
            // Two point tracks from opposite keys that agree on the part are strong evidence (measured, docs/pretrack.md):
            // their pose is a candidate, and every candidate pays for its distance from it.
            const Polygon* agreed = nullptr;
            if (!d.flowPolys.empty() && !d.flowPolys[size_t(fi)][size_t(j)].empty()) agreed = &d.flowPolys[size_t(fi)][size_t(j)];
            if (agreed) add(poseOnto(d.interp[size_t(fi)][size_t(j)], *agreed));
            const double hiddenCost = hiddenCostOf(d.reconcileHiddenDiff);
            std::array<cv::Mat, 2> hidden;
            if (hiddenCost > 0)
                for (int side = 0; side < 2; ++side) hidden[size_t(side)] = hiddenMask(d, settled, j, fi, side, 0);
            std::array<std::vector<ChildProbe>, 2> probes;
            {
                const double around = 0.5 * (fw.steps[size_t(fi)].pick.theta + bw.steps[size_t(fi)].pick.theta);
                const double spread = std::abs(fw.steps[size_t(fi)].pick.theta - bw.steps[size_t(fi)].pick.theta) * 90.0 / CV_PI;
                for (int side = 0; side < 2; ++side)
                    probes[size_t(side)] = childProbes(d, rig, params, levels, j, fi, side, around, spread);
            }
            TemplateMemo templates(d, j, fi, 0, std::max(0, int(std::lround(params.ring * H))), params);
            for (const auto& p : cs) {
                Node nd;
                nd.p = p;
                const ColouredPolygon tA = templates.get(0, p.theta, p.squash, p.axis);
                const ColouredPolygon tB = templates.get(1, p.theta, p.squash, p.axis);
                if (params.truncate > 0) {
                    const double cap = 3.0 * params.truncate * params.truncate;
                    nd.costA = truncatedCost(d.frames[size_t(fi)], tA, p.c, cap, hidden[0], hiddenCost);
                    nd.costB = truncatedCost(d.frames[size_t(fi)], tB, p.c, cap, hidden[1], hiddenCost);
                } else {
                    nd.costA = costMapOccluded(d.frames[size_t(fi)], tA, shiftFor(tA, p.c), 0, hidden[0], hiddenCost).at<float>(0, 0);
                    nd.costB = costMapOccluded(d.frames[size_t(fi)], tB, shiftFor(tB, p.c), 0, hidden[1], hiddenCost).at<float>(0, 0);
                }
                // A key's colouring is less to be trusted the farther the frame is from it (the part turns, overlaps change).
                const double t = double(fi) / double(n - 1);
                nd.unary = std::min(nd.costA * (1 + params.farKeyHandicap * t), nd.costB * (1 + params.farKeyHandicap * (1 - t))) / scale;
                if (!probes[0].empty())
                    nd.unary += std::min(childEvidence(d, probes[0], j, fi, p, params), childEvidence(d, probes[1], j, fi, p, params));
                cv::Point2d hc;
                if (hangCentre(d, rig, settled, j, fi, p, hc)) nd.unary += gapPenalty(cv::norm(p.c - hc), H, params);
                if (agreed && params.flowAgreeWeight > 0) {
                    const double r = cv::norm(p.c - vertexMean(*agreed)) / (kFlowAgreeSigma * H);
                    nd.unary += params.flowAgreeWeight * (1 - std::exp(-r * r));
                }
                nodes[size_t(fi)].push_back(nd);
            }
        }
    });
    return nodes;
}

//! Cauchy, not quadratic, penalty on the acceleration of the centre and of the turn: cartoon motion has impacts (a
//! landing, a snap), which must stay affordable.
struct AccelerationPenalty {
    double weight, sa, sth;
    double operator()(const Pose& a, const Pose& b, const Pose& c) const {
        const cv::Point2d q = a.c - 2 * b.c + c.c;
        const double t = a.theta - 2 * b.theta + c.theta;
        return weight * (std::log1p(q.dot(q) / (sa * sa)) + std::log1p(t * t / (sth * sth)));
    }
};

/** The path from the first key's centre to the last key's of least total cost (unary costs plus acceleration), solved
exactly by dynamic programming over pairs of consecutive nodes: the node chosen per frame. @p cost is left holding the
forward costs, cost[fi][k][m]: the best path ending with node k at fi - 1 and node m at fi. */
std::vector<int> bestPath(const Nodes& nodes, const AccelerationPenalty& acc, PairCosts& cost) {
    const int n = int(nodes.size());
    cost.assign(static_cast<size_t>(n), {});
    std::vector<std::vector<std::vector<int>>> back(static_cast<size_t>(n));
    cost[1].assign(1, std::vector<double>(nodes[1].size()));
    back[1].assign(1, std::vector<int>(nodes[1].size(), -1));
    for (size_t k = 0; k < nodes[1].size(); ++k) cost[1][0][k] = nodes[1][k].unary;
    for (int fi = 2; fi < n; ++fi) {
        const auto& P = nodes[size_t(fi - 2)];
        const auto& Q = nodes[size_t(fi - 1)];
        const auto& R = nodes[size_t(fi)];
        cost[size_t(fi)].assign(Q.size(), std::vector<double>(R.size(), std::numeric_limits<double>::infinity()));
        back[size_t(fi)].assign(Q.size(), std::vector<int>(R.size(), -1));
        for (size_t k = 0; k < Q.size(); ++k)
            for (size_t m = 0; m < R.size(); ++m)
                for (size_t i = 0; i < P.size(); ++i) {
                    const double v = cost[size_t(fi - 1)][i][k] + acc(P[i].p, Q[k].p, R[m].p) + R[m].unary;
                    if (v < cost[size_t(fi)][k][m]) {
                        cost[size_t(fi)][k][m] = v;
                        back[size_t(fi)][k][m] = int(i);
                    }
                }
    }
    std::vector<int> choice(static_cast<size_t>(n), 0);
    {
        size_t bestK = 0;
        double best = std::numeric_limits<double>::infinity();
        for (size_t k = 0; k < nodes[size_t(n - 2)].size(); ++k)
            if (cost[size_t(n - 1)][k][0] < best) best = cost[size_t(n - 1)][k][0], bestK = k;
        choice[size_t(n - 2)] = int(bestK);
        for (int fi = n - 1; fi >= 2; --fi)
            choice[size_t(fi - 2)] = back[size_t(fi)][size_t(choice[size_t(fi - 1)])][size_t(choice[size_t(fi)])];
    }
    return choice;
}

//! Max-marginals: the cost of the best path through each node (forward cost plus the best continuation), [frame][node].
std::vector<std::vector<double>> bestThrough(const Nodes& nodes, const AccelerationPenalty& acc, const PairCosts& cost) {
    const int n = int(nodes.size());
    std::vector<std::vector<double>> through(static_cast<size_t>(n));
    std::vector<std::vector<std::vector<double>>> ahead(static_cast<size_t>(n));
    ahead[size_t(n - 1)].assign(nodes[size_t(n - 2)].size(), std::vector<double>(1, 0.0));
    for (int fi = n - 2; fi >= 1; --fi) {
        const auto& P = nodes[size_t(fi - 1)];
        const auto& Q = nodes[size_t(fi)];
        const auto& R = nodes[size_t(fi + 1)];
        ahead[size_t(fi)].assign(P.size(), std::vector<double>(Q.size(), std::numeric_limits<double>::infinity()));
        for (size_t k = 0; k < P.size(); ++k)
            for (size_t m = 0; m < Q.size(); ++m)
                for (size_t o = 0; o < R.size(); ++o)
                    ahead[size_t(fi)][k][m] = std::min(ahead[size_t(fi)][k][m], acc(P[k].p, Q[m].p, R[o].p) + R[o].unary +
                                                                                       ahead[size_t(fi + 1)][m][o]);
        through[size_t(fi)].assign(Q.size(), std::numeric_limits<double>::infinity());
        for (size_t k = 0; k < P.size(); ++k)
            for (size_t m = 0; m < Q.size(); ++m)
                through[size_t(fi)][m] = std::min(through[size_t(fi)][m], cost[size_t(fi)][k][m] + ahead[size_t(fi)][k][m]);
    }
    return through;
}

}  // namespace

namespace detail {

std::vector<Reconciled> reconcile(const SubseqData& d, int j, const PartTrack& fw, const PartTrack& bw,
                                  const PretrackParams& params, const RigInfo& rig, int levels,
                                  const std::vector<std::vector<Pose>>& settled,
                                  const std::vector<std::vector<Reconciled>>& done) {
    const int n = d.sub.numFrames();
    const double H = d.frames[0].rows;
    const Nodes nodes = scoredCandidates(d, j, fw, bw, params, rig, levels, settled);
    const AccelerationPenalty acc{params.accelerationWeight, params.accelerationSigma * H, params.angleSigma * CV_PI / 180.0};
    PairCosts cost;
    const std::vector<int> choice = bestPath(nodes, acc, cost);
    std::vector<std::vector<double>> through;
    if (params.softPick > 0) through = bestThrough(nodes, acc, cost);
    std::vector<Reconciled> out(static_cast<size_t>(n));
    const double tol = std::max(1.5, params.agreeTolerance * H);
    // CCAP_PRETRACK_DEBUG=1 prints every frame's candidates and choice (for tuning).
    static const bool debug = std::getenv("CCAP_PRETRACK_DEBUG") != nullptr;
    // The part's typical colour cost on this subsequence: costs are judged against it, since a
    // textured or half-hidden part never matches as well as a flat one.
    std::vector<double> chosen;
    for (int fi = 1; fi < n - 1; ++fi) chosen.push_back(nodes[size_t(fi)][size_t(choice[size_t(fi)])].unary);
    std::vector<double> sortedU = chosen;
    std::sort(sortedU.begin(), sortedU.end());
    const double typical = std::max(1e-3, sortedU.empty() ? 1.0 : sortedU[sortedU.size() / 2]);
    for (int fi = 1; fi < n - 1; ++fi) {
        const Node& nd = nodes[size_t(fi)][size_t(choice[size_t(fi)])];
        Reconciled r;
        r.centre = r.written = nd.p.c;
        r.theta = nd.p.theta;
        // Near ties a few pixels apart (one pose a turn step along a sleeve from another) are common, and
        // their weighted mean misses the truth by less than the one chosen (measured: docs/pretrack.md).
        if (params.softPick > 0) {
            const auto& M = through[size_t(fi)];
            const double best = M[size_t(choice[size_t(fi)])];
            const double near = params.softPickRadius * H;
            cv::Point2d sum;
            double sumW = 0;
            for (size_t o = 0; o < M.size(); ++o) {
                const Node& on = nodes[size_t(fi)][o];
                if (cv::norm(on.p.c - nd.p.c) > near || !sameSquash(on.p, nd.p)) continue;
                const double w = std::exp(-(M[o] - best) / params.softPick);
                sum += w * on.p.c;
                sumW += w;
            }
            if (sumW > 0) r.written = sum / sumW;
        }
        r.squash = nd.p.squash;
        r.axis = nd.p.axis;
        r.cost = std::min(nd.costA, nd.costB);
        r.fromKey = nd.costA <= nd.costB ? d.sub.firstKey : d.sub.lastKey;
        // Confidence: both directions found the same place (the strongest sign, measured), no other
        // candidate far away matches about as well, and the colours match as well as usual for this part.
        const cv::Point2d df = fw.steps[size_t(fi)].pick.c - r.centre, db = bw.steps[size_t(fi)].pick.c - r.centre;
        const bool fwAgrees = std::max(std::abs(df.x), std::abs(df.y)) <= tol;
        const bool bwAgrees = std::max(std::abs(db.x), std::abs(db.y)) <= tol;
        double ambiguity = 0;
        for (const Node& o : nodes[size_t(fi)]) {
            const cv::Point2d dd = o.p.c - nd.p.c;
            if (std::max(std::abs(dd.x), std::abs(dd.y)) <= 2 * tol) continue;
            // A rival within 20 % of the part's typical cost is an ambiguity.
            const double gap = (o.unary - nd.unary) / typical;
            ambiguity = std::max(ambiguity, 1.0 - std::min(1.0, std::max(0.0, gap / 0.2)));
        }
        const double agreement = (fwAgrees && bwAgrees) ? 1.0 : (fwAgrees || bwAgrees) ? 0.6 : 0.3;
        const double colour = std::exp(-std::max(0.0, nd.unary / typical - 1.5));
        r.confidence = agreement * (1.0 - 0.5 * ambiguity) * colour;
        // A limb away from its parent's joint, or hanging from a doubtful parent, is doubtful too (measured).
        cv::Point2d hc;
        const double gap = hangCentre(d, rig, settled, j, fi, nd.p, hc) ? cv::norm(nd.p.c - hc) : -1.0;
        if (gap >= 0) {
            const double g = gap / std::max(1e-6, params.jointSigma * H);
            r.confidence *= 1.0 / (1.0 + g * g);
        }
        const int pj = rig.parent[size_t(j)];
        if (pj >= 0) r.confidence *= 1.0 - params.parentDoubt * (1.0 - done[size_t(pj)][size_t(fi)].confidence);
        out[size_t(fi)] = r;
        static const bool features = std::getenv("CCAP_PRETRACK_FEATURES") != nullptr;
        if (features) {
            std::fprintf(stderr, "F %d %d fw %d bw %d amb %.3f u %.4f typ %.4f cA %.1f cB %.1f gap %.2f dfw %.2f dbw %.2f pconf %.3f\n", j,
                         d.sub.firstKey + fi, int(fwAgrees), int(bwAgrees), ambiguity, nd.unary, typical, nd.costA, nd.costB, gap,
                         cv::norm(df), cv::norm(db), pj >= 0 ? done[size_t(pj)][size_t(fi)].confidence : -1.0);
        }
        if (debug) {
            std::fprintf(stderr, "part %d frame %d fw (%.1f,%.1f %.0f) bw (%.1f,%.1f %.0f) pick (%.1f,%.1f %.0f) u%.3f conf %.2f:", j,
                         d.sub.firstKey + fi, fw.steps[size_t(fi)].pick.c.x, fw.steps[size_t(fi)].pick.c.y,
                         fw.steps[size_t(fi)].pick.theta * 180 / CV_PI, bw.steps[size_t(fi)].pick.c.x,
                         bw.steps[size_t(fi)].pick.c.y, bw.steps[size_t(fi)].pick.theta * 180 / CV_PI, nd.p.c.x, nd.p.c.y,
                         nd.p.theta * 180 / CV_PI, nd.unary, r.confidence);
            for (const Node& o : nodes[size_t(fi)])
                std::fprintf(stderr, " (%.0f,%.0f %.0f s%.2f u%.2f)", o.p.c.x, o.p.c.y, o.p.theta * 180 / CV_PI, o.p.squash, o.unary);
            std::fprintf(stderr, "\n");
        }
    }
    return out;
}

}  // namespace detail

}  // namespace ccap
}  // namespace cv

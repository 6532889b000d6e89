// Improved mode's building blocks: poses, pyramid levels, key templates, priors, the children's evidence.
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

namespace detail {

cv::Point2d toLevel(cv::Point2d p, int level) {
    const double s = 1.0 / double(1 << level);
    return {(p.x + 0.5) * s - 0.5, (p.y + 0.5) * s - 0.5};
}
cv::Point2d fromLevel(cv::Point2d p, int level) {
    const double s = double(1 << level);
    return {(p.x + 0.5) * s - 0.5, (p.y + 0.5) * s - 0.5};
}
Polygon polyToLevel(const Polygon& poly, int level) {
    Polygon out;
    out.reserve(poly.size());
    for (const auto& p : poly) out.push_back(toLevel(p, level));
    return out;
}

Polygon lerpPolygon(const Polygon& a, const Polygon& b, double t) {
    Polygon out(a.size());
    for (size_t i = 0; i < a.size(); ++i) out[i] = a[i] * (1 - t) + b[i] * t;
    return out;
}

namespace {

//! The turn of least squares from @p a to @p b about their vertex means (0 for degenerate shapes).
double leastSquaresTurn(const Polygon& a, const Polygon& b) {
    const cv::Point2d ma = vertexMean(a), mb = vertexMean(b);
    double dot = 0, cross = 0;
    for (size_t i = 0; i < a.size(); ++i) {
        const cv::Point2d p = a[i] - ma, q = b[i] - mb;
        dot += p.dot(q);
        cross += p.x * q.y - p.y * q.x;
    }
    return (dot == 0 && cross == 0) ? 0.0 : std::atan2(cross, dot);
}

}  // namespace

Pose poseOnto(const Polygon& P, const Polygon& Q) {
    Pose pose;
    pose.c = vertexMean(Q);
    pose.theta = leastSquaresTurn(P, Q);
    return pose;
}

Polygon rigidLerpPolygon(const Polygon& a, const Polygon& b, double t) {
    const cv::Point2d ma = vertexMean(a), mb = vertexMean(b);
    const double phi = leastSquaresTurn(a, b);
    const double cb = std::cos(-phi), sb = std::sin(-phi), ct = std::cos(t * phi), st = std::sin(t * phi);
    const cv::Point2d m = ma * (1 - t) + mb * t;
    Polygon out(a.size());
    for (size_t i = 0; i < a.size(); ++i) {
        const cv::Point2d q = b[i] - mb;
        const cv::Point2d qa(cb * q.x - sb * q.y, sb * q.x + cb * q.y);  // b's shape turned onto a's
        const cv::Point2d v = (a[i] - ma) * (1 - t) + qa * t;
        out[i] = m + cv::Point2d(ct * v.x - st * v.y, st * v.x + ct * v.y);
    }
    return out;
}

cv::Point2d turnSquash(cv::Point2d v, double theta, double squash, double axis) {
    const double cs = std::cos(theta), sn = std::sin(theta);
    const cv::Point2d w(cs * v.x - sn * v.y, sn * v.x + cs * v.y);
    if (squash == 1.0) return w;
    const cv::Point2d a(std::cos(axis), std::sin(axis)), b(-a.y, a.x);
    return a * (w.dot(a) * squash) + b * (w.dot(b) / squash);
}

Polygon posed(const Polygon& P, double theta, cv::Point2d c, double squash, double axis) {
    const cv::Point2d m = vertexMean(P);
    Polygon out(P.size());
    for (size_t i = 0; i < P.size(); ++i) out[i] = c + turnSquash(P[i] - m, theta, squash, axis);
    return out;
}

bool sameSquash(const Pose& a, const Pose& b) {
    return std::abs(std::log(a.squash / b.squash)) < 0.02 && (a.squash == 1.0 || std::abs(a.axis - b.axis) < 0.02);
}

cv::Point2d meanOf(const Polygon& P, const std::vector<int>& idx) {
    cv::Point2d s(0, 0);
    for (int i : idx) s += P[size_t(i)];
    return s * (1.0 / double(std::max<size_t>(1, idx.size())));
}

int autoLevels(const PretrackParams& p, cv::Size size) {
    if (p.pyramidLevels >= 0) return p.pyramidLevels;
    int levels = 0;
    while ((size.height >> (levels + 1)) >= 120) ++levels;
    return levels;
}

int partLevel(int maxLevels, double minDim) {
    int level = 0;
    while (level < maxLevels && minDim / double(1 << (level + 1)) >= 8.0) ++level;
    return level;
}

std::vector<cv::Point> localMinima(const cv::Mat& total, int k, int sep) {
    std::vector<std::pair<float, cv::Point>> all;
    for (int y = 0; y < total.rows; ++y)
        for (int x = 0; x < total.cols; ++x) {
            const float v = total.at<float>(y, x);
            bool isMin = true;
            for (int dy = -1; dy <= 1 && isMin; ++dy)
                for (int dx = -1; dx <= 1; ++dx) {
                    const int yy = y + dy, xx = x + dx;
                    if ((dx || dy) && yy >= 0 && xx >= 0 && yy < total.rows && xx < total.cols &&
                        total.at<float>(yy, xx) < v) {
                        isMin = false;
                        break;
                    }
                }
            if (isMin) all.push_back({v, {x, y}});
        }
    std::stable_sort(all.begin(), all.end(), [](const auto& a, const auto& b) {
        if (a.first != b.first) return a.first < b.first;
        return a.second.y != b.second.y ? a.second.y < b.second.y : a.second.x < b.second.x;
    });
    std::vector<cv::Point> out;
    for (const auto& c : all) {
        bool far = true;
        for (const auto& o : out)
            if (std::abs(o.x - c.second.x) < sep && std::abs(o.y - c.second.y) < sep) far = false;
        if (far) out.push_back(c.second);
        if (int(out.size()) >= k) break;
    }
    return out;
}

double priorPenalty(cv::Point2d p, const std::vector<cv::Point2d>& hyps, double sigma, double weight) {
    double best = std::numeric_limits<double>::infinity();
    for (const auto& h : hyps) {
        const cv::Point2d d = p - h;
        best = std::min(best, d.dot(d));
    }
    return weight * (1.0 - std::exp(-best / (2 * sigma * sigma)));
}

double anglePenalty(double theta, double predicted, const PretrackParams& p) {
    const double s = p.angleSigma * CV_PI / 180.0, d = theta - predicted;
    return p.angleWeight * (1.0 - std::exp(-d * d / (2 * s * s)));
}

double squashPenalty(double squash, const PretrackParams& p) {
    const double l = std::log(squash), s = std::max(1e-6, p.squashSigma);
    return p.squashWeight * (1.0 - std::exp(-l * l / (2 * s * s)));
}

double gapPenalty(double gap, double H, const PretrackParams& p) {
    const double s = std::max(1e-6, p.jointSigma * H);
    return p.jointWeight * std::log1p(gap * gap / (s * s));
}

bool hangCentre(const SubseqData& d, const RigInfo& rig, const std::vector<std::vector<Pose>>& settled, int j, int fi,
                const Pose& child, cv::Point2d& out) {
    const int pj = rig.parent[size_t(j)];
    if (pj < 0 || settled[size_t(pj)].empty() || rig.jointChild[size_t(j)].empty()) return false;
    const Pose& pp = settled[size_t(pj)][size_t(fi)];
    const Polygon parentNow = posed(d.interp[size_t(fi)][size_t(pj)], pp.theta, pp.c, pp.squash, pp.axis);
    const Polygon& target = d.interp[size_t(fi)][size_t(j)];
    const cv::Point2d jointRel = meanOf(target, rig.jointChild[size_t(j)]) - vertexMean(target);
    out = meanOf(parentNow, rig.jointParent[size_t(j)]) - turnSquash(jointRel, child.theta, child.squash, child.axis);
    return true;
}

std::array<std::vector<std::vector<bool>>, 2> frontOfParts(std::array<std::vector<std::vector<int>>, 2> rel,
                                                           const RigInfo& rig) {
    const size_t np = rel[0].size();
    const auto measured = rel;
    std::array<std::vector<std::vector<bool>>, 2> out;
    for (int side = 0; side < 2; ++side) {
        auto& r = rel[size_t(side)];
        for (size_t j = 0; j < np; ++j)
            for (size_t k = 0; k < np; ++k)
                if (r[j][k] == 0) r[j][k] = measured[size_t(1 - side)][j][k];
        for (int j : rig.order) {
            const int p = rig.parent[size_t(j)];
            if (p < 0) continue;
            for (size_t k = 0; k < np; ++k)
                if (r[size_t(j)][k] == 0 && int(k) != p && int(k) != j) r[size_t(j)][k] = r[size_t(p)][k];
        }
        out[size_t(side)].assign(np, std::vector<bool>(np, false));
        for (size_t j = 0; j < np; ++j)
            for (size_t k = 0; k < np; ++k) out[size_t(side)][j][k] = r[j][k] > 0;
    }
    return out;
}

std::vector<int> frontFirstOrder(const RigInfo& rig, const std::vector<int>& layersA, const std::vector<int>& layersB) {
    const size_t np = rig.order.size();
    std::vector<int> out;
    std::vector<bool> placed(np, false);
    while (out.size() < np) {
        int pick = -1;
        for (int j : rig.order) {
            const int p = rig.parent[size_t(j)];
            if (placed[size_t(j)] || (p >= 0 && !placed[size_t(p)])) continue;
            if (pick < 0 || layersA[size_t(j)] + layersB[size_t(j)] > layersA[size_t(pick)] + layersB[size_t(pick)]) pick = j;
        }
        placed[size_t(pick)] = true;
        out.push_back(pick);
    }
    return out;
}

cv::Mat hiddenMask(const SubseqData& d, const std::vector<std::vector<Pose>>& settled, int j, int fi, int side,
                   int level) {
    if (d.front[size_t(side)].empty()) return {};
    cv::Mat mask;
    const auto& front = d.front[size_t(side)][size_t(j)];
    for (size_t k = 0; k < front.size(); ++k) {
        if (!front[k] || settled[k].empty()) continue;
        if (mask.empty()) mask = cv::Mat::zeros(d.pyramids[size_t(fi)][size_t(level)].size(), CV_8U);
        const Pose& p = settled[k][size_t(fi)];
        fillPolygon(mask, polyToLevel(posed(d.interp[size_t(fi)][k], p.theta, p.c, p.squash, p.axis), level), cv::Point(0, 0));
    }
    return mask;
}

double hiddenCostOf(double hiddenDiff) { return 3.0 * hiddenDiff * hiddenDiff; }

double typicalMismatch(const cv::Mat& cost) {
    cv::Mat sorted = cost.reshape(1, 1).clone();
    cv::sort(sorted, sorted, cv::SORT_ASCENDING);
    return std::max(25.0, double(sorted.at<float>(0, sorted.cols / 2)));
}

int ringPx(const PretrackParams& p, double H, int level) {
    return p.ring > 0 ? std::max(1, int(std::lround(p.ring * H / double(1 << level)))) : 0;
}

ColouredPolygon keyTemplate(const SubseqData& d, int side, int j, int level, const Polygon& target, int ring,
                            const PretrackParams& params) {
    const int n = d.sub.numFrames();
    auto atLevel = [&](const Polygon& P) { return level == 0 ? P : polyToLevel(P, level); };
    auto colour = [&](int k) {
        return affineColourCropped(d.pyramids[k == 0 ? 0 : size_t(n - 1)][size_t(level)], atLevel((k == 0 ? d.keyPolyA : d.keyPolyB)[size_t(j)]),
                            atLevel(target), ring, params.edgeWeight, d.doubt[size_t(k)][size_t(j)][size_t(level)], params.doubtWeight);
    };
    ColouredPolygon t = colour(side);
    if (params.fuseKeys && !t.doubted.empty() && cv::countNonZero(t.doubted) > 0) fillDoubted(t, colour(1 - side));
    return t;
}

PackedTemplate pack(const ColouredPolygon& t) {
    PackedTemplate p;
    p.origin = t.origin;
    p.size = t.image.size();
    p.centre = t.centre;
    p.norm = std::max(1.0, t.weightSum);
    for (int y = 0; y < t.image.rows; ++y) {
        const float* w = t.weight.ptr<float>(y);
        const cv::Vec3b* a = t.image.ptr<cv::Vec3b>(y);
        for (int x = 0; x < t.image.cols; ++x)
            if (w[x] != 0) p.px.push_back({x, y, w[x] * w[x], a[x][0], a[x][1], a[x][2]});
    }
    return p;
}

double leastCostNear(const cv::Mat& frame, const PackedTemplate& t, cv::Point2d centre, int r, double cap) {
    const cv::Point s0 = shiftFor(t.centre, centre);
    const cv::Mat region = regionReplicated(
        frame, cv::Rect(t.origin.x + s0.x - r, t.origin.y + s0.y - r, t.size.width + 2 * r, t.size.height + 2 * r));
    double best = cap * t.norm;
    for (int oy = 0; oy <= 2 * r; ++oy)
        for (int ox = 0; ox <= 2 * r; ++ox) {
            const uchar* base = region.data + size_t(oy) * region.step + size_t(ox) * 3;
            double sum = 0;
            for (size_t i = 0; i < t.px.size(); ++i) {
                const PackedTemplate::Px& p = t.px[i];
                const uchar* q = base + size_t(p.y) * region.step + size_t(p.x) * 3;
                const int db = q[0] - p.blue, dg = q[1] - p.green, dr = q[2] - p.red;
                sum += double(p.w2) * double(db * db + dg * dg + dr * dr);
                if ((i & 15) == 15 && sum >= best) break;
            }
            best = std::min(best, sum);
        }
    return best / t.norm;
}

std::vector<ChildProbe> childProbes(const SubseqData& d, const RigInfo& rig, const PretrackParams& params, int levels,
                                    int j, int fi, int side, double aroundTurn, double extraRange) {
    std::vector<ChildProbe> out;
    if (params.childWeight <= 0 || params.childTurnStep <= 0) return out;
    const double H = d.frames[0].rows;
    for (size_t c = 0; c < rig.parent.size(); ++c) {
        if (rig.parent[c] != j || rig.jointChild[c].empty()) continue;
        ChildProbe p;
        const Polygon& target = d.interp[size_t(fi)][c];
        const cv::Rect box = polygonBox(target);
        p.level = partLevel(levels, std::min(box.width, box.height));
        p.radius = std::max(1, int(std::ceil(params.jointSlack * H / double(1 << p.level))));
        p.jointParent = rig.jointParent[c];
        p.jointRel = meanOf(target, rig.jointChild[c]) - vertexMean(target);
        const int K = int(std::lround((params.childTurnRange + extraRange) / params.childTurnStep));
        for (int k = -K; k <= K; ++k) {
            const double b = aroundTurn + k * params.childTurnStep * CV_PI / 180.0;
            p.turns.push_back(b);
            const ColouredPolygon T = keyTemplate(d, side, int(c), p.level, posed(target, b, vertexMean(target)),
                                                  ringPx(params, H, p.level), params);
            p.templ.push_back(pack(T));
            if (k != 0) continue;
            // The scale the child's costs are judged on: its median mismatch over a wide window, as for the parts themselves.
            const int rW = std::max(2, int(std::lround(params.coarseRadius * H / double(1 << p.level))));
            p.scale = typicalMismatch(costMapAtShift(d.pyramids[size_t(fi)][size_t(p.level)], T,
                                                     shiftFor(T, toLevel(vertexMean(target), p.level)), rW));
        }
        out.push_back(std::move(p));
    }
    return out;
}

double childEvidence(const SubseqData& d, const std::vector<ChildProbe>& probes, int j, int fi, const Pose& pose,
                     const PretrackParams& params) {
    if (probes.empty()) return 0.0;
    const Polygon parentNow = posed(d.interp[size_t(fi)][size_t(j)], pose.theta, pose.c, pose.squash, pose.axis);
    double sum = 0;
    for (const ChildProbe& p : probes) {
        const cv::Point2d joint = meanOf(parentNow, p.jointParent);
        double best = p.scale;  // costs above the scale count as the scale
        for (size_t i = 0; i < p.turns.size(); ++i) {
            const cv::Point2d hung = joint - turnSquash(p.jointRel, p.turns[i], 1.0, CV_PI / 2);
            best = std::min(best, leastCostNear(d.pyramids[size_t(fi)][size_t(p.level)], p.templ[i], toLevel(hung, p.level),
                                                p.radius, best));
        }
        sum += best / p.scale;
    }
    return params.childWeight * sum / double(probes.size());
}

}  // namespace detail

}  // namespace ccap
}  // namespace cv

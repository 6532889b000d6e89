// Point tracks through a subsequence by the dense flow and by Lucas-Kanade, and their loop trust.
#include "solver/flow_tracks.hpp"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace cv {
namespace ccap {
namespace detail {

Tracks denseFlowTrack(const Shot& shot, const Subsequence& sub, const std::map<int, FlowSampler>& flow, int dir) {
    Tracks out;
    const int from = dir == 0 ? sub.firstKey : sub.lastKey, step = dir == 0 ? 1 : -1;
    out[from] = shot.keyPositions.at(from);
    for (int f = from + step; f >= sub.firstKey && f <= sub.lastKey; f += step) {
        const Positions& prev = out[f - step];
        const FlowSampler& u = flow.at(dir == 0 ? f - 1 : f);  // forward: f-1 -> f; backward: f+1 -> f
        Positions now;
        for (const cv::Point2d& p : prev) {
            const cv::Vec2d d = u(p.x, p.y);
            now.emplace_back(p.x + d[0], p.y + d[1]);
        }
        out[f] = std::move(now);
    }
    return out;
}

Positions lucasKanadeStep(const cv::Mat& from, const cv::Mat& to, const Positions& xy, int window, int levels) {
    const cv::TermCriteria crit(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01);
    std::vector<cv::Point2f> p0, p1;
    for (const cv::Point2d& p : xy) p0.emplace_back(static_cast<float>(p.x), static_cast<float>(p.y));
    std::vector<uchar> status;
    std::vector<float> err;
    cv::calcOpticalFlowPyrLK(from, to, p0, p1, status, err, cv::Size(window, window), levels, crit);
    Positions out = xy;
    for (size_t i = 0; i < out.size(); ++i)
        if (status[i] && std::isfinite(p1[i].x) && std::isfinite(p1[i].y)) out[i] = cv::Point2d(p1[i].x, p1[i].y);
    return out;
}

int lucasKanadeWindow(double scale) { return static_cast<int>(std::lround(31 * scale)) | 1; }

int lucasKanadeLevels(double scale) {
    return 3 + std::max(0, static_cast<int>(std::floor(std::log2(std::max(scale, 1.0)))));
}

// LK's 31 px window averages over the compression blocks and grain of real footage, which DIS (its
// 8 px patches, no propagation) follows pixel by pixel; on flat vector colours DIS holds better.
Tracks lucasKanadeTrack(const Shot& shot, const Subsequence& sub, const std::map<int, cv::Mat>& plates, int dir,
                        double scale) {
    const int window = lucasKanadeWindow(scale), levels = lucasKanadeLevels(scale);
    Tracks out;
    const int from = dir == 0 ? sub.firstKey : sub.lastKey, step = dir == 0 ? 1 : -1;
    out[from] = shot.keyPositions.at(from);
    cv::Mat before = greyPlate(plates.at(from));
    for (int f = from + step; f >= sub.firstKey && f <= sub.lastKey; f += step) {
        const cv::Mat now = greyPlate(plates.at(f));
        out[f] = lucasKanadeStep(before, now, out[f - step], window, levels);
        before = now;
    }
    return out;
}

double loopMiss(const Shot& shot, const Subsequence& sub, const Tracks track[2], size_t p) {
    return std::max(cv::norm(track[0].at(sub.lastKey)[p] - shot.keyPositions.at(sub.lastKey)[p]),
                    cv::norm(track[1].at(sub.firstKey)[p] - shot.keyPositions.at(sub.firstKey)[p]));
}

std::vector<double> loopTrust(const Shot& shot, const Subsequence& sub, const Tracks track[2], double tolerance) {
    std::vector<double> trust;
    for (size_t p = 0; p < shot.keyPositions.at(sub.firstKey).size(); ++p) {
        const double miss = loopMiss(shot, sub, track, p);
        trust.push_back(std::exp(-(miss / tolerance) * (miss / tolerance)));
    }
    return trust;
}

int takeBetterClosingTracks(const Shot& shot, const Subsequence& sub, Tracks track[2], const Tracks other[2]) {
    int replaced = 0;
    for (size_t p = 0; p < shot.keyPositions.at(sub.firstKey).size(); ++p) {
        if (loopMiss(shot, sub, other, p) >= loopMiss(shot, sub, track, p)) continue;
        for (int d = 0; d < 2; ++d)
            for (auto& [f, xy] : track[d]) xy[p] = other[d].at(f)[p];
        ++replaced;
    }
    return replaced;
}

std::map<int, std::vector<double>> lucasKanadeRoundTrip(const Subsequence& sub, const std::map<int, cv::Mat>& plates,
                                                        const Tracks& track, int dir, double scale) {
    const int window = lucasKanadeWindow(scale), levels = lucasKanadeLevels(scale);
    const int from = dir == 0 ? sub.firstKey : sub.lastKey, step = dir == 0 ? 1 : -1;
    std::map<int, std::vector<double>> out;
    out[from].assign(track.at(from).size(), 0.0);
    cv::Mat before = greyPlate(plates.at(from));
    for (int f = from + step; f >= sub.firstKey && f <= sub.lastKey; f += step) {
        const cv::Mat now = greyPlate(plates.at(f));
        const Positions back = lucasKanadeStep(now, before, track.at(f), window, levels);
        const Positions& start = track.at(f - step);
        std::vector<double> miss = out.at(f - step);
        for (size_t p = 0; p < miss.size(); ++p) miss[p] = std::max(miss[p], cv::norm(back[p] - start[p]));
        out[f] = std::move(miss);
        before = now;
    }
    return out;
}

std::map<int, std::vector<double>> keyLookMiss(const Subsequence& sub, const std::map<int, cv::Mat>& plates,
                                               const Tracks& track, int dir, int side) {
    const int key = dir == 0 ? sub.firstKey : sub.lastKey;
    cv::Mat keyColour;
    plates.at(key).convertTo(keyColour, CV_32F);
    const Positions& start = track.at(key);
    std::vector<cv::Mat> keyPatch(start.size());
    for (size_t p = 0; p < start.size(); ++p)
        cv::getRectSubPix(keyColour, cv::Size(side, side), cv::Point2f(static_cast<float>(start[p].x), static_cast<float>(start[p].y)),
                          keyPatch[p]);
    std::map<int, std::vector<double>> out;
    for (const auto& [f, xy] : track) {
        cv::Mat colour;
        plates.at(f).convertTo(colour, CV_32F);
        std::vector<double>& miss = out[f];
        for (size_t p = 0; p < xy.size(); ++p) {
            cv::Mat patch;
            cv::getRectSubPix(colour, cv::Size(side, side), cv::Point2f(static_cast<float>(xy[p].x), static_cast<float>(xy[p].y)), patch);
            miss.push_back(cv::norm(patch, keyPatch[p], cv::NORM_L1) / (side * side * colour.channels()));
        }
    }
    return out;
}

TrackTargets roundTripTargets(const Subsequence& sub, const Tracks track[2],
                              const std::map<int, std::vector<double>> miss[2], double tolerance,
                              const Tracks* other, double agreeTolerance,
                              const std::map<int, std::vector<double>>* look, double lookTolerance) {
    TrackTargets out;
    for (int f = sub.firstKey + 1; f < sub.lastKey; ++f) {
        const double s = static_cast<double>(f - sub.firstKey) / (sub.lastKey - sub.firstKey);
        const Positions &a = track[0].at(f), &b = track[1].at(f);
        Positions& xy = out.xy[f];
        std::vector<double>& trust = out.trust[f];
        for (size_t p = 0; p < a.size(); ++p) {
            const double m0 = miss[0].at(f)[p] / tolerance, m1 = miss[1].at(f)[p] / tolerance;
            double t0 = std::exp(-m0 * m0), t1 = std::exp(-m1 * m1);
            if (other && agreeTolerance > 0) {
                const double d0 = cv::norm(a[p] - other[0].at(f)[p]) / agreeTolerance;
                const double d1 = cv::norm(b[p] - other[1].at(f)[p]) / agreeTolerance;
                t0 *= std::exp(-d0 * d0);
                t1 *= std::exp(-d1 * d1);
            }
            if (look && lookTolerance > 0) {
                const double l0 = look[0].at(f)[p] / lookTolerance, l1 = look[1].at(f)[p] / lookTolerance;
                t0 *= std::exp(-l0 * l0);
                t1 *= std::exp(-l1 * l1);
            }
            const double w0 = (1 - s) * t0, w1 = s * t1;
            xy.push_back(w0 + w1 > 1e-12 ? (a[p] * w0 + b[p] * w1) * (1.0 / (w0 + w1)) : a[p] * (1 - s) + b[p] * s);
            trust.push_back(std::max(t0, t1));
        }
    }
    return out;
}

}  // namespace detail
}  // namespace ccap
}  // namespace cv

// Point tracks through a subsequence by the dense flow and by Lucas-Kanade, and their loop trust.
#include "solver/flow_tracks.hpp"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace cv {
namespace ccap {
namespace detail {

namespace {

//! exp(-(miss / tolerance)^2): every trust of a track is this of how far it misses a check.
double closeness(double miss, double tolerance) { return std::exp(-(miss / tolerance) * (miss / tolerance)); }

}  // namespace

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
        trust.push_back(closeness(loopMiss(shot, sub, track, p), tolerance));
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
    // getRectSubPix reads the 8-bit plate straight into a float square: no float copy of the frame.
    auto square = [side](const cv::Mat& plate, cv::Point2d at) {
        cv::Mat patch;
        cv::getRectSubPix(plate, cv::Size(side, side), cv::Point2f(static_cast<float>(at.x), static_cast<float>(at.y)),
                          patch, CV_32F);
        return patch;
    };
    const int key = dir == 0 ? sub.firstKey : sub.lastKey;
    const Positions& start = track.at(key);
    std::vector<cv::Mat> keyPatch;
    for (const cv::Point2d& p : start) keyPatch.push_back(square(plates.at(key), p));
    std::map<int, std::vector<double>> out;
    for (const auto& [f, xy] : track) {
        const cv::Mat& plate = plates.at(f);
        std::vector<double>& miss = out[f];
        for (size_t p = 0; p < xy.size(); ++p)
            miss.push_back(cv::norm(square(plate, xy[p]), keyPatch[p], cv::NORM_L1) / (side * side * plate.channels()));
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
            double t0 = closeness(miss[0].at(f)[p], tolerance), t1 = closeness(miss[1].at(f)[p], tolerance);
            if (other && agreeTolerance > 0) {
                t0 *= closeness(cv::norm(a[p] - other[0].at(f)[p]), agreeTolerance);
                t1 *= closeness(cv::norm(b[p] - other[1].at(f)[p]), agreeTolerance);
            }
            if (look && lookTolerance > 0) {
                t0 *= closeness(look[0].at(f)[p], lookTolerance);
                t1 *= closeness(look[1].at(f)[p], lookTolerance);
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

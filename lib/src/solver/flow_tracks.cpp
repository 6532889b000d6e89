// Point tracks through a subsequence by the dense flow and by Lucas-Kanade, and their loop trust.
#include "solver/flow_tracks.hpp"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "pretrack/pretrack_internal.hpp"

namespace cv {
namespace ccap {
namespace detail {

namespace {

//! exp(-(miss / tolerance)^2): every trust of a track is this of how far it misses a check.
double closeness(double miss, double tolerance) { return std::exp(-(miss / tolerance) * (miss / tolerance)); }

//! The square root of a symmetric positive semi-definite 2x2 matrix (its eigenvalues' roots).
cv::Matx22d symmetricSqrt(const cv::Matx22d& m) {
    cv::Matx21d values;
    cv::Matx22d vectors;  // rows
    cv::eigen(m, values, vectors);
    cv::Matx22d out = cv::Matx22d::zeros();
    for (int i = 0; i < 2; ++i) {
        const cv::Matx21d v(vectors(i, 0), vectors(i, 1));
        out += v * v.t() * std::sqrt(std::max(0.0, values(i)));
    }
    return out;
}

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
                              const std::map<int, std::vector<double>>* look, double lookTolerance,
                              const std::vector<double>* seen, const std::map<int, std::vector<cv::Matx22d>>* metric) {
    TrackTargets out;
    for (int f = sub.firstKey + 1; f < sub.lastKey; ++f) {
        for (int d = 0; d < 2; ++d) {
            const Positions& xy = track[d].at(f);
            std::vector<double>& trust = out.eachTrust[d][f];
            for (size_t p = 0; p < xy.size(); ++p) {
                double t = closeness(miss[d].at(f)[p], tolerance);
                if (other && agreeTolerance > 0) t *= closeness(cv::norm(xy[p] - other[d].at(f)[p]), agreeTolerance);
                if (look && lookTolerance > 0) t *= closeness(look[d].at(f)[p], lookTolerance);
                if (seen) t *= seen[d][p];
                trust.push_back(t);
            }
            out.each[d][f] = xy;
            if (metric) out.eachMetric[d][f] = metric[d].at(f);
        }
    }
    blendTargets(sub, out);
    return out;
}

double trackZoneFor(const TrackTargets& targets, int frame, int point, double zone) {
    if (zone <= 0) return 0;
    const auto t0 = targets.eachTrust[0].find(frame), t1 = targets.eachTrust[1].find(frame);
    if (t0 == targets.eachTrust[0].end() || t1 == targets.eachTrust[1].end()) return zone;
    const size_t p = static_cast<size_t>(point);
    const double b = std::min(t0->second.at(p), t1->second.at(p));
    const double spread = cv::norm(targets.each[0].at(frame).at(p) - targets.each[1].at(frame).at(p));
    return zone * (1 - b * (1 - std::min(1.0, spread / zone)));
}

void blendTargets(const Subsequence& sub, TrackTargets& targets) {
    for (int f = sub.firstKey + 1; f < sub.lastKey; ++f) {
        const double s = static_cast<double>(f - sub.firstKey) / (sub.lastKey - sub.firstKey);
        const Positions &a = targets.each[0].at(f), &b = targets.each[1].at(f);
        const std::vector<double>&t0 = targets.eachTrust[0].at(f), &t1 = targets.eachTrust[1].at(f);
        Positions& xy = targets.xy[f];
        std::vector<double>& trust = targets.trust[f];
        xy.clear();
        trust.clear();
        const bool metric = !targets.eachMetric[0].empty();
        if (metric) targets.metric[f].clear();
        for (size_t p = 0; p < a.size(); ++p) {
            double w0 = (1 - s) * t0[p], w1 = s * t1[p];
            if (w0 + w1 <= 1e-12) {
                w0 = 1 - s;
                w1 = s;
            }
            xy.push_back((a[p] * w0 + b[p] * w1) * (1.0 / (w0 + w1)));
            trust.push_back(std::max(t0[p], t1[p]));
            if (metric) {
                // The blend of the two metrics' squares (their quadratic forms), back to a square root.
                const cv::Matx22d &m0 = targets.eachMetric[0].at(f)[p], &m1 = targets.eachMetric[1].at(f)[p];
                targets.metric[f].push_back(symmetricSqrt((m0 * m0 * w0 + m1 * m1 * w1) * (1.0 / (w0 + w1))));
            }
        }
    }
}

TrackTargets correctedTargets(const Subsequence& sub, const TrackTargets& targets,
                              const std::vector<TrackCorrection>& corrections, double tolerance) {
    TrackTargets out = targets;
    bool changed = false;
    for (const TrackCorrection& c : corrections) {
        if (!sub.isIntermediate(c.frame) || c.points.empty()) continue;
        for (int d = 0; d < 2; ++d) {
            cv::Point2d mean(0, 0);
            for (int p : c.points) mean += targets.each[d].at(c.frame)[static_cast<size_t>(p)];
            if (cv::norm(mean * (1.0 / static_cast<double>(c.points.size())) - c.at) <= tolerance) continue;
            for (int g = c.frame; sub.isIntermediate(g); g += d == 0 ? 1 : -1)
                for (int p : c.points) out.eachTrust[d].at(g)[static_cast<size_t>(p)] = 0;
            changed = true;
        }
    }
    if (changed) blendTargets(sub, out);
    return out;
}

std::map<int, std::vector<cv::Matx22d>> trackMetric(const Subsequence& sub, const std::map<int, cv::Mat>& plates,
                                                    const Tracks& track, int dir, int window, double ratio) {
    const int key = dir == 0 ? sub.firstKey : sub.lastKey;
    std::map<int, std::vector<cv::Matx22d>> out;
    for (const auto& [f, xy] : track) {
        std::vector<cv::Matx22d>& m = out[f];
        if (f == key) {
            m.assign(xy.size(), cv::Matx22d::eye());
            continue;
        }
        const cv::Mat grey = greyPlate(plates.at(f));
        for (const cv::Point2d& at : xy) {
            cv::Mat patch, gx, gy;
            cv::getRectSubPix(grey, cv::Size(window + 2, window + 2),
                              cv::Point2f(static_cast<float>(at.x), static_cast<float>(at.y)), patch, CV_32F);
            cv::Sobel(patch, gx, CV_32F, 1, 0);
            cv::Sobel(patch, gy, CV_32F, 0, 1);
            const cv::Rect inner(1, 1, window, window);
            const double jxx = gx(inner).dot(gx(inner)), jxy = gx(inner).dot(gy(inner)), jyy = gy(inner).dot(gy(inner));
            cv::Matx21d values;
            cv::Matx22d vectors;
            cv::eigen(cv::Matx22d(jxx, jxy, jxy, jyy), values, vectors);
            // No gradient to speak of (a flat fill): nothing to say about the direction.
            if (values(0) <= 1e-6 * window * window) {
                m.push_back(cv::Matx22d::eye());
                continue;
            }
            const double a = std::min(1.0, values(1) / values(0) / ratio);
            const cv::Matx21d n(vectors(0, 0), vectors(0, 1)), t(vectors(1, 0), vectors(1, 1));
            m.push_back(n * n.t() + t * t.t() * std::sqrt(std::max(0.0, a)));
        }
    }
    return out;
}

std::vector<double> seenOnKey(const Shot& shot, int key, const cv::Mat& plate, double radius) {
    cv::Mat bgr = plate;
    if (plate.channels() == 1) cv::cvtColor(plate, bgr, cv::COLOR_GRAY2BGR);
    const Positions& xy = shot.keyPositions.at(key);
    std::vector<std::vector<cv::Point2d>> polygons;
    for (const Part& part : shot.rig.parts()) polygons.push_back(partPolygon(part, xy));
    const std::vector<cv::Mat> covered = coveredOnKey(bgr, polygons);
    std::vector<double> seen(xy.size(), 0.0);
    std::vector<bool> inPart(xy.size(), false);
    const int r = std::max(1, static_cast<int>(std::lround(radius)));
    const cv::Rect image(cv::Point(0, 0), bgr.size());
    for (size_t j = 0; j < polygons.size(); ++j) {
        for (int p : shot.rig.parts()[j].points) {
            const cv::Point c(static_cast<int>(std::lround(xy[static_cast<size_t>(p)].x)),
                              static_cast<int>(std::lround(xy[static_cast<size_t>(p)].y)));
            const cv::Rect box = cv::Rect(c.x - r, c.y - r, 2 * r + 1, 2 * r + 1) & image;
            // The disc's pixels inside part j: a point on the outline has about half of it there.
            cv::Mat inside = cv::Mat::zeros(box.size(), CV_8U);
            fillPolygon(inside, polygons[j], box.tl());
            cv::Mat disc = cv::Mat::zeros(box.size(), CV_8U);
            cv::circle(disc, c - box.tl(), r, cv::Scalar(255), cv::FILLED);
            inside &= disc;
            const int n = cv::countNonZero(inside);
            double seenHere = 1.0;
            if (n > 0) seenHere = 1.0 - cv::countNonZero(covered[j](box) & inside) / static_cast<double>(n);
            const size_t i = static_cast<size_t>(p);
            seen[i] = inPart[i] ? std::max(seen[i], seenHere) : seenHere;
            inPart[i] = true;
        }
    }
    for (size_t i = 0; i < seen.size(); ++i)
        if (!inPart[i]) seen[i] = 1.0;
    return seen;
}

}  // namespace detail
}  // namespace ccap
}  // namespace cv

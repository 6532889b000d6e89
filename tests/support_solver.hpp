// Test fixtures of the solve: a tiny rig and a synthetic articulated character with ground truth,
// drawn, edge-detected and distance-transformed in memory (no files, no other stage needed).
#ifndef CCAP_TESTS_SUPPORT_SOLVER_HPP
#define CCAP_TESTS_SUPPORT_SOLVER_HPP

#include <algorithm>
#include <cmath>
#include <map>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <opencv2/ccap/pretrack.hpp>
#include <opencv2/ccap/shot.hpp>
#include <opencv2/ccap/solver.hpp>

namespace ccap_test {

using cv::ccap::Positions;

//! L1 distance to the nearest non-zero pixel of an edge map (what edges.hpp l1DistanceField does).
inline cv::Mat l1Field(const cv::Mat& edges) {
    cv::Mat inv = edges == 0, d;
    cv::distanceTransform(inv, d, cv::DIST_L1, 3, CV_32F);
    return d;
}

struct FixtureParams {
    cv::Size size{960, 540};
    int firstFrame = 1001;
    int frames = 25;
    int keyEvery = 8;
    double speed = 1.0;        //!< scales every motion amplitude
    double centreNoise = 0.0;  //!< std-dev (px) added to the true part centres
    double centreBias = 0.0;   //!< constant offset (px, x) added to the centres of part 0 on odd frames
    bool clutter = true;       //!< background shapes that give false edges
    unsigned seed = 7;
};

struct FixtureShot {
    cv::ccap::Shot shot;
    std::map<int, Positions> truth;
    std::map<int, cv::Mat> plates;  // BGR 8-bit
    std::map<int, cv::Mat> fields;  // CV_32F L1 distance to Canny edges
    cv::ccap::Centres centres;      // true vertex means (+ noise)
};

/* An articulated character: body (10 points), head, upper arm, forearm and leg sharing joint
points with their neighbours. 19 points, 5 parts, moving fast (tens of px per frame at 540 lines). */
inline cv::ccap::Rig synthRig() {
    std::vector<std::string> names(19);
    for (int i = 0; i < 19; ++i) names[static_cast<size_t>(i)] = "p" + std::to_string(i);
    // body 0..9: B0, N0, N1, B1, S1, B2, B3, L0, B4, B5
    std::vector<cv::ccap::Part> parts = {
        {"body", {0, 1, 2, 3, 4, 5, 6, 7, 8, 9}},
        {"head", {1, 10, 11, 12, 2}},
        {"upper_arm", {3, 13, 14, 4}},
        {"forearm", {13, 15, 16, 14}},
        {"leg", {8, 7, 17, 18}},
    };
    return cv::ccap::Rig(names, parts, "synth");
}

inline cv::Point2d rot(cv::Point2d p, double a) {
    return {p.x * std::cos(a) - p.y * std::sin(a), p.x * std::sin(a) + p.y * std::cos(a)};
}

//! Ground-truth positions at time t (frames from the start), in pixels at 540 lines before scaling.
inline Positions synthPose(double t, double speed) {
    const double w = 2 * CV_PI / 16.0;
    const cv::Point2d root(250 + speed * (11.0 * t + 25 * std::sin(w * t)), 270 + speed * 30 * std::sin(2 * w * t));
    const double phi = speed * 0.15 * std::sin(w * t);
    const double squash = 1 + speed * 0.06 * std::sin(2 * w * t + 0.5);
    auto body = [&](double x, double y) { return root + rot(cv::Point2d(x / squash, y * squash), phi); };
    Positions p(19);
    p[0] = body(-40, -70);
    p[1] = body(-15, -72);
    p[2] = body(15, -72);
    p[3] = body(40, -70);
    p[4] = body(43, -35);
    p[5] = body(46, 10);
    p[6] = body(35, 70);
    p[7] = body(5, 72);
    p[8] = body(-30, 70);
    p[9] = body(-46, 5);
    // head: rigid on the neck, nodding
    const double nod = speed * 0.25 * std::sin(w * t + 1.3);
    const cv::Point2d neck = (p[1] + p[2]) * 0.5;
    auto head = [&](double x, double y) { return neck + rot(rot(cv::Point2d(x, y), nod), phi); };
    p[10] = head(-28, -35);
    p[11] = head(0, -62);
    p[12] = head(28, -35);
    // upper arm hangs from the shoulder (p3, p4), swinging
    const cv::Point2d shoulder = (p[3] + p[4]) * 0.5;
    const double arm = phi + speed * 0.9 * std::sin(w * t + 1.0) - 0.6;
    const cv::Point2d dirA = rot(cv::Point2d(1, 0), arm), nA = rot(cv::Point2d(0, 1), arm);
    const cv::Point2d elbow = shoulder + dirA * 75.0;
    p[13] = elbow - nA * 15.0;
    p[14] = elbow + nA * 15.0;
    const double fore = arm + 0.5 + speed * 0.5 * std::sin(1.3 * w * t);
    const cv::Point2d dirF = rot(cv::Point2d(1, 0), fore), nF = rot(cv::Point2d(0, 1), fore);
    const cv::Point2d wrist = elbow + dirF * 65.0;
    p[15] = wrist - nF * 11.0;
    p[16] = wrist + nF * 11.0;
    // leg hangs from the hip (p8, p7)
    const cv::Point2d hip = (p[7] + p[8]) * 0.5;
    const double leg = phi + CV_PI / 2 + speed * 0.45 * std::sin(w * t + 2.0);
    const cv::Point2d dirL = rot(cv::Point2d(1, 0), leg), nL = rot(cv::Point2d(0, 1), leg);
    const cv::Point2d foot = hip + dirL * 85.0;
    p[17] = foot - nL * 15.0;
    p[18] = foot + nL * 17.0;
    return p;
}

inline std::vector<cv::Point> toPixels(const std::vector<cv::Point2d>& poly, int shift) {
    std::vector<cv::Point> out;
    for (const auto& q : poly)
        out.emplace_back(cvRound(q.x * (1 << shift)), cvRound(q.y * (1 << shift)));
    return out;
}

//! Draws the character (flat colours, dark outlines) over a background with optional clutter.
inline cv::Mat synthPlate(const cv::ccap::Rig& rig, const Positions& xy, cv::Size size, bool clutter,
                          unsigned seed) {
    cv::Mat img(size, CV_8UC3, cv::Scalar(205, 225, 235));
    const double s = size.height / 540.0;
    if (clutter) {
        cv::RNG rng(seed);
        for (int i = 0; i < 14; ++i) {
            const cv::Point c(rng.uniform(0, size.width), rng.uniform(0, size.height));
            const cv::Scalar col(rng.uniform(120, 230), rng.uniform(120, 230), rng.uniform(120, 230));
            if (i % 2)
                cv::circle(img, c, cvRound(rng.uniform(10.0, 40.0) * s), col, -1, cv::LINE_AA);
            else
                cv::line(img, c, c + cv::Point(cvRound(rng.uniform(-150.0, 150.0) * s), cvRound(rng.uniform(-80.0, 80.0) * s)),
                         col, std::max(1, cvRound(3 * s)), cv::LINE_AA);
        }
    }
    const cv::Scalar colours[] = {{60, 110, 220}, {140, 190, 250}, {80, 170, 90}, {70, 140, 60}, {160, 80, 60}};
    const int shift = 4;
    // Back to front: leg, body, head, upper arm, forearm.
    const int order[] = {4, 0, 1, 2, 3};
    for (int j : order) {
        const auto poly = toPixels(cv::ccap::partPolygon(rig.parts()[static_cast<size_t>(j)], xy), shift);
        cv::fillPoly(img, std::vector<std::vector<cv::Point>>{poly}, colours[j % 5], cv::LINE_AA, shift);
        cv::polylines(img, std::vector<std::vector<cv::Point>>{poly}, true, cv::Scalar(30, 30, 30),
                      std::max(1, cvRound(2 * s)), cv::LINE_AA, shift);
    }
    return img;
}

inline cv::Mat synthField(const cv::Mat& plate) {
    cv::Mat grey, edges;
    cv::cvtColor(plate, grey, cv::COLOR_BGR2GRAY);
    cv::Canny(grey, edges, 50, 150);
    return l1Field(edges);
}

inline FixtureShot makeFixtureShot(const FixtureParams& prm) {
    FixtureShot out;
    cv::ccap::Shot& shot = out.shot;
    shot.rig = synthRig();
    shot.plates = "synth.####.png";
    shot.firstFrame = prm.firstFrame;
    shot.lastFrame = prm.firstFrame + prm.frames - 1;
    shot.imageSize = prm.size;
    for (int f = shot.firstFrame; f <= shot.lastFrame; f += prm.keyEvery) shot.keys.push_back(f);
    if (shot.keys.back() != shot.lastFrame) shot.keys.push_back(shot.lastFrame);
    const double s = prm.size.height / 540.0;
    cv::RNG rng(prm.seed);
    for (int f = shot.firstFrame; f <= shot.lastFrame; ++f) {
        Positions p = synthPose(f - shot.firstFrame, prm.speed);
        for (auto& q : p) q *= s;
        out.truth[f] = p;
        if (shot.isKey(f)) shot.keyPositions[f] = p;
    }
    out.centres.mode = "robust";
    for (int f = shot.firstFrame; f <= shot.lastFrame; ++f) {
        out.plates[f] = synthPlate(shot.rig, out.truth[f], prm.size, prm.clutter, prm.seed);
        out.fields[f] = synthField(out.plates[f]);
        if (shot.isKey(f)) continue;
        std::vector<cv::ccap::PartCentre> cs;
        for (int j = 0; j < shot.rig.numParts(); ++j) {
            cv::ccap::PartCentre c;
            c.xy = cv::ccap::vertexMean(cv::ccap::partPolygon(shot.rig.parts()[static_cast<size_t>(j)], out.truth[f]));
            if (prm.centreNoise > 0) c.xy += cv::Point2d(rng.gaussian(prm.centreNoise), rng.gaussian(prm.centreNoise));
            if (j == 0 && (f % 2)) c.xy.x += prm.centreBias;
            c.pretracked = c.xy;
            cs.push_back(c);
        }
        out.centres.frames[f] = cs;
    }
    return out;
}

//! Point errors (px) on intermediate frames of @p frames against the truth.
inline std::vector<double> pointErrors(const FixtureShot& s, const std::map<int, Positions>& frames) {
    std::vector<double> e;
    for (const auto& [f, xy] : frames) {
        if (s.shot.isKey(f)) continue;
        const Positions& t = s.truth.at(f);
        for (size_t i = 0; i < xy.size(); ++i) e.push_back(cv::norm(xy[i] - t[i]));
    }
    return e;
}

struct ErrorStats {
    double mean = 0, median = 0, p95 = 0, max = 0;
};
inline ErrorStats stats(std::vector<double> e) {
    ErrorStats st;
    if (e.empty()) return st;
    std::sort(e.begin(), e.end());
    for (double v : e) st.mean += v;
    st.mean /= static_cast<double>(e.size());
    st.median = e[e.size() / 2];
    st.p95 = e[std::min(e.size() - 1, static_cast<size_t>(0.95 * static_cast<double>(e.size())))];
    st.max = e.back();
    return st;
}

inline std::map<int, Positions> solvedPositions(const cv::ccap::Solved& s) {
    std::map<int, Positions> out;
    for (const auto& [f, sf] : s.frames) out[f] = sf.xy;
    return out;
}

inline std::map<int, Positions> linearPositions(const cv::ccap::Shot& shot) {
    std::map<int, Positions> out;
    for (int f = shot.firstFrame; f <= shot.lastFrame; ++f) out[f] = shot.interpolate(f);
    return out;
}

inline cv::ccap::SolveInputs synthInputs(const FixtureShot& s) {
    cv::ccap::SolveInputs in;
    in.shot = &s.shot;
    in.centres = &s.centres;
    in.fields = [&s](int f) { return s.fields.at(f); };
    in.plates = [&s](int f) { return s.plates.at(f); };
    return in;
}

}  // namespace ccap_test

#endif

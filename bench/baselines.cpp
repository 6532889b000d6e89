// Baselines a user would reach for instead of ccap: key interpolation, a point tracker (Lucas-Kanade,
// as Bregler et al. 2002 used for video capture) and dense optical flow (DIS).
#include "bench_core.hpp"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "solver/flow_tracks.hpp"

namespace ccap_bench {

using cv::ccap::Shot;
using cv::ccap::Subsequence;

std::map<int, Positions> linearBaseline(const Shot& shot) {
    std::map<int, Positions> out;
    for (int f = shot.firstFrame; f <= shot.lastFrame; ++f) out[f] = shot.interpolate(f);
    return out;
}

namespace {

// One tracking direction: the positions on frames from..to (inclusive, either direction), the first given.
using Step = std::function<Positions(int from, int to, const Positions& xy)>;

std::map<int, Positions> blendTracks(const Shot& shot, const Step& step) {
    std::map<int, Positions> out;
    for (const Subsequence& sub : shot.subsequences()) {
        const int k0 = sub.firstKey, k1 = sub.lastKey;
        std::map<int, Positions> fwd, bwd;
        fwd[k0] = shot.keyPositions.at(k0);
        for (int f = k0 + 1; f < k1; ++f) fwd[f] = step(f - 1, f, fwd[f - 1]);
        bwd[k1] = shot.keyPositions.at(k1);
        for (int f = k1 - 1; f > k0; --f) bwd[f] = step(f + 1, f, bwd[f + 1]);
        out[k0] = fwd[k0];
        out[k1] = bwd[k1];
        for (int f = k0 + 1; f < k1; ++f) {
            const double w = static_cast<double>(f - k0) / (k1 - k0);  // weight of the backward track
            Positions p(fwd[f].size());
            for (size_t i = 0; i < p.size(); ++i) p[i] = (1 - w) * fwd[f][i] + w * bwd[f][i];
            out[f] = p;
        }
    }
    return out;
}

double lineScale(const Shot& shot) { return shot.imageSize.height / 540.0; }

cv::Point2d sampleFlow(const cv::Mat& flow, cv::Point2d p) {
    // Bilinear, clamped to the image.
    const double x = std::clamp(p.x, 0.0, flow.cols - 1.0), y = std::clamp(p.y, 0.0, flow.rows - 1.0);
    const int x0 = std::min(static_cast<int>(x), std::max(flow.cols - 2, 0));
    const int y0 = std::min(static_cast<int>(y), std::max(flow.rows - 2, 0));
    const int x1 = std::min(x0 + 1, flow.cols - 1), y1 = std::min(y0 + 1, flow.rows - 1);
    const double fx = x - x0, fy = y - y0;
    auto at = [&](int yy, int xx) {
        const cv::Vec2f v = flow.at<cv::Vec2f>(yy, xx);
        return cv::Point2d(v[0], v[1]);
    };
    return (1 - fy) * ((1 - fx) * at(y0, x0) + fx * at(y0, x1)) + fy * ((1 - fx) * at(y1, x0) + fx * at(y1, x1));
}

}  // namespace

std::map<int, Positions> lkBaseline(const Shot& shot, const GreyLoader& grey, const LkParams& params) {
    // The same LK step as the solve's Lucas-Kanade tracks (lib/src/solver/flow_tracks.hpp).
    const double s = lineScale(shot);
    const int window = params.window > 0 ? params.window : cv::ccap::detail::lucasKanadeWindow(s);
    const int levels = params.levels >= 0 ? params.levels : cv::ccap::detail::lucasKanadeLevels(s);
    return blendTracks(shot, [&](int from, int to, const Positions& xy) {
        return cv::ccap::detail::lucasKanadeStep(grey(from), grey(to), xy, window, levels);
    });
}

std::map<int, Positions> disBaseline(const Shot& shot, const GreyLoader& grey) {
    cv::Ptr<cv::DISOpticalFlow> dis = cv::DISOpticalFlow::create(cv::DISOpticalFlow::PRESET_MEDIUM);
    return blendTracks(shot, [&](int from, int to, const Positions& xy) {
        cv::Mat flow;
        dis->calc(grey(from), grey(to), flow);
        Positions out = xy;
        for (auto& p : out) p += sampleFlow(flow, p);
        return out;
    });
}

}  // namespace ccap_bench

// The paper's own centre search (2.2.1 step 3): one window around the interpolated centre, the better of the two keys.
#include <opencv2/ccap/pretrack.hpp>

#include <algorithm>
#include <functional>
#include <string>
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

Reconciled paperSearch(const SubseqData& d, int fi, int j, int radius) {
    const cv::Point2d c = vertexMean(d.interp[size_t(fi)][size_t(j)]);
    const Match a = searchCentre(d.frames[size_t(fi)], d.templ[size_t(fi)][size_t(j)][0], c, radius);
    const Match b = searchCentre(d.frames[size_t(fi)], d.templ[size_t(fi)][size_t(j)][1], c, radius);
    const Match& w = a.cost <= b.cost ? a : b;
    Reconciled r;
    r.centre = w.centre;
    r.cost = w.cost;
    r.fromKey = a.cost <= b.cost ? d.sub.firstKey : d.sub.lastKey;
    // The paper has no confidence; a minimum on the window border means the part was likely lost.
    // The colour part is added once the part's typical cost over the subsequence is known.
    r.confidence = w.atBorder ? 0.3 : 1.0;
    return r;
}

void searchPaper(const SubseqData& d, const PretrackParams& params, std::vector<std::vector<Reconciled>>& result,
                 const std::function<void(int frames, const std::string& what)>& report) {
    const Subsequence& sub = d.sub;
    const int n = sub.numFrames();
    const int np = int(d.keyPolyA.size());
    const cv::Size size = d.frames[0].size();
    const int radius = params.windowFor(size) / 2;
    cv::parallel_for_(cv::Range(1, n - 1), [&](const cv::Range& r) {
        for (int i = r.start; i < r.end; ++i) {
            for (int j = 0; j < np; ++j) result[size_t(i)][size_t(j)] = paperSearch(d, i, j, radius);
            report(1, "frame " + std::to_string(sub.firstKey + i));
        }
    });
    for (int j = 0; j < np; ++j) {
        std::vector<double> costs;
        for (int i = 1; i < n - 1; ++i) costs.push_back(result[size_t(i)][size_t(j)].cost);
        std::sort(costs.begin(), costs.end());
        const double typical = std::max(1.0, costs[costs.size() / 2]);
        for (int i = 1; i < n - 1; ++i) {
            Reconciled& r = result[size_t(i)][size_t(j)];
            r.confidence *= std::exp(-std::max(0.0, r.cost / typical - 1.5));
        }
    }
}

}  // namespace detail

}  // namespace ccap
}  // namespace cv

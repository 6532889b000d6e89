// The order improved mode places the parts in, and the joints between them.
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
#include <queue>

namespace cv {
namespace ccap {

using namespace detail;

void rigOrder(const Shot& shot, std::vector<int>& order, std::vector<int>& parent) {
    const int np = shot.rig.numParts();
    order.clear();
    parent.assign(size_t(np), -1);
    const Positions& key = shot.keyPositions.at(shot.keys.front());
    std::vector<double> area(static_cast<size_t>(np));
    for (int j = 0; j < np; ++j) area[size_t(j)] = std::abs(signedArea(partPolygon(shot.rig.parts()[size_t(j)], key)));
    // Shared control points make parts neighbours; more shared points, stronger link.
    std::vector<std::vector<int>> shared(static_cast<size_t>(np), std::vector<int>(size_t(np), 0));
    for (int a = 0; a < np; ++a)
        for (int b = a + 1; b < np; ++b) {
            int n = 0;
            for (int p : shot.rig.parts()[size_t(a)].points)
                for (int q : shot.rig.parts()[size_t(b)].points) n += p == q;
            shared[size_t(a)][size_t(b)] = shared[size_t(b)][size_t(a)] = n;
        }
    std::vector<bool> placed(static_cast<size_t>(np), false);
    while (int(order.size()) < np) {
        int root = -1;
        for (int j = 0; j < np; ++j)
            if (!placed[size_t(j)] && (root < 0 || area[size_t(j)] > area[size_t(root)])) root = j;
        std::queue<int> q;
        q.push(root);
        placed[size_t(root)] = true;
        while (!q.empty()) {
            const int a = q.front();
            q.pop();
            order.push_back(a);
            // Children largest first, so a big limb is placed before the hand hanging on it.
            std::vector<int> kids;
            for (int b = 0; b < np; ++b)
                if (!placed[size_t(b)] && shared[size_t(a)][size_t(b)] > 0) kids.push_back(b);
            std::stable_sort(kids.begin(), kids.end(), [&](int x, int y) { return area[size_t(x)] > area[size_t(y)]; });
            for (int b : kids) {
                placed[size_t(b)] = true;
                parent[size_t(b)] = a;
                q.push(b);
            }
        }
    }
}

namespace detail {

RigInfo rigInfo(const Shot& shot) {
    RigInfo r;
    rigOrder(shot, r.order, r.parent);
    const int np = shot.rig.numParts();
    r.jointChild.resize(size_t(np));
    r.jointParent.resize(size_t(np));
    for (int j = 0; j < np; ++j) {
        const int p = r.parent[size_t(j)];
        if (p < 0) continue;
        const auto& cj = shot.rig.parts()[size_t(j)].points;
        const auto& cp = shot.rig.parts()[size_t(p)].points;
        for (size_t a = 0; a < cj.size(); ++a)
            for (size_t b = 0; b < cp.size(); ++b)
                if (cj[a] == cp[b]) {
                    r.jointChild[size_t(j)].push_back(int(a));
                    r.jointParent[size_t(j)].push_back(int(b));
                }
    }
    return r;
}

}  // namespace detail

}  // namespace ccap
}  // namespace cv

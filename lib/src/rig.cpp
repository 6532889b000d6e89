#include <opencv2/ccap/rig.hpp>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include <opencv2/ccap/error.hpp>

namespace cv {
namespace ccap {

Rig::Rig(std::vector<std::string> pointNames, std::vector<Part> parts, const std::string& file)
    : pointNames_(std::move(pointNames)), parts_(std::move(parts)) {
    const int n = numPoints();
    require(n > 0, file, "/points", "a rig needs at least one control point");
    require(!parts_.empty(), file, "/parts", "a rig needs at least one part");
    require(n <= kMaxRigPoints, file, "/points",
            std::to_string(n) + " points; ccap reads rigs of at most " + std::to_string(kMaxRigPoints));
    require(numParts() <= kMaxRigParts, file, "/parts",
            std::to_string(numParts()) + " parts; ccap reads rigs of at most " + std::to_string(kMaxRigParts));
    std::set<std::string> partNames;
    std::vector<int> firstPart(n, -1);
    std::vector<std::array<int, 2>> neighbours(n, {-1, -1});
    std::map<std::pair<int, int>, int> segmentIndex;
    for (int p = 0; p < numParts(); ++p) {
        const Part& part = parts_[p];
        const std::string where = "/parts/" + std::to_string(p);
        require(!part.name.empty(), file, where + "/name", "part has no name");
        require(partNames.insert(part.name).second, file, where + "/name", "part name '" + part.name + "' is used twice");
        const int k = static_cast<int>(part.points.size());
        require(k >= 3, file, where + "/points",
                "part '" + part.name + "' has " + std::to_string(k) + " points; a polygon needs at least 3");
        std::set<int> seen;
        for (int i = 0; i < k; ++i) {
            const int idx = part.points[i];
            const std::string w = where + "/points/" + std::to_string(i);
            require(idx >= 0 && idx < n, file, w,
                    "point index " + std::to_string(idx) + " is out of range 0.." + std::to_string(n - 1));
            require(seen.insert(idx).second, file, w,
                    "point index " + std::to_string(idx) + " repeats in part '" + part.name + "'");
        }
        for (int i = 0; i < k; ++i) {
            const int a = part.points[i], b = part.points[(i + 1) % k];
            if (firstPart[a] < 0) {
                firstPart[a] = p;
                neighbours[a] = {part.points[(i + k - 1) % k], b};
            }
            const auto key = std::minmax(a, b);
            auto it = segmentIndex.find(key);
            if (it == segmentIndex.end()) {
                segmentIndex.emplace(key, static_cast<int>(segments_.size()));
                segments_.push_back(Segment{a, b, {p}});
            } else {
                segments_[it->second].parts.push_back(p);
            }
        }
    }
    for (int i = 0; i < n; ++i)
        require(firstPart[i] >= 0, file, "/points/" + std::to_string(i), pointLabel(i) + " belongs to no part");
    neighbours_ = std::move(neighbours);
}

int Rig::partIndex(const std::string& name) const {
    for (int p = 0; p < numParts(); ++p)
        if (parts_[p].name == name) return p;
    return -1;
}

std::string Rig::pointLabel(int point) const {
    std::string label = "point " + std::to_string(point);
    if (point >= 0 && point < numPoints() && !pointNames_[point].empty()) label += " (" + pointNames_[point] + ")";
    return label;
}

void Rig::validatePositions(const Positions& xy, const std::string& file, const std::string& where) const {
    require(static_cast<int>(xy.size()) == numPoints(), file, where,
            "has " + std::to_string(xy.size()) + " positions; the rig has " + std::to_string(numPoints()) + " points");
    for (int i = 0; i < numPoints(); ++i)
        require(std::isfinite(xy[i].x) && std::isfinite(xy[i].y), file, where + "/" + std::to_string(i),
                pointLabel(i) + " has a non-finite coordinate");
    for (int p = 0; p < numParts(); ++p) {
        const auto poly = partPolygon(parts_[p], xy);
        require(std::abs(signedArea(poly)) > 1e-3, file, where,
                "part '" + parts_[p].name + "' has zero area (degenerate polygon)");
        require(!selfIntersects(poly), file, where, "part '" + parts_[p].name + "' polygon intersects itself");
    }
}

std::vector<cv::Point2d> partPolygon(const Part& part, const Positions& xy) {
    std::vector<cv::Point2d> poly;
    poly.reserve(part.points.size());
    for (int i : part.points) poly.push_back(xy.at(i));
    return poly;
}

double signedArea(const std::vector<cv::Point2d>& polygon) {
    double twice = 0;
    const size_t k = polygon.size();
    for (size_t i = 0; i < k; ++i) {
        const cv::Point2d& a = polygon[i];
        const cv::Point2d& b = polygon[(i + 1) % k];
        twice += a.x * b.y - b.x * a.y;
    }
    return 0.5 * twice;
}

cv::Point2d vertexMean(const std::vector<cv::Point2d>& polygon) {
    cv::Point2d sum(0, 0);
    for (const auto& p : polygon) sum += p;
    return polygon.empty() ? sum : sum * (1.0 / static_cast<double>(polygon.size()));
}

namespace {
double cross(cv::Point2d o, cv::Point2d a, cv::Point2d b) { return (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x); }

bool onSegment(cv::Point2d p, cv::Point2d a, cv::Point2d b) {
    return std::min(a.x, b.x) <= p.x && p.x <= std::max(a.x, b.x) && std::min(a.y, b.y) <= p.y &&
           p.y <= std::max(a.y, b.y);
}

bool segmentsTouch(cv::Point2d p1, cv::Point2d p2, cv::Point2d q1, cv::Point2d q2) {
    const double d1 = cross(q1, q2, p1), d2 = cross(q1, q2, p2);
    const double d3 = cross(p1, p2, q1), d4 = cross(p1, p2, q2);
    if (((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0))) return true;
    return (d1 == 0 && onSegment(p1, q1, q2)) || (d2 == 0 && onSegment(p2, q1, q2)) ||
           (d3 == 0 && onSegment(q1, p1, p2)) || (d4 == 0 && onSegment(q2, p1, p2));
}
}  // namespace

bool selfIntersects(const std::vector<cv::Point2d>& polygon) {
    const size_t k = polygon.size();
    if (k < 3) return false;
    for (size_t i = 0; i < k; ++i) {
        for (size_t j = i + 1; j < k; ++j) {
            const bool adjacent = (j == i + 1) || (i == 0 && j == k - 1);
            if (adjacent) {
                // Adjacent edges share a vertex; they only "intersect" if they fold back onto each other.
                const size_t shared = (j == i + 1) ? j : i;
                const cv::Point2d& s = polygon[shared];
                const cv::Point2d& u = polygon[(shared + k - 1) % k];
                const cv::Point2d& v = polygon[(shared + 1) % k];
                if (cross(s, u, v) == 0 && (u - s).dot(v - s) > 0) return true;
                continue;
            }
            if (segmentsTouch(polygon[i], polygon[(i + 1) % k], polygon[j], polygon[(j + 1) % k])) return true;
        }
    }
    return false;
}

}  // namespace ccap
}  // namespace cv

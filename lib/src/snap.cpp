// Edge snapping (paper section 2.3): banded intelligent scissors, ridge features, sub-pixel
// refinement, part outlines, mattes and SNAPPED.json.
#include <opencv2/ccap/snap.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <functional>
#include <limits>
#include <map>
#include <queue>
#include <utility>

#include <opencv2/imgproc.hpp>
#include <opencv2/imgproc/segmentation.hpp>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/render.hpp>

#include "util/params_io.hpp"

namespace cv {
namespace ccap {

// ---------------------------------------------------------------------------------------------
// Names and parameters

namespace {
using detail::EnumSpelling;
const EnumSpelling<SnapWeights> kWeights[] = {
    {SnapWeights::Paper, "paper"}, {SnapWeights::MortensenBarrett, "mb"}, {SnapWeights::MortensenBarrett, "mortensen-barrett"}};
const EnumSpelling<SnapFeature> kFeatures[] = {{SnapFeature::Edge, "edge"}, {SnapFeature::Ridge, "ridge"}};
const EnumSpelling<SnapSide> kSides[] = {
    {SnapSide::Centre, "centre"}, {SnapSide::Centre, "center"}, {SnapSide::Left, "left"}, {SnapSide::Right, "right"}};
const EnumSpelling<SnapEngine> kEngines[] = {{SnapEngine::Band, "band"}, {SnapEngine::OpenCV, "opencv"}};
const EnumSpelling<OutlineSide> kOutlines[] = {
    {OutlineSide::Centre, "centre"}, {OutlineSide::Centre, "center"}, {OutlineSide::Outer, "outer"}, {OutlineSide::Inner, "inner"}};

//! SnapParams by their SNAPPED.json names, in the order SNAPPED.json records them.
const detail::ParamTable<SnapParams>& snapFields() {
    using P = SnapParams;
    static const detail::ParamTable<P> table = detail::ParamTable<P>()
        .choice("engine", &P::engine, kEngines, "snap engine")
        .choice("feature", &P::feature, kFeatures, "feature")
        .choice("weights", &P::weights, kWeights, "weighting")
        .real("lineWidth", &P::lineWidth)
        .real("bandPx", &P::bandPx)
        .real("bandRel", &P::bandRel)
        .real("bandMaxPx", &P::bandMaxPx)
        .flag("subpixel", &P::subpixel)
        .choice("side", &P::side, kSides, "side")
        .real("maxDeviation", &P::maxDeviation)
        .real("minContrast", &P::minContrast)
        .real("minSupport", &P::minSupport);
    return table;
}
}  // namespace

std::string snapWeightsName(SnapWeights w) { return detail::enumName(kWeights, w); }
SnapWeights parseSnapWeights(const std::string& name) { return detail::parseEnum(kWeights, name, "--weights", "weighting"); }
std::string snapFeatureName(SnapFeature f) { return detail::enumName(kFeatures, f); }
SnapFeature parseSnapFeature(const std::string& name) { return detail::parseEnum(kFeatures, name, "--feature", "feature"); }
std::string snapSideName(SnapSide s) { return detail::enumName(kSides, s); }
SnapSide parseSnapSide(const std::string& name) { return detail::parseEnum(kSides, name, "--side", "side"); }
std::string snapEngineName(SnapEngine e) { return detail::enumName(kEngines, e); }
SnapEngine parseSnapEngine(const std::string& name) { return detail::parseEnum(kEngines, name, "--engine", "snap engine"); }
std::string outlineSideName(OutlineSide s) { return detail::enumName(kOutlines, s); }
OutlineSide parseOutlineSide(const std::string& name) { return detail::parseEnum(kOutlines, name, "--outline", "outline"); }

void SnapParams::validate() const {
    require(bandPx > 0 && bandRel >= 0 && bandMaxPx >= bandPx, "--band", "",
            "band half-width must be positive and --band-max (bandMaxPx) at least --band (bandPx)");
    require(maxDeviation > 0, "--max-deviation", "", "must be positive");
}

Json SnapParams::write() const {
    Json j;
    snapFields().write(*this, j);
    return j;
}

void SnapParams::read(const Json& j, const std::string& file) { snapFields().read(*this, j, file); }

double snapLineWidth(const SnapParams& params, int imageHeight) {
    if (params.lineWidth > 0) return params.lineWidth;
    return std::max(2.0, 3.0 * imageHeight / 540.0);
}

cv::Mat snapGrey(const cv::Mat& image) {
    CV_Assert(!image.empty());
    cv::Mat grey;
    if (image.channels() == 1) grey = image;
    else if (image.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
    else if (image.channels() == 4) cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY);
    else CV_Error(cv::Error::StsBadArg, "snapGrey: 1, 3 or 4 channels expected");
    double scale = 1.0;
    if (grey.depth() == CV_8U) scale = 1.0 / 255.0;
    else if (grey.depth() == CV_16U) scale = 1.0 / 65535.0;
    cv::Mat out;
    grey.convertTo(out, CV_32F, scale);
    if (image.depth() == CV_32F) cv::min(cv::max(out, 0.0), 1.0, out);
    return out;
}

namespace {

struct Weights {
    double z, g, d;
};
Weights weightsOf(SnapWeights w) {
    if (w == SnapWeights::Paper) return {0.43, 0.43, 0.14};
    return {0.43, 0.14, 0.43};
}

double distanceToSegment(cv::Point2d p, cv::Point2d a, cv::Point2d b) {
    const cv::Point2d ab = b - a;
    const double len2 = ab.dot(ab);
    double t = len2 > 0 ? (p - a).dot(ab) / len2 : 0.0;
    t = std::min(1.0, std::max(0.0, t));
    const cv::Point2d d = p - (a + t * ab);
    return std::sqrt(d.dot(d));
}

float bilinear(const cv::Mat& m, double x, double y) {
    x = std::min(std::max(x, 0.0), m.cols - 1.0);
    y = std::min(std::max(y, 0.0), m.rows - 1.0);
    const int x0 = std::min(static_cast<int>(x), m.cols - 2 < 0 ? 0 : m.cols - 2);
    const int y0 = std::min(static_cast<int>(y), m.rows - 2 < 0 ? 0 : m.rows - 2);
    const int x1 = std::min(x0 + 1, m.cols - 1), y1 = std::min(y0 + 1, m.rows - 1);
    const float fx = static_cast<float>(x - x0), fy = static_cast<float>(y - y0);
    const float v00 = m.at<float>(y0, x0), v01 = m.at<float>(y0, x1);
    const float v10 = m.at<float>(y1, x0), v11 = m.at<float>(y1, x1);
    return (v00 * (1 - fx) + v01 * fx) * (1 - fy) + (v10 * (1 - fx) + v11 * fx) * fy;
}

// Features of Eq. 13 on a crop: fZ (0/1), fG cost in [0, 1], unit contour direction.
struct Features {
    cv::Mat fz;   // CV_8U
    cv::Mat fg;   // CV_32F
    cv::Mat dir;  // CV_32FC2
    bool signedDirection = true;  // edge directions have a sign (M-B), ridge directions do not
};

double maskedMax(const cv::Mat& m, const cv::Mat& mask) {
    double mx = 0;
    cv::minMaxLoc(m, nullptr, &mx, nullptr, nullptr, mask);
    return mx;
}

Features edgeFeatures(const cv::Mat& crop, const cv::Mat& mask) {
    Features f;
    cv::Mat s, ix, iy, lap, mag;
    cv::GaussianBlur(crop, s, cv::Size(0, 0), 1.0);
    cv::Sobel(s, ix, CV_32F, 1, 0, 3, 0.125);
    cv::Sobel(s, iy, CV_32F, 0, 1, 3, 0.125);
    cv::Laplacian(s, lap, CV_32F, 3);
    cv::magnitude(ix, iy, mag);
    const double gmax = maskedMax(mag, mask);
    f.fg = cv::Mat(crop.size(), CV_32F, cv::Scalar(1));
    if (gmax > 1e-6) f.fg = 1.0 - mag / gmax;
    f.fz = cv::Mat(crop.size(), CV_8U, cv::Scalar(1));
    f.dir = cv::Mat(crop.size(), CV_32FC2, cv::Scalar(0, 0));
    const float gmin = static_cast<float>(0.05 * gmax);
    for (int y = 0; y < crop.rows; ++y)
        for (int x = 0; x < crop.cols; ++x) {
            const float g = mag.at<float>(y, x);
            if (g > 1e-6f)
                f.dir.at<cv::Vec2f>(y, x) = cv::Vec2f(iy.at<float>(y, x) / g, -ix.at<float>(y, x) / g);
            if (g <= gmin) continue;
            // Zero crossing: the Laplacian changes sign towards a 4-neighbour and this pixel is
            // the one closer to zero (Mortensen and Barrett).
            const float l = lap.at<float>(y, x);
            const int dx[4] = {1, -1, 0, 0}, dy[4] = {0, 0, 1, -1};
            for (int k = 0; k < 4; ++k) {
                const int nx = x + dx[k], ny = y + dy[k];
                if (nx < 0 || ny < 0 || nx >= crop.cols || ny >= crop.rows) continue;
                const float ln = lap.at<float>(ny, nx);
                if ((l > 0) != (ln > 0) && std::abs(l) <= std::abs(ln)) {
                    f.fz.at<uchar>(y, x) = 0;
                    break;
                }
            }
        }
    return f;
}

// Dark-ridge features. Orientation from the Hessian at a scale matched to the line width;
// strength is two-sided: how much darker the pixel is than BOTH sides across the ridge, so a
// step edge between two fills (dark on one side only) gives none.
Features ridgeFeatures(const cv::Mat& crop, const cv::Mat& mask, double lineWidth, cv::Mat* strengthOut) {
    Features f;
    f.signedDirection = false;
    const double sigma = std::max(0.8, 0.35 * lineWidth);
    cv::Mat s, hxx, hyy, hxy;
    cv::GaussianBlur(crop, s, cv::Size(0, 0), sigma);
    cv::Sobel(s, hxx, CV_32F, 2, 0, 3, 0.25);
    cv::Sobel(s, hyy, CV_32F, 0, 2, 3, 0.25);
    cv::Sobel(s, hxy, CV_32F, 1, 1, 3, 0.25);
    const double reach = 0.5 * lineWidth + 1.5 * sigma;
    cv::Mat strength(crop.size(), CV_32F, cv::Scalar(0));
    cv::Mat across(crop.size(), CV_32FC2, cv::Scalar(0, 0));
    f.dir = cv::Mat(crop.size(), CV_32FC2, cv::Scalar(0, 0));
    for (int y = 0; y < crop.rows; ++y) {
        const uchar* m = mask.ptr<uchar>(y);
        const float *pa = hxx.ptr<float>(y), *pb = hxy.ptr<float>(y), *pc = hyy.ptr<float>(y);
        float* st = strength.ptr<float>(y);
        cv::Vec2f* ac = across.ptr<cv::Vec2f>(y);
        cv::Vec2f* dr = f.dir.ptr<cv::Vec2f>(y);
        for (int x = 0; x < crop.cols; ++x) {
            if (!m[x]) continue;
            // Eigenvector of the larger Hessian eigenvalue (across a dark line), without trig:
            // of (b, l1 - a) and (l1 - c, b) take the better conditioned.
            const double a = pa[x], b = pb[x], c = pc[x];
            const double l1 = 0.5 * (a + c) + std::sqrt(0.25 * (a - c) * (a - c) + b * b);
            double ux = b, uy = l1 - a;
            const double vx = l1 - c, vy = b;
            if (vx * vx + vy * vy > ux * ux + uy * uy) {
                ux = vx;
                uy = vy;
            }
            const double n = std::sqrt(ux * ux + uy * uy);
            if (n < 1e-12) {
                ux = 1;
                uy = 0;
            } else {
                ux /= n;
                uy /= n;
            }
            ac[x] = cv::Vec2f(static_cast<float>(ux), static_cast<float>(uy));
            dr[x] = cv::Vec2f(static_cast<float>(-uy), static_cast<float>(ux));
            const float centre = s.at<float>(y, x);
            const float p = bilinear(s, x + reach * ux, y + reach * uy);
            const float q = bilinear(s, x - reach * ux, y - reach * uy);
            st[x] = std::max(0.0f, std::min(p, q) - centre);
        }
    }
    const double rmax = maskedMax(strength, mask);
    f.fg = cv::Mat(crop.size(), CV_32F, cv::Scalar(1));
    if (rmax > 1e-6) f.fg = 1.0 - strength / rmax;
    f.fz = cv::Mat(crop.size(), CV_8U, cv::Scalar(1));
    const float floor = static_cast<float>(0.2 * rmax);
    for (int y = 0; y < crop.rows; ++y)
        for (int x = 0; x < crop.cols; ++x) {
            const float r = strength.at<float>(y, x);
            if (r <= floor || r <= 1e-6f) continue;
            const cv::Vec2f u = across.at<cv::Vec2f>(y, x);
            // Non-maximum suppression across the ridge: the centreline is one pixel thick.
            if (r >= bilinear(strength, x + double(u[0]), y + double(u[1])) &&
                r >= bilinear(strength, x - double(u[0]), y - double(u[1])))
                f.fz.at<uchar>(y, x) = 0;
        }
    if (strengthOut) *strengthOut = strength;
    return f;
}

// acos to ~1e-4 rad (Abramowitz and Stegun 4.4.45); the search calls it twice per edge.
inline float fastAcos(float x) {
    const bool neg = x < 0;
    x = std::min(1.0f, std::abs(x));
    const float r = std::sqrt(1.0f - x) * (1.5707288f + x * (-0.2121144f + x * (0.0742610f - 0.0187293f * x)));
    return neg ? 3.14159265f - r : r;
}

// Minimum-cost 8-connected path from s to t over the masked pixels (Dijkstra; ties broken by
// pixel index, so the result is deterministic). Local cost per unit length, so diagonal steps
// are not favoured: len(p,q) * (wZ fZ(q) + wG fG(q) + wD fD(p,q)), fD of Mortensen and Barrett,
// with unsigned directions for ridges.
std::vector<cv::Point> bandDijkstra(const Features& f, const cv::Mat& mask, cv::Point s, cv::Point t, Weights w) {
    const int W = mask.cols, H = mask.rows, N = W * H;
    std::vector<float> stat(N), dx(N), dy(N);
    std::vector<uchar> ok(N);
    for (int y = 0; y < H; ++y) {
        const uchar* m = mask.ptr<uchar>(y);
        const uchar* z = f.fz.ptr<uchar>(y);
        const float* g = f.fg.ptr<float>(y);
        const cv::Vec2f* d = f.dir.ptr<cv::Vec2f>(y);
        for (int x = 0; x < W; ++x) {
            const int i = y * W + x;
            ok[i] = m[x];
            stat[i] = static_cast<float>(w.z * z[x] + w.g * g[x]);
            dx[i] = d[x][0];
            dy[i] = d[x][1];
        }
    }
    const float wd = static_cast<float>(w.d * 2.0 / (3.0 * CV_PI));
    const bool signedDir = f.signedDirection;
    std::vector<float> dist(N, std::numeric_limits<float>::infinity());
    std::vector<int> prev(N, -1);
    std::vector<uchar> done(N, 0);
    using Item = std::pair<float, int>;
    std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
    const int si = s.y * W + s.x, ti = t.y * W + t.x;
    dist[si] = 0;
    queue.push({0.0f, si});
    const int dxs[8] = {1, 1, 0, -1, -1, -1, 0, 1}, dys[8] = {0, 1, 1, 1, 0, -1, -1, -1};
    const float inv = 1.0f / std::sqrt(2.0f);
    while (!queue.empty()) {
        const auto [d, i] = queue.top();
        queue.pop();
        if (done[i]) continue;
        done[i] = 1;
        if (i == ti) break;
        const int x = i % W, y = i / W;
        for (int k = 0; k < 8; ++k) {
            const int nx = x + dxs[k], ny = y + dys[k];
            if (nx < 0 || ny < 0 || nx >= W || ny >= H) continue;
            const int j = ny * W + nx;
            if (!ok[j] || done[j]) continue;
            const bool diag = dxs[k] != 0 && dys[k] != 0;
            float lx = static_cast<float>(dxs[k]), ly = static_cast<float>(dys[k]);
            if (diag) {
                lx *= inv;
                ly *= inv;
            }
            float a = dx[i] * lx + dy[i] * ly;
            float b;
            if (signedDir) {
                // L points along D'(p) (M-B): flip it when it points against.
                if (a < 0) {
                    a = -a;
                    b = -(lx * dx[j] + ly * dy[j]);
                } else {
                    b = lx * dx[j] + ly * dy[j];
                }
            } else {
                a = std::abs(a);
                b = std::abs(lx * dx[j] + ly * dy[j]);
            }
            const float local = stat[j] + wd * (fastAcos(a) + fastAcos(b));
            const float nd = d + (diag ? 1.41421356f : 1.0f) * local;
            if (nd < dist[j]) {
                dist[j] = nd;
                prev[j] = i;
                queue.push({nd, j});
            }
        }
    }
    std::vector<cv::Point> path;
    if (prev[ti] < 0 && ti != si) return path;
    for (int i = ti; i >= 0; i = prev[i]) {
        path.emplace_back(i % W, i / W);
        if (i == si) break;
    }
    std::reverse(path.begin(), path.end());
    return path;
}

// Profile across the line at a vertex: finds the dark run nearest the vertex and its two
// half-depth crossings (offsets along the left normal, px).
struct Crossing {
    bool ok = false;
    double depth = 0;
    double centre = 0, left = 0, right = 0;
};
Crossing crossLine(const cv::Mat& img, cv::Point2d p, cv::Point2d nL, double halfSpan) {
    const double step = 0.5;
    const int K = static_cast<int>(std::ceil(halfSpan / step));
    std::vector<float> prof(2 * K + 1);
    for (int k = -K; k <= K; ++k)
        prof[k + K] = bilinear(img, p.x + k * step * nL.x, p.y + k * step * nL.y);
    int m = K;
    for (bool moved = true; moved;) {
        moved = false;
        if (m > 0 && prof[m - 1] < prof[m]) {
            --m;
            moved = true;
        } else if (m < 2 * K && prof[m + 1] < prof[m]) {
            ++m;
            moved = true;
        }
    }
    Crossing c;
    if (m == 0 || m == 2 * K) return c;
    float maxNeg = prof[m], maxPos = prof[m];
    for (int k = 0; k < m; ++k) maxNeg = std::max(maxNeg, prof[k]);
    for (int k = m + 1; k <= 2 * K; ++k) maxPos = std::max(maxPos, prof[k]);
    c.depth = std::min(maxNeg, maxPos) - prof[m];
    if (c.depth <= 0) return c;
    const float hPos = 0.5f * (prof[m] + maxPos), hNeg = 0.5f * (prof[m] + maxNeg);
    double tPos = 0, tNeg = 0;
    for (int k = m + 1; k <= 2 * K; ++k)
        if (prof[k] >= hPos) {
            const double frac = (hPos - prof[k - 1]) / std::max(1e-9f, prof[k] - prof[k - 1]);
            tPos = ((k - 1 - K) + frac) * step;
            break;
        }
    for (int k = m - 1; k >= 0; --k)
        if (prof[k] >= hNeg) {
            const double frac = (hNeg - prof[k + 1]) / std::max(1e-9f, prof[k] - prof[k + 1]);
            tNeg = ((k + 1 - K) - frac) * step;
            break;
        }
    c.ok = true;
    c.left = tPos;
    c.right = tNeg;
    c.centre = 0.5 * (tPos + tNeg);
    return c;
}

class SnapperImpl : public Snapper {
public:
    explicit SnapperImpl(const SnapParams& p) : p_(p) {
        p.validate();
    }
    const SnapParams& params() const override { return p_; }

    SegmentSnap snap(const cv::Mat& grey, cv::Point2d a, cv::Point2d b) const override {
        CV_Assert(grey.type() == CV_32F);
        SegmentSnap out;
        out.path = {a, b};
        const double len = std::sqrt((b - a).dot(b - a));
        const cv::Rect image(0, 0, grey.cols, grey.rows);
        auto inside = [&](cv::Point2d q) { return q.x >= 0 && q.y >= 0 && q.x <= grey.cols - 1 && q.y <= grey.rows - 1; };
        if (len < 2.0) return out;  // nothing to snap: the chord is the curve
        if (!inside(a) || !inside(b)) {
            out.fallback = true;
            out.reason = "endpoint outside the image";
            return out;
        }
        const double w = snapLineWidth(p_, grey.rows);
        const double r = std::min(p_.bandMaxPx, p_.bandPx + p_.bandRel * len);
        const int pad = static_cast<int>(std::ceil(r + 2 * w + 4));
        cv::Rect roi(cv::Point(static_cast<int>(std::floor(std::min(a.x, b.x))) - pad,
                               static_cast<int>(std::floor(std::min(a.y, b.y))) - pad),
                     cv::Point(static_cast<int>(std::ceil(std::max(a.x, b.x))) + pad + 1,
                               static_cast<int>(std::ceil(std::max(a.y, b.y))) + pad + 1));
        roi &= image;
        const cv::Mat crop = grey(roi);
        const cv::Point2d o(roi.x, roi.y);
        const cv::Point2d la = a - o, lb = b - o;
        cv::Mat mask(crop.size(), CV_8U, cv::Scalar(0));
        for (int y = 0; y < crop.rows; ++y)
            for (int x = 0; x < crop.cols; ++x)
                if (distanceToSegment(cv::Point2d(x, y), la, lb) <= r) mask.at<uchar>(y, x) = 1;
        const cv::Point s(cvRound(la.x), cvRound(la.y)), t(cvRound(lb.x), cvRound(lb.y));
        mask.at<uchar>(s) = 1;
        mask.at<uchar>(t) = 1;

        std::vector<cv::Point> pix;
        if (p_.engine == SnapEngine::OpenCV) {
            pix = opencvPath(crop, s, t);
        } else {
            const Features f = p_.feature == SnapFeature::Edge ? edgeFeatures(crop, mask)
                                                               : ridgeFeatures(crop, mask, w, nullptr);
            pix = bandDijkstra(f, mask, s, t, weightsOf(p_.weights));
        }
        if (pix.size() < 2) {
            out.fallback = true;
            out.reason = "no path inside the band";
            return out;
        }
        // Pixel path with exact endpoints.
        std::vector<cv::Point2d> path;
        path.reserve(pix.size());
        path.push_back(la);
        for (size_t i = 1; i + 1 < pix.size(); ++i) path.emplace_back(pix[i].x, pix[i].y);
        path.push_back(lb);
        for (const auto& q : path) out.deviation = std::max(out.deviation, distanceToSegment(q, la, lb));

        // Across-line profiles: support (is there an ink line?) and sub-pixel positions.
        cv::Mat smooth;
        cv::GaussianBlur(crop, smooth, cv::Size(0, 0), 0.7);
        const int n = static_cast<int>(path.size());
        std::vector<cv::Point2d> refined = path, leftSide = path, rightSide = path;
        int supported = 0, interior = 0;
        for (int i = 1; i + 1 < n; ++i) {
            cv::Point2d tan = path[std::min(i + 2, n - 1)] - path[std::max(i - 2, 0)];
            const double tl = std::sqrt(tan.dot(tan));
            if (tl < 1e-9) continue;
            tan *= 1.0 / tl;
            const cv::Point2d nL(tan.y, -tan.x);
            const Crossing c = crossLine(smooth, path[i], nL, w + 3.0);
            ++interior;
            if (c.ok && c.depth >= p_.minContrast) ++supported;
            if (!p_.subpixel || !c.ok || c.depth < 0.5 * p_.minContrast) continue;
            const double lim = w + 1.5;
            if (std::abs(c.centre) <= lim) refined[i] = leftSide[i] = rightSide[i] = path[i] + c.centre * nL;
            if (std::abs(c.left) <= lim) leftSide[i] = path[i] + c.left * nL;
            if (std::abs(c.right) <= lim) rightSide[i] = path[i] + c.right * nL;
        }
        out.support = interior > 0 ? static_cast<double>(supported) / interior : 1.0;
        // Light smoothing of the measured positions along the path; endpoints stay.
        auto smoothAlong = [n](std::vector<cv::Point2d>& pts) {
            std::vector<cv::Point2d> sm = pts;
            const double kw[5] = {1, 2, 3, 2, 1};
            for (int i = 1; i + 1 < n; ++i) {
                cv::Point2d acc(0, 0);
                double ws = 0;
                for (int k = -2; k <= 2; ++k) {
                    const int j = i + k;
                    if (j < 1 || j > n - 2) continue;
                    acc += kw[k + 2] * pts[j];
                    ws += kw[k + 2];
                }
                if (ws > 0) sm[i] = acc * (1.0 / ws);
            }
            pts = sm;
        };
        if (p_.subpixel) {
            smoothAlong(refined);
            smoothAlong(leftSide);
            smoothAlong(rightSide);
        }
        if (p_.side == SnapSide::Left) refined = leftSide;
        else if (p_.side == SnapSide::Right) refined = rightSide;
        if (out.deviation > p_.maxDeviation * r) {
            out.fallback = true;
            out.reason = cv::format("strays %.1f px from the chord (limit %.1f)", out.deviation, p_.maxDeviation * r);
            return out;
        }
        if (interior >= 3 && out.support < p_.minSupport) {
            out.fallback = true;
            out.reason = cv::format("no ink line along the segment (%.0f%% supported)", 100.0 * out.support);
            return out;
        }
        auto toImage = [&](const std::vector<cv::Point2d>& pts) {
            std::vector<cv::Point2d> img;
            img.reserve(pts.size());
            for (const auto& q : pts) img.push_back(q + o);
            img.front() = a;
            img.back() = b;
            return img;
        };
        out.path = toImage(refined);
        out.left = toImage(leftSide);
        out.right = toImage(rightSide);
        return out;
    }

private:
    std::vector<cv::Point> opencvPath(const cv::Mat& crop, cv::Point s, cv::Point t) const {
        cv::Mat crop8;
        crop.convertTo(crop8, CV_8U, 255.0);
        const Weights w = weightsOf(p_.weights);
        cv::segmentation::IntelligentScissorsMB tool;
        tool.setWeights(static_cast<float>(w.z), static_cast<float>(w.d), static_cast<float>(w.g));
        tool.setEdgeFeatureZeroCrossingParameters(2.0f);
        tool.applyImage(crop8);
        tool.buildMap(s);
        std::vector<cv::Point> contour;
        tool.getContour(t, contour, false);
        if (!contour.empty() && contour.front() != s) std::reverse(contour.begin(), contour.end());
        return contour;
    }

    SnapParams p_;
};

}  // namespace

cv::Ptr<Snapper> Snapper::create(const SnapParams& params) { return cv::makePtr<SnapperImpl>(params); }

// ---------------------------------------------------------------------------------------------
// Frames and outlines

std::vector<cv::Point2d> partOutline(const Rig& rig, int part, const std::vector<SegmentSnap>& segments,
                                     OutlineSide side, const Positions* xy) {
    const auto& pts = rig.parts().at(part).points;
    const auto& segs = rig.segments();
    CV_Assert(segments.size() == segs.size());
    std::map<std::pair<int, int>, int> index;
    for (int i = 0; i < static_cast<int>(segs.size()); ++i) index[std::minmax(segs[i].a, segs[i].b)] = i;
    // Which side of the walking direction is outside: walking a polygon that is clockwise on
    // screen (positive signedArea) the interior is on the right.
    bool outsideIsLeft = true;
    if (side != OutlineSide::Centre) {
        std::vector<cv::Point2d> poly;
        for (int p : pts) {
            if (xy) {
                poly.push_back(xy->at(p));
            } else {
                // The control points are the segment endpoints.
                for (const auto& [key, si] : index)
                    if (segs[si].a == p || segs[si].b == p) {
                        poly.push_back(segs[si].a == p ? segments[si].path.front() : segments[si].path.back());
                        break;
                    }
            }
        }
        outsideIsLeft = signedArea(poly) > 0;
        if (side == OutlineSide::Inner) outsideIsLeft = !outsideIsLeft;
    }
    std::vector<cv::Point2d> outline;
    const size_t k = pts.size();
    for (size_t i = 0; i < k; ++i) {
        const int a = pts[i], b = pts[(i + 1) % k];
        const int si = index.at(std::minmax(a, b));
        const SegmentSnap& sg = segments[si];
        const bool forward = segs[si].a == a;
        const std::vector<cv::Point2d>* path = &sg.path;
        if (side != OutlineSide::Centre) {
            // Left of the walking direction is the segment's left when walked forward.
            const bool wantLeft = outsideIsLeft == forward;
            const auto& chosen = wantLeft ? sg.left : sg.right;
            if (chosen.size() >= 2) path = &chosen;
        }
        // Each segment's last vertex is the next one's first: leave it out.
        if (forward)
            outline.insert(outline.end(), path->begin(), path->end() - 1);
        else
            outline.insert(outline.end(), path->rbegin(), path->rend() - 1);
    }
    return outline;
}

SnappedFrame snapFrame(const Snapper& snapper, const cv::Mat& grey, const Rig& rig, const Positions& xy,
                       OutlineSide side) {
    CV_Assert(static_cast<int>(xy.size()) == rig.numPoints());
    SnappedFrame f;
    for (const auto& s : rig.segments()) f.segments.push_back(snapper.snap(grey, xy[s.a], xy[s.b]));
    for (int p = 0; p < rig.numParts(); ++p) f.outlines.push_back(partOutline(rig, p, f.segments, side, &xy));
    return f;
}

std::map<int, SnappedFrame> snapFrames(const Snapper& snapper, const Rig& rig, const std::map<int, Positions>& positions,
                                       const std::function<cv::Mat(int)>& loadImage,
                                       const std::function<void(int, const SnappedFrame&, const cv::Mat&)>& perFrame,
                                       const ProgressFn& progress, OutlineSide side) {
    std::vector<int> frames;
    for (const auto& kv : positions) frames.push_back(kv.first);
    const int n = static_cast<int>(frames.size());
    std::vector<SnappedFrame> slots(n);
    std::vector<std::exception_ptr> errors(n);
    std::atomic<int> done{0};
    cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& range) {
        for (int i = range.start; i < range.end; ++i) {
            const int frame = frames[i];
            try {
                const cv::Mat image = loadImage(frame);
                slots[i] = snapFrame(snapper, snapGrey(image), rig, positions.at(frame), side);
                if (perFrame) perFrame(frame, slots[i], image);
            } catch (...) {
                errors[i] = std::current_exception();
            }
            const int d = ++done;
            if (progress) progress(d, n, "frame " + std::to_string(frame));
        }
    });
    for (const auto& e : errors)
        if (e) std::rethrow_exception(e);
    std::map<int, SnappedFrame> out;
    for (int i = 0; i < n; ++i) out.emplace(frames[i], std::move(slots[i]));
    return out;
}

// ---------------------------------------------------------------------------------------------
// Overlay (the mattes are in mattes.cpp)

cv::Mat snapOverlay(const cv::Mat& plate, const Rig& rig, const Positions& xy, const SnappedFrame& frame,
                    const std::string& title) {
    CV_Assert(plate.type() == CV_8UC3 && frame.segments.size() == rig.segments().size());
    cv::Mat canvas = plate.clone();
    const double w = styleLineWidth(canvas, {});
    for (int p = 0; p < rig.numParts(); ++p)
        drawPolyline(canvas, partPolygon(rig.parts()[p], xy), true, cv::Scalar(150, 150, 150), std::max(1.0, 0.5 * w));
    int fallbacks = 0;
    for (size_t i = 0; i < frame.segments.size(); ++i) {
        const auto& sg = frame.segments[i];
        const cv::Scalar colour = sg.fallback ? cv::Scalar(0, 0, 255) : partColour(rig.segments()[i].parts.front());
        drawPolyline(canvas, sg.path, false, colour, sg.fallback ? 1.5 * w : w);
        if (sg.fallback) {
            ++fallbacks;
            drawMarker(canvas, 0.5 * (sg.path.front() + sg.path.back()), Marker::Cross, colour, 4 * w, w);
        }
    }
    for (const auto& q : xy) drawMarker(canvas, q, Marker::Dot, cv::Scalar(255, 255, 255), 1.5 * w, w);
    drawTitle(canvas, title + cv::format("  |  %zu segments, %d fell back to the chord (red)", frame.segments.size(), fallbacks));
    return canvas;
}

}  // namespace ccap
}  // namespace cv

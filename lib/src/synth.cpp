// Synthetic cel-cartoon shots with exact ground truth (docs/synth.md).
//
// A character is a tree of bones. Each part is a closed polygon of control points: points in its
// bone's local frame, plus the two seam points of every joint it touches, which the parts on both
// sides of the joint share. The drawn line of each segment is a cubic Bezier through its two
// control points (tangents from the neighbouring points, plus a per-segment bulge), so the true
// contour is never the polygon edge. Every frame is a pure function of the parameters and the frame
// number, which keeps rendering deterministic under any threading.
#include <opencv2/ccap/synth.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <mutex>
#include <numeric>
#include <stdexcept>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/sequence.hpp>

#include "util/round.hpp"

namespace cv {
namespace ccap {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kShift = 4;  // fixed-point bits for OpenCV drawing
constexpr double kFix = 1 << kShift;

double rad(double deg) { return deg * kPi / 180.0; }
double clamp01(double x) { return std::min(1.0, std::max(0.0, x)); }
//! sin^2 bump, 0 outside [a, b], 1 in the middle.
double bump(double t, double a, double b) {
    if (t <= a || t >= b) return 0.0;
    const double s = std::sin(kPi * (t - a) / (b - a));
    return s * s;
}
using detail::round3;
cv::Point2d unit(cv::Point2d v) {
    const double n = std::hypot(v.x, v.y);
    return n > 1e-12 ? v * (1.0 / n) : cv::Point2d(1, 0);
}
double dist(cv::Point2d a, cv::Point2d b) { return std::hypot(a.x - b.x, a.y - b.y); }

// ----------------------------------------------------------------------------------------------
// Character definition (sizes in px at 540 lines, before characterScale)

struct BoneDef {
    std::string name;   //!< part name of the bone
    std::string joint;  //!< name of the joint at its origin (seam point names)
    int parent = -1;
    double attachU = 1.0, attachV = 0.0;  //!< origin in the parent frame: u fraction of its length, v px
    double length = 0;
    double rest = 0;           //!< angle relative to the parent (root: absolute), radians
    double jointHalfWidth = 0; //!< half the seam length at the origin
};

struct PointDef {
    bool seam = false;
    int bone = 0;
    double u = 0, v = 0;  //!< local: u fraction of the bone length, v px across
    int sign = 0;         //!< seam: -1 or +1
};

struct PartDef {
    std::string name;
    int bone = 0;
    std::vector<int> points;
    cv::Vec3b colour;
    double depth = 0;  //!< rest depth (larger is nearer the viewer)
};

enum class DetailKind { Eye, Mouth, Nose };
struct DetailDef {
    DetailKind kind;
    int part = 0;
    double u = 0, v = 0;      //!< u px along the bone, v px across
    double size = 0;          //!< px
};

struct Character {
    std::vector<BoneDef> bones;
    std::vector<PointDef> points;
    std::vector<std::string> names;
    std::vector<PartDef> parts;
    std::vector<DetailDef> details;
    double groundToRoot = 0;  //!< root height above the ground line at rest, px at 540
    double halfLength = 0;    //!< half the horizontal extent at rest (path margins)
    double height = 0;        //!< vertical extent at rest
};

class Builder {
public:
    Character c;

    int bone(const std::string& name, const std::string& joint, int parent, double au, double av, double length,
             double restDeg, double halfWidth) {
        BoneDef b;
        b.name = name;
        b.joint = joint;
        b.parent = parent;
        b.attachU = au;
        b.attachV = av;
        b.length = length;
        b.rest = rad(restDeg);
        b.jointHalfWidth = halfWidth;
        c.bones.push_back(b);
        return static_cast<int>(c.bones.size()) - 1;
    }
    int local(const std::string& part, int bone, double u, double v) {
        PointDef p;
        p.bone = bone;
        p.u = u;
        p.v = v;
        c.points.push_back(p);
        c.names.push_back(part + "_" + std::to_string(counter_[part]++));
        return static_cast<int>(c.points.size()) - 1;
    }
    //! Local point given in px along the bone.
    int localPx(const std::string& part, int bone, double upx, double v) {
        return local(part, bone, upx / c.bones[bone].length, v);
    }
    int seam(int bone, int sign) {
        const auto key = std::make_pair(bone, sign);
        auto it = seams_.find(key);
        if (it != seams_.end()) return it->second;
        PointDef p;
        p.seam = true;
        p.bone = bone;
        p.sign = sign;
        c.points.push_back(p);
        c.names.push_back(c.bones[bone].joint + (sign < 0 ? "_a" : "_b"));
        const int idx = static_cast<int>(c.points.size()) - 1;
        seams_[key] = idx;
        return idx;
    }
    void part(const std::string& name, int bone, std::vector<int> pts, cv::Vec3b colour, double depth) {
        PartDef p;
        p.name = name;
        p.bone = bone;
        p.points = std::move(pts);
        p.colour = colour;
        p.depth = depth;
        c.parts.push_back(p);
    }
    int partIndex(const std::string& name) const {
        for (size_t i = 0; i < c.parts.size(); ++i)
            if (c.parts[i].name == name) return static_cast<int>(i);
        return -1;
    }

    /** Outline of a limb: proximal seam P-, the -v side, the distal seam (or the end cap, given as
    (u px, v px) from the -v side round to the +v side), the +v side, proximal seam P+. */
    std::vector<int> limb(const std::string& part, int b, int child, double w0, double w1, int nSide,
                          const std::vector<cv::Point2d>& cap) {
        std::vector<int> pts{seam(b, -1)};
        std::vector<double> us, ws;
        for (int k = 0; k < nSide; ++k) {
            const double u = 0.22 + 0.56 * (k + 0.5) / nSide;
            us.push_back(u);
            ws.push_back((w0 + (w1 - w0) * u) * (1.0 + 0.1 * std::sin(kPi * u)));
        }
        for (int k = 0; k < nSide; ++k) pts.push_back(local(part, b, us[k], -ws[k]));
        if (child >= 0) {
            pts.push_back(seam(child, -1));
            pts.push_back(seam(child, +1));
        } else {
            for (const auto& q : cap) pts.push_back(localPx(part, b, q.x, q.y));
        }
        for (int k = nSide - 1; k >= 0; --k) pts.push_back(local(part, b, us[k], ws[k]));
        pts.push_back(seam(b, +1));
        return pts;
    }

private:
    std::map<std::pair<int, int>, int> seams_;
    std::map<std::string, int> counter_;
};

//! @p n points picked evenly (ends included) from a dense outline.
std::vector<cv::Point2d> pick(const std::vector<cv::Point2d>& dense, int n) {
    if (n >= static_cast<int>(dense.size())) return dense;
    std::vector<cv::Point2d> out;
    for (int i = 0; i < n; ++i) {
        const double t = n == 1 ? 0.5 : static_cast<double>(i) / (n - 1);
        out.push_back(dense[static_cast<size_t>(std::lround(t * (static_cast<double>(dense.size()) - 1)))]);
    }
    return out;
}

//! Round mitten cap at the end of a bone of length L: from the -v side round the tip to +v.
std::vector<cv::Point2d> mittenCap(double L, double r, int n) {
    std::vector<cv::Point2d> out;
    const double c = L + 0.45 * r;
    for (int i = 0; i < n; ++i) {
        const double g = rad(-105.0 + 210.0 * (n == 1 ? 0.5 : static_cast<double>(i) / (n - 1)));
        out.emplace_back(c + r * std::cos(g), r * std::sin(g));
    }
    return out;
}

struct Palette {
    cv::Vec3b skin, shirt, pants, fur;
};

Palette pickPalette(cv::RNG& rng) {
    static const cv::Vec3b shirts[] = {{60, 60, 215}, {200, 125, 50}, {70, 170, 60}, {50, 195, 240}, {160, 80, 150}};
    static const cv::Vec3b pants[] = {{140, 75, 40}, {50, 85, 125}, {110, 50, 105}, {90, 90, 90}};
    static const cv::Vec3b skins[] = {{165, 205, 250}, {120, 165, 215}, {95, 130, 175}};
    static const cv::Vec3b furs[] = {{40, 130, 230}, {55, 95, 150}, {150, 150, 155}, {70, 175, 215}};
    Palette p;
    p.shirt = shirts[rng.uniform(0, 5)];
    p.pants = pants[rng.uniform(0, 4)];
    p.skin = skins[rng.uniform(0, 3)];
    p.fur = furs[rng.uniform(0, 4)];
    return p;
}

cv::Vec3b shade(cv::Vec3b c, double f) {
    return {cv::saturate_cast<uchar>(c[0] * f), cv::saturate_cast<uchar>(c[1] * f), cv::saturate_cast<uchar>(c[2] * f)};
}

struct DetailLevels {
    int limbSide, cap, head, torsoSide, torsoTop, foot;
};
DetailLevels detailLevels(int detail) {
    switch (detail) {
        case 0: return {1, 3, 5, 1, 0, 3};
        case 1: return {1, 5, 7, 2, 1, 5};
        case 2: return {2, 7, 11, 3, 1, 7};
        default: return {3, 9, 15, 4, 2, 9};
    }
}

//! The human's bones (facing right; the torso points up, so +v of the torso is screen right).
struct HumanBones {
    int torso, head, rUp, rLo, lUp, lLo, rTh, rSh, lTh, lSh;
};

HumanBones humanBones(Builder& b) {
    HumanBones h{};
    h.torso = b.bone("torso", "root", -1, 0, 0, 92, -90, 0);
    h.head = b.bone("head", "neck", h.torso, 1.0, 0, 80, 0, 12);
    h.rUp = b.bone("r_upper_arm", "r_shoulder", h.torso, 0.86, 34, 60, 160, 11);
    h.rLo = b.bone("r_forearm", "r_elbow", h.rUp, 1, 0, 56, -10, 9);
    h.lUp = b.bone("l_upper_arm", "l_shoulder", h.torso, 0.86, -34, 60, -160, 11);
    h.lLo = b.bone("l_forearm", "l_elbow", h.lUp, 1, 0, 56, -10, 9);
    h.rTh = b.bone("r_thigh", "r_hip", h.torso, 0, 19, 68, 180, 13);
    h.rSh = b.bone("r_shin", "r_knee", h.rTh, 1, 0, 64, 5, 11);
    h.lTh = b.bone("l_thigh", "l_hip", h.torso, 0, -19, 68, 180, 13);
    h.lSh = b.bone("l_shin", "l_knee", h.lTh, 1, 0, 64, 5, 11);
    return h;
}

//! The torso's outline, clockwise on screen from the neck, through the seams of the head and the limbs.
void addHumanTorso(Builder& b, const HumanBones& h, const DetailLevels& d, const Palette& pal) {
    const int torso = h.torso, head = h.head, rUp = h.rUp, lUp = h.lUp, rTh = h.rTh, lTh = h.lTh;
    std::vector<int> t{b.seam(head, -1), b.seam(head, +1)};
    auto topPts = [&](int sgn) {
        std::vector<int> out;
        for (int k = 0; k < d.torsoTop; ++k) {
            const double f = (k + 1.0) / (d.torsoTop + 1.0);
            out.push_back(b.local("torso", torso, 1.0 - 0.09 * f, sgn * (14 + 20 * f)));
        }
        return out;
    };
    auto sidePts = [&](int sgn) {
        std::vector<int> out;
        for (int k = 0; k < d.torsoSide; ++k) {
            const double u = 0.68 - 0.52 * (k + 0.5) / d.torsoSide;
            out.push_back(b.local("torso", torso, u, sgn * (34 + 4 * std::sin(kPi * u))));
        }
        return out;
    };
    for (int p : topPts(+1)) t.push_back(p);
    t.push_back(b.seam(rUp, -1));
    t.push_back(b.seam(rUp, +1));
    for (int p : sidePts(+1)) t.push_back(p);
    t.push_back(b.seam(rTh, -1));
    t.push_back(b.seam(rTh, +1));
    t.push_back(b.seam(lTh, -1));
    t.push_back(b.seam(lTh, +1));
    {
        auto s = sidePts(-1);
        std::reverse(s.begin(), s.end());
        t.insert(t.end(), s.begin(), s.end());
    }
    t.push_back(b.seam(lUp, -1));
    t.push_back(b.seam(lUp, +1));
    {
        auto s = topPts(-1);
        std::reverse(s.begin(), s.end());
        t.insert(t.end(), s.begin(), s.end());
    }
    b.part("torso", torso, t, pal.shirt, 0.0);
}

//! The head: an ellipse over the neck seam, from the -v (back) side over the top to the +v (face) side; eyes, mouth.
void addHumanHead(Builder& b, const HumanBones& h, const DetailLevels& d, const Palette& pal) {
    const int head = h.head;
    std::vector<int> outline{b.seam(head, -1)};
    const double L = 80, uc = 0.52 * L, au = 0.47 * L, av = 34, delta = 0.62;
    for (int k = 0; k < d.head; ++k) {
        const double psi = -(kPi - delta) + 2.0 * (kPi - delta) * k / (d.head - 1);
        double v = av * std::sin(psi);
        if (v > 0 && std::abs(psi) > 1.9) v += 3;  // chin on the face side
        outline.push_back(b.localPx("head", head, uc + au * std::cos(psi), v));
    }
    outline.push_back(b.seam(head, +1));
    b.part("head", head, outline, pal.skin, 0.5);
    b.c.details.push_back({DetailKind::Eye, 1, 46, 9, 7.5});
    b.c.details.push_back({DetailKind::Eye, 1, 46, 27, 6.5});
    b.c.details.push_back({DetailKind::Mouth, 1, 24, 18, 10});
}

//! Arms with mitten hands and legs with feet; the far side's (l_) shaded and behind the torso.
void addHumanLimbs(Builder& b, const HumanBones& h, const DetailLevels& d, const Palette& pal) {
    const int rUp = h.rUp, rLo = h.rLo, lUp = h.lUp, lLo = h.lLo, rTh = h.rTh, rSh = h.rSh, lTh = h.lTh, lSh = h.lSh;
    const auto hand = mittenCap(56, 12, d.cap);
    // Foot: from the shin's -v side (front, toes when facing right) round the sole to the heel.
    std::vector<cv::Point2d> footDense{{62, -16}, {63, -24}, {65, -32}, {70, -37}, {76, -36},
                                       {78, -20}, {78, -4},  {77, 10},  {70, 15}};
    const auto foot = pick(footDense, d.foot);
    const cv::Vec3b farShade = shade(pal.shirt, 0.8), farSkin = shade(pal.skin, 0.82), farPants = shade(pal.pants, 0.8);
    b.part("r_upper_arm", rUp, b.limb("r_upper_arm", rUp, rLo, 11, 9, d.limbSide, {}), pal.shirt, 2.0);
    b.part("r_forearm", rLo, b.limb("r_forearm", rLo, -1, 9, 8, d.limbSide, hand), pal.skin, 2.1);
    b.part("l_upper_arm", lUp, b.limb("l_upper_arm", lUp, lLo, 11, 9, d.limbSide, {}), farShade, -2.0);
    b.part("l_forearm", lLo, b.limb("l_forearm", lLo, -1, 9, 8, d.limbSide, hand), farSkin, -1.9);
    b.part("r_thigh", rTh, b.limb("r_thigh", rTh, rSh, 13, 11, d.limbSide, {}), pal.pants, 1.0);
    b.part("r_shin", rSh, b.limb("r_shin", rSh, -1, 11, 9, d.limbSide, foot), pal.pants, 1.1);
    b.part("l_thigh", lTh, b.limb("l_thigh", lTh, lSh, 13, 11, d.limbSide, {}), farPants, -1.0);
    b.part("l_shin", lSh, b.limb("l_shin", lSh, -1, 11, 9, d.limbSide, foot), farPants, -0.9);
}

Character buildHuman(int detail, const Palette& pal) {
    const DetailLevels d = detailLevels(detail);
    Builder b;
    const HumanBones h = humanBones(b);
    addHumanTorso(b, h, d, pal);
    addHumanHead(b, h, d, pal);
    addHumanLimbs(b, h, d, pal);
    // Parts in file order: torso first so that joint points take their curvature neighbours from it.
    Character c = b.c;
    c.groundToRoot = 68 + 64 + 14;
    c.halfLength = 60;
    c.height = 68 + 64 + 14 + 92 + 80;
    return c;
}

Character buildQuadruped(int detail, const Palette& pal) {
    const DetailLevels d = detailLevels(detail);
    Builder b;
    // Body points right from the rump; +v is down.
    const int body = b.bone("body", "root", -1, 0, 0, 150, 0, 0);
    const int head = b.bone("head", "neck", body, 0.96, -22, 62, -35, 13);
    const int tail = b.bone("tail", "tail_base", body, 0.0, -17, 58, 210, 7);
    const int nfU = b.bone("nf_upper_leg", "nf_shoulder", body, 0.72, 31, 42, 90, 10);
    const int nfL = b.bone("nf_lower_leg", "nf_knee", nfU, 1, 0, 40, 0, 8);
    const int ffU = b.bone("ff_upper_leg", "ff_shoulder", body, 0.88, 30, 42, 90, 10);
    const int ffL = b.bone("ff_lower_leg", "ff_knee", ffU, 1, 0, 40, 0, 8);
    const int nhU = b.bone("nh_upper_leg", "nh_hip", body, 0.29, 31, 44, 90, 11);
    const int nhL = b.bone("nh_lower_leg", "nh_hock", nhU, 1, 0, 40, 0, 8);
    const int fhU = b.bone("fh_upper_leg", "fh_hip", body, 0.13, 30, 44, 90, 11);
    const int fhL = b.bone("fh_lower_leg", "fh_hock", fhU, 1, 0, 40, 0, 8);

    std::vector<int> t{b.seam(tail, -1), b.seam(tail, +1)};
    const int nTop = d.torsoSide + 1;
    for (int k = 0; k < nTop; ++k) {
        const double u = 0.18 + 0.66 * (k + 0.5) / nTop;
        t.push_back(b.local("body", body, u, -(33 + 4 * std::sin(kPi * u))));
    }
    t.push_back(b.seam(head, -1));
    t.push_back(b.seam(head, +1));
    t.push_back(b.local("body", body, 1.05, 4));
    if (d.torsoSide >= 2) t.push_back(b.local("body", body, 1.01, 22));
    t.push_back(b.seam(ffU, -1));
    t.push_back(b.seam(ffU, +1));
    t.push_back(b.seam(nfU, -1));
    t.push_back(b.seam(nfU, +1));
    for (int k = 0; k < d.torsoSide; ++k) {
        const double u = 0.62 - 0.24 * (k + 0.5) / d.torsoSide;
        t.push_back(b.local("body", body, u, 35 + 2 * std::sin(kPi * u)));
    }
    t.push_back(b.seam(nhU, -1));
    t.push_back(b.seam(nhU, +1));
    t.push_back(b.seam(fhU, -1));
    t.push_back(b.seam(fhU, +1));
    t.push_back(b.local("body", body, -0.05, 20));
    if (d.torsoSide >= 2) t.push_back(b.local("body", body, -0.07, 2));
    b.part("body", body, t, pal.fur, 0.0);

    {
        // Skull, one ear, snout; from the -v side (top of the neck) to the +v side (throat).
        std::vector<cv::Point2d> dense{{12, -21}, {18, -25}, {22, -30}, {30, -45}, {36, -30}, {44, -24},
                                       {54, -20}, {64, -13}, {72, -5},  {73, 4},   {66, 10}, {54, 15},
                                       {42, 19},  {30, 21}};
        const int n = std::min(static_cast<int>(dense.size()), d.head + 3);
        std::vector<int> h{b.seam(head, -1)};
        // Keep the ear tip (index 3) at every level: it is what makes the silhouette read as a head.
        std::vector<cv::Point2d> chosen = pick(dense, n);
        if (std::find(chosen.begin(), chosen.end(), dense[3]) == chosen.end()) {
            chosen[1] = dense[3];
        }
        for (const auto& q : chosen) h.push_back(b.localPx("head", head, q.x, q.y));
        h.push_back(b.seam(head, +1));
        b.part("head", head, h, pal.fur, 0.5);
        b.c.details.push_back({DetailKind::Eye, 1, 50, -7, 5.5});
        b.c.details.push_back({DetailKind::Nose, 1, 71, -1, 4.5});
    }
    b.part("tail", tail, b.limb("tail", tail, -1, 7, 3, d.limbSide, {{61, 0}}), shade(pal.fur, 0.9), -1.0);
    const auto paw = mittenCap(40, 8, std::max(3, d.cap - 2));
    const cv::Vec3b farFur = shade(pal.fur, 0.78);
    b.part("nf_upper_leg", nfU, b.limb("nf_upper_leg", nfU, nfL, 10, 8, d.limbSide, {}), pal.fur, 1.0);
    b.part("nf_lower_leg", nfL, b.limb("nf_lower_leg", nfL, -1, 8, 6, d.limbSide, paw), pal.fur, 1.1);
    b.part("ff_upper_leg", ffU, b.limb("ff_upper_leg", ffU, ffL, 10, 8, d.limbSide, {}), farFur, -2.0);
    b.part("ff_lower_leg", ffL, b.limb("ff_lower_leg", ffL, -1, 8, 6, d.limbSide, paw), farFur, -1.9);
    b.part("nh_upper_leg", nhU, b.limb("nh_upper_leg", nhU, nhL, 11, 8, d.limbSide, {}), pal.fur, 1.0);
    b.part("nh_lower_leg", nhL, b.limb("nh_lower_leg", nhL, -1, 8, 6, d.limbSide, paw), pal.fur, 1.1);
    b.part("fh_upper_leg", fhU, b.limb("fh_upper_leg", fhU, fhL, 11, 8, d.limbSide, {}), farFur, -2.0);
    b.part("fh_lower_leg", fhL, b.limb("fh_lower_leg", fhL, -1, 8, 6, d.limbSide, paw), farFur, -1.9);
    Character c = b.c;
    c.groundToRoot = 33 + 84 + 8;
    c.halfLength = 110;
    c.height = 33 + 84 + 8 + 33 + 60;
    return c;
}

// ----------------------------------------------------------------------------------------------
// Poses and motion

struct Pose {
    cv::Point2d root;             //!< image position of the root bone's origin (facing right)
    std::vector<double> rel;      //!< per bone: angle relative to the parent (root: absolute)
    std::vector<double> stretch;  //!< per bone: length factor (width is divided by its square root)
    double squash = 1.0;          //!< scale along squashAxis (1/squash across it)
    double squashAxis = kPi / 2;
    cv::Point2d squashCentre;
    std::vector<double> depth;    //!< per part
};

struct MotionSpec {
    std::string kind;
    double phase = 0;     //!< cycle phase at frame 0
    bool facingLeft = false;
    double travel = 0;    //!< px from the first to the last frame (before mirroring)
    double startX = 0;
    double groundY = 0;
    double lean = 0;      //!< random variation of poses
    double armAmp = 1, legAmp = 1;
};

struct Bones {
    std::vector<cv::Point2d> origin;
    std::vector<double> angle, length, wscale;
    cv::Point2d dir(int b) const { return {std::cos(angle[b]), std::sin(angle[b])}; }
    cv::Point2d perp(int b) const { return {-std::sin(angle[b]), std::cos(angle[b])}; }
    cv::Point2d local(int b, double u, double v) const { return origin[b] + dir(b) * (u * length[b]) + perp(b) * (v * wscale[b]); }
};

//! Maps image coordinates into a supersampled ROI canvas, in OpenCV fixed point.
struct Canvas {
    cv::Rect roi;
    int ss = 1;
    cv::Point fix(cv::Point2d p) const {
        const double x = (p.x - roi.x + 0.5) * ss - 0.5, y = (p.y - roi.y + 0.5) * ss - 0.5;
        return {static_cast<int>(std::lround(x * kFix)), static_cast<int>(std::lround(y * kFix))};
    }
    int fixLen(double px) const { return std::max(1, static_cast<int>(std::lround(px * ss * kFix))); }
};

}  // namespace

// ----------------------------------------------------------------------------------------------
// Parameters and presets

std::vector<std::string> synthPresetNames() {
    return {"easy", "fast", "occlusion", "clutter", "noisy", "nonhuman", "large", "sample"};
}

SynthParams synthPreset(const std::string& name) {
    SynthParams p;
    p.preset = name;
    if (name == "easy") {
        p.motion = "walk";
        p.speed = 0.7;
    } else if (name == "fast") {
        p.motion = "jump";
        p.speed = 0.9;
    } else if (name == "occlusion") {
        p.motion = "dance";
        p.speed = 1.0;
    } else if (name == "clutter") {
        p.motion = "walk";
        p.clutter = 1.0;
    } else if (name == "noisy") {
        p.motion = "walk";
        p.clutter = 0.25;
        p.grain = 7.0;
        p.blur = 0.8;
        p.paperTint = 0.6;
        p.jpegQuality = 40;
    } else if (name == "nonhuman") {
        p.character = "quadruped";
        p.motion = "gallop";
        p.clutter = 0.2;
    } else if (name == "large") {
        p.motion = "walk";
        p.detail = 2;
    } else if (name == "sample") {
        p.motion = "walk";
        p.speed = 1.1;
        p.clutter = 0.35;
        p.paperTint = 0.3;
    } else {
        std::string all;
        for (const auto& n : synthPresetNames()) all += (all.empty() ? "" : ", ") + n;
        throw InputError("synth", "preset", "unknown preset '" + name + "' (one of: " + all + ")");
    }
    return p;
}

void validateSynthParams(const SynthParams& p) {
    const std::string f = "synth";
    require(p.width >= 64 && p.width <= 16384, f, "width", "must be 64..16384");
    require(p.height >= 64 && p.height <= 16384, f, "height", "must be 64..16384");
    require(p.frames >= 2 && p.frames <= 2000, f, "frames", "must be 2..2000");
    require(p.character == "human" || p.character == "quadruped", f, "character",
            "is '" + p.character + "'; expected human or quadruped");
    static const std::vector<std::string> humanMotions{"auto", "walk", "jump", "dance"};
    static const std::vector<std::string> quadMotions{"auto", "gallop"};
    const auto& allowed = p.character == "human" ? humanMotions : quadMotions;
    require(std::find(allowed.begin(), allowed.end(), p.motion) != allowed.end(), f, "motion",
            "'" + p.motion + "' is not a motion of the " + p.character + " (human: walk, jump, dance; quadruped: gallop)");
    require(p.speed > 0 && p.speed <= 4, f, "speed", "must be in (0, 4]");
    require(p.detail >= 0 && p.detail <= 3, f, "detail", "must be 0..3");
    require(p.characterScale >= 0.3 && p.characterScale <= 1.5, f, "characterScale", "must be 0.3..1.5");
    require(p.clutter >= 0 && p.clutter <= 1, f, "clutter", "must be 0..1");
    require(p.grain >= 0 && p.grain <= 64, f, "grain", "must be 0..64");
    require(p.blur >= 0 && p.blur <= 10, f, "blur", "must be 0..10");
    require(p.paperTint >= 0 && p.paperTint <= 1, f, "paperTint", "must be 0..1");
    require(p.jpegQuality >= 0 && p.jpegQuality <= 100, f, "jpegQuality", "must be 0 (off) or 1..100");
    require(p.inkWidth >= 0 && p.inkWidth <= 64, f, "inkWidth", "must be 0 (auto) or up to 64 px");
    require(p.bulge >= 0 && p.bulge <= 3, f, "bulge", "must be 0..3");
    require(p.squash >= 0 && p.squash <= 3, f, "squash", "must be 0..3");
    require(p.shading >= 0 && p.shading <= 1, f, "shading", "must be 0..1");
    const int last = p.firstFrame + p.frames - 1;
    if (!p.keys.empty()) {
        require(p.keys.size() >= 2, f, "keys", "needs at least the first and the last frame");
        require(p.keys.front() == p.firstFrame && p.keys.back() == last, f, "keys",
                "must start at the first frame " + std::to_string(p.firstFrame) + " and end at the last " +
                    std::to_string(last));
        for (size_t i = 1; i < p.keys.size(); ++i)
            require(p.keys[i] > p.keys[i - 1], f, "keys", "must be strictly increasing");
    }
}

Json synthParamsToJson(const SynthParams& p) {
    return Json{{"preset", p.preset},
                {"width", p.width},
                {"height", p.height},
                {"frames", p.frames},
                {"firstFrame", p.firstFrame},
                {"seed", p.seed},
                {"character", p.character},
                {"motion", p.motion},
                {"speed", p.speed},
                {"keys", p.keys},
                {"middleKey", p.middleKey},
                {"detail", p.detail},
                {"characterScale", p.characterScale},
                {"clutter", p.clutter},
                {"grain", p.grain},
                {"blur", p.blur},
                {"paperTint", p.paperTint},
                {"jpegQuality", p.jpegQuality},
                {"inkWidth", p.inkWidth},
                {"bulge", p.bulge},
                {"squash", p.squash},
                {"shading", p.shading}};
}

SynthParams synthParamsFromJson(const Json& j) {
    SynthParams p;
    p.preset = j.value("preset", p.preset);
    p.width = j.value("width", p.width);
    p.height = j.value("height", p.height);
    p.frames = j.value("frames", p.frames);
    p.firstFrame = j.value("firstFrame", p.firstFrame);
    p.seed = j.value("seed", p.seed);
    p.character = j.value("character", p.character);
    p.motion = j.value("motion", p.motion);
    p.speed = j.value("speed", p.speed);
    p.keys = j.value("keys", p.keys);
    p.middleKey = j.value("middleKey", p.middleKey);
    p.detail = j.value("detail", p.detail);
    p.characterScale = j.value("characterScale", p.characterScale);
    p.clutter = j.value("clutter", p.clutter);
    p.grain = j.value("grain", p.grain);
    p.blur = j.value("blur", p.blur);
    p.paperTint = j.value("paperTint", p.paperTint);
    p.jpegQuality = j.value("jpegQuality", p.jpegQuality);
    p.inkWidth = j.value("inkWidth", p.inkWidth);
    p.bulge = j.value("bulge", p.bulge);
    p.squash = j.value("squash", p.squash);
    p.shading = j.value("shading", p.shading);
    return p;
}

// ----------------------------------------------------------------------------------------------
// The scene

struct SynthScene::Impl {
    SynthParams params;
    Character ch;
    Rig rig;
    MotionSpec motion;
    double k = 1;            //!< px per definition unit
    double inkBase = 3;      //!< widest ink line, px
    double amp = 1;
    std::vector<double> bulgeFrac;   //!< per segment, of the chord length
    std::vector<double> inkWidth;    //!< per segment, px
    std::vector<std::vector<int>> incident;  //!< per point: segments touching it
    std::vector<std::vector<std::pair<int, bool>>> partEdges;  //!< per part: (segment, reversed) in polygon order
    cv::Mat background;
    uint64_t backgroundSeed = 0;
    mutable std::once_flag backgroundOnce;
    std::vector<int> keys;

    struct Geometry {
        Positions points;
        Bones bones;
        Pose pose;
        std::vector<std::array<cv::Point2d, 4>> bezier;
        std::vector<std::vector<cv::Point2d>> curves;
        std::vector<int> drawOrder;
    };

    explicit Impl(const SynthParams& p);
    Pose pose(double f) const;
    //! What every motion's pose reads: the frame, its share of the shot, the pace, the root's path.
    struct PoseTime {
        double f = 0, tau = 0, speed = 1, squash = 0, hipY = 0, x = 0, swing = 1;
        int frames = 1;
    };
    size_t boneIndex(const char* name) const;
    size_t partIndex(const char* name) const;
    //! The bone turned by @p deltaDeg times the motion's amplitude.
    void turnBone(Pose& ps, const char* name, double deltaDeg) const;
    void walkPose(Pose& ps, const PoseTime& pt) const;
    void jumpPose(Pose& ps, const PoseTime& pt) const;
    void dancePose(Pose& ps, const PoseTime& pt) const;
    void gallopPose(Pose& ps, const PoseTime& pt) const;
    Bones evalBones(const Pose& pose) const;
    cv::Point2d toImage(const Pose& pose, cv::Point2d p) const;
    Positions pointsOf(const Pose& pose, const Bones& bones) const;
    Geometry geometry(int frame) const;
    void curvesOf(Geometry& g) const;
    std::vector<cv::Point2d> contour(const Geometry& g, int part) const;
    cv::Mat renderFrame(int frame, GroundTruthFrame* truth) const;
    // The steps of renderFrame.
    cv::Rect characterRegion(const Geometry& g) const;
    void paintCharacter(cv::Mat& out, const Geometry& g, const std::vector<std::vector<cv::Point2d>>& contours,
                        cv::Rect roi) const;
    void paintShadow(cv::Mat& colour, const Canvas& cvs, const std::vector<cv::Point2d>& contour,
                     const cv::Vec3b& fill) const;
    void paintDetails(cv::Mat& colour, const Canvas& cvs, const Geometry& g, int part) const;
    GroundTruthFrame truthOf(int frame, const Geometry& g, const std::vector<std::vector<cv::Point2d>>& contours) const;
    std::vector<std::string> visibility(const Geometry& g, const std::vector<std::vector<cv::Point2d>>& contours) const;
    void paintBackground(cv::RNG& rng);
    void addPaintTexture(cv::RNG& rng);  // the last step of paintBackground
    void indexSegments();                 // incident, partEdges
    void dampUntilValid();                // amp, lowered until every frame's polygons are valid
    //! Painted on first use: positions-only users (tests, statistics) never pay for it.
    const cv::Mat& backgroundImage() const {
        std::call_once(backgroundOnce, [this]() {
            cv::RNG bgRng(backgroundSeed);
            const_cast<Impl*>(this)->paintBackground(bgRng);
        });
        return background;
    }
    void degrade(cv::Mat& img, int frame) const;
};

namespace {

uint64_t mix64(uint64_t x) {
    x += 0x9E3779B97F4A7C15ull;
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
    return x ^ (x >> 31);
}

}  // namespace

SynthScene::Impl::Impl(const SynthParams& p) : params(p) {
    validateSynthParams(p);
    if (params.motion == "auto") params.motion = params.character == "human" ? "walk" : "gallop";
    cv::RNG rng(mix64(p.seed));
    const Palette pal = pickPalette(rng);
    ch = params.character == "human" ? buildHuman(p.detail, pal) : buildQuadruped(p.detail, pal);
    std::vector<Part> parts;
    for (const auto& pd : ch.parts) parts.push_back({pd.name, pd.points});
    rig = Rig(ch.names, parts, "synth");

    const double s = p.height / 540.0;
    k = s * 0.85 * p.characterScale;
    inkBase = p.inkWidth > 0 ? p.inkWidth : 3.0 * s;

    // Keys.
    const int last = p.firstFrame + p.frames - 1;
    if (!p.keys.empty()) {
        keys = p.keys;
    } else {
        keys = {p.firstFrame};
        if (p.middleKey && p.frames >= 3) keys.push_back(p.firstFrame + (p.frames - 1) / 2);
        keys.push_back(last);
    }

    // Motion layout: travel across the frame, centred, facing the way it goes.
    motion.kind = params.motion;
    motion.phase = rng.uniform(0.0, 2 * kPi);
    motion.facingLeft = rng.uniform(0, 2) == 1;
    motion.lean = rng.uniform(-1.0, 1.0);
    motion.armAmp = rng.uniform(0.85, 1.15);
    motion.legAmp = rng.uniform(0.85, 1.15);
    double perFrame = 0;
    if (motion.kind == "walk") perFrame = 13;
    else if (motion.kind == "jump") perFrame = 18;
    else if (motion.kind == "dance") perFrame = 9;
    else perFrame = 17;
    const double maxTravel = std::max(0.0, p.width - 2.0 * (ch.halfLength * k + 0.06 * p.width));
    motion.travel = std::min(perFrame * k * p.speed * (p.frames - 1), maxTravel);
    motion.startX = 0.5 * (p.width - motion.travel);
    if (params.character == "quadruped") motion.startX -= 75 * k;  // root is the rump
    motion.groundY = p.height * 0.9;

    indexSegments();
    // Per-segment bulge and ink width, fixed for the shot. Outline segments bulge outwards.
    const auto& segs = rig.segments();
    amp = 1.0;
    const Pose restPose = pose(0);
    const Bones restBones = evalBones(restPose);
    const Positions rest = pointsOf(restPose, restBones);
    bulgeFrac.resize(segs.size());
    inkWidth.resize(segs.size());
    for (size_t i = 0; i < segs.size(); ++i) {
        const auto& sg = segs[i];
        const bool seamSeg = sg.parts.size() > 1;
        double frac = seamSeg ? rng.uniform(-0.06, 0.06) : rng.uniform(0.05, 0.14);
        if (!seamSeg) {
            const auto poly = partPolygon(rig.parts()[static_cast<size_t>(sg.parts[0])], rest);
            const cv::Point2d c = vertexMean(poly);
            const cv::Point2d a = rest[static_cast<size_t>(sg.a)], b = rest[static_cast<size_t>(sg.b)];
            const cv::Point2d n = unit(cv::Point2d(-(b - a).y, (b - a).x));
            if (n.dot((a + b) * 0.5 - c) < 0) frac = -frac;
        }
        bulgeFrac[i] = frac * p.bulge;
        inkWidth[i] = inkBase * rng.uniform(0.85, 1.12) * (seamSeg ? 0.8 : 1.0);
    }

    const uint64_t lo = rng.next();
    const uint64_t hi = rng.next();
    backgroundSeed = mix64(lo ^ (hi << 32));

    dampUntilValid();
}

void SynthScene::Impl::indexSegments() {
    const auto& segs = rig.segments();
    incident.assign(static_cast<size_t>(rig.numPoints()), {});
    for (size_t i = 0; i < segs.size(); ++i) {
        incident[static_cast<size_t>(segs[i].a)].push_back(static_cast<int>(i));
        incident[static_cast<size_t>(segs[i].b)].push_back(static_cast<int>(i));
    }
    std::map<std::pair<int, int>, int> segIndex;
    for (size_t i = 0; i < segs.size(); ++i)
        segIndex[{std::min(segs[i].a, segs[i].b), std::max(segs[i].a, segs[i].b)}] = static_cast<int>(i);
    partEdges.resize(ch.parts.size());
    for (size_t pi = 0; pi < ch.parts.size(); ++pi) {
        const auto& pts = ch.parts[pi].points;
        for (size_t j = 0; j < pts.size(); ++j) {
            const int a = pts[j], b = pts[(j + 1) % pts.size()];
            const int si = segIndex.at({std::min(a, b), std::max(a, b)});
            partEdges[pi].push_back({si, segs[static_cast<size_t>(si)].a != a});
        }
    }
}

void SynthScene::Impl::dampUntilValid() {
    // Damp the motion until every part polygon is valid on every frame.
    for (int attempt = 0;; ++attempt) {
        bool ok = true;
        std::string why;
        for (int f = 0; f < params.frames && ok; ++f) {
            const Pose ps = pose(f);
            const Positions xy = pointsOf(ps, evalBones(ps));
            try {
                rig.validatePositions(xy, "synth", "frame " + std::to_string(params.firstFrame + f));
            } catch (const InputError& e) {
                ok = false;
                why = e.what();
            }
        }
        if (ok) break;
        if (attempt >= 8) throw std::runtime_error("synth: cannot make a valid pose: " + why);
        amp *= 0.8;
    }
}

size_t SynthScene::Impl::boneIndex(const char* name) const {
    for (size_t b = 0; b < ch.bones.size(); ++b)
        if (ch.bones[b].name == name) return b;
    throw std::logic_error(std::string("synth: no bone ") + name);
}

size_t SynthScene::Impl::partIndex(const char* name) const {
    for (size_t i = 0; i < ch.parts.size(); ++i)
        if (ch.parts[i].name == name) return i;
    throw std::logic_error(std::string("synth: no part ") + name);
}

void SynthScene::Impl::turnBone(Pose& ps, const char* name, double deltaDeg) const {
    ps.rel[boneIndex(name)] += amp * rad(deltaDeg);
}

Pose SynthScene::Impl::pose(double f) const {
    Pose ps;
    const size_t nb = ch.bones.size();
    ps.rel.resize(nb);
    for (size_t b = 0; b < nb; ++b) ps.rel[b] = ch.bones[b].rest;
    ps.stretch.assign(nb, 1.0);
    ps.depth.resize(ch.parts.size());
    for (size_t i = 0; i < ch.parts.size(); ++i) ps.depth[i] = ch.parts[i].depth;
    PoseTime t;
    t.f = f;
    t.frames = params.frames;
    t.tau = t.frames > 1 ? f / (t.frames - 1) : 0.0;
    t.speed = params.speed;
    t.squash = params.squash * amp;
    t.hipY = motion.groundY - ch.groundToRoot * k;
    t.x = motion.startX + motion.travel * t.tau;
    t.swing = std::min(1.5, std::sqrt(t.speed));
    ps.squashAxis = kPi / 2;
    if (motion.kind == "walk")
        walkPose(ps, t);
    else if (motion.kind == "jump")
        jumpPose(ps, t);
    else if (motion.kind == "dance")
        dancePose(ps, t);
    else
        gallopPose(ps, t);
    return ps;
}

void SynthScene::Impl::walkPose(Pose& ps, const PoseTime& pt) const {
    const double f = pt.f, sp = pt.speed, a = amp, sq = pt.squash, hipY = pt.hipY, x = pt.x, swing = pt.swing;
    auto set = [&](const char* name, double deltaDeg) { turnBone(ps, name, deltaDeg); };
    const double period = std::min(12.0, std::max(5.0, 8.0 / std::sqrt(sp)));
    const double ph = 2 * kPi * f / period + motion.phase;
    const double bob = 14 * k * sp * (0.5 - 0.5 * std::cos(2 * ph));
    ps.root = {x, hipY - bob + 4 * k};
    ps.rel[0] += a * rad(6 + 3 * motion.lean + 4 * std::sin(2 * ph));
    set("head", -6 * std::sin(2 * ph + 0.7));
    const double A = 30 * swing * motion.legAmp, B = 45 * swing * motion.armAmp;
    set("r_thigh", -A * std::sin(ph));
    set("l_thigh", A * std::sin(ph));
    set("r_shin", 35 * (0.5 + 0.5 * std::sin(ph - 1.2)));
    set("l_shin", 35 * (0.5 + 0.5 * std::sin(ph + kPi - 1.2)));
    set("r_upper_arm", B * std::sin(ph));
    set("l_upper_arm", -B * std::sin(ph));
    set("r_forearm", -22 * (0.5 + 0.5 * std::sin(ph + 0.8)));
    set("l_forearm", -22 * (0.5 + 0.5 * std::sin(ph + kPi + 0.8)));
    ps.squash = 1 + sq * 0.07 * std::cos(2 * ph);
    ps.stretch[0] = 1 + sq * 0.05 * std::sin(2 * ph);
    ps.squashCentre = {x, motion.groundY};
}

void SynthScene::Impl::jumpPose(Pose& ps, const PoseTime& pt) const {
    const int N = pt.frames;
    const double tau = pt.tau, sp = pt.speed, a = amp, sq = pt.squash, hipY = pt.hipY;
    auto set = [&](const char* name, double deltaDeg) { turnBone(ps, name, deltaDeg); };
    // One jump per ~11 frames, so the pace per frame stays the same in longer shots.
    const int jumps = std::max(1, static_cast<int>(std::lround((N - 1) / 11.0)));
    const auto localTime = [&](double t, int* index) {
        const int j = std::min(jumps - 1, std::max(0, static_cast<int>(std::floor(t * jumps))));
        if (index) *index = j;
        return t * jumps - j;
    };
    const double ta = 0.2, tb = 0.84;
    const double lt = localTime(tau, nullptr);
    const double crouch = bump(lt, 0.0, ta + 0.03), land = bump(lt, tb - 0.03, 1.0);
    const double u = clamp01((lt - ta) / (tb - ta));
    const double inAir = lt > ta && lt < tb ? 1.0 : 0.0;
    const double hj = std::min(90 * k * sp, 0.3 * params.height);
    auto rootAt = [&](double t) {
        int j = 0;
        const double l = localTime(t, &j);
        const double xs = motion.startX + motion.travel * (j + l - 0.6 * std::sin(2 * kPi * l) / (2 * kPi)) / jumps;
        const double uu = clamp01((l - ta) / (tb - ta));
        const double lift = (l > ta && l < tb) ? hj * 4 * uu * (1 - uu) : 0.0;
        const double dip = 20 * k * (bump(l, 0.0, ta + 0.03) + bump(l, tb - 0.03, 1.0));
        return cv::Point2d(xs, hipY - lift + dip + 4 * k);
    };
    ps.root = rootAt(tau);
    const cv::Point2d vel = rootAt(tau + 0.01) - rootAt(tau - 0.01);
    const double air = inAir * std::sin(kPi * u);
    ps.rel[0] += a * rad(16 * crouch + 14 * land + 10 * air + 3 * motion.lean);
    set("head", -12 * crouch + 8 * air);
    set("r_upper_arm", 30 * crouch - 70 * air * motion.armAmp + 15 * land);
    set("l_upper_arm", 30 * crouch - 60 * air * motion.armAmp + 15 * land);
    set("r_forearm", -12 - 25 * air);
    set("l_forearm", -12 - 20 * air);
    set("r_thigh", -28 * crouch - 40 * air * motion.legAmp - 25 * land);
    set("l_thigh", -22 * crouch - 30 * air * motion.legAmp - 28 * land);
    set("r_shin", 45 * crouch + 55 * air + 40 * land);
    set("l_shin", 40 * crouch + 45 * air + 45 * land);
    const double stretchAir = inAir * std::abs(1 - 2 * u);
    ps.squash = 1 - sq * 0.2 * (crouch + land) + sq * 0.18 * stretchAir;
    ps.squashAxis = stretchAir > 0 && std::hypot(vel.x, vel.y) > 1e-9 ? std::atan2(vel.y, vel.x) : kPi / 2;
    ps.squashCentre = (crouch + land) > 0 ? cv::Point2d(ps.root.x, motion.groundY) : ps.root;
}

void SynthScene::Impl::dancePose(Pose& ps, const PoseTime& pt) const {
    const int N = pt.frames;
    const double tau = pt.tau, sp = pt.speed, a = amp, sq = pt.squash, hipY = pt.hipY, x = pt.x, swing = pt.swing;
    auto set = [&](const char* name, double deltaDeg) { turnBone(ps, name, deltaDeg); };
    auto partIdx = [&](const char* name) { return partIndex(name); };
    const double cycles = std::max(1.0, (N - 1) / 10.0) * std::sqrt(sp);
    const double th = 2 * kPi * cycles * tau + motion.phase;
    const double hops = 12 * k * sp * std::abs(std::sin(kPi * tau * std::max(2.0, (N - 1) / 4.0)));
    ps.root = {x, hipY - 45 * k * sp * std::sin(kPi * tau) - hops + 4 * k};
    ps.rel[0] += a * rad(10 * std::sin(th * 0.5) + 3 * motion.lean);
    set("head", -8 * std::sin(th + 1));
    // Windmill arms: each crosses the body; which side of the torso it passes switches at its
    // outermost point, so draw order changes without a visible pop.
    const double A = 72 * swing * motion.armAmp;
    set("r_upper_arm", A * std::sin(th));
    set("r_forearm", -45 * (0.5 + 0.5 * std::sin(th)));
    set("l_upper_arm", -A * std::sin(th + kPi));
    set("l_forearm", -45 * (0.5 + 0.5 * std::sin(th + kPi)));
    const auto cycleOf = [](double angle) { return static_cast<int>(std::floor((angle + kPi / 2) / (2 * kPi))); };
    const bool rFront = (cycleOf(th) % 2 + 2) % 2 == 0;
    const bool lFront = (cycleOf(th + kPi) % 2 + 2) % 2 == 1;
    ps.depth[partIdx("r_upper_arm")] = rFront ? 2.0 : -2.5;
    ps.depth[partIdx("r_forearm")] = rFront ? 2.1 : -2.4;
    ps.depth[partIdx("l_upper_arm")] = lFront ? 2.2 : -2.0;
    ps.depth[partIdx("l_forearm")] = lFront ? 2.3 : -1.9;
    const double kick = std::sin(th * 0.5 + 0.6);
    set("r_thigh", -40 * std::max(0.0, kick) * motion.legAmp + 15 * std::max(0.0, -kick));
    set("l_thigh", -40 * std::max(0.0, -kick) * motion.legAmp + 15 * std::max(0.0, kick));
    set("r_shin", 10 + 50 * std::max(0.0, kick));
    set("l_shin", 10 + 50 * std::max(0.0, -kick));
    ps.squash = 1 + sq * 0.08 * std::cos(2 * kPi * tau * std::max(2.0, (N - 1) / 4.0));
    ps.squashCentre = {ps.root.x, motion.groundY};
}

void SynthScene::Impl::gallopPose(Pose& ps, const PoseTime& pt) const {
    const double f = pt.f, sp = pt.speed, a = amp, sq = pt.squash, hipY = pt.hipY, x = pt.x, swing = pt.swing;
    auto set = [&](const char* name, double deltaDeg) { turnBone(ps, name, deltaDeg); };
    const double period = std::min(10.0, std::max(5.0, 7.0 / std::sqrt(sp)));
    const double ph = 2 * kPi * f / period + motion.phase;
    const double hop = 30 * k * sp * (0.5 - 0.5 * std::cos(ph));
    ps.root = {x, hipY - hop + 6 * k};
    ps.rel[0] = a * rad(10 * std::sin(ph + 0.8) + 2 * motion.lean);
    set("head", 12 * std::sin(ph + 2.0));
    set("tail", 22 * std::sin(ph + 1.0));
    const double A = 32 * swing * motion.legAmp;
    set("nf_upper_leg", -A * std::sin(ph));
    set("ff_upper_leg", -A * std::sin(ph + 0.6));
    set("nf_lower_leg", 12 + 38 * (0.5 + 0.5 * std::sin(ph + 1.4)));
    set("ff_lower_leg", 12 + 38 * (0.5 + 0.5 * std::sin(ph + 2.0)));
    set("nh_upper_leg", A * std::sin(ph + kPi * 0.55));
    set("fh_upper_leg", A * std::sin(ph + kPi * 0.55 + 0.6));
    set("nh_lower_leg", -(12 + 35 * (0.5 + 0.5 * std::sin(ph + 3.0))));
    set("fh_lower_leg", -(12 + 35 * (0.5 + 0.5 * std::sin(ph + 3.6))));
    ps.squash = 1 + sq * 0.08 * std::sin(ph + 0.3);
    ps.squashAxis = ps.rel[0];
    ps.squashCentre = ps.root + cv::Point2d(75 * k, 0);
}

Bones SynthScene::Impl::evalBones(const Pose& ps) const {
    Bones bs;
    const size_t nb = ch.bones.size();
    bs.origin.resize(nb);
    bs.angle.resize(nb);
    bs.length.resize(nb);
    bs.wscale.resize(nb);
    for (size_t b = 0; b < nb; ++b) {
        const BoneDef& d = ch.bones[b];
        bs.length[b] = d.length * k * ps.stretch[b];
        bs.wscale[b] = k / std::sqrt(ps.stretch[b]);
        if (d.parent < 0) {
            bs.origin[b] = ps.root;
            bs.angle[b] = ps.rel[b];
        } else {
            bs.origin[b] = bs.local(d.parent, d.attachU, d.attachV);
            bs.angle[b] = bs.angle[static_cast<size_t>(d.parent)] + ps.rel[b];
        }
    }
    return bs;
}

cv::Point2d SynthScene::Impl::toImage(const Pose& ps, cv::Point2d p) const {
    // Squash and stretch keeps area: scale s along the axis, 1/s across it.
    const cv::Point2d d = p - ps.squashCentre;
    const double c = std::cos(ps.squashAxis), s = std::sin(ps.squashAxis);
    const double along = d.x * c + d.y * s, across = -d.x * s + d.y * c;
    const double a2 = along * ps.squash, c2 = across / ps.squash;
    cv::Point2d q = ps.squashCentre + cv::Point2d(a2 * c - c2 * s, a2 * s + c2 * c);
    if (motion.facingLeft) q.x = params.width - 1 - q.x;
    return q;
}

Positions SynthScene::Impl::pointsOf(const Pose& ps, const Bones& bs) const {
    Positions out(ch.points.size());
    for (size_t i = 0; i < ch.points.size(); ++i) {
        const PointDef& d = ch.points[i];
        cv::Point2d p;
        if (d.seam) {
            // The seam turns by half the joint's bend, like a mitre, so both parts keep their width.
            const BoneDef& bd = ch.bones[static_cast<size_t>(d.bone)];
            const double beta = bs.angle[static_cast<size_t>(d.bone)] - 0.5 * (ps.rel[static_cast<size_t>(d.bone)] - bd.rest);
            const cv::Point2d m(-std::sin(beta), std::cos(beta));
            p = bs.origin[static_cast<size_t>(d.bone)] + m * (d.sign * bd.jointHalfWidth * k);
        } else {
            p = bs.local(d.bone, d.u, d.v);
        }
        out[i] = round3(toImage(ps, p));
    }
    return out;
}

void SynthScene::Impl::curvesOf(Geometry& g) const {
    const auto& segs = rig.segments();
    const auto& xy = g.points;
    const auto& parts = rig.parts();
    // Tangent at a point towards a neighbour: smooth (Catmull-Rom direction) where the point joins
    // exactly two segments, the chord where parts meet (joints keep their corner).
    auto tangent = [&](int p, int q) {
        const auto& inc = incident[static_cast<size_t>(p)];
        const cv::Point2d chord = xy[static_cast<size_t>(q)] - xy[static_cast<size_t>(p)];
        if (inc.size() != 2) return unit(chord);
        int nb[2];
        for (int i = 0; i < 2; ++i) {
            const auto& s = segs[static_cast<size_t>(inc[static_cast<size_t>(i)])];
            nb[i] = s.a == p ? s.b : s.a;
        }
        cv::Point2d d = unit(xy[static_cast<size_t>(nb[1])] - xy[static_cast<size_t>(nb[0])]);
        if (d.dot(chord) < 0) d = -d;
        return d;
    };
    (void)parts;
    g.bezier.resize(segs.size());
    g.curves.resize(segs.size());
    for (size_t i = 0; i < segs.size(); ++i) {
        const int a = segs[i].a, b = segs[i].b;
        const cv::Point2d A = xy[static_cast<size_t>(a)], B = xy[static_cast<size_t>(b)];
        const double len = dist(A, B);
        const cv::Point2d n = unit(cv::Point2d(-(B - A).y, (B - A).x));
        const cv::Point2d off = n * (bulgeFrac[i] * len * 4.0 / 3.0);
        const double kt = 0.3 * len;
        std::array<cv::Point2d, 4> bz{A, A + tangent(a, b) * kt + off, B + tangent(b, a) * kt + off, B};
        for (auto& q : bz) q = round3(q);
        g.bezier[i] = bz;
        const double est = dist(bz[0], bz[1]) + dist(bz[1], bz[2]) + dist(bz[2], bz[3]);
        const int n_ = std::max(2, static_cast<int>(std::ceil(est / 0.8)));
        auto& c = g.curves[i];
        c.resize(static_cast<size_t>(n_) + 1);
        for (int j = 0; j <= n_; ++j) {
            const double t = static_cast<double>(j) / n_, u = 1 - t;
            c[static_cast<size_t>(j)] =
                round3(bz[0] * (u * u * u) + bz[1] * (3 * u * u * t) + bz[2] * (3 * u * t * t) + bz[3] * (t * t * t));
        }
        c.front() = A;
        c.back() = B;
    }
}

SynthScene::Impl::Geometry SynthScene::Impl::geometry(int frame) const {
    Geometry g;
    g.pose = pose(frame - params.firstFrame);
    g.bones = evalBones(g.pose);
    g.points = pointsOf(g.pose, g.bones);
    curvesOf(g);
    g.drawOrder.resize(ch.parts.size());
    std::iota(g.drawOrder.begin(), g.drawOrder.end(), 0);
    std::stable_sort(g.drawOrder.begin(), g.drawOrder.end(),
                     [&](int x, int y) { return g.pose.depth[static_cast<size_t>(x)] < g.pose.depth[static_cast<size_t>(y)]; });
    return g;
}

std::vector<cv::Point2d> SynthScene::Impl::contour(const Geometry& g, int part) const {
    std::vector<cv::Point2d> out;
    for (const auto& e : partEdges[static_cast<size_t>(part)]) {
        const auto& c = g.curves[static_cast<size_t>(e.first)];
        if (e.second)
            for (size_t j = c.size() - 1; j > 0; --j) out.push_back(c[j]);
        else
            for (size_t j = 0; j + 1 < c.size(); ++j) out.push_back(c[j]);
    }
    return out;
}

namespace {

void fillPolygon(cv::Mat& img, const Canvas& cv_, const std::vector<cv::Point2d>& poly, const cv::Scalar& colour) {
    std::vector<cv::Point> pts;
    pts.reserve(poly.size());
    for (const auto& p : poly) pts.push_back(cv_.fix(p));
    const cv::Point* ptr = pts.data();
    const int n = static_cast<int>(pts.size());
    cv::fillPoly(img, &ptr, &n, 1, colour, cv::LINE_8, kShift);
}

/** A brush stroke along a polyline: width tapers from 0.6 w at the ends to w in the middle, round
caps. Drawn as quads between consecutive samples so that no part of the band is left out. */
void strokeCurve(cv::Mat& img, const Canvas& c, const std::vector<cv::Point2d>& curve, double w, const cv::Scalar& colour) {
    const size_t n = curve.size();
    if (n < 2) return;
    std::vector<cv::Point2d> left(n), right(n);
    for (size_t i = 0; i < n; ++i) {
        const cv::Point2d d = unit(curve[std::min(n - 1, i + 1)] - curve[i == 0 ? 0 : i - 1]);
        const cv::Point2d nrm(-d.y, d.x);
        const double t = static_cast<double>(i) / static_cast<double>(n - 1);
        const double half = 0.5 * w * (0.6 + 0.4 * std::sin(kPi * t));
        left[i] = curve[i] + nrm * half;
        right[i] = curve[i] - nrm * half;
    }
    for (size_t i = 0; i + 1 < n; ++i) {
        const cv::Point q[4] = {c.fix(left[i]), c.fix(left[i + 1]), c.fix(right[i + 1]), c.fix(right[i])};
        cv::fillConvexPoly(img, q, 4, colour, cv::LINE_8, kShift);
    }
    cv::circle(img, c.fix(curve.front()), c.fixLen(0.3 * w), colour, cv::FILLED, cv::LINE_8, kShift);
    cv::circle(img, c.fix(curve.back()), c.fixLen(0.3 * w), colour, cv::FILLED, cv::LINE_8, kShift);
}

const cv::Scalar kInk(28, 22, 20);

}  // namespace

cv::Rect SynthScene::Impl::characterRegion(const Geometry& g) const {
    // The curves' bounds plus ink and a margin, inside the image.
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    for (const auto& c : g.curves)
        for (const auto& p : c) {
            x0 = std::min(x0, p.x);
            y0 = std::min(y0, p.y);
            x1 = std::max(x1, p.x);
            y1 = std::max(y1, p.y);
        }
    const double margin = 2 * inkBase + 3;
    cv::Rect roi(static_cast<int>(std::floor(x0 - margin)), static_cast<int>(std::floor(y0 - margin)), 0, 0);
    roi.width = static_cast<int>(std::ceil(x1 + margin)) - roi.x + 1;
    roi.height = static_cast<int>(std::ceil(y1 + margin)) - roi.y + 1;
    return roi & cv::Rect(0, 0, params.width, params.height);
}

void SynthScene::Impl::paintShadow(cv::Mat& colour, const Canvas& cvs, const std::vector<cv::Point2d>& contour,
                                   const cv::Vec3b& fill) const {
    // Cel shadow: the part minus itself moved towards the light (top left) leaves a flat
    // darker crescent on the far side; a colour edge with no ink, on purpose.
    const double d = 8.0 * k;
    std::vector<cv::Point2d> moved = contour;
    for (auto& q : moved) q += cv::Point2d(-0.6 * d, -0.8 * d);
    cv::Mat partMask(colour.size(), CV_8UC1, cv::Scalar(0)), litMask(colour.size(), CV_8UC1, cv::Scalar(0));
    fillPolygon(partMask, cvs, contour, cv::Scalar(255));
    fillPolygon(litMask, cvs, moved, cv::Scalar(255));
    cv::bitwise_and(partMask, ~litMask, partMask);
    const double f = 1.0 - 0.28 * params.shading;
    colour.setTo(cv::Scalar(fill[0] * f, fill[1] * f, fill[2] * f), partMask);
}

void SynthScene::Impl::paintDetails(cv::Mat& colour, const Canvas& cvs, const Geometry& g, int part) const {
    // Interior details move with the part's bone (through the same squash and mirror).
    const int b = ch.parts[static_cast<size_t>(part)].bone;
    auto at = [&](double upx, double v) {
        return toImage(g.pose, g.bones.local(b, upx / ch.bones[static_cast<size_t>(b)].length, v));
    };
    auto ellipse = [&](double cu, double cv0, double ru, double rv) {
        std::vector<cv::Point2d> e;
        for (int i = 0; i < 28; ++i) {
            const double t = 2 * kPi * i / 28;
            e.push_back(at(cu + ru * std::cos(t), cv0 + rv * std::sin(t)));
        }
        return e;
    };
    for (const auto& d : ch.details) {
        if (d.part != part) continue;
        if (d.kind == DetailKind::Eye) {
            auto white = ellipse(d.u, d.v, d.size, d.size * 0.72);
            fillPolygon(colour, cvs, white, cv::Scalar(250, 250, 250));
            white.push_back(white.front());
            strokeCurve(colour, cvs, white, 0.55 * inkBase, kInk);
            fillPolygon(colour, cvs, ellipse(d.u - 0.1 * d.size, d.v + 0.25 * d.size, d.size * 0.45, d.size * 0.38), kInk);
        } else if (d.kind == DetailKind::Nose) {
            fillPolygon(colour, cvs, ellipse(d.u, d.v, d.size * 0.8, d.size), kInk);
        } else {
            std::vector<cv::Point2d> m;
            for (int i = 0; i <= 12; ++i) {
                const double t = i / 12.0;
                m.push_back(at(d.u - 0.3 * d.size * std::sin(kPi * t) + 0.1 * d.size, d.v + d.size * (t - 0.5)));
            }
            strokeCurve(colour, cvs, m, 0.7 * inkBase, kInk);
        }
    }
}

void SynthScene::Impl::paintCharacter(cv::Mat& out, const Geometry& g, const std::vector<std::vector<cv::Point2d>>& contours,
                                      cv::Rect roi) const {
    Canvas cvs;
    cvs.roi = roi;
    cvs.ss = params.height <= 1200 ? 4 : 2;
    cv::Mat colour(roi.height * cvs.ss, roi.width * cvs.ss, CV_8UC3, cv::Scalar::all(0));
    cv::Mat cover(colour.size(), CV_8UC1, cv::Scalar(0));
    for (int p : g.drawOrder) {
        const PartDef& pd = ch.parts[static_cast<size_t>(p)];
        const std::vector<cv::Point2d>& contour = contours[static_cast<size_t>(p)];
        fillPolygon(colour, cvs, contour, cv::Scalar(pd.colour[0], pd.colour[1], pd.colour[2]));
        fillPolygon(cover, cvs, contour, cv::Scalar(255));
        if (params.shading > 0) paintShadow(colour, cvs, contour, pd.colour);
        paintDetails(colour, cvs, g, p);
        for (const auto& e : partEdges[static_cast<size_t>(p)]) {
            strokeCurve(colour, cvs, g.curves[static_cast<size_t>(e.first)], inkWidth[static_cast<size_t>(e.first)], kInk);
            strokeCurve(cover, cvs, g.curves[static_cast<size_t>(e.first)], inkWidth[static_cast<size_t>(e.first)], cv::Scalar(255));
        }
    }
    cv::Mat colourLo, coverLo;
    cv::resize(colour, colourLo, roi.size(), 0, 0, cv::INTER_AREA);
    cv::resize(cover, coverLo, roi.size(), 0, 0, cv::INTER_AREA);
    // The canvas is black where nothing was drawn, so the averaged colour is premultiplied.
    cv::Mat dst = out(roi);
    for (int y = 0; y < roi.height; ++y) {
        cv::Vec3b* o = dst.ptr<cv::Vec3b>(y);
        const cv::Vec3b* c = colourLo.ptr<cv::Vec3b>(y);
        const uchar* a = coverLo.ptr<uchar>(y);
        for (int x = 0; x < roi.width; ++x) {
            const int inv = 255 - a[x];
            for (int ch_ = 0; ch_ < 3; ++ch_) o[x][ch_] = cv::saturate_cast<uchar>(c[x][ch_] + (o[x][ch_] * inv + 127) / 255);
        }
    }
}

std::vector<std::string> SynthScene::Impl::visibility(const Geometry& g,
                                                      const std::vector<std::vector<cv::Point2d>>& contours) const {
    // Which part is on top at each curve sample (part fills and their ink, no AA).
    const auto& segs = rig.segments();
    const cv::Size size(params.width, params.height);
    cv::Mat ids(size, CV_8UC1, cv::Scalar(0));
    Canvas one;
    one.roi = cv::Rect(0, 0, size.width, size.height);
    one.ss = 1;
    for (int p : g.drawOrder) {
        const cv::Scalar id(p + 1);
        fillPolygon(ids, one, contours[static_cast<size_t>(p)], id);
        for (const auto& e : partEdges[static_cast<size_t>(p)])
            strokeCurve(ids, one, g.curves[static_cast<size_t>(e.first)], 0.8 * inkWidth[static_cast<size_t>(e.first)], id);
    }
    std::vector<std::string> visible(segs.size());
    for (size_t i = 0; i < segs.size(); ++i) {
        std::string& v = visible[i];
        v.reserve(g.curves[i].size());
        for (const auto& p : g.curves[i]) {
            const int x = static_cast<int>(std::lround(p.x)), y = static_cast<int>(std::lround(p.y));
            bool vis = false;
            if (x >= 0 && y >= 0 && x < size.width && y < size.height) {
                const int top = ids.at<uchar>(y, x) - 1;
                vis = std::find(segs[i].parts.begin(), segs[i].parts.end(), top) != segs[i].parts.end();
            }
            v.push_back(vis ? '1' : '0');
        }
    }
    return visible;
}

GroundTruthFrame SynthScene::Impl::truthOf(int frame, const Geometry& g,
                                           const std::vector<std::vector<cv::Point2d>>& contours) const {
    const auto& segs = rig.segments();
    GroundTruthFrame t;
    t.frame = frame;
    t.points = g.points;
    for (const auto& pd : ch.parts) t.centres.push_back(round3(vertexMean(partPolygon({pd.name, pd.points}, g.points))));
    t.drawOrder = g.drawOrder;
    t.bezier = g.bezier;
    t.curves = g.curves;
    t.inkWidth.resize(segs.size());
    t.bulge.resize(segs.size());
    for (size_t i = 0; i < segs.size(); ++i) {
        t.inkWidth[i] = round3(inkWidth[i]);
        const auto& bz = g.bezier[i];
        const cv::Point2d mid = (bz[0] + bz[1] * 3.0 + bz[2] * 3.0 + bz[3]) * 0.125;
        const cv::Point2d n = unit(cv::Point2d(-(bz[3] - bz[0]).y, (bz[3] - bz[0]).x));
        t.bulge[i] = round3(n.dot(mid - (bz[0] + bz[3]) * 0.5));
    }
    t.visible = visibility(g, contours);
    return t;
}

cv::Mat SynthScene::Impl::renderFrame(int frame, GroundTruthFrame* truth) const {
    const Geometry g = geometry(frame);
    const cv::Rect roi = characterRegion(g);
    cv::Mat out = backgroundImage().clone();
    std::vector<std::vector<cv::Point2d>> contours(ch.parts.size());
    for (size_t p = 0; p < ch.parts.size(); ++p) contours[p] = contour(g, static_cast<int>(p));
    if (roi.area() > 0) paintCharacter(out, g, contours, roi);
    if (truth) *truth = truthOf(frame, g, contours);
    degrade(out, frame);
    return out;
}

void SynthScene::Impl::paintBackground(cv::RNG& rng) {
    const int W = params.width, H = params.height;
    const double s = H / 540.0;
    const double c = params.clutter;
    const int ss = static_cast<long long>(W) * H <= 2200000 ? 3 : 2;
    cv::Mat bg(H * ss, W * ss, CV_8UC3);
    Canvas cvs;
    cvs.roi = cv::Rect(0, 0, W, H);
    cvs.ss = ss;
    const cv::Vec3d paper(228, 238, 244);
    const double horizon = H * (0.66 + rng.uniform(-0.04, 0.04));
    // Sky and ground: a soft gradient on plain paper, a painted sky over a painted ground with clutter.
    const cv::Vec3d skyTop = c > 0 ? cv::Vec3d(230, 200, 150) : paper * 0.985, skyLow = c > 0 ? cv::Vec3d(238, 228, 205) : paper;
    const cv::Vec3d ground = c > 0 ? cv::Vec3d(120, 185, 150) : paper;
    for (int y = 0; y < bg.rows; ++y) {
        const double yy = (y + 0.5) / ss;
        cv::Vec3d col;
        if (c > 0 && yy > horizon) col = ground * (1.0 - 0.12 * (yy - horizon) / (H - horizon));
        else col = skyTop + (skyLow - skyTop) * std::min(1.0, yy / std::max(1.0, horizon));
        bg.row(y).setTo(cv::Scalar(col[0], col[1], col[2]));
    }
    if (c > 0) {
        const double ink = 0.8 * inkBase;
        auto blob = [&](cv::Point2d centre, double rx, double ry, int lobes, double phase) {
            std::vector<cv::Point2d> pts;
            for (int i = 0; i < 72; ++i) {
                const double t = 2 * kPi * i / 72;
                const double r = 1 + 0.18 * std::sin(lobes * t + phase);
                pts.push_back(centre + cv::Point2d(rx * r * std::cos(t), ry * r * std::sin(t)));
            }
            return pts;
        };
        auto inked = [&](std::vector<cv::Point2d> pts, cv::Scalar fill, double width) {
            fillPolygon(bg, cvs, pts, fill);
            pts.push_back(pts.front());
            if (width > 0) strokeCurve(bg, cvs, pts, width, kInk);
        };
        // Hills behind the horizon.
        const int nHills = 2 + static_cast<int>(std::lround(2 * c));
        for (int i = 0; i < nHills; ++i) {
            const double cx = rng.uniform(0.0, 1.0) * W, rx = rng.uniform(0.2, 0.45) * W, ry = rng.uniform(0.08, 0.2) * H;
            std::vector<cv::Point2d> pts;
            for (int j = 0; j <= 48; ++j) {
                const double t = kPi * j / 48;
                pts.emplace_back(cx - rx * std::cos(t), horizon - ry * std::sin(t));
            }
            const double g = rng.uniform(0.75, 1.0);
            inked(pts, cv::Scalar(100 * g, 170 * g, 130 * g), c > 0.5 ? ink * 0.7 : 0);
        }
        cv::Mat groundBand = bg.rowRange(static_cast<int>(horizon * ss), bg.rows);
        groundBand.setTo(cv::Scalar(ground[0], ground[1], ground[2]));
        const int nClouds = static_cast<int>(std::lround(1 + 3 * c));
        for (int i = 0; i < nClouds; ++i) {
            const cv::Point2d ctr(rng.uniform(0.0, 1.0) * W, rng.uniform(0.06, 0.3) * H);
            inked(blob(ctr, rng.uniform(40.0, 80.0) * s, rng.uniform(16.0, 28.0) * s, 5, rng.uniform(0.0, 6.0)),
                  cv::Scalar(252, 250, 248), ink * 0.8);
        }
        // Houses and trees along the horizon, rocks and flowers on the ground; some in the
        // character's colours so that they confuse colour matching.
        const int nHouses = static_cast<int>(std::lround(2 * c));
        for (int i = 0; i < nHouses; ++i) {
            const double w = rng.uniform(70.0, 120.0) * s, h = rng.uniform(60.0, 100.0) * s;
            const double cx = rng.uniform(0.1, 0.9) * W, base = horizon + rng.uniform(0.0, 20.0) * s;
            inked({{cx - w / 2, base}, {cx + w / 2, base}, {cx + w / 2, base - h}, {cx - w / 2, base - h}},
                  cv::Scalar(170, 205, 235), ink);
            inked({{cx - w * 0.62, base - h}, {cx + w * 0.62, base - h}, {cx, base - h - 0.6 * w}},
                  rng.uniform(0, 2) ? cv::Scalar(60, 60, 200) : cv::Scalar(190, 110, 50), ink);
            const double ww = 0.2 * w;
            inked({{cx - ww, base - 0.35 * h}, {cx + ww, base - 0.35 * h}, {cx + ww, base - 0.75 * h}, {cx - ww, base - 0.75 * h}},
                  cv::Scalar(235, 220, 160), ink * 0.7);
        }
        const int nTrees = static_cast<int>(std::lround(1 + 5 * c));
        for (int i = 0; i < nTrees; ++i) {
            const double cx = rng.uniform(0.0, 1.0) * W, base = horizon + rng.uniform(-5.0, 40.0) * s;
            const double th = rng.uniform(50.0, 90.0) * s, tw = rng.uniform(8.0, 14.0) * s;
            inked({{cx - tw, base}, {cx + tw, base}, {cx + tw * 0.7, base - th}, {cx - tw * 0.7, base - th}},
                  cv::Scalar(40, 80, 120), ink);
            inked(blob({cx, base - th - 30 * s}, rng.uniform(35.0, 55.0) * s, rng.uniform(35.0, 50.0) * s, 6,
                       rng.uniform(0.0, 6.0)),
                  cv::Scalar(60, rng.uniform(130.0, 170.0), 70), ink);
        }
        const int nSmall = static_cast<int>(std::lround(12 * c));
        for (int i = 0; i < nSmall; ++i) {
            const cv::Point2d ctr(rng.uniform(0.0, 1.0) * W, rng.uniform(horizon + 15 * s, H - 5.0));
            const int kind = rng.uniform(0, 3);
            const cv::Scalar col = kind == 0 ? cv::Scalar(150, 150, 160)
                                 : kind == 1 ? cv::Scalar(60, 70, 210) : cv::Scalar(50, 200, 240);
            const double r = kind == 0 ? rng.uniform(12.0, 26.0) * s : rng.uniform(5.0, 9.0) * s;
            inked(blob(ctr, r * 1.3, r, kind == 0 ? 3 : 5, rng.uniform(0.0, 6.0)), col, ink * (kind == 0 ? 1.0 : 0.7));
        }
    }
    cv::resize(bg, background, cv::Size(W, H), 0, 0, cv::INTER_AREA);
    addPaintTexture(rng);
}

void SynthScene::Impl::addPaintTexture(cv::RNG& rng) {
    const int W = params.width, H = params.height;
    const double s = H / 540.0;
    const double c = params.clutter;
    // Paint texture: low-frequency wash plus fine paper fibre, fixed for the shot.
    cv::Mat low(8, 14, CV_32F), fine(H, W, CV_32F);
    rng.fill(low, cv::RNG::NORMAL, 0.0, 1.0);
    cv::resize(low, low, cv::Size(W, H), 0, 0, cv::INTER_CUBIC);
    rng.fill(fine, cv::RNG::NORMAL, 0.0, 1.0);
    cv::GaussianBlur(fine, fine, cv::Size(0, 0), 0.7 * s);
    // Fibre only with scan grain: clean plates stay flat (and compress well as PNG).
    cv::Mat tex = low * (2.0 + 4.0 * c) + fine * (1.5 * std::min(1.0, params.grain / 4.0));
    cv::Mat bgf;
    background.convertTo(bgf, CV_32FC3);
    cv::Mat tex3;
    cv::merge(std::vector<cv::Mat>{tex, tex, tex}, tex3);
    bgf += tex3;
    bgf.convertTo(background, CV_8UC3);
}

void SynthScene::Impl::degrade(cv::Mat& img, int frame) const {
    const double s = params.height / 540.0;
    cv::RNG rng(mix64(params.seed ^ mix64(static_cast<uint64_t>(static_cast<int64_t>(frame)) + 0x51u)));
    if (params.paperTint > 0) {
        const double t = params.paperTint;
        cv::multiply(img, cv::Scalar(1 - 0.22 * t, 1 - 0.07 * t, 1.0), img);
    }
    if (params.blur > 0) cv::GaussianBlur(img, img, cv::Size(0, 0), params.blur * s);
    if (params.grain > 0) {
        cv::Mat f;
        img.convertTo(f, CV_32FC3);
        cv::Mat lum(img.size(), CV_32F), chroma(img.size(), CV_32FC3);
        rng.fill(lum, cv::RNG::NORMAL, 0.0, params.grain);
        rng.fill(chroma, cv::RNG::NORMAL, 0.0, params.grain * 0.35);
        // Grain clumps a little at scan resolution.
        if (s > 1.2) cv::GaussianBlur(lum, lum, cv::Size(0, 0), 0.5 * s);
        cv::Mat lum3;
        cv::merge(std::vector<cv::Mat>{lum, lum, lum}, lum3);
        const double flicker = 1.0 + 0.012 * rng.gaussian(1.0);
        f = f * flicker + lum3 + chroma;
        // Dust and hairs from the scanner glass.
        const int nDust = rng.uniform(2, 7);
        for (int i = 0; i < nDust; ++i) {
            const cv::Point2d p(rng.uniform(0.0, static_cast<double>(img.cols)), rng.uniform(0.0, static_cast<double>(img.rows)));
            const double r = rng.uniform(0.6, 1.8) * s;
            const cv::Scalar col = rng.uniform(0, 2) ? cv::Scalar(40, 40, 40) : cv::Scalar(250, 250, 250);
            if (rng.uniform(0, 4) == 0) {
                const cv::Point2d q = p + cv::Point2d(rng.uniform(-25.0, 25.0), rng.uniform(-25.0, 25.0)) * s;
                cv::line(f, cv::Point(static_cast<int>(p.x * kFix), static_cast<int>(p.y * kFix)),
                         cv::Point(static_cast<int>(q.x * kFix), static_cast<int>(q.y * kFix)), col, 1, cv::LINE_AA, kShift);
            } else {
                cv::circle(f, cv::Point(static_cast<int>(p.x * kFix), static_cast<int>(p.y * kFix)),
                           std::max(1, static_cast<int>(r * kFix)), col, cv::FILLED, cv::LINE_AA, kShift);
            }
        }
        f.convertTo(img, CV_8UC3);
    }
    if (params.jpegQuality > 0) {
        std::vector<uchar> buf;
        cv::imencode(".jpg", img, buf, {cv::IMWRITE_JPEG_QUALITY, params.jpegQuality});
        img = cv::imdecode(buf, cv::IMREAD_COLOR);
    }
}

// ----------------------------------------------------------------------------------------------

SynthScene::SynthScene(const SynthParams& params) : impl_(std::make_unique<Impl>(params)) {}
SynthScene::~SynthScene() = default;
SynthScene::SynthScene(SynthScene&&) noexcept = default;
SynthScene& SynthScene::operator=(SynthScene&&) noexcept = default;
const SynthParams& SynthScene::params() const { return impl_->params; }
const Rig& SynthScene::rig() const { return impl_->rig; }
int SynthScene::firstFrame() const { return impl_->params.firstFrame; }
int SynthScene::lastFrame() const { return impl_->params.firstFrame + impl_->params.frames - 1; }
std::vector<int> SynthScene::keys() const { return impl_->keys; }
double SynthScene::amplitude() const { return impl_->amp; }
const cv::Mat& SynthScene::background() const { return impl_->backgroundImage(); }

Positions SynthScene::positions(int frame) const {
    const Pose ps = impl_->pose(frame - impl_->params.firstFrame);
    return impl_->pointsOf(ps, impl_->evalBones(ps));
}

GroundTruthFrame SynthScene::truth(int frame) const {
    GroundTruthFrame t;
    impl_->renderFrame(frame, &t);
    return t;
}

cv::Mat SynthScene::render(int frame, GroundTruthFrame* truth) const { return impl_->renderFrame(frame, truth); }

// ----------------------------------------------------------------------------------------------
// Shots

const GroundTruthFrame& GroundTruth::at(int frame) const {
    if (frame < firstFrame || frame > lastFrame || frames.size() != static_cast<size_t>(lastFrame - firstFrame + 1))
        throw std::out_of_range("ground truth has no frame " + std::to_string(frame));
    return frames[static_cast<size_t>(frame - firstFrame)];
}

RigLabels SynthShot::labels() const {
    RigLabels l;
    l.rig = rig;
    l.plates = truth.plates;
    l.firstFrame = truth.firstFrame;
    l.lastFrame = truth.lastFrame;
    l.keys = truth.keys;
    for (int key : truth.keys) {
        l.positions[key] = truth.at(key).points;
        // The layers an artist sees on the key: the parts' drawing order.
        const std::vector<int>& order = truth.at(key).drawOrder;
        std::vector<int> layer(order.size());
        for (size_t i = 0; i < order.size(); ++i) layer[size_t(order[i])] = int(i);
        l.layers[key] = layer;
    }
    return l;
}

SynthShot generateShot(const SynthParams& params, const ProgressFn& progress) {
    SynthScene scene(params);
    SynthShot shot;
    shot.params = scene.params();
    shot.rig = scene.rig();
    const int first = scene.firstFrame(), n = params.frames;
    shot.plates.resize(static_cast<size_t>(n));
    GroundTruth& gt = shot.truth;
    gt.rig = scene.rig();
    gt.plates = "plates/shot.####.png";
    gt.rigFile = "rig.json";
    gt.firstFrame = first;
    gt.lastFrame = scene.lastFrame();
    gt.keys = scene.keys();
    gt.imageSize = cv::Size(params.width, params.height);
    gt.generator = synthParamsToJson(shot.params);
    gt.generator["amplitude"] = round3(scene.amplitude());
    gt.frames.resize(static_cast<size_t>(n));
    std::atomic<int> done{0};
    cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& r) {
        for (int i = r.start; i < r.end; ++i) {
            shot.plates[static_cast<size_t>(i)] = scene.render(first + i, &gt.frames[static_cast<size_t>(i)]);
            const int d = ++done;
            if (progress) progress(d, n, "frame " + std::to_string(first + i));
        }
    });
    return shot;
}

cv::Mat renderSynthFrame(const SynthParams& params, int frame, GroundTruthFrame* truth) {
    SynthScene scene(params);
    require(frame >= scene.firstFrame() && frame <= scene.lastFrame(), "synth", "frame",
            std::to_string(frame) + " is outside the shot");
    return scene.render(frame, truth);
}

namespace {

Json pointJson(cv::Point2d p) { return Json::array({p.x, p.y}); }
Json pointsJson(const std::vector<cv::Point2d>& v) {
    Json a = Json::array();
    for (const auto& p : v) a.push_back(pointJson(p));
    return a;
}
std::vector<cv::Point2d> pointsFrom(const Json& a) {
    std::vector<cv::Point2d> out;
    out.reserve(a.size());
    for (const auto& p : a) out.emplace_back(p[0].get<double>(), p[1].get<double>());
    return out;
}

double srgbToLinear(double c) { return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4); }

}  // namespace

Json groundTruthToJson(const GroundTruth& t, const std::string& path) {
    (void)path;
    Json doc = {{"ccap", "groundtruth"},
                {"version", kGroundTruthVersion},
                {"plates", t.plates},
                {"rig", t.rigFile},
                {"frames", {t.firstFrame, t.lastFrame}},
                {"keys", t.keys},
                {"imageSize", {t.imageSize.width, t.imageSize.height}},
                {"generator", t.generator}};
    Json pts = Json::array();
    for (const auto& n : t.rig.pointNames()) pts.push_back(Json{{"name", n}});
    doc["points"] = pts;
    Json parts = Json::array();
    for (const auto& p : t.rig.parts()) parts.push_back(Json{{"name", p.name}, {"points", p.points}});
    doc["parts"] = parts;
    Json segs = Json::array();
    for (const auto& s : t.rig.segments()) segs.push_back(Json{{"a", s.a}, {"b", s.b}, {"parts", s.parts}});
    doc["segments"] = segs;
    Json frames = Json::array();
    for (const auto& f : t.frames) {
        Json fs = Json::array();
        for (size_t i = 0; i < f.curves.size(); ++i) {
            Json bz = Json::array();
            for (const auto& q : f.bezier[i]) bz.push_back(pointJson(q));
            fs.push_back(Json{{"bulge", f.bulge[i]},
                              {"inkWidth", f.inkWidth[i]},
                              {"bezier", bz},
                              {"visible", f.visible[i]},
                              {"curve", pointsJson(f.curves[i])}});
        }
        frames.push_back(Json{{"frame", f.frame},
                              {"points", pointsJson(f.points)},
                              {"centres", pointsJson(f.centres)},
                              {"drawOrder", f.drawOrder},
                              {"segments", fs}});
    }
    doc["truth"] = frames;
    return doc;
}

void writeGroundTruthFile(const std::string& path, const GroundTruth& truth) {
    writeJsonAtomic(path, groundTruthToJson(truth, path));
}

GroundTruth readGroundTruthFile(const std::string& path) {
    const Json doc = readJsonFile(path, "groundtruth", kGroundTruthVersion);
    GroundTruth t;
    t.path = path;
    std::vector<std::string> names;
    for (const auto& p : doc["points"]) names.push_back(p.value("name", std::string()));
    std::vector<Part> parts;
    for (const auto& p : doc["parts"]) parts.push_back({p["name"].get<std::string>(), p["points"].get<std::vector<int>>()});
    t.rig = Rig(names, parts, path);
    const auto& segs = t.rig.segments();
    require(doc["segments"].size() == segs.size(), path, "/segments",
            "has " + std::to_string(doc["segments"].size()) + " segments; the parts make " + std::to_string(segs.size()));
    for (size_t i = 0; i < segs.size(); ++i) {
        const Json& s = doc["segments"][i];
        require(s["a"].get<int>() == segs[i].a && s["b"].get<int>() == segs[i].b, path, "/segments/" + std::to_string(i),
                "does not match the segments of the parts (order of first appearance)");
    }
    t.plates = resolveRelativeTo(path, doc["plates"].get<std::string>());
    t.rigFile = resolveRelativeTo(path, doc["rig"].get<std::string>());
    t.firstFrame = doc["frames"][0].get<int>();
    t.lastFrame = doc["frames"][1].get<int>();
    require(t.lastFrame >= t.firstFrame, path, "/frames", "last frame before the first");
    t.keys = doc["keys"].get<std::vector<int>>();
    t.imageSize = cv::Size(doc["imageSize"][0].get<int>(), doc["imageSize"][1].get<int>());
    t.generator = doc["generator"];
    const Json& frames = doc["truth"];
    const size_t n = static_cast<size_t>(t.lastFrame - t.firstFrame + 1);
    require(frames.size() == n, path, "/truth", "has " + std::to_string(frames.size()) + " frames; expected " + std::to_string(n));
    t.frames.resize(n);
    for (size_t i = 0; i < n; ++i) {
        const Json& fj = frames[i];
        const std::string where = "/truth/" + std::to_string(i);
        GroundTruthFrame& f = t.frames[i];
        f.frame = fj["frame"].get<int>();
        require(f.frame == t.firstFrame + static_cast<int>(i), path, where + "/frame", "frames must be consecutive from the first");
        f.points = pointsFrom(fj["points"]);
        t.rig.validatePositions(f.points, path, where + "/points");
        f.centres = pointsFrom(fj["centres"]);
        require(f.centres.size() == static_cast<size_t>(t.rig.numParts()), path, where + "/centres", "needs one centre per part");
        f.drawOrder = fj["drawOrder"].get<std::vector<int>>();
        std::vector<int> sorted = f.drawOrder;
        std::sort(sorted.begin(), sorted.end());
        std::vector<int> iota(static_cast<size_t>(t.rig.numParts()));
        std::iota(iota.begin(), iota.end(), 0);
        require(sorted == iota, path, where + "/drawOrder", "must list every part once");
        const Json& sj = fj["segments"];
        require(sj.size() == segs.size(), path, where + "/segments", "needs one entry per segment");
        for (size_t s = 0; s < segs.size(); ++s) {
            const Json& e = sj[s];
            std::array<cv::Point2d, 4> bz;
            const auto bp = pointsFrom(e["bezier"]);
            std::copy(bp.begin(), bp.end(), bz.begin());
            f.bezier.push_back(bz);
            f.curves.push_back(pointsFrom(e["curve"]));
            f.visible.push_back(e["visible"].get<std::string>());
            require(f.visible.back().size() == f.curves.back().size(), path, where + "/segments/" + std::to_string(s) + "/visible",
                    "needs one flag per curve sample");
            f.bulge.push_back(e["bulge"].get<double>());
            f.inkWidth.push_back(e["inkWidth"].get<double>());
        }
    }
    return t;
}

void writeSynthShot(const SynthShot& shot, const std::string& dir, const SynthWriteOptions& options,
                    const ProgressFn& progress) {
    require(options.format == "png" || options.format == "exr", "synth", "format",
            "is '" + options.format + "'; expected png or exr");
    namespace fs = std::filesystem;
    const std::string pattern = options.plateStem + ".####." + options.format;
    ensureDirectory(dir);
    ensureDirectory((fs::path(dir) / fs::path(pattern).parent_path()).string());
    const int n = static_cast<int>(shot.plates.size());
    std::atomic<int> done{0};
    // sRGB -> linear lookup for EXR plates (scene-linear by convention, see sequence.hpp).
    cv::Mat lut(1, 256, CV_32F);
    for (int i = 0; i < 256; ++i) lut.at<float>(i) = static_cast<float>(srgbToLinear(i / 255.0));
    cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& r) {
        for (int i = r.start; i < r.end; ++i) {
            const int frame = shot.firstFrame() + i;
            const std::string path = (fs::path(dir) / expandFramePattern(pattern, frame)).string();
            const cv::Mat& img = shot.plates[static_cast<size_t>(i)];
            if (options.format == "png") {
                writeImageAtomic(path, img, {{"Software", "ccap-synth"}});
            } else {
                cv::Mat f;
                img.convertTo(f, CV_32FC3);
                for (int y = 0; y < f.rows; ++y) {
                    float* row = f.ptr<float>(y);
                    const uchar* src = img.ptr<uchar>(y);
                    for (int x = 0; x < f.cols * 3; ++x) row[x] = lut.at<float>(src[x]);
                }
                writeImageAtomic(path, f, {{"Software", "ccap-synth"}});
            }
            const int d = ++done;
            if (progress) progress(d, n, "frame " + std::to_string(frame));
        }
    });
    GroundTruth gt = shot.truth;
    gt.plates = pattern;
    gt.rigFile = "rig.json";
    RigLabels labels = shot.labels();
    labels.plates = pattern;
    writeJsonAtomic((fs::path(dir) / "rig.json").string(), rigToJson(labels));
    writeGroundTruthFile((fs::path(dir) / "groundtruth.json").string(), gt);
}

MotionStats motionStats(const GroundTruth& t) {
    MotionStats m;
    m.points = t.rig.numPoints();
    std::vector<double> steps;
    for (size_t i = 0; i + 1 < t.frames.size(); ++i)
        for (size_t j = 0; j < t.frames[i].points.size(); ++j) steps.push_back(dist(t.frames[i].points[j], t.frames[i + 1].points[j]));
    if (!steps.empty()) {
        std::sort(steps.begin(), steps.end());
        m.meanStep = std::accumulate(steps.begin(), steps.end(), 0.0) / static_cast<double>(steps.size());
        m.medianStep = steps[steps.size() / 2];
        m.p95Step = steps[std::min(steps.size() - 1, static_cast<size_t>(0.95 * static_cast<double>(steps.size())))];
        m.maxStep = steps.back();
    }
    double sum = 0;
    long count = 0;
    for (size_t k = 0; k + 1 < t.keys.size(); ++k) {
        const int k0 = t.keys[k], k1 = t.keys[k + 1];
        const auto& a = t.at(k0).points;
        const auto& b = t.at(k1).points;
        for (int f = k0 + 1; f < k1; ++f) {
            const double w = static_cast<double>(f - k0) / (k1 - k0);
            const auto& g = t.at(f).points;
            for (size_t j = 0; j < g.size(); ++j) {
                const double e = dist(a[j] * (1 - w) + b[j] * w, g[j]);
                sum += e;
                m.linearMax = std::max(m.linearMax, e);
                ++count;
            }
        }
    }
    m.intermediatePoints = static_cast<int>(count);
    m.linearMean = count ? sum / static_cast<double>(count) : 0.0;
    double off = 0;
    long nOff = 0;
    for (const auto& f : t.frames)
        for (const auto& c : f.curves) {
            const cv::Point2d a = c.front(), b = c.back();
            const double len = dist(a, b);
            if (len < 1e-9) continue;
            for (const auto& p : c) {
                off += std::abs((b - a).cross(p - a)) / len;
                ++nOff;
            }
        }
    m.curveMeanOffset = nOff ? off / static_cast<double>(nOff) : 0.0;
    return m;
}

double distanceToTrueCurve(const GroundTruthFrame& truth, int segment, cv::Point2d p) {
    const auto& c = truth.curves.at(static_cast<size_t>(segment));
    double best = c.empty() ? std::numeric_limits<double>::infinity() : dist(c.front(), p);
    for (size_t i = 0; i + 1 < c.size(); ++i) {
        const cv::Point2d d = c[i + 1] - c[i];
        const double l2 = d.dot(d);
        const double t = l2 > 0 ? std::min(1.0, std::max(0.0, (p - c[i]).dot(d) / l2)) : 0.0;
        best = std::min(best, dist(c[i] + d * t, p));
    }
    return best;
}

CurveError curveError(const GroundTruthFrame& truth, int segment, const std::vector<cv::Point2d>& result,
                      double tolerance) {
    CurveError e;
    if (result.empty()) return e;
    if (result.size() == 1) {
        e.mean = e.max = distanceToTrueCurve(truth, segment, result[0]);
        e.within = e.mean <= tolerance ? 1.0 : 0.0;
        return e;
    }
    double sum = 0, inside = 0;
    for (size_t i = 0; i + 1 < result.size(); ++i) {
        const double len = dist(result[i], result[i + 1]);
        if (len <= 0) continue;
        const int n = std::max(1, static_cast<int>(std::ceil(len / 0.25)));
        const double step = len / n;
        for (int j = 0; j < n; ++j) {
            // Midpoint rule along each piece: every sample stands for `step` px of the result.
            const double t = (j + 0.5) / n;
            const double d = distanceToTrueCurve(truth, segment, result[i] + (result[i + 1] - result[i]) * t);
            sum += d * step;
            if (d <= tolerance) inside += step;
            e.max = std::max(e.max, d);
        }
        e.length += len;
    }
    if (e.length > 0) {
        e.mean = sum / e.length;
        e.within = inside / e.length;
    }
    return e;
}

}  // namespace ccap
}  // namespace cv

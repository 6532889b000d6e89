// Energy terms: residuals against hand-computed values, Eq. 12, gradients of every cost function,
// and the frame ranges of each sum (paper Eqs. 2-9).
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <map>
#include <memory>

#include <ceres/cost_function.h>
#include <ceres/gradient_checker.h>
#include <ceres/types.h>
#include <opencv2/imgproc.hpp>

#include <opencv2/ccap/edges.hpp>
#include <opencv2/ccap/energy.hpp>
#include <opencv2/ccap/solver.hpp>

#include "energy_terms.hpp"
#include "solver/flow_tracks.hpp"
#include "solver/problem.hpp"
#include "support_solver.hpp"

using namespace cv::ccap;

namespace {

//! A field with one edge pixel at (ex, ey): D is the L1 distance to it.
cv::Mat pointField(cv::Size size, int ex, int ey) {
    cv::Mat edges = cv::Mat::zeros(size, CV_8U);
    edges.at<uchar>(ey, ex) = 255;
    return ccap_test::l1Field(edges);
}

//! The L1 distance field of a polygon outline drawn into a 64x48 image.
cv::Mat polygonField() {
    cv::Mat edges = cv::Mat::zeros(48, 64, CV_8U);
    std::vector<cv::Point> poly = {{10, 8}, {50, 12}, {44, 40}, {14, 36}};
    cv::polylines(edges, std::vector<std::vector<cv::Point>>{poly}, true, cv::Scalar(255), 1);
    cv::circle(edges, {30, 24}, 5, cv::Scalar(255), 1);
    return ccap_test::l1Field(edges);
}

void expectGradientsMatch(const ceres::CostFunction* cost, std::vector<std::vector<double>> params,
                          double precision = 1e-5) {
    // The checker differentiates with Ridders' method; its default first step (1% of the parameter)
    // is wider than a few-pixel segment or a distance-field cell, so start from a small one.
    ceres::NumericDiffOptions nd;
    nd.ridders_relative_initial_step_size = 1e-6;
    ceres::GradientChecker checker(cost, static_cast<const std::vector<const ceres::Manifold*>*>(nullptr), nd);
    std::vector<const double*> ptrs;
    for (auto& p : params) ptrs.push_back(p.data());
    ceres::GradientChecker::ProbeResults res;
    EXPECT_TRUE(checker.Probe(ptrs.data(), precision, &res)) << res.error_log;
}

double evalResidual(const ceres::CostFunction* cost, std::vector<std::vector<double>> params, int index = 0) {
    std::vector<const double*> ptrs;
    for (auto& p : params) ptrs.push_back(p.data());
    std::vector<double> r(static_cast<size_t>(cost->num_residuals()));
    EXPECT_TRUE(cost->Evaluate(ptrs.data(), r.data(), nullptr));
    return r[static_cast<size_t>(index)];
}

}  // namespace

TEST(EnergyResidual, LengthMatchesHandValue) {
    const double a0[2] = {0, 0}, b0[2] = {3, 4}, a1[2] = {1, 1}, b1[2] = {7, 9};  // lengths 5 and 10
    double r = 0;
    LengthResidual{std::sqrt(8.0)}(a0, b0, a1, b1, &r);
    EXPECT_NEAR(r, std::sqrt(8.0) * (5.0 - 10.0), 1e-12);
    std::unique_ptr<ceres::CostFunction> c(LengthResidual::Create(8));
    EXPECT_NEAR(evalResidual(c.get(), {{0, 0}, {3, 4}, {1, 1}, {7, 9}}), std::sqrt(8.0) * -5.0, 1e-12);
}

TEST(EnergyResidual, CurvatureIsEq4Difference) {
    // f_C = (n1 - c) - (c - n2): c=(1,1), n1=(0,0), n2=(2,0) -> (0,-2); c=(1,2) -> (0,-4).
    const double c0[2] = {1, 1}, n10[2] = {0, 0}, n20[2] = {2, 0};
    const double c1[2] = {1, 2}, n11[2] = {0, 0}, n21[2] = {2, 0};
    double r[2];
    CurvatureResidual{3.0}(c0, n10, n20, c1, n11, n21, r);
    EXPECT_NEAR(r[0], 0.0, 1e-12);
    EXPECT_NEAR(r[1], 3.0 * (-2.0 - -4.0), 1e-12);
}

TEST(EnergyResidual, LocalCurvatureIgnoresRotationButNotBending) {
    const double c0[2] = {1, 1}, n10[2] = {0, 0}, n20[2] = {2, 0};
    // The same three points rotated by 90 degrees about the origin.
    const double c1[2] = {-1, 1}, n11[2] = {0, 0}, n21[2] = {0, 2};
    double r[2], p[2];
    LocalCurvatureResidual{1.0}(c0, n10, n20, c1, n11, n21, r);
    EXPECT_NEAR(r[0], 0.0, 1e-9);
    EXPECT_NEAR(r[1], 0.0, 1e-9);
    CurvatureResidual{1.0}(c0, n10, n20, c1, n11, n21, p);
    EXPECT_GT(std::hypot(p[0], p[1]), 1.0);  // the paper's term pays for the rotation
    const double c2[2] = {1, 3};             // bent further: |f| 2 -> 6
    LocalCurvatureResidual{1.0}(c0, n10, n20, c2, n10, n20, r);
    EXPECT_NEAR(std::hypot(r[0], r[1]), 4.0, 1e-9);
}

TEST(EnergyResidual, AreaIsShoelaceDifference) {
    // Unit square, then the square scaled by 2 (area 4).
    std::vector<std::vector<double>> v = {{0, 0}, {1, 0}, {1, 1}, {0, 1}, {0, 0}, {2, 0}, {2, 2}, {0, 2}};
    std::unique_ptr<ceres::CostFunction> c(AreaResidual::Create(4, 3));
    EXPECT_NEAR(evalResidual(c.get(), v), std::sqrt(3.0) * (1.0 - 4.0), 1e-12);
    // Same sign convention as rig.hpp signedArea().
    std::vector<const double*> ptrs;
    for (auto& p : v) ptrs.push_back(p.data());
    EXPECT_NEAR(shoelaceArea(ptrs.data(), 4), signedArea({{0, 0}, {1, 0}, {1, 1}, {0, 1}}), 1e-12);
}

TEST(EnergyResidual, VelocityIsSecondDifference) {
    std::unique_ptr<ceres::CostFunction> c(VelocityResidual::Create(4));
    // (c1 - c0) - (c2 - c1) = (1,0) - (2,0) = (-1, 0)
    EXPECT_NEAR(evalResidual(c.get(), {{0, 0}, {1, 0}, {3, 0}}, 0), -2.0, 1e-12);
    EXPECT_NEAR(evalResidual(c.get(), {{0, 0}, {1, 0}, {3, 0}}, 1), 0.0, 1e-12);
}

TEST(EnergyResidual, RegionIsVertexMeanMinusCentre) {
    std::unique_ptr<ceres::CostFunction> c(RegionResidual::Create(4, {1, 2}, 32));
    const std::vector<std::vector<double>> sq = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};  // mean (0.5, 0.5)
    EXPECT_NEAR(evalResidual(c.get(), sq, 0), std::sqrt(32.0) * -0.5, 1e-12);
    EXPECT_NEAR(evalResidual(c.get(), sq, 1), std::sqrt(32.0) * -1.5, 1e-12);
}

TEST(EnergyResidual, TrackIsOffsetTimesItsDeadZoneFactor) {
    // c - t = (3, 4), |c - t|^2 = 25, zone 3: factor 25 / 34.
    std::unique_ptr<ceres::CostFunction> c(TrackResidual::Create({1, 2}, 3, 16));
    EXPECT_NEAR(evalResidual(c.get(), {{4, 6}}, 0), 4.0 * 3 * 25 / 34, 1e-12);
    EXPECT_NEAR(evalResidual(c.get(), {{4, 6}}, 1), 4.0 * 4 * 25 / 34, 1e-12);
    // Far beyond the zone it is the plain offset; at the target its derivative is finite and zero.
    EXPECT_NEAR(evalResidual(c.get(), {{301, 2}}, 0) / (4.0 * 300), 1.0, 1e-4);
    std::vector<double> at = {1, 2}, r(2), j(4);
    const double* v[] = {at.data()};
    double* jp[] = {j.data()};
    ASSERT_TRUE(c->Evaluate(v, r.data(), jp));
    for (double x : j) EXPECT_EQ(x, 0.0);
    expectGradientsMatch(c.get(), {{2.5, 0.5}});
    // No zone: RegionResidual's one-vertex offset.
    std::unique_ptr<ceres::CostFunction> plain(TrackResidual::Create({1, 2}, 0, 16));
    EXPECT_NEAR(evalResidual(plain.get(), {{4, 6}}, 0), 4.0 * 3, 1e-12);
}

TEST(EnergyResidual, TrackMeasuresItsOffsetThroughItsMetric) {
    // Across x in full, along y at half: A (3, 4) = (3, 2), |A d|^2 = 13, zone 3: factor 13 / 22.
    const cv::Matx22d metric(1, 0, 0, 0.5);
    std::unique_ptr<ceres::CostFunction> c(TrackResidual::Create({1, 2}, 3, 16, metric));
    EXPECT_NEAR(evalResidual(c.get(), {{4, 6}}, 0), 4.0 * 3 * 13 / 22, 1e-12);
    EXPECT_NEAR(evalResidual(c.get(), {{4, 6}}, 1), 4.0 * 2 * 13 / 22, 1e-12);
    expectGradientsMatch(c.get(), {{2.5, 0.5}});
    // A rotated metric (the line at 45 degrees): an offset along the line counts by its factor only.
    const double h = std::sqrt(0.5), a = 0.3;
    const cv::Matx21d n(h, -h), t(h, h);
    std::unique_ptr<ceres::CostFunction> rotated(TrackResidual::Create({0, 0}, 0, 1, n * n.t() + t * t.t() * a));
    EXPECT_NEAR(evalResidual(rotated.get(), {{5, 5}}, 0), a * 5, 1e-9);
    EXPECT_NEAR(evalResidual(rotated.get(), {{5, 5}}, 1), a * 5, 1e-9);
    EXPECT_NEAR(evalResidual(rotated.get(), {{5, -5}}, 0), 5, 1e-9);
}

TEST(EnergyResidual, ShapeIsVertexMinusItsAffineKeyImage) {
    // u = (1, 2) under [2 0 1; 0 3 -1] lands at (3, 5); the vertex at (5, 6) is off by (2, 1).
    std::unique_ptr<ceres::CostFunction> c(ShapeResidual::Create({1, 2}, 4));
    EXPECT_NEAR(evalResidual(c.get(), {{5, 6}, {2, 0, 1, 0, 3, -1}}, 0), 2 * 2.0, 1e-12);
    EXPECT_NEAR(evalResidual(c.get(), {{5, 6}, {2, 0, 1, 0, 3, -1}}, 1), 2 * 1.0, 1e-12);
    EXPECT_NEAR(evalResidual(c.get(), {{3, 5}, {2, 0, 1, 0, 3, -1}}, 0), 0.0, 1e-12);
}

TEST(EnergyField, PaperExtensionIsEq12) {
    const cv::Mat d = pointField({20, 16}, 10, 7);
    const DistanceSampler s(d, FieldInterpolation::Paper);
    // At pixel centres it is D itself.
    EXPECT_DOUBLE_EQ(s(12, 9), 4.0);
    // Between them: min over the 4 corners of D + L1 offset; with one edge pixel that is the L1 distance.
    double dx = 0, dy = 0;
    EXPECT_NEAR(s(12.25, 7.5, &dx, &dy), 2.75, 1e-12);
    EXPECT_EQ(dx, 1.0);
    EXPECT_EQ(dy, 1.0);
    EXPECT_NEAR(s(8.5, 5.25, &dx, &dy), 1.5 + 1.75, 1e-12);
    EXPECT_EQ(dx, -1.0);
    EXPECT_EQ(dy, -1.0);
    // Hand check of Eq. 12 on a cell with unequal corners.
    const double x = 3.3, y = 4.6;
    const double v = std::min({d.at<float>(4, 3) + 0.3 + 0.6, d.at<float>(4, 4) + 0.7 + 0.6,
                               d.at<float>(5, 3) + 0.3 + 0.4, d.at<float>(5, 4) + 0.7 + 0.4});
    EXPECT_NEAR(s(x, y), v, 1e-6);
}

TEST(EnergyField, OutsideIsClampedPlusFinitePenalty) {
    const cv::Mat d = pointField({20, 16}, 10, 7);
    const DistanceSampler s(d, FieldInterpolation::Paper, 2.0);
    double dx = 0, dy = 0;
    EXPECT_NEAR(s(-3, 7, &dx, &dy), 10.0 + 2.0 * 3, 1e-12);
    EXPECT_EQ(dx, -2.0);  // the penalty pulls the point back in
    EXPECT_NEAR(s(25, 20, &dx, &dy), (9 + 8) + 2.0 * (6 + 5), 1e-12);
    EXPECT_EQ(dx, 2.0);
    EXPECT_EQ(dy, 2.0);
    for (auto interp : {FieldInterpolation::Bilinear, FieldInterpolation::Bicubic}) {
        const DistanceSampler b(d, interp, 2.0);
        EXPECT_NEAR(b(-3, 7), 10.0 + 6.0, 1e-9);
        EXPECT_TRUE(std::isfinite(b(-1e6, 1e6)));
    }
}

TEST(EnergyField, AgreesWithEdgesPaperDistance) {
    const cv::Mat d = polygonField();
    const DistanceSampler s(d, FieldInterpolation::Paper, 1.0);
    cv::RNG rng(3);
    for (int i = 0; i < 200; ++i) {
        const double x = rng.uniform(-5.0, 70.0), y = rng.uniform(-5.0, 55.0);
        EXPECT_NEAR(s(x, y), paperDistance(d, x, y, 1.0), 1e-5) << x << ", " << y;
    }
}

TEST(EnergyField, InterpolationsAgreeAtPixelCentres) {
    const cv::Mat d = polygonField();
    for (auto interp : {FieldInterpolation::Paper, FieldInterpolation::Bilinear, FieldInterpolation::Bicubic}) {
        const DistanceSampler s(d, interp);
        for (int y = 0; y < d.rows; y += 5)
            for (int x = 0; x < d.cols; x += 7) EXPECT_NEAR(s(x, y), d.at<float>(y, x), 1e-6);
    }
}

TEST(EnergyResidual, EdgeIsSegmentDistanceOfEq7) {
    const cv::Mat d = pointField({20, 16}, 10, 7);
    const DistanceSampler s(d, FieldInterpolation::Paper);
    // t = 3 samples on (12,7)-(14,9): (12,7), (13,8), (14,9) -> 2 + 4 + 6.
    EXPECT_NEAR(segmentDistance(s, {12, 7}, {14, 9}, 3), 12.0, 1e-12);
    std::unique_ptr<ceres::CostFunction> sum(EdgeResidual::Create(s, 3, EdgeResidualKind::SegmentSum, 4));
    EXPECT_EQ(sum->num_residuals(), 1);
    EXPECT_NEAR(evalResidual(sum.get(), {{12, 7}, {14, 9}}), 2.0 * 12.0, 1e-12);
    std::unique_ptr<ceres::CostFunction> per(EdgeResidual::Create(s, 3, EdgeResidualKind::PerSample, 4));
    EXPECT_EQ(per->num_residuals(), 3);
    EXPECT_NEAR(evalResidual(per.get(), {{12, 7}, {14, 9}}, 1), 2.0 * 4.0, 1e-12);
    EXPECT_DOUBLE_EQ(segmentSampleParameter(0, 4), 0.0);
    EXPECT_DOUBLE_EQ(segmentSampleParameter(3, 4), 1.0);
}

TEST(EnergyGradient, AutodiffTermsMatchNumericDifferences) {
    cv::RNG rng(11);
    auto pt = [&]() { return std::vector<double>{rng.uniform(0.0, 50.0), rng.uniform(0.0, 50.0)}; };
    for (int trial = 0; trial < 5; ++trial) {
        std::unique_ptr<ceres::CostFunction> length(LengthResidual::Create(8));
        expectGradientsMatch(length.get(), {pt(), pt(), pt(), pt()});
        std::unique_ptr<ceres::CostFunction> curv(CurvatureResidual::Create(9));
        expectGradientsMatch(curv.get(), {pt(), pt(), pt(), pt(), pt(), pt()});
        std::unique_ptr<ceres::CostFunction> local(LocalCurvatureResidual::Create(9));
        expectGradientsMatch(local.get(), {pt(), pt(), pt(), pt(), pt(), pt()});
        std::unique_ptr<ceres::CostFunction> area(AreaResidual::Create(5, 3));
        expectGradientsMatch(area.get(), {pt(), pt(), pt(), pt(), pt(), pt(), pt(), pt(), pt(), pt()});
        std::unique_ptr<ceres::CostFunction> vel(VelocityResidual::Create(4));
        expectGradientsMatch(vel.get(), {pt(), pt(), pt()});
        std::unique_ptr<ceres::CostFunction> region(RegionResidual::Create(3, {20, 30}, 32));
        expectGradientsMatch(region.get(), {pt(), pt(), pt()});
        std::unique_ptr<ceres::CostFunction> shape(
            ShapeResidual::Create({rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5)}, 20));
        expectGradientsMatch(shape.get(), {pt(), {rng.uniform(-40.0, 40.0), rng.uniform(-40.0, 40.0), pt()[0],
                                                  rng.uniform(-40.0, 40.0), rng.uniform(-40.0, 40.0), pt()[1]}});
    }
}

TEST(EnergyGradient, EdgeAnalyticDerivativesMatchNumericDifferences) {
    const cv::Mat d = polygonField();
    cv::RNG rng(5);
    for (auto interp : {FieldInterpolation::Paper, FieldInterpolation::Bilinear, FieldInterpolation::Bicubic}) {
        const DistanceSampler s(d, interp);
        for (auto kind : {EdgeResidualKind::SegmentSum, EdgeResidualKind::PerSample}) {
            std::unique_ptr<ceres::CostFunction> edge(EdgeResidual::Create(s, 5, kind, 4));
            for (int trial = 0; trial < 20; ++trial) {
                // Random points; Eq. 12 is piecewise linear, a central difference straddles a kink
                // with negligible probability at the checker's step.
                std::vector<double> a = {rng.uniform(2.0, 60.0), rng.uniform(2.0, 45.0)};
                std::vector<double> b = {rng.uniform(2.0, 60.0), rng.uniform(2.0, 45.0)};
                expectGradientsMatch(edge.get(), {a, b}, 1e-5);
            }
        }
    }
    // Outside the image the penalty slope is checked too.
    const DistanceSampler s(d, FieldInterpolation::Bilinear, 1.5);
    std::unique_ptr<ceres::CostFunction> edge(EdgeResidual::Create(s, 4, EdgeResidualKind::PerSample, 4));
    expectGradientsMatch(edge.get(), {{-7.3, 20.2}, {70.6, 52.1}}, 1e-5);
}

namespace {
// A 3-frame subsequence of one triangle: keys 10 and 12, frame 11 intermediate.
struct TinyShot {
    Shot shot;
    std::map<int, Positions> xy;
    Centres centres;
    cv::Mat field;
    TinyShot() {
        shot.rig = Rig({"a", "b", "c"}, {{"tri", {0, 1, 2}}}, "tiny");
        shot.firstFrame = 10;
        shot.lastFrame = 12;
        shot.keys = {10, 12};
        shot.imageSize = {40, 30};
        xy[10] = {{5, 5}, {15, 5}, {5, 15}};
        xy[11] = {{6, 5}, {17, 6}, {6, 16}};
        xy[12] = {{8, 5}, {18, 5}, {8, 15}};
        shot.keyPositions = {{10, xy[10]}, {12, xy[12]}};
        PartCentre c;
        c.xy = {10, 10};
        centres.frames[11] = {c};
        field = pointField({40, 30}, 20, 10);
    }
};
}  // namespace

TEST(EnergyTotal, FrameRangesOfEachSumFollowThePaper) {
    TinyShot t;
    SolveOptions o = paperOptions();
    o.edgeSamples = 3;
    const Subsequence sub{0, 10, 12};
    const TermEnergies e = evaluatePaperEnergy(t.shot, sub, t.xy, &t.centres, [&](int) { return t.field; }, o);
    auto len = [](cv::Point2d a, cv::Point2d b) { return cv::norm(a - b); };
    // Eq. 2: pairs (10,11), (11,12) over the 3 segments.
    double el = 0;
    const int segs[3][2] = {{0, 1}, {1, 2}, {2, 0}};
    for (int f = 10; f < 12; ++f)
        for (auto& s : segs) {
            const double d = len(t.xy[f][s[0]], t.xy[f][s[1]]) - len(t.xy[f + 1][s[0]], t.xy[f + 1][s[1]]);
            el += d * d;
        }
    EXPECT_NEAR(e.length, el, 1e-9);
    // Eq. 3/4 with each point's neighbours in the triangle (predecessor, successor).
    double ec = 0;
    for (int f = 10; f < 12; ++f)
        for (int j = 0; j < 3; ++j) {
            const auto& nb = t.shot.rig.curvatureNeighbours()[j];
            auto fc = [&](int g) { return (t.xy[g][nb[0]] - t.xy[g][j]) - (t.xy[g][j] - t.xy[g][nb[1]]); };
            const cv::Point2d d = fc(f) - fc(f + 1);
            ec += d.dot(d);
        }
    EXPECT_NEAR(e.curvature, ec, 1e-9);
    // Eq. 5
    double ea = 0;
    for (int f = 10; f < 12; ++f) {
        const double d = signedArea(t.xy[f]) - signedArea(t.xy[f + 1]);
        ea += d * d;
    }
    EXPECT_NEAR(e.area, ea, 1e-9);
    // Eq. 6: one triple (10, 11, 12).
    double ev = 0;
    for (int j = 0; j < 3; ++j) {
        const cv::Point2d d = (t.xy[11][j] - t.xy[10][j]) - (t.xy[12][j] - t.xy[11][j]);
        ev += d.dot(d);
    }
    EXPECT_NEAR(e.velocity, ev, 1e-9);
    // Eq. 8: intermediate frame 11 only, every segment, t = 3.
    const DistanceSampler s(t.field, FieldInterpolation::Paper);
    double ee = 0;
    for (auto& sg : segs) {
        const double v = segmentDistance(s, t.xy[11][sg[0]], t.xy[11][sg[1]], 3);
        ee += v * v;
    }
    EXPECT_NEAR(e.edge, ee, 1e-9);
    // Eq. 9: frame 11 only.
    const cv::Point2d dc = vertexMean(t.xy[11]) - cv::Point2d(10, 10);
    EXPECT_NEAR(e.region, dc.dot(dc), 1e-9);
    EXPECT_NEAR(e.total, 8 * el + 9 * ec + 3 * ea + 4 * ev + 4 * ee + 32 * dc.dot(dc), 1e-6);
}

namespace {
//! A textured quad on grey, drawn at offset (dx, dy).
cv::Mat quadImage(double dx, double dy) {
    cv::Mat img(60, 80, CV_8UC3, cv::Scalar(128, 128, 128));
    std::vector<cv::Point> q;
    for (auto p : {cv::Point2d(20, 15), cv::Point2d(50, 18), cv::Point2d(48, 42), cv::Point2d(22, 40)})
        q.emplace_back(cvRound((p.x + dx) * 16), cvRound((p.y + dy) * 16));
    cv::fillPoly(img, std::vector<std::vector<cv::Point>>{q}, cv::Scalar(40, 90, 200), cv::LINE_AA, 4);
    cv::circle(img, cv::Point(cvRound((35 + dx) * 16), cvRound((28 + dy) * 16)), 6 * 16, cv::Scalar(230, 230, 60), -1,
               cv::LINE_AA, 4);
    cv::Mat blurred;
    cv::GaussianBlur(img, blurred, cv::Size(), 1.0);
    return blurred;
}
const std::vector<cv::Point2d> kQuad = {{20, 15}, {50, 18}, {48, 42}, {22, 40}};
}  // namespace

TEST(EnergyAppearance, SamplesAreAffineCoordinatesOfTheKeyPolygon) {
    const AppearanceSamples s = appearanceSamples(quadImage(0, 0), kQuad, 50);
    ASSERT_FALSE(s.points.empty());
    EXPECT_LE(s.points.size(), 50u);
    for (size_t i = 0; i < s.points.size(); ++i) {
        cv::Point2d back(0, 0);
        double sum = 0;
        for (size_t v = 0; v < kQuad.size(); ++v) {
            back += kQuad[v] * s.weights[i][v];
            sum += s.weights[i][v];
        }
        EXPECT_NEAR(sum, 1.0, 1e-9);
        EXPECT_NEAR(back.x, s.points[i].x, 1e-9);
        EXPECT_NEAR(back.y, s.points[i].y, 1e-9);
    }
    // At the key polygon itself every residual is zero.
    std::unique_ptr<ceres::CostFunction> c(AppearanceResidual::Create(ImageSampler(quadImage(0, 0)), s, 0.2, 1.0));
    std::vector<std::vector<double>> v;
    for (const auto& p : kQuad) v.push_back({p.x, p.y});
    std::vector<const double*> ptrs;
    for (auto& p : v) ptrs.push_back(p.data());
    std::vector<double> r(static_cast<size_t>(c->num_residuals()));
    c->Evaluate(ptrs.data(), r.data(), nullptr);
    for (double e : r) EXPECT_NEAR(e, 0.0, 1e-5);
}

TEST(EnergyAppearance, GradientMatchesNumericDifferencesAndPointsTowardsTheMotion) {
    const AppearanceSamples s = appearanceSamples(quadImage(0, 0), kQuad, 40);
    const ImageSampler moved(quadImage(2.5, -1.5));
    std::unique_ptr<ceres::CostFunction> c(AppearanceResidual::Create(moved, s, 0.2, 3.0));
    std::vector<std::vector<double>> v;
    for (const auto& p : kQuad) v.push_back({p.x + 0.3, p.y + 0.2});
    expectGradientsMatch(c.get(), v, 1e-4);
    // Gauss-Newton step of the appearance alone moves the polygon with the picture (+x, -y).
    std::vector<const double*> ptrs;
    for (auto& p : v) ptrs.push_back(p.data());
    const int nr = c->num_residuals();
    std::vector<double> r(static_cast<size_t>(nr));
    std::vector<std::vector<double>> jac(4, std::vector<double>(static_cast<size_t>(nr) * 2));
    std::vector<double*> jp;
    for (auto& j : jac) jp.push_back(j.data());
    c->Evaluate(ptrs.data(), r.data(), jp.data());
    double gx = 0, gy = 0;  // gradient of 1/2 |r|^2 wrt a common translation
    for (int k = 0; k < nr; ++k)
        for (int i = 0; i < 4; ++i) {
            gx += r[static_cast<size_t>(k)] * jac[static_cast<size_t>(i)][static_cast<size_t>(k) * 2];
            gy += r[static_cast<size_t>(k)] * jac[static_cast<size_t>(i)][static_cast<size_t>(k) * 2 + 1];
        }
    EXPECT_LT(gx, 0);  // descent direction -g has +x
    EXPECT_GT(gy, 0);  // and -y
}

TEST(EnergyKeyLine, WeightsFallFromOnTheLineToOffIt) {
    // One horizontal edge line at y = 20; D is the distance to it.
    cv::Mat edges = cv::Mat::zeros(48, 64, CV_8U);
    cv::line(edges, {0, 20}, {63, 20}, cv::Scalar(255));
    const DistanceSampler key(ccap_test::l1Field(edges), FieldInterpolation::Paper);
    // On the line: every sample counts.
    for (double w : keyLineWeights(key, {5, 20}, {55, 20}, 5, 2, 5)) EXPECT_DOUBLE_EQ(w, 1.0);
    // A chord from the line (y 20) to 8 px off it (y 28): D along it is 0, 2, 4, 6, 8.
    const std::vector<double> w = keyLineWeights(key, {10, 20}, {10, 28}, 5, 2, 5);
    ASSERT_EQ(w.size(), 5u);
    EXPECT_DOUBLE_EQ(w[0], 1.0);
    EXPECT_DOUBLE_EQ(w[1], 1.0);              // D = 2 = near
    EXPECT_NEAR(w[2], (5.0 - 4.0) / 3.0, 1e-12);  // linear between near and far
    EXPECT_DOUBLE_EQ(w[3], 0.0);
    EXPECT_DOUBLE_EQ(w[4], 0.0);
}

TEST(EnergyKeyLine, ZeroWeightSamplesAddNothingToTheEdgeResidual) {
    const cv::Mat d = polygonField();
    const DistanceSampler s(d, FieldInterpolation::Bilinear);
    const std::vector<double> a = {12.3, 20.1}, b = {40.2, 31.7};
    std::unique_ptr<ceres::CostFunction> all(EdgeResidual::Create(s, 5, EdgeResidualKind::PerSample, 4));
    std::unique_ptr<ceres::CostFunction> some(
        EdgeResidual::Create(s, 5, EdgeResidualKind::PerSample, 4, {1.0, 0.0, 0.5, 0.0, 1.0}));
    EXPECT_DOUBLE_EQ(evalResidual(some.get(), {a, b}, 0), evalResidual(all.get(), {a, b}, 0));
    EXPECT_DOUBLE_EQ(evalResidual(some.get(), {a, b}, 1), 0.0);
    EXPECT_DOUBLE_EQ(evalResidual(some.get(), {a, b}, 2), 0.5 * evalResidual(all.get(), {a, b}, 2));
    expectGradientsMatch(some.get(), {a, b}, 1e-5);
}

TEST(EnergyFlow, SamplerReadsTheFieldAndItsDerivatives) {
    // u = 0.5 x + 2, v = -0.25 y + 1: bicubic interpolation is exact on a linear field away from the border.
    cv::Mat flow(40, 50, CV_32FC2);
    for (int y = 0; y < flow.rows; ++y)
        for (int x = 0; x < flow.cols; ++x) flow.at<cv::Vec2f>(y, x) = {static_cast<float>(0.5 * x + 2), static_cast<float>(-0.25 * y + 1)};
    const FlowSampler s(flow);
    double j[4];
    const cv::Vec2d u = s(20.3, 17.6, j);
    EXPECT_NEAR(u[0], 0.5 * 20.3 + 2, 1e-5);
    EXPECT_NEAR(u[1], -0.25 * 17.6 + 1, 1e-5);
    EXPECT_NEAR(j[0], 0.5, 1e-5);
    EXPECT_NEAR(j[1], 0.0, 1e-5);
    EXPECT_NEAR(j[2], 0.0, 1e-5);
    EXPECT_NEAR(j[3], -0.25, 1e-5);
}

TEST(EnergyFlow, ResidualIsTheMissAfterTheFlowAndItsGradientIsRight) {
    cv::Mat flow(40, 50, CV_32FC2);
    for (int y = 0; y < flow.rows; ++y)
        for (int x = 0; x < flow.cols; ++x)
            flow.at<cv::Vec2f>(y, x) = {static_cast<float>(3 + std::sin(0.2 * x)), static_cast<float>(-2 + std::cos(0.15 * y))};
    const FlowSampler s(flow);
    std::unique_ptr<ceres::CostFunction> cost(FlowResidual::Create(s, 9));
    const double x = 21.4, y = 13.2;
    const cv::Vec2d u = s(x, y);
    // Landing exactly where the flow says costs nothing; 1 px off in x costs sqrt(9) * 1.
    EXPECT_NEAR(evalResidual(cost.get(), {{x, y}, {x + u[0], y + u[1]}}, 0), 0.0, 1e-12);
    EXPECT_NEAR(evalResidual(cost.get(), {{x, y}, {x + u[0] + 1, y + u[1]}}, 0), 3.0, 1e-12);
    cv::RNG rng(3);
    for (int trial = 0; trial < 10; ++trial)
        expectGradientsMatch(cost.get(), {{rng.uniform(5.0, 45.0), rng.uniform(5.0, 35.0)},
                                          {rng.uniform(5.0, 45.0), rng.uniform(5.0, 35.0)}},
                             1e-5);
}

TEST(EnergyFlow, DenseFlowFindsAFlatColourDrawingsShift) {
    // A flat-colour cel with an ink outline, moved by (4, -3) px.
    auto draw = [](cv::Point2i offset) {
        cv::Mat img(120, 160, CV_8UC3, cv::Scalar(235, 240, 245));
        const std::vector<cv::Point> poly = {{50, 40}, {100, 35}, {110, 80}, {60, 90}};
        std::vector<cv::Point> moved;
        for (const auto& p : poly) moved.push_back(p + offset);
        cv::fillPoly(img, std::vector<std::vector<cv::Point>>{moved}, cv::Scalar(40, 160, 230));
        cv::polylines(img, std::vector<std::vector<cv::Point>>{moved}, true, cv::Scalar(20, 20, 20), 2);
        cv::circle(img, cv::Point(80, 60) + offset, 8, cv::Scalar(200, 60, 60), -1);
        return img;
    };
    const cv::Mat flow = denseFlow(draw({0, 0}), draw({4, -3}));
    ASSERT_EQ(flow.type(), CV_32FC2);
    const FlowSampler s(flow);
    for (const cv::Point2d p : {cv::Point2d(50, 40), cv::Point2d(100, 35), cv::Point2d(80, 60), cv::Point2d(60, 90)}) {
        const cv::Vec2d u = s(p.x, p.y);
        EXPECT_NEAR(u[0], 4.0, 1.0) << p;
        EXPECT_NEAR(u[1], -3.0, 1.0) << p;
    }
}

namespace {

// A shot of one subsequence 0..frames-1 whose keys hold the given positions (only what the tracks read).
Shot trackShot(int frames, const Positions& first, const Positions& last) {
    Shot shot;
    shot.firstFrame = 0;
    shot.lastFrame = frames - 1;
    shot.keys = {0, frames - 1};
    shot.keyPositions = {{0, first}, {frames - 1, last}};
    return shot;
}

}  // namespace

// Plates 0..frames-1 of a textured cel moving by @p step px per frame over a flat background under
// 8x8 block noise of sigma @p noise, as in compressed video.
std::map<int, cv::Mat> texturedCelPlates(int frames, cv::Point2d step, double noise) {
    cv::RNG rng(11);
    cv::Mat texture(60, 80, CV_8UC3);
    rng.fill(texture, cv::RNG::UNIFORM, 40, 220);
    cv::GaussianBlur(texture, texture, cv::Size(), 1.5);
    std::map<int, cv::Mat> plates;
    for (int f = 0; f < frames; ++f) {
        cv::Mat img(160, 220, CV_8UC3, cv::Scalar(230, 235, 240));
        const cv::Point at(60 + static_cast<int>(step.x) * f, 60 + static_cast<int>(step.y) * f);
        texture.copyTo(img(cv::Rect(at, texture.size())));
        cv::Mat blocks(img.rows / 8, img.cols / 8, CV_32FC3);
        rng.fill(blocks, cv::RNG::NORMAL, 0, noise);
        cv::resize(blocks, blocks, img.size(), 0, 0, cv::INTER_NEAREST);
        cv::Mat noisy;
        img.convertTo(noisy, CV_32FC3);
        noisy += blocks;
        noisy.convertTo(plates[f], CV_8UC3);
    }
    return plates;
}

TEST(FlowTracks, LucasKanadeFollowsATexturedDrawingThroughBlockNoise) {
    // A textured cel moving (3, -2) px per frame under 8x8 block noise, as in compressed video.
    const cv::Point2d step(3, -2);
    const int frames = 7;
    const std::map<int, cv::Mat> plates = texturedCelPlates(frames, step, 4);
    const Positions first = {{75, 70}, {120, 100}, {95, 85}};
    Positions last;
    for (const cv::Point2d& p : first) last.push_back(p + step * (frames - 1));
    const Shot shot = trackShot(frames, first, last);
    const Subsequence sub{0, 0, frames - 1};
    const detail::Tracks lk[2] = {detail::lucasKanadeTrack(shot, sub, plates, 0, 1.0),
                                  detail::lucasKanadeTrack(shot, sub, plates, 1, 1.0)};
    for (int f = 0; f < frames; ++f)
        for (size_t p = 0; p < first.size(); ++p)
            for (int d = 0; d < 2; ++d) {
                const cv::Point2d truth = first[p] + step * f;
                EXPECT_LT(cv::norm(lk[d].at(f)[p] - truth), 1.0) << "frame " << f << " point " << p << " dir " << d;
            }
    for (size_t p = 0; p < first.size(); ++p) EXPECT_LT(detail::loopMiss(shot, sub, lk, p), 1.0);
    const std::vector<double> trust = detail::loopTrust(shot, sub, lk, 5.0);
    for (double t : trust) EXPECT_GT(t, 0.96);
}

TEST(FlowTracks, EachPointTakesTheTrackerWhoseLoopClosesBetter) {
    // Two points over frames 0..4. Tracker a lands point 0 4 px off the last key and point 1 on it;
    // tracker b lands point 0 1 px off and point 1 6 px off. Each tracker marks its intermediate frames
    // (tag) so that the test can tell whose track a point ended with.
    const Positions first = {{10, 10}, {50, 20}}, last = {{30, 10}, {50, 60}};
    const Shot shot = trackShot(5, first, last);
    const Subsequence sub{0, 0, 4};
    auto tracker = [&](cv::Point2d miss0, cv::Point2d miss1, double tag) {
        std::array<detail::Tracks, 2> t;
        for (int f = 0; f <= 4; ++f) {
            const double s = f / 4.0, mark = f > 0 && f < 4 ? tag : 0.0;
            t[0][f] = {first[0] + (last[0] - first[0]) * s + miss0 * s + cv::Point2d(mark, 0),
                       first[1] + (last[1] - first[1]) * s + miss1 * s + cv::Point2d(mark, 0)};
            t[1][f] = {first[0] + (last[0] - first[0]) * s + cv::Point2d(mark, 0),
                       first[1] + (last[1] - first[1]) * s + cv::Point2d(mark, 0)};
        }
        return t;
    };
    std::array<detail::Tracks, 2> a = tracker({0, 4}, {0, 0}, 0.0);
    const std::array<detail::Tracks, 2> b = tracker({1, 0}, {0, 6}, 0.25);
    EXPECT_NEAR(detail::loopMiss(shot, sub, a.data(), 0), 4.0, 1e-12);
    EXPECT_NEAR(detail::loopMiss(shot, sub, a.data(), 1), 0.0, 1e-12);
    EXPECT_NEAR(detail::loopMiss(shot, sub, b.data(), 0), 1.0, 1e-12);
    EXPECT_NEAR(detail::loopMiss(shot, sub, b.data(), 1), 6.0, 1e-12);
    EXPECT_EQ(detail::takeBetterClosingTracks(shot, sub, a.data(), b.data()), 1);
    for (size_t d = 0; d < 2; ++d)
        for (int f = 0; f <= 4; ++f) {
            EXPECT_EQ(a[d].at(f)[0], b[d].at(f)[0]) << "point 0 takes b's track, frame " << f;
            EXPECT_EQ(a[d].at(f)[1], tracker({0, 4}, {0, 0}, 0.0)[d].at(f)[1]) << "point 1 keeps a's, frame " << f;
        }
    const std::vector<double> trust = detail::loopTrust(shot, sub, a.data(), 5.0);
    EXPECT_NEAR(trust[0], std::exp(-(1.0 / 5) * (1.0 / 5)), 1e-12);
    EXPECT_NEAR(trust[1], 1.0, 1e-12);
    // A tie keeps the first tracker's.
    std::array<detail::Tracks, 2> c = tracker({0, 4}, {0, 0}, 0.0);
    EXPECT_EQ(detail::takeBetterClosingTracks(shot, sub, c.data(), tracker({0, 4}, {0, 0}, 0.5).data()), 0);
    EXPECT_EQ(c[0].at(2)[0], tracker({0, 4}, {0, 0}, 0.0)[0].at(2)[0]);
}

TEST(FlowTracks, RoundTripFlagsATrackFromTheFrameItWentWrong) {
    // LK's track of a textured cel, then point 0 knocked 12 px off from frame 3 on (a lost track):
    // its round-trip miss is small up to frame 2 and large from frame 3, and stays large (the maximum).
    const cv::Point2d step(3, -2);
    const int frames = 6;
    const std::map<int, cv::Mat> plates = texturedCelPlates(frames, step, 2);
    const Positions first = {{75, 70}, {120, 100}};
    Positions last;
    for (const cv::Point2d& p : first) last.push_back(p + step * (frames - 1));
    const Shot shot = trackShot(frames, first, last);
    const Subsequence sub{0, 0, frames - 1};
    detail::Tracks lk = detail::lucasKanadeTrack(shot, sub, plates, 0, 1.0);
    for (int f = 3; f < frames; ++f) lk[f][0] += cv::Point2d(12, 0);
    const auto miss = detail::lucasKanadeRoundTrip(sub, plates, lk, 0, 1.0);
    EXPECT_EQ(miss.at(0)[0], 0.0);
    for (int f = 1; f < frames; ++f) {
        EXPECT_LT(miss.at(f)[1], 0.5) << "frame " << f;
        if (f < 3) EXPECT_LT(miss.at(f)[0], 0.5) << "frame " << f;
        else EXPECT_GT(miss.at(f)[0], 8.0) << "frame " << f;
    }
}

TEST(FlowTracks, RoundTripTargetsBlendTheTracksThatHeld) {
    // Frames 0..4, three points; track 0 at x = 0, track 1 at x = 10 on every frame. Point 0: both
    // held (miss 0); point 1: track 0 lost (miss 6 tolerances); point 2: both lost.
    const Subsequence sub{0, 0, 4};
    detail::Tracks track[2];
    std::map<int, std::vector<double>> miss[2];
    for (int f = 0; f <= 4; ++f) {
        track[0][f] = Positions(3, cv::Point2d(0, 5));
        track[1][f] = Positions(3, cv::Point2d(10, 5));
        miss[0][f] = {0.0, 12.0, 12.0};
        miss[1][f] = {0.0, 0.0, 12.0};
    }
    const detail::TrackTargets t = detail::roundTripTargets(sub, track, miss, 2.0);
    EXPECT_EQ(t.xy.size(), 3u);  // intermediate frames only
    for (int f = 1; f <= 3; ++f) {
        const double s = f / 4.0;
        EXPECT_NEAR(t.xy.at(f)[0].x, 10 * s, 1e-9);  // the time blend
        EXPECT_NEAR(t.trust.at(f)[0], 1.0, 1e-12);
        EXPECT_NEAR(t.xy.at(f)[1].x, 10.0, 1e-6);  // the track that held, alone
        EXPECT_NEAR(t.trust.at(f)[1], 1.0, 1e-12);
        EXPECT_NEAR(t.xy.at(f)[2].x, 10 * s, 1e-6);  // nothing held: the time blend, no trust
        EXPECT_LT(t.trust.at(f)[2], 1e-12);
        EXPECT_EQ(t.xy.at(f)[0].y, 5.0);
    }
    // The dense flow's tracks 3 px from each LK track, at an agreement tolerance of 3: factor exp(-1).
    detail::Tracks other[2] = {track[0], track[1]};
    for (int d = 0; d < 2; ++d)
        for (auto& [f, xy] : other[d])
            for (auto& p : xy) p.y += 3;
    const detail::TrackTargets a = detail::roundTripTargets(sub, track, miss, 2.0, other, 3.0);
    EXPECT_NEAR(a.trust.at(2)[0], std::exp(-1.0), 1e-12);
    EXPECT_NEAR(a.xy.at(2)[0].x, 5.0, 1e-9);
}

TEST(FlowTracks, TheDeadZoneShrinksToTheSpreadOfTwoTracksThatHeld) {
    // Frames 0..2, four points. Point 0: both tracks held and agree to 0.5 px; point 1: both held, 10 px
    // apart; point 2: only the forward track held; point 3: both half trusted, on top of each other.
    const Subsequence sub{0, 0, 2};
    detail::Tracks track[2];
    std::map<int, std::vector<double>> miss[2];
    for (int f = 0; f <= 2; ++f) {
        track[0][f] = {{0, 0}, {0, 0}, {0, 0}, {0, 0}};
        track[1][f] = {{0.5, 0}, {0, 10}, {0, 0}, {0, 0}};
        const double half = 2.0 * std::sqrt(std::log(2.0));  // exp(-(half / 2)^2) = 0.5
        miss[0][f] = {0.0, 0.0, 0.0, half};
        miss[1][f] = {0.0, 0.0, 12.0, half};
    }
    const detail::TrackTargets t = detail::roundTripTargets(sub, track, miss, 2.0);
    // With a zone wider than any spread: both held (b = 1) gives the spread itself, the half-trusted pair
    // on top of each other (spread 0) gives the zone times 1 - b.
    EXPECT_NEAR(detail::trackZoneFor(t, 1, 0, 100.0), 0.5, 1e-12);
    EXPECT_NEAR(detail::trackZoneFor(t, 1, 1, 100.0), 10.0, 1e-12);
    EXPECT_NEAR(detail::trackZoneFor(t, 1, 3, 100.0), 50.0, 1e-9);
    const double zone = 3.0;
    EXPECT_NEAR(detail::trackZoneFor(t, 1, 0, zone), 0.5, 1e-12);   // the spread itself
    EXPECT_NEAR(detail::trackZoneFor(t, 1, 1, zone), zone, 1e-12);  // they disagree: the whole zone
    EXPECT_NEAR(detail::trackZoneFor(t, 1, 2, zone), zone, 1e-9);   // one track alone: the whole zone
    EXPECT_NEAR(detail::trackZoneFor(t, 1, 3, zone), 0.5 * zone, 1e-12);  // half way by the trust
    EXPECT_EQ(detail::trackZoneFor(t, 1, 0, 0.0), 0.0);
    // Targets without both tracks' trust on the frame: the zone as given.
    detail::TrackTargets bare = t;
    bare.eachTrust[1].clear();
    EXPECT_EQ(detail::trackZoneFor(bare, 1, 0, zone), zone);
}

TEST(Flow, TheFinestLevelStaysAtThePresetsUpTo540LinesAndIsCoarserAbove) {
    for (int rows : {2, 270, 360, 480, 540, 720, 763}) EXPECT_EQ(denseFlowFinestLevel(rows), 1) << rows;
    for (int rows : {764, 1080, 2160, 4320}) EXPECT_EQ(denseFlowFinestLevel(rows), 2) << rows;
}

TEST(Flow, A1080pPlateGetsTheFlowOfItsHalfSizeCopy) {
    // Level 2 of a 1080-line plate is level 1 of its 540-line copy: the same drawing, the same flow in
    // the drawing's units (the point of denseFlowFinestLevel).
    auto draw = [](double scale, cv::Point2d offset) {
        cv::Mat img(static_cast<int>(540 * scale), static_cast<int>(720 * scale), CV_8UC3, cv::Scalar(235, 240, 245));
        std::vector<cv::Point> poly;
        for (const cv::Point2d p : {cv::Point2d(250, 200), cv::Point2d(450, 175), cv::Point2d(500, 350), cv::Point2d(300, 400)})
            poly.emplace_back(cv::Point((p + offset) * scale));
        cv::fillPoly(img, std::vector<std::vector<cv::Point>>{poly}, cv::Scalar(40, 160, 230));
        cv::polylines(img, std::vector<std::vector<cv::Point>>{poly}, true, cv::Scalar(20, 20, 20),
                      static_cast<int>(3 * scale));
        cv::circle(img, cv::Point((cv::Point2d(375, 290) + offset) * scale), static_cast<int>(30 * scale),
                   cv::Scalar(200, 60, 60), -1);
        return img;
    };
    const cv::Point2d shift(6, -4);
    const FlowSampler full(denseFlow(draw(2, {0, 0}), draw(2, shift)));
    const FlowSampler half(denseFlow(draw(1, {0, 0}), draw(1, shift)));
    for (const cv::Point2d p : {cv::Point2d(250, 200), cv::Point2d(450, 175), cv::Point2d(500, 350),
                                cv::Point2d(300, 400), cv::Point2d(375, 290)}) {
        const cv::Vec2d a = full(2 * p.x, 2 * p.y), b = half(p.x, p.y);
        EXPECT_NEAR(a[0], 2 * b[0], 1.0) << p;  // 1 px at 1080 lines: half a pixel of the copy
        EXPECT_NEAR(a[1], 2 * b[1], 1.0) << p;
    }
}

TEST(FlowTracks, KeyLookMissIsZeroWhereTheTrackLooksLikeItsKey) {
    // A cel moving (3, -2) px per frame without noise: the true track looks exactly like the key;
    // a track moved onto the flat background does not.
    const cv::Point2d step(3, -2);
    const int frames = 4;
    const std::map<int, cv::Mat> plates = texturedCelPlates(frames, step, 0);
    const Subsequence sub{0, 0, frames - 1};
    detail::Tracks track;
    for (int f = 0; f < frames; ++f) track[f] = {cv::Point2d(80, 80) + step * f, cv::Point2d(80, 80) + step * f};
    for (int f = 1; f < frames; ++f) track[f][1] += cv::Point2d(0, 40);  // below the cel
    const auto look = detail::keyLookMiss(sub, plates, track, 0, 9);
    for (int f = 0; f < frames; ++f) EXPECT_LT(look.at(f)[0], 1e-3) << "frame " << f;
    for (int f = 1; f < frames; ++f) EXPECT_GT(look.at(f)[1], 20.0) << "frame " << f;
}

TEST(FlowTracks, ACorrectionOffATrackEndsItsTrustFromItsFrameOn) {
    // Frames 0..6, three points; track 0 at x = 0, track 1 at x = 10, both held everywhere.
    const Subsequence sub{0, 0, 6};
    detail::Tracks track[2];
    std::map<int, std::vector<double>> miss[2];
    for (int f = 0; f <= 6; ++f)
        for (int d = 0; d < 2; ++d) {
            track[d][f] = Positions(3, cv::Point2d(10.0 * d, 5));
            miss[d][f] = {0.0, 0.0, 0.0};
        }
    const detail::TrackTargets t = detail::roundTripTargets(sub, track, miss, 2.0);
    // Point 0 pinned on track 1 at frame 3: track 0 went wrong by then. Point 1 pinned off both.
    const std::vector<detail::TrackCorrection> pins = {{3, {0}, {10.5, 5}}, {3, {1}, {30, 5}}};
    const detail::TrackTargets p = detail::correctedTargets(sub, t, pins, 1.0);
    for (int f = 1; f <= 5; ++f) {
        const double s = f / 6.0;
        if (f < 3) {
            EXPECT_EQ(p.xy.at(f)[0], t.xy.at(f)[0]) << f;  // before the pin: unchanged, the time blend
            EXPECT_NEAR(p.xy.at(f)[0].x, 10 * s, 1e-9) << f;
            EXPECT_NEAR(p.xy.at(f)[1].x, 0.0, 1e-9) << f;  // track 1 is wrong up to the pin: track 0 alone
        } else {
            EXPECT_NEAR(p.xy.at(f)[0].x, 10.0, 1e-9) << f;  // track 0 lost from the pin on
            EXPECT_EQ(p.trust.at(f)[0], 1.0) << f;
        }
        if (f > 3) {
            EXPECT_NEAR(p.xy.at(f)[1].x, 10.0, 1e-9) << f;
        }
        EXPECT_EQ(p.xy.at(f)[2], t.xy.at(f)[2]) << f;  // not corrected
    }
    EXPECT_EQ(p.trust.at(3)[1], 0.0);  // neither track holds where the pin is
    EXPECT_EQ(p.eachTrust[1].at(1)[1], 0.0);
    EXPECT_EQ(p.eachTrust[0].at(5)[1], 0.0);
    // An edited centre: the mean of points 1 and 2 at x = 0 on frame 2 agrees with track 0 only.
    const detail::TrackTargets c = detail::correctedTargets(sub, t, {{2, {1, 2}, {0.4, 5}}}, 1.0);
    for (int f = 1; f <= 2; ++f) {
        EXPECT_NEAR(c.xy.at(f)[1].x, 0.0, 1e-9) << f;
        EXPECT_NEAR(c.xy.at(f)[2].x, 0.0, 1e-9) << f;
    }
    for (int f = 3; f <= 5; ++f) EXPECT_EQ(c.xy.at(f)[1], t.xy.at(f)[1]) << f;
    EXPECT_EQ(c.xy.at(2)[0], t.xy.at(2)[0]);
    // No corrections: the same targets.
    const detail::TrackTargets none = detail::correctedTargets(sub, t, {}, 1.0);
    for (int f = 1; f <= 5; ++f) EXPECT_EQ(none.xy.at(f), t.xy.at(f));
}

TEST(FlowTracks, TrackMetricDiscountsOnlyTheSlideAlongAStraightEdge) {
    // Frame 1: dark left of x = 60, light right of it, a light square's corner at (140, 50); frame 0 the key.
    cv::Mat plate(120, 200, CV_8UC3, cv::Scalar(200, 200, 200));
    plate(cv::Rect(0, 0, 60, 120)).setTo(cv::Scalar(40, 40, 40));
    plate(cv::Rect(140, 50, 60, 70)).setTo(cv::Scalar(90, 90, 90));
    const std::map<int, cv::Mat> plates = {{0, plate}, {1, plate}, {2, plate}};
    const Subsequence sub{0, 0, 2};
    detail::Tracks track;
    for (int f = 0; f <= 2; ++f) track[f] = {{59.5, 60}, {140, 50}, {100, 20}};
    const auto m = detail::trackMetric(sub, plates, track, 0, 15, 0.25);
    EXPECT_EQ(m.at(0)[0], cv::Matx22d::eye());  // the key
    const cv::Matx22d& edge = m.at(1)[0];  // across (x) in full, along (y) not at all
    EXPECT_NEAR(edge(0, 0), 1.0, 1e-6);
    EXPECT_NEAR(edge(1, 1), 0.0, 1e-6);
    EXPECT_NEAR(edge(0, 1), 0.0, 1e-6);
    const cv::Matx22d& corner = m.at(1)[1];  // both directions have gradient: no discount
    EXPECT_NEAR(cv::norm(corner - cv::Matx22d::eye()), 0.0, 1e-6);
    EXPECT_EQ(m.at(1)[2], cv::Matx22d::eye());  // flat: nothing known
}

TEST(FlowTracks, SeenOnKeyIsZeroForPointsAnotherPartHides) {
    // A blue arm drawn first, a red body over its right end: the arm's right corners are hidden.
    const Rig rig({"b0", "b1", "b2", "b3", "a0", "a1", "a2", "a3"},
                  {{"body", {0, 1, 2, 3}}, {"arm", {4, 5, 6, 7}}}, "body");
    Shot shot;
    shot.rig = rig;
    shot.firstFrame = 0;
    shot.lastFrame = 2;
    shot.keys = {0, 2};
    const Positions key = {{100, 40}, {160, 40}, {160, 120}, {100, 120}, {40, 70}, {130, 70}, {130, 90}, {40, 90}};
    shot.keyPositions = {{0, key}, {2, key}};
    cv::Mat plate(160, 200, CV_8UC3, cv::Scalar(235, 235, 235));
    cv::rectangle(plate, cv::Point(40, 70), cv::Point(130, 90), cv::Scalar(200, 80, 40), cv::FILLED);
    cv::rectangle(plate, cv::Point(100, 40), cv::Point(160, 120), cv::Scalar(40, 60, 210), cv::FILLED);
    const std::vector<double> seen = detail::seenOnKey(shot, 0, plate, 3);
    ASSERT_EQ(seen.size(), 8u);
    for (int p : {0, 1, 2, 3, 4, 7}) EXPECT_EQ(seen[static_cast<size_t>(p)], 1.0) << p;
    for (int p : {5, 6}) EXPECT_EQ(seen[static_cast<size_t>(p)], 0.0) << p;
    // The same in grey.
    cv::Mat grey;
    cv::cvtColor(plate, grey, cv::COLOR_BGR2GRAY);
    EXPECT_EQ(detail::seenOnKey(shot, 0, grey, 3), seen);
}

// ---- Windowed samplers (the solve keeps only the box its points reach of each blurred copy) ----

namespace {

cv::Mat noise(cv::Size size, int type, uint64_t seed, double lo = 0, double hi = 1) {
    cv::Mat m(size, type);
    cv::RNG rng(seed);
    rng.fill(m, cv::RNG::UNIFORM, lo, hi);
    return m;
}

//! Read positions in, on the edges of, just outside and far outside @p window of a @p size image.
std::vector<cv::Point2d> probes(cv::Size size, cv::Rect window) {
    std::vector<cv::Point2d> out;
    const double xs[] = {-7.3, 0, 0.4, window.x - 1.5, window.x + 0.0, window.x + 0.7, window.x + 1.2, window.x + 2.5,
                         window.x + window.width / 2.0 + 0.31, window.br().x - 3.4, window.br().x - 2.0, window.br().x - 1.6,
                         window.br().x - 1.0, window.br().x + 0.5, size.width - 1.2, size.width - 1.0, size.width + 4.6};
    const double ys[] = {-2.2, 0, window.y - 0.5, window.y + 1.0, window.y + 1.5, window.y + window.height / 2.0 + 0.77,
                         window.br().y - 2.5, window.br().y - 1.0, window.br().y + 3.0, size.height - 1.0, size.height + 9.0};
    for (double x : xs)
        for (double y : ys) out.emplace_back(x, y);
    return out;
}

}  // namespace

TEST(EnergyWindow, DistanceSamplerReadsTheWholeFieldsValuesEverywhere) {
    const cv::Size size(40, 30);
    const cv::Mat field = noise(size, CV_32F, 7, 0, 20);
    // A window inside the image, and one on its left and top borders (the border clamp is the window's).
    for (const cv::Rect window : {cv::Rect(9, 6, 17, 13), cv::Rect(0, 0, 12, 10)})
        for (FieldInterpolation mode : {FieldInterpolation::Paper, FieldInterpolation::Bilinear, FieldInterpolation::Bicubic}) {
            int built = 0;
            const DistanceSampler whole(field, mode, 1.5);
            const DistanceSampler part(field, mode, 1.5, window, [&] {
                ++built;
                return field.clone();
            });
            EXPECT_EQ(part.size(), size);
            const std::vector<cv::Point2d> at = probes(size, window);
            // Reads well inside first: they need nothing outside the window.
            for (const cv::Point2d& p : at)
                if (p.x >= window.x + 2 && p.x <= window.br().x - 3 && p.y >= window.y + 2 && p.y <= window.br().y - 3)
                    part(p.x, p.y);
            EXPECT_TRUE(part.windowOnly());
            EXPECT_EQ(built, 0);
            for (const cv::Point2d& p : at) {
                double wx, wy, px, py;
                const double w = whole(p.x, p.y, &wx, &wy), v = part(p.x, p.y, &px, &py);
                EXPECT_EQ(w, v) << p;
                EXPECT_EQ(wx, px) << p;
                EXPECT_EQ(wy, py) << p;
            }
            EXPECT_FALSE(part.windowOnly());
            EXPECT_EQ(built, 1);  // once, however many reads left the window
            EXPECT_EQ(cv::norm(part.field(), field, cv::NORM_INF), 0.0);
        }
}

TEST(EnergyWindow, ImageAndFlowSamplersAndTheAppearanceCostReadTheWholeImagesValues) {
    const cv::Size size(36, 28);
    const cv::Rect window(8, 5, 14, 15);
    const cv::Mat image = noise(size, CV_32FC3, 11), flow = noise(size, CV_32FC2, 13, -2, 2);
    int built = 0;
    const ImageSampler wholeImage(image), partImage(image, window, [&] {
        ++built;
        return image.clone();
    });
    const FlowSampler wholeFlow(flow), partFlow(flow, window, [&] {
        ++built;
        return flow.clone();
    });
    for (const cv::Point2d& p : probes(size, window)) {
        EXPECT_EQ(wholeImage(p.x, p.y), partImage(p.x, p.y)) << p;
        double wj[4], pj[4];
        EXPECT_EQ(wholeFlow(p.x, p.y, wj), partFlow(p.x, p.y, pj)) << p;
        for (int k = 0; k < 4; ++k) EXPECT_EQ(wj[k], pj[k]) << p;
    }
    EXPECT_EQ(built, 2);

    // The appearance cost on a part sampled inside the window, moved to inside it and out of it.
    const std::vector<cv::Point2d> key = {{10, 7}, {18, 7}, {18, 16}, {10, 16}};
    cv::Mat key8;
    image.convertTo(key8, CV_8UC3, 255.0);
    const AppearanceSamples samples = appearanceSamples(key8, key, 20);
    ASSERT_FALSE(samples.points.empty());
    const ImageSampler fresh(image, window, [&] { return image.clone(); });
    const std::unique_ptr<ceres::CostFunction> a(AppearanceResidual::Create(wholeImage, samples, 0.2, 3.0)),
        b(AppearanceResidual::Create(fresh, samples, 0.2, 3.0));
    for (const cv::Point2d shift : {cv::Point2d(0.3, 0.6), cv::Point2d(-9.5, 4.2)}) {
        std::vector<std::array<double, 2>> v;
        for (const cv::Point2d& c : key) v.push_back({c.x + shift.x, c.y + shift.y});
        std::vector<const double*> ptrs;
        for (const auto& c : v) ptrs.push_back(c.data());
        const size_t n = static_cast<size_t>(a->num_residuals());
        std::vector<double> ra(n), rb(n);
        std::vector<std::vector<double>> ja(key.size(), std::vector<double>(2 * n)), jb = ja;
        std::vector<double*> pa, pb;
        for (size_t i = 0; i < key.size(); ++i) {
            pa.push_back(ja[i].data());
            pb.push_back(jb[i].data());
        }
        ASSERT_TRUE(a->Evaluate(ptrs.data(), ra.data(), pa.data()));
        ASSERT_TRUE(b->Evaluate(ptrs.data(), rb.data(), pb.data()));
        EXPECT_EQ(ra, rb) << shift;
        EXPECT_EQ(ja, jb) << shift;
        EXPECT_EQ(fresh.windowOnly(), shift.x > 0) << shift;  // the far shift left the window
    }
}

// StageData blurs only the window of each field and plate (reading the pixels around it): every read,
// inside the window or past it (the whole blur, built then), must be the whole image's blur bit for bit,
// for the kernels that take that path and for the small ones that blur the whole image instead.
TEST(EnergyWindow, StageDataBlursOnlyTheWindowYetReadsTheWholeBlur) {
    const cv::Size size(301, 211);
    std::map<int, cv::Mat> fields = {{1, noise(size, CV_32F, 21, 0, 40)}, {2, noise(size, CV_32F, 22, 0, 40)}};
    std::map<int, cv::Mat> plates;
    for (int f : {1, 2}) {
        cv::Mat p;
        noise(size, CV_32FC3, 30 + static_cast<uint64_t>(f), 0, 255).convertTo(p, CV_8UC3);
        plates[f] = p;
    }
    // Odd offsets and widths: the SIMD and scalar parts of OpenCV's filters split the rows elsewhere.
    for (const cv::Rect window : {cv::Rect(37, 23, 151, 97), cv::Rect(0, 0, 133, 90), cv::Rect(171, 120, 130, 91)}) {
        detail::StageData whole(fields, plates, 1.0), part(fields, plates, 1.0);
        part.keepOnly(window);
        for (double sigma : {0.0, 0.5, 1.0, 2.5, 9.0}) {
            for (int f : {1, 2}) {
                const DistanceSampler& wf = whole.fields(sigma, FieldInterpolation::Paper).at(f);
                const DistanceSampler& pf = part.fields(sigma, FieldInterpolation::Paper).at(f);
                const ImageSampler& wi = whole.images(sigma).at(f);
                const ImageSampler& pi = part.images(sigma).at(f);
                for (const cv::Point2d& p : probes(size, window))
                    if (p.x >= window.x + 2 && p.x <= window.br().x - 3 && p.y >= window.y + 2 && p.y <= window.br().y - 3) {
                        EXPECT_EQ(wf(p.x, p.y), pf(p.x, p.y)) << window << " sigma " << sigma << " " << p;
                        EXPECT_EQ(wi(p.x, p.y), pi(p.x, p.y)) << window << " sigma " << sigma << " " << p;
                    }
                EXPECT_EQ(pf.windowOnly(), sigma > 0);  // the unblurred field is shared whole, not copied
                EXPECT_TRUE(pi.windowOnly());
                // A read past the window builds the whole blur: the same image as the unwindowed one.
                EXPECT_EQ(cv::norm(pf.field(), wf.field(), cv::NORM_INF), 0.0) << window << " sigma " << sigma;
                EXPECT_EQ(cv::norm(pi.image(), wi.image(), cv::NORM_INF), 0.0) << window << " sigma " << sigma;
            }
        }
    }
}

TEST(SolveBackend, AutoFactorisesLongStagesWithCholmodAndShortOnesWithEigen) {
    SolveOptions o;
    ASSERT_EQ(o.backend, SparseBackend::Auto);
    if (!ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)) GTEST_SKIP() << "Ceres without SuiteSparse";
    EXPECT_FALSE(detail::usesSuiteSparse(o, 1));  // the sequential start's one-frame problems
    EXPECT_FALSE(detail::usesSuiteSparse(o, detail::kAutoEigenMaxFrames));
    EXPECT_TRUE(detail::usesSuiteSparse(o, detail::kAutoEigenMaxFrames + 1));
    o.backend = SparseBackend::EigenSparse;
    EXPECT_FALSE(detail::usesSuiteSparse(o, 500));
    o.backend = SparseBackend::SuiteSparse;
    EXPECT_TRUE(detail::usesSuiteSparse(o, 1));
}

// Prefilter, Canny and the L1 distance field (paper 2.2.1).
#include <opencv2/ccap/edges.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <sstream>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include <opencv2/ccap/error.hpp>

#include "util/params_io.hpp"

namespace cv {
namespace ccap {

namespace {
const detail::EnumSpelling<Prefilter> kPrefilters[] = {{Prefilter::MeanShift, "meanshift"},
                                                       {Prefilter::MeanShiftPyramid, "meanshift-pyramid"},
                                                       {Prefilter::Bilateral, "bilateral"},
                                                       {Prefilter::None, "none"}};
}  // namespace

std::string prefilterName(Prefilter p) { return detail::enumName(kPrefilters, p); }

Prefilter parsePrefilter(const std::string& name) { return detail::parseEnum(kPrefilters, name, "--prefilter", "prefilter"); }

cv::Mat prefilterFrame(const cv::Mat& bgr, const EdgeParams& params) {
    CV_Assert(bgr.type() == CV_8UC3);
    cv::Mat out;
    switch (params.prefilter) {
        case Prefilter::MeanShift:
            cv::pyrMeanShiftFiltering(bgr, out, params.spatialRadius, params.colorRadius, params.meanShiftLevels);
            break;
        case Prefilter::MeanShiftPyramid: {
            // Half the pixels in each direction and half the radius: about an eighth of the work.
            cv::Mat half, filtered;
            cv::pyrDown(bgr, half);
            cv::pyrMeanShiftFiltering(half, filtered, std::max(1.0, params.spatialRadius * 0.5), params.colorRadius,
                                      std::max(0, params.meanShiftLevels - 1));
            cv::resize(filtered, out, bgr.size(), 0, 0, cv::INTER_LINEAR);
            break;
        }
        case Prefilter::Bilateral:
            cv::bilateralFilter(bgr, out, params.bilateralDiameter, params.bilateralSigmaColor,
                                params.bilateralSigmaSpace);
            break;
        case Prefilter::None: out = bgr.clone(); break;
    }
    return out;
}

cv::Mat detectEdges(const cv::Mat& bgr, const EdgeParams& params) {
    cv::Mat filtered = prefilterFrame(bgr, params), grey, edges;
    cv::cvtColor(filtered, grey, cv::COLOR_BGR2GRAY);
    cv::Canny(grey, edges, params.cannyLow, params.cannyHigh, params.cannyAperture, true);
    return edges;
}

cv::Mat l1DistanceField(const cv::Mat& edges) {
    CV_Assert(edges.type() == CV_8UC1 && !edges.empty());
    if (cv::countNonZero(edges) == 0)
        return cv::Mat(edges.size(), CV_32F, cv::Scalar(float(edges.cols - 1 + edges.rows - 1)));
    // distanceTransform measures the distance to the nearest zero pixel, so edges become zeros.
    // DIST_L1 uses the 3x3 chamfer mask a=1, b=2, which is exact for the city-block metric.
    cv::Mat inverted = edges == 0, field;
    cv::distanceTransform(inverted, field, cv::DIST_L1, cv::DIST_MASK_3, CV_32F);
    return field;
}

namespace {
std::string num(double v) {
    std::ostringstream s;
    s.precision(10);
    s << v;
    return s.str();
}
std::string padded(const std::string& dir, const char* stem, int frame, const char* ext) {
    char name[64];
    std::snprintf(name, sizeof name, "%s.%04d.%s", stem, frame, ext);
    return (std::filesystem::path(dir) / name).string();
}
}  // namespace

ImageMetadata edgeParamsMetadata(const EdgeParams& p) {
    ImageMetadata m;
    m["ccap:prefilter"] = prefilterName(p.prefilter);
    if (p.prefilter == Prefilter::MeanShift || p.prefilter == Prefilter::MeanShiftPyramid) {
        m["ccap:meanshift_sp"] = num(p.spatialRadius);
        m["ccap:meanshift_sr"] = num(p.colorRadius);
        m["ccap:meanshift_levels"] = num(p.meanShiftLevels);
    }
    if (p.prefilter == Prefilter::Bilateral) {
        m["ccap:bilateral_d"] = num(p.bilateralDiameter);
        m["ccap:bilateral_sigma_color"] = num(p.bilateralSigmaColor);
        m["ccap:bilateral_sigma_space"] = num(p.bilateralSigmaSpace);
    }
    m["ccap:canny_low"] = num(p.cannyLow);
    m["ccap:canny_high"] = num(p.cannyHigh);
    m["ccap:canny_aperture"] = num(p.cannyAperture);
    m["ccap:distance"] = "L1";
    return m;
}

std::string distanceFieldPath(const std::string& dir, int frame) { return padded(dir, "distance", frame, "exr"); }
std::string edgeMapPath(const std::string& dir, int frame) { return padded(dir, "edges", frame, "png"); }

void writeDistanceField(const std::string& path, const cv::Mat& field, const ImageMetadata& metadata) {
    CV_Assert(field.type() == CV_32FC1);
    writeImageAtomic(path, field, metadata, {"D"});  // stamps no DateTime: re-runs stay byte-identical
}

cv::Mat readDistanceField(const std::string& path, cv::Size expectedSize) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec))
        throw InputError(path, "", "distance field missing (run ccap-pretrack with --fields)");
    std::vector<std::string> names;
    cv::Mat img = readImageFloat(path, &names);
    if (img.channels() != 1)
        throw InputError(path, "", "distance field has " + std::to_string(img.channels()) +
                                       " channels, expected 1");
    if (img.size() != expectedSize)
        throw InputError(path, "", "distance field is " + std::to_string(img.cols) + "x" + std::to_string(img.rows) +
                                       ", plates are " + std::to_string(expectedSize.width) + "x" +
                                       std::to_string(expectedSize.height));
    if (names.size() != 1 || names[0] != "D")
        throw InputError(path, "", "distance field channel is '" + (names.empty() ? std::string() : names[0]) +
                                       "'; expected one channel 'D' (written by ccap-pretrack)");
    if (img.type() != CV_32FC1) img.convertTo(img, CV_32F);
    cv::Point bad;
    // A distance is finite and at least 0; NaN or a negative value would poison every energy it touches.
    if (!cv::checkRange(img, true, &bad, 0.0, 1e9))
        throw InputError(path, "pixel (" + std::to_string(bad.x) + ", " + std::to_string(bad.y) + ")",
                         "distance field value " + std::to_string(img.at<float>(bad)) + " is not a finite distance >= 0");
    return img;
}

void checkDistanceFields(const std::string& fieldsDir, cv::Size expectedSize, int first, int last) {
    const int n = last - first + 1;
    std::vector<std::exception_ptr> errors(static_cast<size_t>(std::max(0, n)));
    cv::parallel_for_(cv::Range(0, std::max(0, n)), [&](const cv::Range& r) {
        for (int i = r.start; i < r.end; ++i) {
            try {
                readDistanceField(distanceFieldPath(fieldsDir, first + i), expectedSize);
            } catch (...) {
                errors[static_cast<size_t>(i)] = std::current_exception();
            }
        }
    });
    for (const auto& e : errors)
        if (e) std::rethrow_exception(e);
}

double paperDistance(const cv::Mat& field, double x, double y, double outsidePenalty) {
    CV_Assert(field.type() == CV_32FC1 && !field.empty());
    const int w = field.cols, h = field.rows;
    const double xc = std::min(std::max(x, 0.0), double(w - 1));
    const double yc = std::min(std::max(y, 0.0), double(h - 1));
    const double outside = outsidePenalty * (std::abs(x - xc) + std::abs(y - yc));
    int xi = std::min(int(std::floor(xc)), std::max(w - 2, 0));
    int yi = std::min(int(std::floor(yc)), std::max(h - 2, 0));
    const double xf = xc - xi, yf = yc - yi;
    const int x1 = std::min(xi + 1, w - 1), y1 = std::min(yi + 1, h - 1);
    const double d00 = field.at<float>(yi, xi) + xf + yf;
    const double d10 = field.at<float>(yi, x1) + (1 - xf) + yf;
    const double d01 = field.at<float>(y1, xi) + xf + (1 - yf);
    const double d11 = field.at<float>(y1, x1) + (1 - xf) + (1 - yf);
    return std::min(std::min(d00, d10), std::min(d01, d11)) + outside;
}

void writeDistanceFields(const PlateSequence& plates, const EdgeParams& params, const std::string& fieldsDir,
                         bool writeEdges, const ProgressFn& progress) {
    namespace fs = std::filesystem;
    std::atomic<int> done{0};
    const int n = plates.lastFrame() - plates.firstFrame() + 1;
    const ImageMetadata meta = edgeParamsMetadata(params);
    const std::string fieldsAbs = fs::absolute(fieldsDir).lexically_normal().string();
    cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& r) {
        for (int i = r.start; i < r.end; ++i) {
            const int frame = plates.firstFrame() + i;
            const cv::Mat img = plates.readWorking(frame);
            const cv::Mat edges = detectEdges(img, params);
            ImageMetadata m = meta;
            m["ccap:plate"] = fs::path(plates.framePath(frame)).lexically_relative(fieldsAbs).string();
            m["ccap:frame"] = std::to_string(frame);
            writeDistanceField(distanceFieldPath(fieldsDir, frame), l1DistanceField(edges), m);
            if (writeEdges) writeImageAtomic(edgeMapPath(fieldsDir, frame), edges, m);
            const int finished = ++done;
            if (progress) progress(finished, n, "frame " + std::to_string(frame));
        }
    });
}

}  // namespace ccap
}  // namespace cv

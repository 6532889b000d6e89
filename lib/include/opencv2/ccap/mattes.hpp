// Per-part mattes as a compositor takes them: exact supersampled coverage, parts held out by their
// depth order, sanitised EXR channel names, and a Cryptomatte (docs/formats.md, "Mattes").
#ifndef OPENCV_CCAP_MATTES_HPP
#define OPENCV_CCAP_MATTES_HPP

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/sequence.hpp>
#include <opencv2/ccap/shot.hpp>

namespace cv {
namespace ccap {

struct SnappedFrame;  // snap.hpp

/** @brief Anti-aliased coverage (CV_32F, 0..1) of a closed polygon, by @p supersample^2 samples
per pixel (pixel centres at integer coordinates). */
cv::Mat renderCoverage(const std::vector<cv::Point2d>& polygon, cv::Size size, int supersample = 4);

/** @brief The parts of a frame from back to front. Layers (Shot::keyLayers, larger nearer): a key
frame's own, an intermediate frame the sum of its two keys' (as the pretrack orders them); equal
layers, and a shot without layers, keep the rig's order with later parts in front. */
std::vector<int> partsBackToFront(const Shot& shot, int frame);

/** @brief A frame's mattes on the box holding every part (pixels outside it are 0): the union of all
parts and one coverage per part (CV_32F, box-sized). With a depth order, each sample belongs to the
nearest part covering it, so the parts' mattes add up to the union exactly; without one, each
part's matte is its own coverage and they overlap. */
struct FrameMattes {
    cv::Rect box;
    cv::Mat all;
    std::vector<cv::Mat> parts;
};
FrameMattes computeMattes(const std::vector<std::vector<cv::Point2d>>& outlines, cv::Size size, int supersample = 4,
                          const std::vector<int>* backToFront = nullptr);

/** @brief A part name as an EXR layer name that Nuke and Blender keep as one layer: characters
other than letters, digits and '_' become '_', a leading digit gets a '_' before it, and names
that are channels or layers of their own in Nuke (rgba, rgb, alpha, depth, ...) or Cryptomatte's
get a trailing '_'. */
std::string matteLayerName(const std::string& partName);
/** @brief The matte file's part channels: "A" (all parts), then "<layer>.A" per part in rig order
(matteLayerName, made unique with _2, _3, ... in rig order). */
std::vector<std::string> matteChannelNames(const Rig& rig);

/** @brief The matte of a frame: channel 0 is the union of all parts ("A"), then one channel per
part in rig order (matteChannelNames). CV_32FC(1 + parts), or half float with @p depth = CV_16F.
Overlapping part mattes, or held out with @p backToFront (computeMattes). Limited to CV_CN_MAX - 1
parts by cv::Mat; writeMatteFile has no limit. */
cv::Mat renderMattes(const SnappedFrame& frame, const Rig& rig, cv::Size size, int supersample = 4, int depth = CV_32F,
                     const std::vector<int>* backToFront = nullptr);

//! MurmurHash3_x86_32 of @p text, seed 0 (the Cryptomatte specification's hash).
uint32_t murmurHash3_32(const std::string& text);
/** @brief A name's Cryptomatte id: its MurmurHash3_32 with bit 23 flipped when the exponent bits
are all 0 or all 1, so that the id read as a float is neither denormal, inf nor NaN. */
uint32_t cryptomatteId(const std::string& name);
//! The id stored in the id channels: the bits of cryptomatteId as a float.
float cryptomatteIdFloat(const std::string& name);

//! What goes into a matte file besides the part mattes.
struct MatteFileOptions {
    int cryptomatteRanks = 6;            //!< Cryptomatte ranks (2 per CryptoObjectNN layer); 0: none
    std::string cryptomatteLayer = "CryptoObject";
    ImageMetadata metadata;              //!< extra string attributes
};

/** @brief Writes one frame's mattes as one OpenEXR file, atomically: the channels of
matteChannelNames in half float, and the Cryptomatte (float32 id and coverage channels
`<layer>00.R/G/B/A`..., ranked by coverage, ties by rig order; the manifest and the
`cryptomatte/<key>/name|hash|conversion|manifest` attributes). Coverage in the Cryptomatte is
always the held-out one, as the specification needs it. OpenEXR has no limit on the number of
channels, so any number of parts fits one file. */
void writeMatteFile(const std::string& path, const Rig& rig, const FrameMattes& mattes, const FrameMattes& heldOut,
                    cv::Size size, const MatteFileOptions& options = {});

}  // namespace ccap
}  // namespace cv

#endif

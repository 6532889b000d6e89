// Plate sequences through OpenImageIO: frame patterns, windows, colour space.
#ifndef OPENCV_CCAP_SEQUENCE_HPP
#define OPENCV_CCAP_SEQUENCE_HPP

#include <map>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace cv {
namespace ccap {

/** @brief Expands a frame pattern as oiiotool reads it (docs/formats.md, "Frame patterns"): `#` is
4 digits, `@` one digit (`#@@`: 6), a run of two or more `#` alone one digit per `#` (`####`: 4, the
ccap contract), printf `%04d` / `%d`, Houdini `$F4` / `$F`, zero padded; a frame range before the
wildcard (`plate.1001-1012#.exr`) is dropped. Only the first token is expanded; a pattern without
one is returned unchanged. */
std::string expandFramePattern(const std::string& pattern, int frame);
//! True when the pattern holds a frame token.
bool hasFrameToken(const std::string& pattern);
/** @brief The frame range of a pattern in oiiotool's range form (`plate.1001-1012#.exr`: 1001, 1012;
a backward range is reordered). False when the pattern has none. */
bool patternFrameRange(const std::string& pattern, int* first, int* last);

//! What the plate's pixel values mean. "auto": EXR, HDR and float TIFF are scene-linear, everything else sRGB.
std::string resolveColorSpace(const std::string& requested, const std::string& path);

//! Limits on every image ccap reads (docs/formats.md), checked on the header before any pixel is allocated.
constexpr int kMaxImageSide = 32768;
constexpr long long kMaxImagePixels = 1ll << 27;  // 134 M pixels, e.g. 16384x8192
constexpr int kMaxImageChannels = 64;

/** @brief A numbered plate sequence read through OpenImageIO.

The working image for colour and edge work is 8-bit BGR (OpenCV order), display-referred sRGB, the
size of the display window: pixels outside the data window are black, alpha is dropped (plates are
taken as premultiplied, i.e. over black), grey is replicated to three channels, and scene-linear
plates are converted to sRGB with OpenImageIO's colour conversion. */
class PlateSequence {
public:
    /** @param colorConfig an OCIO config file for the colour space names ("": `$OCIO`, else
    OpenImageIO's built-in spaces). */
    PlateSequence(std::string pattern, int firstFrame, int lastFrame, std::string colorSpace = "auto",
                  std::string colorConfig = "");

    const std::string& pattern() const { return pattern_; }
    int firstFrame() const { return first_; }
    int lastFrame() const { return last_; }
    std::string framePath(int frame) const { return expandFramePattern(pattern_, frame); }

    /** @brief Display window size, read from the first frame. Throws InputError naming the frame
    when it is missing or unreadable. */
    cv::Size size() const;
    /** @brief Checks the colour space can be converted to sRGB (with the colour config, if given):
    InputError naming @p option (the flag or file that gave the name) otherwise. Cheap; the tools
    call it before writing anything. */
    void checkColorSpace(const std::string& option = "--plate-colorspace") const;
    /** Checks every frame exists, is readable and has the first frame's display window size, and
    that the frames lie in the pattern's own range if it gives one, and checkColorSpace (InputError). */
    void checkAll() const;
    //! The working image of a frame (CV_8UC3). InputError names the frame on a missing,
    //! unreadable or wrongly sized file.
    cv::Mat readWorking(int frame) const;
    //! The plate as float RGB(A) in its own colour space, display window (for tests and mattes).
    cv::Mat readFloat(int frame) const;

private:
    std::string pattern_;
    int first_, last_;
    std::string colorSpace_, colorConfig_;
    mutable cv::Size size_;
    struct ColorState;  // the OCIO config and its processors, made on first use
    std::shared_ptr<ColorState> color_;
    struct CheckedFiles;  // plates whose container was checked once (a re-read skips the PNG inflate)
    std::shared_ptr<CheckedFiles> checked_;
    const void* processorFor(const std::string& space, const std::string& option) const;
    void requireSanePlate(const std::string& path, const std::string& where) const;
};

/** @brief InputError(@p file, @p where) unless @p plates are @p expected in size (the image size a SHOT.json
records): "plates are WxH, SHOT.json says WxH". */
void requirePlateSize(const PlateSequence& plates, cv::Size expected, const std::string& file, const std::string& where);

//! Attributes written into an image header (string values).
using ImageMetadata = std::map<std::string, std::string>;

/** @brief Writes an image through OpenImageIO atomically (temp file in the same folder + rename).
@param image CV_8U/CV_16U/CV_32F, 1 to 4 channels; 3 and 4 channel images are BGR(A) as in OpenCV and
are written as RGB(A). @param channelNames optional names for EXR; with names, channels are
written in the Mat's order, unswapped. */
void writeImageAtomic(const std::string& path, const cv::Mat& image, const ImageMetadata& metadata = {},
                      const std::vector<std::string>& channelNames = {});

/** @brief Reads one image through OpenImageIO as float, all channels in file order (not BGR),
cropped/padded to the display window. Channel names and string metadata are returned if asked. */
cv::Mat readImageFloat(const std::string& path, std::vector<std::string>* channelNames = nullptr,
                       ImageMetadata* metadata = nullptr);

}  // namespace ccap
}  // namespace cv

#endif

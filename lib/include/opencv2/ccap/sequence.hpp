// Plate sequences through OpenImageIO: frame patterns, windows, colour space.
#ifndef OPENCV_CCAP_SEQUENCE_HPP
#define OPENCV_CCAP_SEQUENCE_HPP

#include <map>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace cv {
namespace ccap {

/** @brief Expands a frame pattern: `####` (one digit per #, zero padded), `#` runs of any length,
or printf style `%04d` / `%d`. A pattern without a frame token is returned unchanged. */
std::string expandFramePattern(const std::string& pattern, int frame);
//! True when the pattern holds a frame token.
bool hasFrameToken(const std::string& pattern);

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
    PlateSequence(std::string pattern, int firstFrame, int lastFrame, std::string colorSpace = "auto");

    const std::string& pattern() const { return pattern_; }
    int firstFrame() const { return first_; }
    int lastFrame() const { return last_; }
    std::string framePath(int frame) const { return expandFramePattern(pattern_, frame); }

    /** @brief Display window size, read from the first frame. Throws InputError naming the frame
    when it is missing or unreadable. */
    cv::Size size() const;
    //! Checks every frame exists, is readable and has the first frame's display window size.
    void checkAll() const;
    //! The working image of a frame (CV_8UC3). InputError names the frame on a missing,
    //! unreadable or wrongly sized file.
    cv::Mat readWorking(int frame) const;
    //! The plate as float RGB(A) in its own colour space, display window (for tests and mattes).
    cv::Mat readFloat(int frame) const;

private:
    std::string pattern_;
    int first_, last_;
    std::string colorSpace_;
    mutable cv::Size size_;
};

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

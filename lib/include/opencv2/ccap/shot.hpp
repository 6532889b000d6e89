// A rig on a plate sequence: key frames, subsequences and key positions (paper section 2.1).
#ifndef OPENCV_CCAP_SHOT_HPP
#define OPENCV_CCAP_SHOT_HPP

#include <map>
#include <string>
#include <vector>

#include <opencv2/ccap/rig.hpp>

namespace cv {
namespace ccap {

//! Frames firstKey..lastKey inclusive; both ends are key frames, the rest are intermediate.
//! Limit against hostile input (docs/formats.md): frames in a shot, checked before any per-frame work.
constexpr int kMaxShotFrames = 100000;

struct Subsequence {
    int index = 0;
    int firstKey = 0;
    int lastKey = 0;
    int numFrames() const { return lastKey - firstKey + 1; }
    bool contains(int frame) const { return frame >= firstKey && frame <= lastKey; }
    bool isIntermediate(int frame) const { return frame > firstKey && frame < lastKey; }
};

//! The user's key-frame labels as given in RIG.json (keys may lack positions).
struct RigLabels {
    Rig rig;
    std::string plates;                 //!< pattern as written, relative to the RIG.json folder
    int firstFrame = 0, lastFrame = 0;
    std::vector<int> keys;
    std::map<int, Positions> positions; //!< only the keys the file gives
    /** Optional depth order: per key frame (only the keys the file gives), one layer per part, larger
    nearer the viewer, equal saying nothing (e.g. the parts' order in the key's SVG). */
    std::map<int, std::vector<int>> layers;
    std::string path;                   //!< the file it was read from
};

/** @brief The normalised shot every later stage works on (SHOT.json).

Every key frame has positions (a key left out in RIG.json takes the positions of the key
before it, as the paper copies curves to the next key). */
struct Shot {
    Rig rig;
    std::string plates;                 //!< plate pattern, absolute (resolved on read)
    std::string colorSpace = "auto";    //!< plate colour space, see sequence.hpp
    std::string colorConfig;            //!< OCIO config file for colorSpace (absolute); empty: $OCIO or built-in
    int firstFrame = 0, lastFrame = 0;
    std::vector<int> keys;
    std::map<int, Positions> keyPositions;
    //! Empty, or the layers (RigLabels::layers) of every key frame: a key left out takes the key before's.
    std::map<int, std::vector<int>> keyLayers;
    cv::Size imageSize;                 //!< display window size of the plates
    std::string rigPath;                //!< absolute path of the RIG.json it came from
    std::string path;                   //!< the SHOT.json it was read from (absolute), if any

    int numFrames() const { return lastFrame - firstFrame + 1; }
    bool isKey(int frame) const;
    std::vector<Subsequence> subsequences() const;
    //! The subsequence holding an intermediate frame, or the one starting at a key frame.
    Subsequence subsequenceOf(int frame) const;
    //! Positions at any frame by linear interpolation between the enclosing key frames.
    Positions interpolate(int frame) const;
};

/** @brief Fills in missing key positions, validates, and builds the shot.
@param imageSize size of the plates (from PlateSequence). */
Shot makeShot(const RigLabels& labels, const std::string& platesAbsolute, cv::Size imageSize,
              const std::string& colorSpace = "auto");

}  // namespace ccap
}  // namespace cv

#endif

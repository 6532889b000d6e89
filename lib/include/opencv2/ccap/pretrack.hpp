// Rough part centres: affine colouring (Algorithm 1) and the centre search (paper 2.2.1).
#ifndef OPENCV_CCAP_PRETRACK_HPP
#define OPENCV_CCAP_PRETRACK_HPP

#include <map>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/shot.hpp>

namespace cv {
namespace ccap {

//! The rough centre of one part on one intermediate frame (CENTERS.json).
struct PartCenter {
    cv::Point2d xy;              //!< the centre the solve uses (the pretracked one unless a person moved it)
    cv::Point2d pretracked;      //!< what ccap-pretrack found; xy != pretracked means a person edited it
    double colorDifference = 0;  //!< mean colour difference over the part's pixels at the found position
    int fromKey = 0;             //!< key frame whose affine colouring won
    double confidence = 1;       //!< 0..1
    bool flagged = false;        //!< a person should look at it
    bool edited = false;         //!< set by a person or detected (xy != pretracked)
};

//! CENTERS.json, version 1.
struct Centers {
    std::string shotPath;                          //!< absolute, the SHOT.json it was made from
    std::string fieldsDir;                         //!< absolute, the distance fields
    std::string mode;                              //!< search mode name
    Json parameters;                               //!< pretrack parameters, for the record
    std::map<int, std::vector<PartCenter>> frames; //!< intermediate frame -> one centre per part
};
constexpr int kCentersVersion = 1;
Centers readCentersFile(const std::string& path, const Shot& shot);
//! Reads without checking against a shot (still schema-validated).
Centers readCentersFile(const std::string& path);
void writeCentersFile(const std::string& path, const Centers& centers);

}  // namespace ccap
}  // namespace cv

#endif

// Builds and solves the space-time energy with Ceres: fixed keys, pins, init (paper 2.2.2, 2.2.3).
#ifndef OPENCV_CCAP_SOLVER_HPP
#define OPENCV_CCAP_SOLVER_HPP

#include <map>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/shot.hpp>

namespace cv {
namespace ccap {

enum class PointState { Key, Pin, Solved };

//! SOLVED.json, version 1.
struct SolvedFrame {
    Positions xy;
    std::vector<PointState> state;
};
struct TermEnergies {
    double length = 0, curvature = 0, area = 0, velocity = 0, edge = 0, region = 0;
    double total = 0;  //!< weighted sum
};
struct SubsequenceReport {
    int index = 0, firstKey = 0, lastKey = 0;
    TermEnergies before, after;
    int iterations = 0;
    std::string termination;
    double seconds = 0;
};
struct Solved {
    std::string shotPath, centersPath, fieldsDir, pinsPath, initPath;  //!< absolute; empty if unused
    Json options;                            //!< the solve options, for the record
    std::map<int, SolvedFrame> frames;       //!< every frame of the solved subsequences
    std::vector<SubsequenceReport> subsequences;
};
constexpr int kSolvedVersion = 1;
Solved readSolvedFile(const std::string& path);
void writeSolvedFile(const std::string& path, const Solved& solved);

}  // namespace ccap
}  // namespace cv

#endif

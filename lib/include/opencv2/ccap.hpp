// ccap: cartoon capture by key-frame based contour tracking (Zhou & Xiao 2010).
// Umbrella header, one header per concept below.
#ifndef OPENCV_CCAP_HPP
#define OPENCV_CCAP_HPP

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/progress.hpp>
#include <opencv2/ccap/rig.hpp>
#include <opencv2/ccap/shot.hpp>
#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/sequence.hpp>
#include <opencv2/ccap/edges.hpp>
#include <opencv2/ccap/pretrack.hpp>
#include <opencv2/ccap/energy.hpp>
#include <opencv2/ccap/solver.hpp>
#include <opencv2/ccap/solve_session.hpp>
#include <opencv2/ccap/snap.hpp>
#include <opencv2/ccap/mattes.hpp>
#include <opencv2/ccap/render.hpp>
#include <opencv2/ccap/svg.hpp>
#include <opencv2/ccap/merge.hpp>
#include <opencv2/ccap/edit.hpp>

#endif

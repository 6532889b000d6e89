// The pretrack's modes and parameters, as CENTERS.json records them and ccap-pretrack --set sets them.
#include <opencv2/ccap/pretrack.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/ccap/error.hpp>

#include "pretrack/pretrack_internal.hpp"
#include "util/params_io.hpp"

namespace cv {
namespace ccap {

using namespace detail;

namespace {

// The files and the command line spell the improved mode "robust" (a product surface); "improved" is read too.
const EnumSpelling<SearchMode> kSearchModes[] = {
    {SearchMode::Paper, "paper"}, {SearchMode::Improved, "robust"}, {SearchMode::Improved, "improved"}};

constexpr const char* kRetired = "removed, measured worse (docs/pretrack.md)";

//! The improved-mode parameters by their CENTERS.json names, in the order CENTERS.json records them.
const ParamTable<PretrackParams>& improvedFields() {
    using P = PretrackParams;
    static const ParamTable<P> table = ParamTable<P>()
        .integer("pyramid_levels", &P::pyramidLevels, -1)
        .real("coarse_radius", &P::coarseRadius)
        .real("prior_sigma", &P::priorSigma)
        .real("prior_weight", &P::priorWeight)
        .integer("candidates", &P::candidates, 1)
        .integer("elsewhere_candidates", &P::elsewhereCandidates, -1)
        .real("angle_step", &P::angleStep)
        .real("angle_range", &P::angleRange)
        .real("root_angle_range", &P::rootAngleRange)
        .real("angle_sigma", &P::angleSigma)
        .real("angle_weight", &P::angleWeight)
        .flag("rigid_interpolation", &P::rigidInterpolation)
        .real("squash_range", &P::squashRange)
        .real("squash_step", &P::squashStep)
        .real("squash_sigma", &P::squashSigma)
        .real("squash_weight", &P::squashWeight)
        .real("joint_slack", &P::jointSlack)
        .real("joint_sigma", &P::jointSigma)
        .real("joint_weight", &P::jointWeight)
        .real("acceleration_sigma", &P::accelerationSigma)
        .real("acceleration_weight", &P::accelerationWeight)
        .real("soft_pick", &P::softPick)
        .real("soft_pick_radius", &P::softPickRadius)
        .real("agree_tolerance", &P::agreeTolerance)
        .real("parent_doubt", &P::parentDoubt)
        .real("doubt_weight", &P::doubtWeight)
        .fixed("hidden_diff", 0.0, kRetired)
        .real("layered_hidden_diff", &P::layeredHiddenDiff)
        .flag("layered_tracks", &P::layeredTracks)
        .flag("front_first", &P::frontFirst)
        .real("align_shift", &P::alignShift)
        .real("align_size_fraction", &P::alignSizeFraction)
        .real("truncate", &P::truncate)
        .real("child_weight", &P::childWeight)
        .real("child_turn_range", &P::childTurnRange)
        .real("child_turn_step", &P::childTurnStep)
        .real("ring", &P::ring)
        .real("edge_weight", &P::edgeWeight)
        .fixed("limb_free_search", false, kRetired)
        .fixed("cross_tracks", false, kRetired)
        .real("far_key_handicap", &P::farKeyHandicap)
        .flag("fuse_keys", &P::fuseKeys)
        .flag("flow_candidates", &P::flowCandidates)
        .real("flow_agree_tolerance", &P::flowAgreeTolerance)
        .real("flow_agree_weight", &P::flowAgreeWeight)
        .integer("search_lines", &P::searchLines, 0);
    return table;
}

//! The parameters of both modes.
const ParamTable<PretrackParams>& commonFields() {
    using P = PretrackParams;
    static const ParamTable<P> table = ParamTable<P>()
        .integer("window", &P::window, 0)
        .real("flag_below", &P::flagBelow, -std::numeric_limits<double>::infinity());
    return table;
}

}  // namespace

std::string searchModeName(SearchMode m) { return enumName(kSearchModes, m); }

SearchMode parseSearchMode(const std::string& name) { return parseEnum(kSearchModes, name, "--mode", "mode"); }

double PretrackParams::flagThreshold() const {
    if (flagBelow >= 0) return flagBelow;
    return mode == SearchMode::Paper ? 0.7 : 0.5;
}

int PretrackParams::windowFor(cv::Size imageSize) const {
    if (window > 0) return window;
    return std::max(8, int(std::lround(100.0 * imageSize.height / 480.0)));
}

Json PretrackParams::write() const {
    Json j;
    j["mode"] = searchModeName(mode);
    j["window"] = window;
    if (mode == SearchMode::Improved) improvedFields().write(*this, j);
    j["flag_below"] = flagThreshold();
    return j;
}

void PretrackParams::read(const Json& j, const std::string& file) {
    if (j.contains("mode")) {
        if (!j.at("mode").is_string()) throw InputError(file, "/mode", "needs a name");
        mode = parseSearchMode(j.at("mode").get<std::string>());
    }
    commonFields().read(*this, j, file);
    // A record from before flow_candidates existed is read as the pretrack that wrote it ran.
    if (mode == SearchMode::Improved && !j.contains("flow_candidates")) flowCandidates = false;
    // ... and one from before search_lines (session 22) as searched at full resolution.
    if (mode == SearchMode::Improved && !j.contains("search_lines")) searchLines = 0;
    improvedFields().read(*this, j, file);
}

void PretrackParams::set(const std::string& name, const std::string& value) {
    if (commonFields().set(*this, name, value, "--set") || improvedFields().set(*this, name, value, "--set")) return;
    throw InputError("option", "--set",
                     "unknown parameter '" + name + "' (" + commonFields().names() + ", " + improvedFields().names() + ")");
}

}  // namespace ccap
}  // namespace cv

// SolveOptions: their names in SOLVED.json's "options", read, written and set by one table.
#include <opencv2/ccap/solver.hpp>

#include <limits>

#include <opencv2/ccap/error.hpp>

#include "util/params_io.hpp"

namespace cv {
namespace ccap {
namespace {

using detail::EnumSpelling;
using detail::ParamTable;
using O = SolveOptions;

const EnumSpelling<EnergyMode> kModes[] = {{EnergyMode::Paper, "paper"}, {EnergyMode::Improved, "improved"}};
const EnumSpelling<FieldInterpolation> kInterpolations[] = {{FieldInterpolation::Paper, "paper"},
                                                            {FieldInterpolation::Bilinear, "bilinear"},
                                                            {FieldInterpolation::Bicubic, "bicubic"}};
const EnumSpelling<SparseBackend> kBackends[] = {{SparseBackend::EigenSparse, "eigen"},
                                                 {SparseBackend::SuiteSparse, "suitesparse"},
                                                 {SparseBackend::Auto, "auto"}};

const ParamTable<EnergyWeights>& weightFields() {
    using W = EnergyWeights;
    static const ParamTable<W> table = ParamTable<W>()
        .real("length", &W::length)
        .real("curvature", &W::curvature)
        .real("area", &W::area)
        .real("velocity", &W::velocity)
        .real("edge", &W::edge)
        .real("region", &W::region);
    return table;
}

//! Both modes, in the order SOLVED.json has always written them.
const ParamTable<O>& commonFields() {
    static const ParamTable<O> table = ParamTable<O>()
        .choice("energy", &O::mode, kModes, "energy")
        .group("weights", &O::weights, weightFields())
        .integer("edgeSamples", &O::edgeSamples, 2)
        .choice("interpolation", &O::interpolation, kInterpolations, "interpolation")
        .real("outsidePenalty", &O::outsidePenalty)
        .integer("maxIterations", &O::maxIterations, 1)
        .real("functionTolerance", &O::functionTolerance)
        .real("parameterTolerance", &O::parameterTolerance)
        .real("gradientTolerance", &O::gradientTolerance)
        .choice("sparseBackend", &O::backend, kBackends, "sparse back end");
    return table;
}

//! Improved mode only; some written only where they take part (as SOLVED.json always had it).
// The track term's options are recorded only where it runs (it reads the plates through the flow term).
bool flowTermOn(const O& o) { return o.flowWeight > 0; }
bool trackTermOn(const O& o) { return flowTermOn(o) && o.trackWeight > 0; }

const ParamTable<O>& improvedFields() {
    static const ParamTable<O> table = ParamTable<O>()
        .flag("centreStart", &O::centreStart)
        .reals("blurSigmas", &O::blurSigmas)
        .real("edgeLossScale", &O::edgeLossScale)
        .real("regionLossScale", &O::regionLossScale)
        .real("velocityLossScale", &O::velocityLossScale)
        .flag("confidenceWeights", &O::confidenceWeights)
        .flag("localCurvature", &O::localCurvature)
        // weights.velocity and .region again, as SOLVED.json has always recorded improved mode's: read after the
        // group, so a file from before they were one (the group holding the paper's 4 and 32) reads as it solved.
        .real("velocityWeight", &O::weights, &EnergyWeights::velocity)
        .real("regionWeight", &O::weights, &EnergyWeights::region)
        .flag("sequentialStart", &O::sequentialStart)
        .reals("sequentialSigmas", &O::sequentialSigmas)
        .integer("sequentialMaxIterations", &O::sequentialMaxIterations, 1)
        .real("appearanceWeight", &O::appearanceWeight)
        .real("appearanceRobust", &O::appearanceRobust)
        .integer("appearanceSamples", &O::appearanceSamples, 1)
        .real("shapeWeight", &O::shapeWeight)
        .real("shapeLossScale", &O::shapeLossScale)
        .real("flowWeight", &O::flowWeight)
        .real("flowLossScale", &O::flowLossScale).onlyIf(flowTermOn)
        .real("flowLoopTolerance", &O::flowLoopTolerance).onlyIf(flowTermOn)
        .flag("flowCheckCentres", &O::flowCheckCentres).onlyIf(flowTermOn)
        .real("flowCheckTolerance", &O::flowCheckTolerance)
        .onlyIf([](const O& o) { return o.flowWeight > 0 && o.flowCheckCentres; })
        .flag("flowStart", &O::flowStart).onlyIf(flowTermOn)
        .flag("lucasKanadeTracks", &O::lucasKanadeTracks).onlyIf(flowTermOn)
        .flag("pickWithoutCentres", &O::pickWithoutCentres)
        .real("flagCentreDistance", &O::flagCentreDistance)
        .real("flagEdgeShare", &O::flagEdgeShare)
        .flag("edgeFromKeys", &O::edgeFromKeys)
        .real("keyLineNear", &O::keyLineNear).onlyIf([](const O& o) { return o.edgeFromKeys; })
        .real("keyLineFar", &O::keyLineFar).onlyIf([](const O& o) { return o.edgeFromKeys; })
        .real("trackWeight", &O::trackWeight).onlyIf(trackTermOn)
        .real("trackLossScale", &O::trackLossScale).onlyIf(trackTermOn)
        .real("trackRoundTripTolerance", &O::trackRoundTripTolerance, 0.01).onlyIf(trackTermOn)
        .real("trackAgreeTolerance", &O::trackAgreeTolerance).onlyIf(trackTermOn)
        .real("trackDeadZone", &O::trackDeadZone).onlyIf(trackTermOn)
        .real("trackLookTolerance", &O::trackLookTolerance).onlyIf(trackTermOn)
        .real("trackLookSide", &O::trackLookSide, 1).onlyIf(trackTermOn)
        .flag("trackSeenOnKey", &O::trackSeenOnKey).onlyIf(trackTermOn)
        .real("trackAlongRatio", &O::trackAlongRatio).onlyIf(trackTermOn)
        .flag("trackZoneBySpread", &O::trackZoneBySpread).onlyIf(trackTermOn)
        .integer("flowFinestLevel", &O::flowFinestLevel, 0).onlyIf(flowTermOn);
    return table;
}

const ParamTable<O>& sliceFields() {
    static const ParamTable<O> table = ParamTable<O>()
        .integer("subsequence", &O::subsequence, -1).onlyIf([](const O& o) { return o.subsequence >= 0; });
    return table;
}

}  // namespace

std::string energyModeName(EnergyMode m) { return detail::enumName(kModes, m); }

// As solver.hpp and energy.hpp promise: InputError("option", "--energy" / "--interpolation").
EnergyMode parseEnergyMode(const std::string& name) {
    return detail::parseEnum(kModes, name, "option", "--energy", "energy");
}

std::string interpolationName(FieldInterpolation f) { return detail::enumName(kInterpolations, f); }

FieldInterpolation parseInterpolation(const std::string& name) {
    return detail::parseEnum(kInterpolations, name, "option", "--interpolation", "interpolation");
}

Json SolveOptions::toJson() const {
    Json j;
    commonFields().write(*this, j);
    if (mode == EnergyMode::Improved) improvedFields().write(*this, j);
    sliceFields().write(*this, j);
    return j;
}

void SolveOptions::read(const Json& j, const std::string& file, const std::string& at) {
    if (!j.is_object()) throw InputError(file, at, "needs an object");
    commonFields().read(*this, j, file, at);
    // A record from before an option existed reads as that solve ran: without the track term (before
    // 81d5fbe), without its seen check and along-the-line metric (before session 17's defaults), with a
    // fixed dead zone and the dense flow at DIS's level 1 (before session 22).
    if (!j.contains("trackWeight")) trackWeight = 0;
    if (!j.contains("trackSeenOnKey")) trackSeenOnKey = false;
    if (!j.contains("trackAlongRatio")) trackAlongRatio = 0;
    if (!j.contains("trackZoneBySpread")) trackZoneBySpread = false;
    if (!j.contains("flowFinestLevel")) flowFinestLevel = 1;  // before session 22, level 1 at every size
    improvedFields().read(*this, j, file, at);
    sliceFields().read(*this, j, file, at);
}

void SolveOptions::set(const std::string& name, const std::string& value) {
    if (commonFields().set(*this, name, value, "--set") || improvedFields().set(*this, name, value, "--set") ||
        sliceFields().set(*this, name, value, "--set"))
        return;
    throw InputError("option", "--set",
                     "unknown solve option '" + name + "' (" + commonFields().names() + ", " +
                         improvedFields().names() + ", " + sliceFields().names() + ")");
}

void SolveOptions::validate() const {
    auto fail = [](const char* field, const std::string& why) { throw InputError("option", field, why); };
    if (edgeSamples < 2 || edgeSamples > 100) fail("edgeSamples", "needs 2 to 100 samples per segment");
    if (maxIterations < 1) fail("maxIterations", "needs at least one iteration");
    if (mode == EnergyMode::Paper) return;
    if (edgeFromKeys && keyLineFar <= keyLineNear) fail("keyLineFar", "must be larger than keyLineNear");
    if (flagEdgeShare > 1) fail("flagEdgeShare", "is a share of the outline: 0 to 1");
    if (flowWeight > 0 && flowLoopTolerance <= 0) fail("flowLoopTolerance", "must be positive");
    if (appearanceWeight > 0 && appearanceRobust <= 0) fail("appearanceRobust", "must be positive");
}

SolveOptions paperOptions() {
    SolveOptions o;
    o.mode = EnergyMode::Paper;
    o.weights = EnergyWeights();  // the paper's (8, 9, 3, 4, 4, 32)
    o.interpolation = FieldInterpolation::Paper;
    o.centreStart = false;
    o.blurSigmas = {0.0};
    o.edgeLossScale = 0;
    o.regionLossScale = 0;
    o.velocityLossScale = 0;
    o.confidenceWeights = false;
    o.localCurvature = false;
    o.sequentialStart = false;
    o.appearanceWeight = 0;
    o.shapeWeight = 0;
    o.edgeFromKeys = false;
    o.flowWeight = 0;
    o.flowStart = false;
    o.pickWithoutCentres = false;
    return o;
}

}  // namespace ccap
}  // namespace cv

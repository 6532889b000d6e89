// ccap-merge SLICE... -o FILE: the whole run's CENTERS.json, SOLVED.json or SNAPPED.json, byte for byte,
// from the slices farm tasks wrote with --subsequence K or --frames A-B (docs/farm.md).
#include <opencv2/ccap.hpp>
#include <opencv2/ccap/merge.hpp>

#include "tool_common.hpp"

using namespace cv::ccap;

int main(int argc, char** argv) {
    CLI::App app("Joins the slices of one pretrack, solve or snap run (written with --subsequence K or --frames A-B, "
                 "in any order) into exactly the file the whole run writes. A missing, duplicated or overlapping "
                 "slice, or slices of different runs, is bad input: one line, exit 2, nothing written.",
                 "ccap-merge");
    ccap_tool::CommonOptions common;
    std::vector<std::string> slices;
    std::string outPath;
    app.add_option("slices", slices, "The slice files: all CENTERS.json, all SOLVED.json or all SNAPPED.json")->required();
    app.add_option("-o,--output", outPath, "The merged file to write (for SNAPPED.json with mattes: the --merged "
                                           "the slices were snapped with)")
        ->required();
    bool overwriteEdits = false;
    app.add_flag("--overwrite-edits", overwriteEdits, "CENTERS.json: replace the centres a person edited in an existing "
                                                      "-o (kept by default, as ccap-pretrack keeps them)");
    return ccap_tool::runTool(app, common, argc, argv, [&]() {
        std::vector<ccap_tool::NamedPath> inputs;
        for (const auto& s : slices) inputs.push_back({"slice", s});
        ccap_tool::refuseOutputsOverInputs({{"-o", outPath}}, inputs);
        int kept = 0;
        const Json merged = mergeSliceFiles(slices, outPath, overwriteEdits, &kept);  // reads and checks; writes nothing
        ccap_tool::prepareOutputFolder(outPath);
        OutputBatch batch;
        writeJsonAtomic(outPath, merged);
        batch.commit(outPath);
        ccap_tool::info(common, std::to_string(slices.size()) + " " + merged["ccap"].get<std::string>() +
                                    " slices merged into " + outPath);
        if (kept) ccap_tool::info(common, "kept " + std::to_string(kept) + " edited centre" + (kept == 1 ? "" : "s") + " from " + outPath);
        return ccap_tool::kOk;
    });
}

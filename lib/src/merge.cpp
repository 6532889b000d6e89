// Farm slices and their merge (docs/farm.md): the whole run's file, byte for byte, from its slices.
#include <opencv2/ccap/merge.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <sstream>

#include <opencv2/ccap/error.hpp>

namespace cv {
namespace ccap {

namespace {

std::string range(int a, int b) { return std::to_string(a) + ".." + std::to_string(b); }

bool samePath(const std::string& a, const std::string& b) {
    namespace fs = std::filesystem;
    if (a.empty() || b.empty()) return a == b;
    return fs::weakly_canonical(fs::absolute(a)) == fs::weakly_canonical(fs::absolute(b));
}

//! What every slice of one run shares with the first: one line naming the field that differs.
class SameRun {
public:
    SameRun(const std::vector<std::string>& files) : files_(files) {}
    void text(size_t i, const std::string& where, const std::string& first, const std::string& other) const {
        require(first == other, files_[i], where, "'" + other + "' differs from '" + first + "' in " + files_[0] +
                                                      " (slices of different runs)");
    }
    void json(size_t i, const std::string& where, const Json& first, const Json& other) const {
        if (first == other) return;
        const Json patch = Json::diff(first, other);
        const std::string at = patch.empty() ? "" : patch[0].value("path", "");
        throw InputError(files_[i], where + at, "differs from " + files_[0] + " (slices of different runs)");
    }
    void slice(size_t i, const Slice& first, const Slice& other) const {
        require(other.present, files_[i], "/slice",
                "missing: the file of a whole run, not a slice (made without --subsequence or --frames)");
        require(other.wholeFirst == first.wholeFirst && other.wholeLast == first.wholeLast, files_[i], "/slice/of",
                "frames " + range(other.wholeFirst, other.wholeLast) + ", " + files_[0] + " is a slice of " +
                    range(first.wholeFirst, first.wholeLast) + " (slices of different runs)");
    }

private:
    const std::vector<std::string>& files_;
};

/** The slices in frame order, checked to make up the run exactly once. @p sharedKeys: subsequence slices,
each starting on the key the one before ends on; else disjoint frame ranges. */
std::vector<size_t> tile(const std::vector<const Slice*>& slices, const std::vector<std::string>& files, bool sharedKeys) {
    require(!slices.empty(), "option", "slices", "no slice files given");
    std::vector<size_t> order(slices.size());
    std::iota(order.begin(), order.end(), size_t(0));
    std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
        return std::make_pair(slices[a]->firstFrame, slices[a]->lastFrame) <
               std::make_pair(slices[b]->firstFrame, slices[b]->lastFrame);
    });
    const Slice& any = *slices[order[0]];
    int next = any.wholeFirst;  // the first frame the next slice must start on
    for (size_t k = 0; k < order.size(); ++k) {
        const size_t i = order[k];
        const Slice& s = *slices[i];
        if (sharedKeys)
            require(s.subsequence >= 0, files[i], "/slice/subsequence",
                    "missing: CENTERS.json and SOLVED.json slices are whole subsequences (--subsequence K)");
        if (k > 0) {
            const size_t p = order[k - 1];
            const Slice& prev = *slices[p];
            require(!(s.firstFrame == prev.firstFrame && s.lastFrame == prev.lastFrame), files[i], "/slice/frames",
                    "frames " + range(s.firstFrame, s.lastFrame) + " again, also in " + files[p] + " (a slice given twice)");
            require(s.firstFrame >= next, files[i], "/slice/frames",
                    "frames " + range(s.firstFrame, s.lastFrame) + " overlap " + files[p] + "'s " +
                        range(prev.firstFrame, prev.lastFrame));
        }
        require(s.firstFrame <= next, files[i], "/slice/frames",
                "starts at " + std::to_string(s.firstFrame) + ": frames " + range(next, s.firstFrame - (sharedKeys ? 0 : 1)) +
                    " are in no slice (a slice is missing)");
        next = sharedKeys ? s.lastFrame : s.lastFrame + 1;
    }
    const size_t last = order.back();
    const int end = sharedKeys ? next : next - 1;
    require(end == any.wholeLast, files[last], "/slice/of",
            "frames " + range(end + (sharedKeys ? 0 : 1), any.wholeLast) + " of the run " + range(any.wholeFirst, any.wholeLast) +
                " are in no slice (a slice is missing)");
    return order;
}

template <class Frames>
void requireInside(const Frames& frames, const Slice& s, const std::string& file, bool keys) {
    for (const auto& kv : frames) {
        const bool inside = keys ? kv.first >= s.firstFrame && kv.first <= s.lastFrame
                                 : kv.first > s.firstFrame && kv.first < s.lastFrame;
        require(inside, file, "/frames/" + std::to_string(kv.first),
                "outside the slice's frames " + range(s.firstFrame, s.lastFrame) + " (/slice/frames)");
    }
}

Json withoutSubsequence(Json options) {
    if (options.is_object()) options.erase("subsequence");
    return options;
}

std::string peekKind(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    require(bool(in), path, "", "cannot be read");
    std::ostringstream text;
    text << in.rdbuf();
    const Json j = parseJsonText(text.str(), path);
    require(j.is_object() && j.contains("ccap") && j["ccap"].is_string(), path, "/ccap", "missing: not a ccap file");
    const std::string kind = j["ccap"].get<std::string>();
    require(kind == "centers" || kind == "solved" || kind == "snapped", path, "/ccap",
            "is '" + kind + "'; ccap-merge merges centers, solved and snapped slices");
    return kind;
}

}  // namespace

Slice subsequenceSlice(const Shot& shot, int index) {
    const std::vector<Subsequence> subs = shot.subsequences();
    require(index >= 0 && index < static_cast<int>(subs.size()), "option", "--subsequence",
            "subsequence " + std::to_string(index) + " does not exist (the shot has " + std::to_string(subs.size()) + ")");
    const Subsequence& sub = subs[static_cast<size_t>(index)];
    Slice s = frameSlice(sub.firstKey, sub.lastKey, shot.firstFrame, shot.lastFrame);
    s.subsequence = index;
    return s;
}

Slice frameSlice(int first, int last, int wholeFirst, int wholeLast) {
    require(first <= last && first >= wholeFirst && last <= wholeLast, "option", "--frames",
            range(first, last) + " is not inside the frames " + range(wholeFirst, wholeLast));
    Slice s;
    s.present = true;
    s.firstFrame = first;
    s.lastFrame = last;
    s.wholeFirst = wholeFirst;
    s.wholeLast = wholeLast;
    return s;
}

std::pair<int, int> parseFrameRange(const std::string& text) {
    // FIRST-LAST, each an integer of at most 9 digits (a leading '-' for negative frames).
    auto number = [&](size_t begin, size_t end, int& value) {
        size_t i = begin + (begin < end && text[begin] == '-' ? 1 : 0);
        if (end - i < 1 || end - i > 9) return false;
        for (size_t k = i; k < end; ++k)
            if (text[k] < '0' || text[k] > '9') return false;
        value = std::stoi(text.substr(begin, end - begin));
        return true;
    };
    const size_t dash = text.find('-', 1);
    int a = 0, b = 0;
    require(dash != std::string::npos && number(0, dash, a) && number(dash + 1, text.size(), b), "option", "--frames",
            "'" + text + "' is not FIRST-LAST (e.g. 1001-1008)");
    require(a <= b, "option", "--frames", "'" + text + "': the first frame is after the last");
    return {a, b};
}

std::pair<int, int> ownedFrames(const Slice& s) {
    if (!s.present) return {s.wholeFirst, s.wholeLast};
    if (s.subsequence < 0 || s.lastFrame == s.wholeLast) return {s.firstFrame, s.lastFrame};
    return {s.firstFrame, s.lastFrame - 1};
}

namespace {

/** Each slice checked against the first (its slice object, @p header: what the format's slices share, its
frames inside its range; @p keysHeld: the file holds its range's keys), then the ranges tiled: the merge order. */
template <class T, class Header>
std::vector<size_t> checkSlices(const std::vector<T>& slices, const std::vector<std::string>& files, bool sharedKeys,
                                bool keysHeld, const Header& header) {
    CV_Assert(slices.size() == files.size());
    require(!slices.empty(), "option", "slices", "no slice files given");
    const SameRun same(files);
    std::vector<const Slice*> ranges;
    for (size_t i = 0; i < slices.size(); ++i) {
        same.slice(i, slices[0].slice, slices[i].slice);
        header(same, i, slices[0], slices[i]);
        requireInside(slices[i].frames, slices[i].slice, files[i], keysHeld);
        ranges.push_back(&slices[i].slice);
    }
    return tile(ranges, files, sharedKeys);
}

}  // namespace

Centres mergeCentres(const std::vector<Centres>& slices, const std::vector<std::string>& files) {
    const std::vector<size_t> order =
        checkSlices(slices, files, true, false, [](const SameRun& same, size_t i, const Centres& a, const Centres& c) {
            same.text(i, "/shot", a.shotPath, c.shotPath);
            same.text(i, "/fields", a.fieldsDir, c.fieldsDir);
            same.text(i, "/mode", a.mode, c.mode);
            same.json(i, "/parameters", a.parameters, c.parameters);
            same.json(i, "/parts", Json(a.partNames), Json(c.partNames));
        });
    Centres out = slices[0];
    out.slice = Slice();
    out.frames.clear();
    for (size_t i : order) out.frames.insert(slices[i].frames.begin(), slices[i].frames.end());
    return out;
}

Solved mergeSolved(const std::vector<Solved>& slices, const std::vector<std::string>& files) {
    const std::vector<size_t> order =
        checkSlices(slices, files, true, true, [](const SameRun& same, size_t i, const Solved& a, const Solved& s) {
            same.text(i, "/shot", a.shotPath, s.shotPath);
            same.text(i, "/centers", a.centresPath, s.centresPath);
            same.text(i, "/fields", a.fieldsDir, s.fieldsDir);
            same.text(i, "/pins", a.pinsPath, s.pinsPath);
            same.text(i, "/init", a.initPath, s.initPath);
            same.json(i, "/options", withoutSubsequence(a.options), withoutSubsequence(s.options));
        });
    Solved out = slices[0];
    out.slice = Slice();
    out.options = withoutSubsequence(out.options);
    out.frames.clear();
    out.subsequences.clear();
    for (size_t i : order) {
        const Solved& s = slices[i];
        for (const auto& [f, sf] : s.frames) {
            // The key two subsequences share: the user's positions in both, written once.
            auto it = out.frames.find(f);
            if (it != out.frames.end())
                require(it->second.xy == sf.xy && it->second.state == sf.state, files[i], "/frames/" + std::to_string(f),
                        "the shared key differs from the slice before (slices of different runs)");
            out.frames[f] = sf;
        }
        out.subsequences.insert(out.subsequences.end(), s.subsequences.begin(), s.subsequences.end());
    }
    return out;
}

Snapped mergeSnapped(const std::vector<Snapped>& slices, const std::vector<std::string>& files, const std::string& mergedPath) {
    const std::vector<size_t> order = checkSlices(
        slices, files, false, true, [&](const SameRun& same, size_t i, const Snapped& a, const Snapped& s) {
            same.text(i, "/solved", a.solvedPath, s.solvedPath);
            same.text(i, "/shot", a.shotPath, s.shotPath);
            same.text(i, "/plates", a.plates, s.plates);
            same.json(i, "/image", Json::array({a.imageSize.width, a.imageSize.height}),
                      Json::array({s.imageSize.width, s.imageSize.height}));
            same.text(i, "/mattes", a.mattes, s.mattes);
            same.text(i, "/svg", a.svg, s.svg);
            same.text(i, "/overlay", a.overlay, s.overlay);
            same.json(i, "/options", a.options, s.options);
            same.json(i, "/parts", Json(a.partNames), Json(s.partNames));
            same.json(i, "/segments", Json(a.segments), Json(s.segments));
            // The mattes name the merged SNAPPED.json as their source (ccap:source): it must be this one.
            require(s.mattes.empty() || samePath(s.slice.merged, mergedPath), files[i], "/slice/merged",
                    "its mattes name " + (s.slice.merged.empty() ? std::string("no merged file") : s.slice.merged) +
                        " as their SNAPPED.json; merge into that file (-o) or snap again with --merged " + mergedPath);
        });
    Snapped out = slices[0];
    out.slice = Slice();
    out.frames.clear();
    for (size_t i : order) out.frames.insert(slices[i].frames.begin(), slices[i].frames.end());
    return out;
}

Json mergeSliceFiles(const std::vector<std::string>& slicePaths, const std::string& outPath, bool overwriteEdits,
                     int* keptEdits) {
    if (keptEdits) *keptEdits = 0;
    require(!slicePaths.empty(), "option", "slices", "no slice files given");
    const std::string kind = peekKind(slicePaths[0]);
    // Through the readers and writers: the merged document is what the whole run's writer makes.
    if (kind == "centers") {
        std::vector<Centres> slices;
        for (const auto& p : slicePaths) slices.push_back(readCentresFile(p));
        Centres merged = mergeCentres(slices, slicePaths);
        std::error_code ec;
        if (!overwriteEdits && std::filesystem::exists(outPath, ec)) {
            // The CENTERS.json this merge replaces: its hand edits stay, as in ccap-pretrack.
            Centres previous;
            try {
                previous = readCentresFile(outPath);
            } catch (const InputError& e) {
                throw InputError(e.file(), e.where(), e.message() + " (existing output; --overwrite-edits replaces it)");
            }
            require(!previous.slice.present, outPath, "/slice", "existing output is a slice; --overwrite-edits replaces it");
            require(previous.partNames == merged.partNames, outPath, "/parts",
                    "existing output was made for other parts; --overwrite-edits replaces it");
            const int kept = keepEdits(merged, previous);
            if (keptEdits) *keptEdits = kept;
        }
        return centresToJson(merged, outPath);
    }
    if (kind == "solved") {
        std::vector<Solved> slices;
        for (const auto& p : slicePaths) slices.push_back(readSolvedFile(p));
        return solvedToJson(mergeSolved(slices, slicePaths), outPath);
    }
    std::vector<Snapped> slices;
    for (const auto& p : slicePaths) slices.push_back(readSnappedFile(p));
    return snappedToJson(mergeSnapped(slices, slicePaths, outPath), outPath);
}

}  // namespace ccap
}  // namespace cv

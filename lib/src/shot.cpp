#include <opencv2/ccap/shot.hpp>

#include <algorithm>

#include <opencv2/ccap/error.hpp>

namespace cv {
namespace ccap {

bool Shot::isKey(int frame) const { return std::binary_search(keys.begin(), keys.end(), frame); }

std::vector<Subsequence> Shot::subsequences() const {
    std::vector<Subsequence> out;
    for (size_t i = 0; i + 1 < keys.size(); ++i)
        out.push_back(Subsequence{static_cast<int>(i), keys[i], keys[i + 1]});
    return out;
}

Subsequence Shot::subsequenceOf(int frame) const {
    const auto subs = subsequences();
    for (const auto& s : subs)
        if (frame >= s.firstKey && frame < s.lastKey) return s;
    if (!subs.empty() && frame == subs.back().lastKey) return subs.back();
    throw InputError(path, "frame " + std::to_string(frame),
                     "is outside the shot " + std::to_string(firstFrame) + ".." + std::to_string(lastFrame));
}

Positions Shot::interpolate(int frame) const {
    if (isKey(frame)) return keyPositions.at(frame);
    const Subsequence s = subsequenceOf(frame);
    const Positions& a = keyPositions.at(s.firstKey);
    const Positions& b = keyPositions.at(s.lastKey);
    const double t = static_cast<double>(frame - s.firstKey) / static_cast<double>(s.lastKey - s.firstKey);
    Positions out(a.size());
    for (size_t i = 0; i < a.size(); ++i) out[i] = a[i] * (1.0 - t) + b[i] * t;
    return out;
}

Shot makeShot(const RigLabels& labels, const std::string& platesAbsolute, cv::Size imageSize,
              const std::string& colorSpace) {
    const std::string& file = labels.path;
    require(labels.firstFrame <= labels.lastFrame, file, "/frames",
            "first frame " + std::to_string(labels.firstFrame) + " is after last frame " + std::to_string(labels.lastFrame));
    require(static_cast<long long>(labels.lastFrame) - labels.firstFrame < kMaxShotFrames, file, "/frames",
            "frames " + std::to_string(labels.firstFrame) + ".." + std::to_string(labels.lastFrame) +
                "; ccap reads shots of at most " + std::to_string(kMaxShotFrames) + " frames");
    require(labels.keys.size() >= 2, file, "/keys", "needs at least two key frames (the first and the last frame)");
    for (size_t i = 0; i < labels.keys.size(); ++i) {
        const int k = labels.keys[i];
        const std::string w = "/keys/" + std::to_string(i);
        require(k >= labels.firstFrame && k <= labels.lastFrame, file, w,
                "key frame " + std::to_string(k) + " is outside the frame range " + std::to_string(labels.firstFrame) +
                    ".." + std::to_string(labels.lastFrame));
        require(i == 0 || k > labels.keys[i - 1], file, w, "key frames must be sorted and distinct");
    }
    require(labels.keys.front() == labels.firstFrame, file, "/keys",
            "must include the first frame " + std::to_string(labels.firstFrame));
    require(labels.keys.back() == labels.lastFrame, file, "/keys",
            "must include the last frame " + std::to_string(labels.lastFrame));
    for (const auto& kv : labels.positions)
        require(std::binary_search(labels.keys.begin(), labels.keys.end(), kv.first), file,
                "/positions/" + std::to_string(kv.first), "frame " + std::to_string(kv.first) + " is not a key frame");
    require(labels.positions.count(labels.keys.front()) == 1, file, "/positions",
            "the first key frame " + std::to_string(labels.keys.front()) + " has no positions");
    for (const auto& kv : labels.layers) {
        const std::string w = "/layers/" + std::to_string(kv.first);
        require(std::binary_search(labels.keys.begin(), labels.keys.end(), kv.first), file, w,
                "frame " + std::to_string(kv.first) + " is not a key frame");
        require(kv.second.size() == labels.rig.parts().size(), file, w,
                "has " + std::to_string(kv.second.size()) + " layers; the rig has " + std::to_string(labels.rig.parts().size()) +
                    " parts");
    }
    require(labels.layers.empty() || labels.layers.count(labels.keys.front()) == 1, file, "/layers",
            "the first key frame " + std::to_string(labels.keys.front()) + " has no layers (needed when any key has them)");
    require(imageSize.width > 0 && imageSize.height > 0, file, "/plates", "plates have an empty display window");

    Shot shot;
    shot.rig = labels.rig;
    shot.plates = platesAbsolute;
    shot.colorSpace = colorSpace;
    shot.firstFrame = labels.firstFrame;
    shot.lastFrame = labels.lastFrame;
    shot.keys = labels.keys;
    shot.imageSize = imageSize;
    shot.rigPath = labels.path;
    const Positions* previous = nullptr;
    for (int k : labels.keys) {
        auto it = labels.positions.find(k);
        const Positions& xy = it != labels.positions.end() ? it->second : *previous;
        labels.rig.validatePositions(xy, file, "/positions/" + std::to_string(k));
        shot.keyPositions[k] = xy;
        previous = &shot.keyPositions[k];
    }
    if (!labels.layers.empty()) {
        const std::vector<int>* before = nullptr;
        for (int k : labels.keys) {
            auto it = labels.layers.find(k);
            shot.keyLayers[k] = it != labels.layers.end() ? it->second : *before;
            before = &shot.keyLayers[k];
        }
    }
    return shot;
}

}  // namespace ccap
}  // namespace cv

// ccap-edit's behaviour: what each click, drag and key does, and what the window shows.
#include <opencv2/ccap/edit.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>

#include <opencv2/imgproc.hpp>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/mattes.hpp>
#include <opencv2/ccap/render.hpp>

namespace cv {
namespace ccap {

namespace {

constexpr double kPickRadius = 9;  // screen px: a click this near a point or centre takes it
constexpr size_t kPlateCacheFrames = 32;

// highgui's key codes differ by backend (Qt and GTK give X11 keysyms for the arrows, Windows its own).
bool isKey(int code, std::initializer_list<int> codes) { return std::find(codes.begin(), codes.end(), code) != codes.end(); }
bool isEnter(int c) { return isKey(c, {10, 13, 65293, 65421}); }
bool isEscape(int c) { return isKey(c, {27, 65307}); }
bool isBackspace(int c) { return isKey(c, {8, 65288, 127}); }
bool isLeft(int c) { return isKey(c, {65361, 2424832}); }
bool isRight(int c) { return isKey(c, {65363, 2555904}); }

bool insidePolygon(const std::vector<cv::Point2d>& poly, cv::Point2d p) {
    bool inside = false;
    for (size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++)
        if ((poly[i].y > p.y) != (poly[j].y > p.y) &&
            p.x < (poly[j].x - poly[i].x) * (p.y - poly[i].y) / (poly[j].y - poly[i].y) + poly[i].x)
            inside = !inside;
    return inside;
}

cv::Scalar confidenceColour(double c) {
    c = std::clamp(c, 0.0, 1.0);
    return {40, 80 + 175 * c, 255 * (1 - c)};  // BGR: red (doubtful) to green (sure)
}

std::string frameLabel(int f) { return std::to_string(f); }

}  // namespace

std::string editLayerName(EditLayer layer) {
    switch (layer) {
        case EditLayer::Polygons: return "polygons";
        case EditLayer::PointNames: return "point names";
        case EditLayer::PartNames: return "part names";
        case EditLayer::Centres: return "centres";
        case EditLayer::DistanceField: return "distance field";
        case EditLayer::Snapped: return "snapped outlines";
        case EditLayer::Mattes: return "mattes";
        case EditLayer::Count: break;
    }
    return "?";
}

EditController::EditController(EditDocument& doc, Services services, cv::Size canvas)
    : doc_(doc), services_(std::move(services)), view_(doc.imageSize(), canvas), frame_(doc.state().firstFrame),
      shown_(static_cast<size_t>(EditLayer::Count), false) {
    for (EditLayer l : {EditLayer::Polygons, EditLayer::PartNames, EditLayer::Centres, EditLayer::Snapped})
        shown_[static_cast<size_t>(l)] = true;
    say("h: help");
}

std::vector<std::string> EditController::help() {
    return {
        ", . Left Right   previous / next frame",
        "[ ]              previous / next key frame",
        "click timeline   go to that frame",
        "wheel = -        zoom at the cursor / centre",
        "0                fit the plate",
        "drag on nothing  pan (also right / middle drag)",
        "1..7             polygons, point names, part names,",
        "                 centres, distance field, snapped, mattes",
        "on a key frame:",
        "  drag a point   move its label",
        "  a              add points by clicking (Esc ends)",
        "  p              make a part: click its points in order,",
        "                 new or shared; Enter or the first point closes",
        "  x              delete the point under the cursor",
        "  click a part    select it; n names it (type, Enter)",
        "  f / b          selected part in front / behind here",
        "  c              copy this key to the next key",
        "on an intermediate frame:",
        "  drag a point   pin it there",
        "  drag a centre   move the part's centre (the crosses)",
        "  x, right-click  remove the pin under the cursor",
        "  k              make this frame a key",
        "  s              re-solve this subsequence with the pins",
        "g                snap this frame to the ink (on screen)",
        "w                save every changed file (atomically)",
        "u / y            undo / redo",
        "q                quit (asks when edits are unsaved)",
        "h, Esc           this help / leave a mode",
    };
}

void EditController::setFrame(int frame) {
    frame_ = std::clamp(frame, doc_.state().firstFrame, doc_.state().lastFrame);
    // Selection and a part in the making belong to a frame's labels.
    if (mode_ == Mode::MakePart && !doc_.isKey(frame_)) {
        mode_ = Mode::Normal;
        partPoints_.clear();
    }
}

int EditController::pointNear(cv::Point screen) const {
    const Positions xy = doc_.positionsAt(frame_);
    int best = -1;
    double bestD = kPickRadius;
    for (size_t i = 0; i < xy.size(); ++i) {
        const double d = cv::norm(view_.toScreen(xy[i]) - cv::Point2d(screen));
        if (d <= bestD) {
            bestD = d;
            best = static_cast<int>(i);
        }
    }
    return best;
}

int EditController::centreNear(cv::Point screen) const {
    if (!layerShown(EditLayer::Centres)) return -1;
    int best = -1;
    double bestD = kPickRadius;
    for (int j = 0; j < static_cast<int>(doc_.state().parts.size()); ++j) {
        const PartCentre* c = doc_.centreAt(frame_, j);
        if (!c) continue;
        const double d = cv::norm(view_.toScreen(c->xy) - cv::Point2d(screen));
        if (d <= bestD) {
            bestD = d;
            best = j;
        }
    }
    return best;
}

int EditController::partUnder(cv::Point2d image) const {
    const Positions xy = doc_.positionsAt(frame_);
    const auto& parts = doc_.state().parts;
    for (int j = static_cast<int>(parts.size()) - 1; j >= 0; --j)
        if (insidePolygon(partPolygon(parts[static_cast<size_t>(j)], xy), image)) return j;
    return -1;
}

void EditController::mouse(MouseEvent event, cv::Point screen, int wheel) {
    try {
        const cv::Point2d image = view_.toImage(screen);
        if (event == Wheel) {
            view_.zoomAt(screen, std::pow(1.25, wheel));
            return;
        }
        if (event == Move) {
            if (drag_ == Drag::Pan) {
                view_.pan(cv::Point2d(screen - lastMouse_));
            } else if (drag_ == Drag::Point) {
                doc_.movePoint(frame_, dragIndex_, image, dragMoved_);
                dragMoved_ = true;
            } else if (drag_ == Drag::Centre) {
                doc_.moveCentre(frame_, dragIndex_, image, dragMoved_);
                dragMoved_ = true;
            }
            lastMouse_ = screen;
            return;
        }
        lastMouse_ = screen;
        if (event == LeftUp || event == RightUp || event == MiddleUp) {
            drag_ = Drag::None;
            return;
        }
        if (event == MiddleDown) {
            drag_ = Drag::Pan;
            return;
        }
        if (view_.timelineArea().contains(screen)) {
            if (event == LeftDown) {
                const int n = doc_.state().lastFrame - doc_.state().firstFrame + 1;
                setFrame(doc_.state().firstFrame + screen.x * n / std::max(1, view_.canvasSize().width));
            }
            return;
        }
        if (event == RightDown) {
            const int p = pointNear(screen);
            if (p >= 0 && doc_.pinAt(frame_, p)) {
                doc_.removePin(frame_, p);
                say("pin removed from point " + std::to_string(p));
            } else {
                drag_ = Drag::Pan;
            }
            return;
        }
        // LeftDown in the plate.
        if (mode_ == Mode::AddPoint) {
            const int p = doc_.addPoint(frame_, image);
            say("point " + std::to_string(p) + " added (Esc: done)");
            return;
        }
        if (mode_ == Mode::MakePart) {
            int p = pointNear(screen);
            if (p >= 0 && !partPoints_.empty() && p == partPoints_.front() && partPoints_.size() >= 3) {
                finishPart();
                return;
            }
            if (p < 0) p = doc_.addPoint(frame_, image);
            if (std::find(partPoints_.begin(), partPoints_.end(), p) == partPoints_.end()) partPoints_.push_back(p);
            say("part: " + std::to_string(partPoints_.size()) + " points (Enter closes it, Esc cancels)");
            return;
        }
        const int p = pointNear(screen);
        const int c = doc_.isKey(frame_) ? -1 : centreNear(screen);
        const double dp = p >= 0 ? cv::norm(view_.toScreen(doc_.positionsAt(frame_)[static_cast<size_t>(p)]) - cv::Point2d(screen)) : 1e9;
        const double dc = c >= 0 ? cv::norm(view_.toScreen(doc_.centreAt(frame_, c)->xy) - cv::Point2d(screen)) : 1e9;
        dragMoved_ = false;
        if (p >= 0 && dp <= dc) {
            drag_ = Drag::Point;
            dragIndex_ = p;
        } else if (c >= 0) {
            drag_ = Drag::Centre;
            dragIndex_ = c;
            selectedPart_ = c;
        } else {
            selectedPart_ = partUnder(image);
            if (selectedPart_ >= 0) say("part " + doc_.state().parts[static_cast<size_t>(selectedPart_)].name + " (n: name it, f / b: layer)");
            drag_ = Drag::Pan;
        }
    } catch (const InputError& e) {
        drag_ = Drag::None;
        say(e.message() + " (" + e.where() + ")");
    } catch (const std::exception& e) {
        // A failed solve or an unreadable plate is a message, not the end of the session's edits.
        drag_ = Drag::None;
        say(std::string("failed: ") + e.what());
    }
}

void EditController::finishPart() {
    const int j = doc_.addPart(partPoints_);
    partPoints_.clear();
    mode_ = Mode::Normal;
    selectedPart_ = j;
    say("part " + doc_.state().parts[static_cast<size_t>(j)].name + " made (n: name it)");
}

void EditController::key(int code) {
    try {
        if (mode_ == Mode::Naming) {
            if (isEnter(code)) {
                mode_ = Mode::Normal;
                doc_.renamePart(selectedPart_, typed_);
                say("part named " + typed_);
            } else if (isEscape(code)) {
                mode_ = Mode::Normal;
                say("naming cancelled");
            } else if (isBackspace(code)) {
                if (!typed_.empty()) typed_.pop_back();
            } else if (code >= 32 && code < 127) {
                typed_ += static_cast<char>(code);
            }
            return;
        }
        if (mode_ == Mode::ConfirmQuit) {
            mode_ = Mode::Normal;
            if (code == 'q') {
                quit_ = true;
            } else if (code == 'w') {
                saveAll();
                quit_ = !doc_.dirty();
            } else {
                say("quit cancelled");
            }
            return;
        }
        if (isEscape(code)) {
            mode_ = Mode::Normal;
            partPoints_.clear();
            helpShown_ = false;
            say("");
            return;
        }
        if (mode_ == Mode::MakePart && isEnter(code)) {
            finishPart();
            return;
        }
        const int first = doc_.state().firstFrame, last = doc_.state().lastFrame;
        const auto& keys = doc_.state().keys;
        if (code == ',' || isLeft(code)) setFrame(frame_ - 1);
        else if (code == '.' || isRight(code)) setFrame(frame_ + 1);
        else if (code == '[') setFrame(frame_ <= first ? first : *(std::lower_bound(keys.begin(), keys.end(), frame_) - 1));
        else if (code == ']') setFrame(frame_ >= last ? last : *std::upper_bound(keys.begin(), keys.end(), frame_));
        else if (code == '=' || code == '+') view_.zoomAt(cv::Point2d(view_.plateArea().x + view_.plateArea().width / 2.0, view_.plateArea().y + view_.plateArea().height / 2.0), 1.25);
        else if (code == '-') view_.zoomAt(cv::Point2d(view_.plateArea().x + view_.plateArea().width / 2.0, view_.plateArea().y + view_.plateArea().height / 2.0), 0.8);
        else if (code == '0') view_.fit();
        else if (code >= '1' && code <= '7') {
            const size_t l = static_cast<size_t>(code - '1');
            shown_[l] = !shown_[l];
            say(editLayerName(static_cast<EditLayer>(l)) + (shown_[l] ? " on" : " off"));
        } else if (code == 'a') {
            require(doc_.isKey(frame_), "edit", "frame " + frameLabel(frame_), "points are added on key frames");
            mode_ = Mode::AddPoint;
            say("click to add points (Esc: done)");
        } else if (code == 'p') {
            require(doc_.isKey(frame_), "edit", "frame " + frameLabel(frame_), "parts are made on key frames");
            mode_ = Mode::MakePart;
            partPoints_.clear();
            say("click the part's points in order (Enter closes it, Esc cancels)");
        } else if (code == 'x') {
            const int p = pointNear(lastMouse_);
            require(p >= 0, "edit", "x", "no point under the cursor");
            if (doc_.isKey(frame_)) {
                doc_.deletePoint(p);
                say("point " + std::to_string(p) + " deleted");
            } else {
                doc_.removePin(frame_, p);
                say("pin removed from point " + std::to_string(p));
            }
        } else if (code == 'n') {
            require(selectedPart_ >= 0 && selectedPart_ < static_cast<int>(doc_.state().parts.size()), "edit", "n",
                    "click a part first");
            mode_ = Mode::Naming;
            typed_.clear();
            say("type the name, Enter");
        } else if (code == 'f' || code == 'b') {
            require(selectedPart_ >= 0, "edit", std::string(1, static_cast<char>(code)), "click a part first");
            doc_.raisePart(frame_, selectedPart_, code == 'f' ? 1 : -1);
            say("part " + doc_.state().parts[static_cast<size_t>(selectedPart_)].name + " layer " +
                std::to_string(doc_.layersAt(frame_)[static_cast<size_t>(selectedPart_)]) + " on key " + frameLabel(frame_));
        } else if (code == 'c') {
            doc_.copyKeyToNext(frame_);
            say("key " + frameLabel(frame_) + " copied to the next key");
        } else if (code == 'k') {
            doc_.makeKey(frame_);
            say(frameLabel(frame_) + " is a key now");
        } else if (code == 's') {
            resolveHere();
        } else if (code == 'g') {
            snapHere();
        } else if (code == 'w') {
            saveAll();
        } else if (code == 'u') {
            say(doc_.undo() ? "undone" : "nothing to undo");
        } else if (code == 'y') {
            say(doc_.redo() ? "redone" : "nothing to redo");
        } else if (code == 'h') {
            helpShown_ = !helpShown_;
        } else if (code == 'q') {
            if (doc_.dirty()) {
                mode_ = Mode::ConfirmQuit;
                say("unsaved edits: w saves and quits, q quits without saving, any other key stays");
            } else {
                quit_ = true;
            }
        }
    } catch (const InputError& e) {
        say(e.message() + (e.where().empty() ? "" : " (" + e.where() + ")"));
    } catch (const std::exception& e) {
        say(std::string("failed: ") + e.what());
    }
}

void EditController::resolveHere() {
    require(static_cast<bool>(services_.resolve), "edit", "s",
            "no re-solve here: open a SOLVED.json, or give --centers and --fields");
    const auto start = std::chrono::steady_clock::now();
    const std::map<int, Positions> frames = services_.resolve(doc_, frame_);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (frames.empty()) return;
    doc_.setSolution(frames, "re-solve");
    std::ostringstream m;
    m.precision(2);
    m << std::fixed << "re-solved " << frames.begin()->first - 1 << "-" << frames.rbegin()->first + 1 << " in " << seconds << " s";
    say(m.str());
}

void EditController::snapHere() {
    require(!doc_.state().parts.empty(), "edit", "g", "no parts to snap");
    const Shot shot = doc_.shot();
    const cv::Mat plate = cachedPlate(frame_);
    const cv::Ptr<Snapper> snapper = Snapper::create();
    snapped_[frame_] = snapFrame(*snapper, snapGrey(plate), shot.rig, doc_.positionsAt(frame_));
    int fallbacks = 0;
    for (const auto& s : snapped_[frame_].segments) fallbacks += s.fallback ? 1 : 0;
    shown_[static_cast<size_t>(EditLayer::Snapped)] = true;
    say("snapped " + frameLabel(frame_) + ": " + std::to_string(fallbacks) + " of " +
        std::to_string(snapped_[frame_].segments.size()) + " segments fell back to the chord");
}

void EditController::saveAll() {
    std::function<Solved(const Shot&)> solve;
    if (services_.solveForSave) solve = [&](const Shot& shot) { return services_.solveForSave(doc_, shot); };
    const SaveReport r = doc_.save(solve);
    std::string names;
    for (const auto& w : r.written) names += (names.empty() ? "" : ", ") + w.substr(w.find_last_of('/') + 1);
    say((names.empty() ? std::string("nothing to save") : "saved " + names) +
        (r.labelCheck.empty() ? "" : " | ccap-label: " + r.labelCheck));
}

cv::Mat EditController::cachedPlate(int frame) {
    auto it = plateCache_.find(frame);
    if (it != plateCache_.end()) return it->second;
    cv::Mat plate = services_.plate ? services_.plate(frame) : cv::Mat();
    if (plate.empty()) plate = cv::Mat(doc_.imageSize(), CV_8UC3, cv::Scalar(64, 64, 64));
    plateCache_[frame] = plate;
    plateOrder_.push_back(frame);
    if (plateOrder_.size() > kPlateCacheFrames) {
        plateCache_.erase(plateOrder_.front());
        plateOrder_.erase(plateOrder_.begin());
    }
    return plate;
}

cv::Mat EditController::shrunk(const cv::Mat& image, int frame, int level, std::map<std::pair<int, int>, cv::Mat>& cache) {
    if (level == 0) return image;
    const auto key = std::make_pair(frame, level);
    auto it = cache.find(key);
    if (it != cache.end()) return it->second;
    // A 4K plate shrunk once per frame and zoom level, not once per picture.
    if (cache.size() > kPlateCacheFrames) cache.clear();
    const double s = 1.0 / (1 << level);
    cv::Mat small;
    cv::resize(image, small, cv::Size(), s, s, cv::INTER_AREA);
    return cache[key] = small;
}

cv::Mat EditController::cachedField(int frame) {
    auto it = fieldCache_.find(frame);
    if (it != fieldCache_.end()) return it->second;
    cv::Mat shown;
    const cv::Mat field = services_.field ? services_.field(frame) : cv::Mat();
    if (!field.empty()) {
        // 0..20 px of distance to the nearest edge, as a colour ramp.
        cv::Mat grey;
        field.convertTo(grey, CV_8U, -255.0 / 20.0, 255.0);
        cv::applyColorMap(grey, shown, cv::COLORMAP_INFERNO);
    }
    if (fieldCache_.size() > kPlateCacheFrames) fieldCache_.clear();
    fieldCache_[frame] = shown;
    return shown;
}

void EditController::drawOverlays(cv::Mat& canvas) {
    const EditState& s = doc_.state();
    const Positions xy = doc_.positionsAt(frame_);
    std::vector<cv::Point2d> screen(xy.size());
    for (size_t i = 0; i < xy.size(); ++i) screen[i] = view_.toScreen(xy[i]);
    const bool key = doc_.isKey(frame_);
    const auto snapped = snapped_.find(frame_);
    const bool haveSnap = snapped != snapped_.end() && layerShown(EditLayer::Snapped);
    auto toScreenPoly = [&](const std::vector<cv::Point2d>& poly) {
        std::vector<cv::Point2d> out;
        for (const auto& p : poly) out.push_back(view_.toScreen(p));
        return out;
    };
    if (layerShown(EditLayer::Mattes)) {
        cv::Mat tint = canvas.clone();
        for (size_t j = 0; j < s.parts.size(); ++j) {
            std::vector<cv::Point2d> poly = haveSnap && j < snapped->second.outlines.size()
                                                ? toScreenPoly(snapped->second.outlines[j])
                                                : toScreenPoly(partPolygon(s.parts[j], xy));
            std::vector<cv::Point> ip;
            for (const auto& p : poly) ip.emplace_back(cvRound(p.x), cvRound(p.y));
            if (ip.size() >= 3) cv::fillPoly(tint, std::vector<std::vector<cv::Point>>{ip}, partColour(static_cast<int>(j)), cv::LINE_AA);
        }
        cv::addWeighted(canvas, 0.6, tint, 0.4, 0, canvas);
    }
    if (layerShown(EditLayer::Polygons))
        for (size_t j = 0; j < s.parts.size(); ++j) {
            std::vector<cv::Point2d> poly;
            for (int p : s.parts[j].points) poly.push_back(screen[static_cast<size_t>(p)]);
            drawPolyline(canvas, poly, true, partColour(static_cast<int>(j)), static_cast<int>(j) == selectedPart_ ? 3 : 1.5);
        }
    if (haveSnap) {
        const auto& segs = snapped->second.segments;
        for (const auto& seg : segs)
            drawPolyline(canvas, toScreenPoly(seg.path), false, seg.fallback ? cv::Scalar(40, 40, 255) : cv::Scalar(255, 255, 80), 1.5);
    }
    if (!partPoints_.empty()) {
        std::vector<cv::Point2d> poly;
        for (int p : partPoints_) poly.push_back(screen[static_cast<size_t>(p)]);
        drawPolyline(canvas, poly, false, cv::Scalar(255, 255, 255), 2);
    }
    for (size_t i = 0; i < screen.size(); ++i) {
        const bool pinned = doc_.pinAt(frame_, static_cast<int>(i)) != nullptr;
        if (pinned) drawMarker(canvas, screen[i], Marker::Diamond, cv::Scalar(255, 0, 255), 9, 2);
        drawMarker(canvas, screen[i], Marker::Dot, key ? cv::Scalar(255, 255, 255) : cv::Scalar(200, 255, 200), 3, 1);
        if (layerShown(EditLayer::PointNames)) {
            const std::string& name = s.pointNames[i];
            drawLabel(canvas, std::to_string(i) + (name.empty() ? "" : " " + name), screen[i] + cv::Point2d(5, -5),
                      cv::Scalar(230, 230, 230), 0.35);
        }
    }
    if (layerShown(EditLayer::PartNames))
        for (size_t j = 0; j < s.parts.size(); ++j) {
            std::vector<cv::Point2d> poly;
            for (int p : s.parts[j].points) poly.push_back(screen[static_cast<size_t>(p)]);
            std::string label = s.parts[j].name;
            const std::vector<int> layers = key ? doc_.layersAt(frame_) : std::vector<int>();
            if (j < layers.size()) label += " [" + std::to_string(layers[j]) + "]";
            drawLabel(canvas, label, vertexMean(poly), partColour(static_cast<int>(j)), 0.4);
        }
    if (layerShown(EditLayer::Centres) && !key)
        for (int j = 0; j < static_cast<int>(s.parts.size()); ++j) {
            const PartCentre* c = doc_.centreAt(frame_, j);
            if (!c) continue;
            const cv::Point2d at = view_.toScreen(c->xy);
            drawMarker(canvas, at, isEdited(*c) ? Marker::Square : Marker::Cross, confidenceColour(c->confidence), 8, 2);
            std::ostringstream t;
            t.precision(2);
            t << std::fixed << c->confidence << (c->flagged ? " !" : "");
            drawLabel(canvas, t.str(), at + cv::Point2d(6, 12), confidenceColour(c->confidence), 0.33);
        }
}

void EditController::drawTimeline(cv::Mat& canvas) {
    const cv::Rect area = view_.timelineArea();
    cv::rectangle(canvas, area, cv::Scalar(28, 28, 28), cv::FILLED);
    const EditState& s = doc_.state();
    const int n = s.lastFrame - s.firstFrame + 1;
    const double w = static_cast<double>(area.width) / n;
    std::set<int> pinned, flagged;
    for (const Pin& p : s.pins) pinned.insert(p.frame);
    if (s.hasCentres)
        for (const auto& [f, cs] : s.centres.frames)
            for (const auto& c : cs)
                if (c.flagged) flagged.insert(f);
    for (int i = 0; i < n; ++i) {
        const int f = s.firstFrame + i;
        const int x0 = area.x + static_cast<int>(i * w), x1 = area.x + static_cast<int>((i + 1) * w) - 1;
        const cv::Scalar cell = f == frame_ ? cv::Scalar(120, 120, 120) : cv::Scalar(55, 55, 55);
        cv::rectangle(canvas, cv::Rect(x0, area.y + 4, std::max(1, x1 - x0), area.height - 8), cell, cv::FILLED);
        if (doc_.isKey(f)) cv::rectangle(canvas, cv::Rect(x0, area.y + 4, std::max(1, x1 - x0), 5), cv::Scalar(255, 255, 255), cv::FILLED);
        const int cy = area.y + area.height / 2 + 3;
        const int cx = (x0 + x1) / 2;
        if (pinned.count(f)) cv::circle(canvas, {cx - 5, cy}, 3, cv::Scalar(255, 0, 255), cv::FILLED);
        if (flagged.count(f)) cv::circle(canvas, {cx, cy}, 3, cv::Scalar(0, 160, 255), cv::FILLED);
        auto snap = snapped_.find(f);
        if (snap != snapped_.end() &&
            std::any_of(snap->second.segments.begin(), snap->second.segments.end(), [](const SegmentSnap& x) { return x.fallback; }))
            cv::circle(canvas, {cx + 5, cy}, 3, cv::Scalar(40, 40, 255), cv::FILLED);
        if (w >= 34 || i % std::max(1, static_cast<int>(std::ceil(34 / w))) == 0)
            cv::putText(canvas, std::to_string(f % 10000), {x0 + 2, area.y + area.height - 6}, cv::FONT_HERSHEY_PLAIN, 0.8,
                        cv::Scalar(200, 200, 200), 1, cv::LINE_AA);
    }
}

void EditController::drawStatus(cv::Mat& canvas) {
    cv::rectangle(canvas, cv::Rect(0, 0, canvas.cols, EditView::kStatusHeight), cv::Scalar(20, 20, 20), cv::FILLED);
    const char* modes[] = {"", "ADD POINTS", "MAKE PART", "NAME", "QUIT?"};
    std::ostringstream t;
    t << frame_ << (doc_.isKey(frame_) ? " key" : "") << "  " << static_cast<int>(std::lround(view_.zoom() * 100)) << "%";
    if (mode_ != Mode::Normal) t << "  " << modes[static_cast<int>(mode_)];
    if (mode_ == Mode::Naming) t << ": " << typed_ << "_";
    if (doc_.dirty()) t << "  *unsaved";
    t << "  " << message_;
    cv::putText(canvas, t.str(), {6, 16}, cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(235, 235, 235), 1, cv::LINE_AA);
}

void EditController::drawHelp(cv::Mat& canvas) {
    const std::vector<std::string> lines = help();
    // As many columns as fit, the font scaled down on a small window.
    const int font = cv::FONT_HERSHEY_PLAIN;
    int baseline = 0;
    double widest = 0;
    for (const auto& l : lines) widest = std::max(widest, static_cast<double>(cv::getTextSize(l, font, 1.0, 1, &baseline).width));
    const cv::Rect area = view_.plateArea();
    const int rowsFit = std::max(1, (area.height - 20) / 15);
    const int columns = static_cast<int>(std::ceil(static_cast<double>(lines.size()) / rowsFit));
    const double scale = std::min(1.0, (area.width - 20.0) / (columns * (widest + 16)));
    const int rows = static_cast<int>(std::ceil(static_cast<double>(lines.size()) / columns));
    const int lineHeight = std::max(9, static_cast<int>(15 * scale));
    const cv::Rect box = cv::Rect(area.x + 6, area.y + 6, area.width - 12, rows * lineHeight + 12) & area;
    cv::Mat roi = canvas(box);
    roi *= 0.2;
    // The font is proportional: the action starts in its own column (lines are "keys   action").
    const int actionAt = cv::getTextSize("drag on nothing  ", font, scale, 1, &baseline).width;
    for (size_t i = 0; i < lines.size(); ++i) {
        const int col = static_cast<int>(i) / rows, row = static_cast<int>(i) % rows;
        const cv::Point at(box.x + 8 + static_cast<int>(col * (widest + 16) * scale), box.y + 6 + (row + 1) * lineHeight);
        const size_t split = lines[i].find_first_not_of(' ', lines[i].find("  ", 2));
        const bool twoColumns = lines[i].find("  ", 2) != std::string::npos && split != std::string::npos;
        const std::string keys = twoColumns ? lines[i].substr(0, lines[i].find("  ", 2)) : lines[i];
        cv::putText(canvas, keys, at, font, scale, cv::Scalar(140, 230, 255), 1, cv::LINE_AA);
        if (twoColumns)
            cv::putText(canvas, lines[i].substr(split), at + cv::Point(actionAt, 0), font, scale, cv::Scalar(240, 240, 240), 1, cv::LINE_AA);
    }
}

cv::Mat EditController::render() {
    cv::Mat canvas(view_.canvasSize(), CV_8UC3, cv::Scalar(32, 32, 32));
    const cv::Rect area = view_.plateArea();
    const int level = view_.shrinkLevel();
    const double scale = 1.0 / (1 << level);
    cv::Mat shown = view_.viewOf(shrunk(cachedPlate(frame_), frame_, level, shrunkPlates_), scale);
    if (layerShown(EditLayer::DistanceField)) {
        const cv::Mat field = cachedField(frame_);
        if (!field.empty()) cv::addWeighted(shown, 0.4, view_.viewOf(shrunk(field, frame_, level, shrunkFields_), scale), 0.6, 0, shown);
    }
    shown.copyTo(canvas(area));
    // Overlays in screen coordinates (lines stay thin at any zoom); the bars are drawn over any spill.
    drawOverlays(canvas);
    drawStatus(canvas);
    drawTimeline(canvas);
    if (helpShown_) drawHelp(canvas);
    return canvas;
}

}  // namespace ccap
}  // namespace cv

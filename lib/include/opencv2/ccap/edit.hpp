// The interactive loop of the paper (2.1, 2.2.1, 2.2.3): label keys, move centres, pin points,
// re-solve. The editing model behind ccap-edit, with no window in it, so tests can drive it.
#ifndef OPENCV_CCAP_EDIT_HPP
#define OPENCV_CCAP_EDIT_HPP

#include <functional>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include <opencv2/ccap/files.hpp>
#include <opencv2/ccap/pretrack.hpp>
#include <opencv2/ccap/rig.hpp>
#include <opencv2/ccap/shot.hpp>
#include <opencv2/ccap/snap.hpp>
#include <opencv2/ccap/solver.hpp>

namespace cv {
namespace ccap {

/** @brief Everything an edit can change: plain data, copied whole for undo (a shot's labels, centres,
pins and solution are small next to its plates). The rig is a draft: points may belong to no part
yet and there may be no part at all, which a Rig refuses; labelCheck() says what ccap-label would. */
struct EditState {
    std::string plates;                       //!< as RIG.json writes it (relative to the RIG.json folder)
    int firstFrame = 0, lastFrame = 0;
    std::vector<int> keys;                    //!< sorted, first and last frame included
    std::vector<std::string> pointNames;
    std::vector<Part> parts;
    std::map<int, Positions> keyPositions;    //!< only the keys that have their own (RIG.json "positions")
    std::map<int, std::vector<int>> layers;   //!< RIG.json "layers": per key, one layer per part
    bool hasCentres = false;
    Centres centres;                          //!< CENTERS.json as edited (edited centres marked)
    std::vector<Pin> pins;                    //!< sorted by frame, then point
    std::map<int, Positions> solution;        //!< intermediate frames solved so far (SOLVED.json or a re-solve)
};

//! The files of a document (absolute paths; empty: none). The ones the document was opened from.
struct EditFiles {
    std::string rig, shot, centres, pins, solved, fields;
};

//! What save() wrote and what the label check said.
struct SaveReport {
    std::vector<std::string> written;  //!< paths, in the order written
    std::string labelCheck;            //!< "" when ccap-label accepts the labels, else its one-line message
};

/** @brief A shot being edited: the state, undo and redo, and the files.

Every edit is one undo step; a drag passes merge = true after its first move so the whole drag is
one step. Nothing is written until save(). Edits that would break a file's rules are refused
with InputError (the document does not change): a pin on a key frame, a part of fewer than three
points, a point index out of range. */
class EditDocument {
public:
    /** @brief Opens a RIG.json, SHOT.json or SOLVED.json (by its "ccap" field) and what it leads to:
    SHOT.json -> its RIG.json; SOLVED.json -> its SHOT.json, CENTERS.json, fields and pins. A RIG.json
    may be a draft (points in no part) or only a header (plates, frames, keys). */
    static EditDocument open(const std::string& path);
    //! A new shot on a plate sequence, saved as @p rigOut; keys: the first and the last frame.
    static EditDocument fromPlates(const std::string& platesPattern, int firstFrame, int lastFrame, const std::string& rigOut);

    const EditState& state() const { return state_; }
    const EditFiles& files() const { return files_; }
    //! Set files the document was not opened from (--centers, --fields, --pins, --solved on the command line).
    void setFile(const std::string& role, const std::string& path);
    cv::Size imageSize() const { return imageSize_; }
    //! Absolute plate pattern (resolved against the RIG.json folder).
    const std::string& platesPattern() const { return platesAbsolute_; }
    //! The plates' colour space and OCIO config, from SHOT.json ("auto" and none for a RIG.json).
    const std::string& plateColorSpace() const { return colorSpace_; }
    const std::string& plateColorConfig() const { return colorConfig_; }
    const SolveOptions& solveOptions() const { return solveOptions_; }
    void setSolveOptions(const SolveOptions& options) { solveOptions_ = options; }

    int numPoints() const { return static_cast<int>(state_.pointNames.size()); }
    bool isKey(int frame) const;
    //! The key at or before @p frame (the first key for frames before it).
    int keyAtOrBefore(int frame) const;
    //! A key's positions: its own, or the key before's (as ccap-label copies them).
    Positions keyPositions(int key) const;
    /** Positions shown on a frame: a key's labels; on an intermediate frame the solution, or the
    keys' linear interpolation where there is none, with the frame's pins in place. */
    Positions positionsAt(int frame) const;
    //! The pin of (frame, point), or nullptr.
    const Pin* pinAt(int frame, int point) const;
    //! The centre of a part on an intermediate frame, or nullptr.
    const PartCentre* centreAt(int frame, int part) const;
    //! Layers of a key (RIG.json "layers", the key before's when it has none of its own); empty: none.
    std::vector<int> layersAt(int key) const;

    // Key-frame labelling (paper 2.1). Each returns after one undo step.
    //! Adds a point at @p xy on @p key, and at the same place on every other key that has positions.
    int addPoint(int key, cv::Point2d xy);
    /** Moves a point: on a key its label (the key gets positions of its own); on an intermediate
    frame it pins the point there (paper 2.2.3). */
    void movePoint(int frame, int point, cv::Point2d xy, bool merge = false);
    //! Removes a point from the rig (and from its parts; a part left with fewer than 3 points goes too).
    void deletePoint(int point);
    //! A part through these points in drawing order; @p name empty: "part N". Returns its index.
    int addPart(const std::vector<int>& points, std::string name = "");
    void renamePart(int part, const std::string& name);
    //! Moves a part @p steps layers nearer the viewer on @p key (negative: further); starts layers if none.
    void raisePart(int key, int part, int steps);
    //! Copies @p key's positions to the next key (paper 2.1: curves copied for the user to adjust).
    void copyKeyToNext(int key);
    //! Makes an intermediate frame a key with the positions shown there (pins become labels).
    void makeKey(int frame);

    // Intermediate frames (paper 2.2.1, 2.2.3).
    //! Moves a part's centre (CENTERS.json edit, paper 2.2.1).
    void moveCentre(int frame, int part, cv::Point2d xy, bool merge = false);
    void removePin(int frame, int point);
    //! Replaces the solution of a subsequence's intermediate frames (a re-solve), one undo step.
    void setSolution(const std::map<int, Positions>& frames, const std::string& what);

    bool undo();
    bool redo();
    bool canUndo() const { return !undo_.empty(); }
    bool canRedo() const { return !redo_.empty(); }
    //! What the last undo step was ("move point 3"), for the status line.
    std::string lastEdit() const { return undo_.empty() ? std::string() : undo_.back().what; }
    //! The state differs from what was last read or saved.
    bool dirty() const;

    //! "" when ccap-label would accept the labels, else its one-line message (file RIG.json, JSON pointer).
    std::string labelCheck() const;
    //! The shot of the current labels (InputError as ccap-label: the message of labelCheck()).
    Shot shot() const;
    //! RIG.json as save() writes it.
    Json rigJson() const;

    /** @brief Writes what changed, each file atomically: RIG.json always when the labels changed (a draft
    too, so no work is lost), then, when ccap-label accepts them, SHOT.json, and unless the rig changed,
    CENTERS.json and PINS.json, and SOLVED.json from @p solveForSave when the solve's inputs changed
    (pins, centres, keys): the exact solve, so that the file is what ccap-solve --pins --init writes. */
    SaveReport save(const std::function<Solved(const Shot&)>& solveForSave = {});
    /** The SOLVED.json as read or last saved, the --init of the save's solve; nullptr when there is none
    or it no longer fits the rig (points added or deleted, a solved frame made a key): ccap-solve would
    refuse it, so the save solves from the keys. */
    const Solved* saveInit() const;

private:
    struct Step {
        std::string what;
        EditState state;
    };
    void push(const std::string& what, bool merge);
    void requirePoint(int point) const;
    void requirePart(int part) const;
    void sortPins();
    void adoptSolved(Solved solved, const Shot& shot, const std::string& path);

    EditState state_;
    EditState saved_;
    EditFiles files_;
    cv::Size imageSize_;
    std::string platesAbsolute_;
    std::string colorSpace_ = "auto", colorConfig_;
    SolveOptions solveOptions_;
    Solved solvedOnDisk_;     //!< the SOLVED.json read (the --init of the save's solve)
    bool hasSolvedOnDisk_ = false;
    std::vector<Step> undo_, redo_;
};

//! Overlays the view can draw; each toggled by a key.
enum class EditLayer { Polygons, PointNames, PartNames, Centres, DistanceField, Snapped, Mattes, Count };
std::string editLayerName(EditLayer layer);

/** @brief What the editor shows: the viewport (zoom and pan over the plate), the overlays, a status line
on top and the timeline strip below. Screen coordinates are those of the rendered canvas (pixel
centres at integers, origin top-left); image coordinates those of the plate. */
class EditView {
public:
    //! @p canvas size of the whole window; the plate area is what the status line and timeline leave.
    EditView(cv::Size plate, cv::Size canvas);
    cv::Size canvasSize() const { return canvas_; }
    cv::Rect plateArea() const;
    cv::Rect timelineArea() const;
    double zoom() const { return zoom_; }
    //! Whole plate in view, centred.
    void fit();
    //! Zooms by @p factor keeping the image point under @p screen where it is.
    void zoomAt(cv::Point2d screen, double factor);
    void pan(cv::Point2d screenDelta);
    cv::Point2d toImage(cv::Point2d screen) const;
    cv::Point2d toScreen(cv::Point2d image) const;
    /** @brief The plate resampled into the plate area (nearest pixel when zoomed in past 2x, else bilinear).
    @p image is the plate, or the plate shrunk by @p imageScale = 2^-shrinkLevel() (INTER_AREA), which a
    caller drawing often keeps; given the plate itself while zoomed out, it shrinks it first. */
    cv::Mat viewOf(const cv::Mat& image, double imageScale = 1.0) const;
    //! How many halvings of the plate to resample from at this zoom (0 at 50 % and more).
    int shrinkLevel() const;

    static constexpr int kStatusHeight = 22;
    static constexpr int kTimelineHeight = 34;

private:
    cv::Size plate_, canvas_;
    double zoom_ = 1;
    cv::Point2d offset_;  //!< screen position of image (0, 0) inside the plate area
};

/** @brief Turns mouse and key events into edits, re-solves and saves, and draws the window.
The tool only forwards highgui's events and shows render(). Keys are those of help(). */
class EditController {
public:
    //! Plates, fields and a re-solve, provided by the tool (or a test).
    struct Services {
        std::function<cv::Mat(int)> plate;          //!< working image (CV_8UC3) of a frame
        std::function<cv::Mat(int)> field;          //!< distance field of a frame, or empty Mat
        /** Re-solves the subsequence holding a frame with the document's pins and centres, starting
        from its current solution; returns its intermediate frames. Empty: no re-solve possible. */
        std::function<std::map<int, Positions>(const EditDocument&, int frame)> resolve;
        //! The exact solve save() writes (EditDocument::save's solveForSave); empty: SOLVED.json not written.
        std::function<Solved(const EditDocument&, const Shot&)> solveForSave;
    };

    EditController(EditDocument& doc, Services services, cv::Size canvas);

    enum MouseEvent { Move, LeftDown, LeftUp, RightDown, RightUp, MiddleDown, MiddleUp, Wheel };
    //! @p wheel: wheel steps (positive away from the user: zoom in).
    void mouse(MouseEvent event, cv::Point screen, int wheel = 0);
    //! A key as highgui's waitKeyEx returns it (ASCII, or the Qt/GTK codes of the arrows, Enter, Escape).
    void key(int code);
    cv::Mat render();
    bool quitRequested() const { return quit_; }

    int frame() const { return frame_; }
    void setFrame(int frame);
    EditView& view() { return view_; }
    bool layerShown(EditLayer layer) const { return shown_[static_cast<size_t>(layer)]; }
    const std::string& message() const { return message_; }
    //! Every key and mouse action, one per line (the 'h' panel and ccap-edit --help).
    static std::vector<std::string> help();

private:
    enum class Mode { Normal, AddPoint, MakePart, Naming, ConfirmQuit };
    enum class Drag { None, Point, Centre, Pan };
    int pointNear(cv::Point screen) const;
    int centreNear(cv::Point screen) const;
    int partUnder(cv::Point2d image) const;
    void resolveHere();
    void snapHere();
    void saveAll();
    void say(const std::string& text) { message_ = text; }
    void finishPart();
    void drawOverlays(cv::Mat& canvas);
    void drawTimeline(cv::Mat& canvas);
    void drawStatus(cv::Mat& canvas);
    void drawHelp(cv::Mat& canvas);
    cv::Mat cachedPlate(int frame);
    cv::Mat cachedField(int frame);
    static cv::Mat shrunk(const cv::Mat& image, int frame, int level, std::map<std::pair<int, int>, cv::Mat>& cache);

    EditDocument& doc_;
    Services services_;
    EditView view_;
    int frame_;
    Mode mode_ = Mode::Normal;
    Drag drag_ = Drag::None;
    int dragIndex_ = -1;
    bool dragMoved_ = false;
    cv::Point lastMouse_;
    int selectedPart_ = -1;
    std::vector<int> partPoints_;  //!< the part being made (MakePart)
    std::string typed_;            //!< the name being typed (Naming)
    bool helpShown_ = false;
    bool quit_ = false;
    std::string message_;
    std::vector<bool> shown_;
    std::map<int, SnappedFrame> snapped_;  //!< frames snapped on screen (not saved: ccap-snap writes SNAPPED.json)
    std::map<int, cv::Mat> plateCache_, fieldCache_;
    std::map<std::pair<int, int>, cv::Mat> shrunkPlates_, shrunkFields_;  //!< (frame, level)
    std::vector<int> plateOrder_;
};

/** @brief The editor's plates, fields, re-solve and save-solve for @p doc's files, on one SolveSession
(made again when the labels change): the image evidence of a subsequence is built on its first solve
and kept. The re-solve is SolveSession::resolve from the solution shown (what `ccap-solve --pins --init
--subsequence K` gives), or with @p fastResolve SolveSession::resolveFast (only the frames near what
changed move; docs/solve.md says how far it lands from the exact one). The save-solve is resolveAll
from EditDocument::saveInit(). Without fields there is no distance-field overlay; without centres and
fields, no re-solve and no SOLVED.json on save. A failed solve throws (solveFailure). */
EditController::Services editServices(const EditDocument& doc, bool fastResolve = false);

}  // namespace ccap
}  // namespace cv

#endif

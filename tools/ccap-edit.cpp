// ccap-edit FILE | --plates PATTERN --frames A-B -o RIG.json: label, correct and re-solve a shot in a
// window (paper 2.1, 2.2.1, 2.2.3). The behaviour is the library's EditController; this is the window.
#include <algorithm>
#include <sstream>

#include <opencv2/ccap.hpp>
#include <opencv2/highgui.hpp>

#include "tool_common.hpp"

using namespace cv::ccap;

namespace {

const char* kWindow = "ccap-edit";

struct MouseSink {
    EditController* controller = nullptr;
};

void onMouse(int event, int x, int y, int flags, void* user) {
    EditController& c = *static_cast<MouseSink*>(user)->controller;
    const cv::Point at(x, y);
    switch (event) {
        case cv::EVENT_MOUSEMOVE: c.mouse(EditController::Move, at); break;
        case cv::EVENT_LBUTTONDOWN: c.mouse(EditController::LeftDown, at); break;
        case cv::EVENT_LBUTTONUP: c.mouse(EditController::LeftUp, at); break;
        case cv::EVENT_RBUTTONDOWN: c.mouse(EditController::RightDown, at); break;
        case cv::EVENT_RBUTTONUP: c.mouse(EditController::RightUp, at); break;
        case cv::EVENT_MBUTTONDOWN: c.mouse(EditController::MiddleDown, at); break;
        case cv::EVENT_MBUTTONUP: c.mouse(EditController::MiddleUp, at); break;
        case cv::EVENT_MOUSEWHEEL: c.mouse(EditController::Wheel, at, cv::getMouseWheelDelta(flags) > 0 ? 1 : -1); break;
        default: break;
    }
}

// The window: the plate fitted into at most 1600x960 (less on a small plate), plus the bars.
cv::Size defaultCanvas(cv::Size plate) {
    const double s = std::min({1.0, 1600.0 / plate.width, 960.0 / plate.height});
    return {std::max(640, static_cast<int>(plate.width * s)),
            static_cast<int>(plate.height * s) + EditView::kStatusHeight + EditView::kTimelineHeight};
}

}  // namespace

int main(int argc, char** argv) {
    ccap_tool::keepFreedMemoryForReuse();
    std::string help;
    for (const auto& line : EditController::help()) help += "  " + line + "\n";
    CLI::App app("Label key frames, move part centres, pin points and re-solve a shot in a window (paper 2.1, 2.2.1, "
                 "2.2.3). Nothing is written until you save (w); every save is atomic.\n\nKeys and mouse:\n" + help,
                 "ccap-edit");
    ccap_tool::CommonOptions common;
    std::string file, plates, frames, rigOut, centres, fields, pins, solved, screenshot, view;
    app.add_option("file", file, "RIG.json, SHOT.json or SOLVED.json to open (a SOLVED.json brings its shot, centres, "
                                 "fields and pins)");
    app.add_option("--plates", plates, "Start from nothing on this plate sequence (with --frames and -o)");
    app.add_option("--frames", frames, "With --plates: first and last frame, A-B");
    app.add_option("-o,--output", rigOut, "With --plates: the RIG.json to save");
    app.add_option("--centers", centres, "CENTERS.json to show and edit (default: the one SOLVED.json names)");
    app.add_option("--fields", fields, "Distance-field folder (default: the one SOLVED.json or CENTERS.json names)");
    app.add_option("--pins", pins, "PINS.json to edit (default: the one SOLVED.json names, else PINS.json beside it)");
    app.add_option("--solved", solved, "SOLVED.json a save re-solves into (opening a SHOT.json)");
    app.add_option("--view", view, "Window size WxH (default: the plate fitted into 1600x960)");
    app.add_option("--screenshot", screenshot, "On quit, write the last picture of the window to this PNG");
    bool fast = false;
    app.add_flag("--fast", fast, "Re-solve (s) only the frames near what changed, a few times faster (docs/solve.md, "
                                 "SolveSession::resolveFast); a save still writes the full solve");
    return ccap_tool::runTool(app, common, argc, argv, [&]() {
        require(file.empty() != plates.empty(), "option", file.empty() ? "--plates" : "file",
                "open a file, or start on plates with --plates, --frames and -o");
        EditDocument doc;
        if (!plates.empty()) {
            int first = 0, last = 0;
            char dash = 0;
            std::istringstream r(frames);
            require(static_cast<bool>(r >> first >> dash >> last) && dash == '-', "option", "--frames", "expected A-B");
            require(!rigOut.empty(), "option", "-o", "the RIG.json to save is required with --plates");
            doc = EditDocument::fromPlates(plates, first, last, rigOut);
        } else {
            doc = EditDocument::open(file);
        }
        if (!fields.empty()) doc.setFile("fields", fields);
        if (!centres.empty()) doc.setFile("centers", centres);
        if (!pins.empty()) doc.setFile("pins", pins);
        if (!solved.empty()) doc.setFile("solved", solved);
        cv::Size canvas = defaultCanvas(doc.imageSize());
        if (!view.empty()) {
            char x = 0;
            std::istringstream r(view);
            require(static_cast<bool>(r >> canvas.width >> x >> canvas.height) && x == 'x' && canvas.width >= 200 &&
                        canvas.height >= 120,
                    "option", "--view", "expected WxH, at least 200x120");
        }
        EditController controller(doc, editServices(doc, fast), canvas);
        MouseSink sink{&controller};
        cv::namedWindow(kWindow, cv::WINDOW_AUTOSIZE | cv::WINDOW_GUI_NORMAL);
        cv::moveWindow(kWindow, 0, 0);
        cv::setMouseCallback(kWindow, onMouse, &sink);
        ccap_tool::info(common, "window " + std::to_string(canvas.width) + "x" + std::to_string(canvas.height) +
                                    "; h in the window for help");
        cv::Mat shown;
        std::string said;
        while (!controller.quitRequested()) {
            shown = controller.render();
            cv::imshow(kWindow, shown);
            const int code = cv::waitKeyEx(30);
            if (code >= 0) controller.key(code);
            // The status line on stderr too: a log of the session, and what a script driving the window waits for.
            if (controller.message() != said) {
                said = controller.message();
                if (!said.empty()) ccap_tool::info(common, said);
            }
            // Closing the window is quitting: unsaved edits are asked about in it, so reopen it to ask.
            if (cv::getWindowProperty(kWindow, cv::WND_PROP_VISIBLE) < 1) {
                if (!doc.dirty()) break;
                controller.key('q');
                cv::namedWindow(kWindow, cv::WINDOW_AUTOSIZE | cv::WINDOW_GUI_NORMAL);
                cv::setMouseCallback(kWindow, onMouse, &sink);
            }
        }
        if (!screenshot.empty()) writeImageAtomic(screenshot, shown);
        cv::destroyAllWindows();
        if (doc.dirty()) ccap_tool::info(common, "quit without saving the last edits");
        return ccap_tool::kOk;
    });
}

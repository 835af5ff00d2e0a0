#pragma once
// The lighting plan of a capture: the states the daemon sequences (capture/sequencer.h) and
// the simulator renders (sim/simulate.h) — one definition, so that a replayed simulator
// recording holds exactly the states a capture asks for.

#include <string_view>
#include <vector>

#include "core/capture_set.h"
#include "rig-config/rig.h"

namespace photorig::rigconfig {

// In order: "dark-start" (kind "dark", all LEDs off; when sequence.dark_frames > 0), one
// "ledNN" state (kind "light", LedStateName) per LED in capture order, "board" (kind "board",
// every LED lit at BoardExposureUs(): the board evenly lit for AprilTag detection; when the
// rig has a board), "dark-end" (as dark-start: a dark level after the sequence too). Every
// state but the board is taken at each of rig.Exposures().
std::vector<core::CaptureState> PlanStates(const Rig& rig);

// Frames kept (averaged) per exposure of a state of `kind`: dark_frames for "dark" states
// when it is > 0, frames_per_state otherwise.
int KeptFrames(int frames_per_state, int dark_frames, core::StateKind kind);

}  // namespace photorig::rigconfig

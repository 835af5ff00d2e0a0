#include "rig-config/plan.h"

namespace photorig::rigconfig {

std::vector<core::CaptureState> PlanStates(const Rig& rig) {
  std::vector<core::CaptureState> states;
  const std::vector<double> exposures = rig.Exposures();
  if (rig.sequence.dark_frames > 0) states.push_back({"dark-start", core::StateKind::kDark, {}, exposures});
  for (int index : rig.CaptureOrder())
    states.push_back({LedStateName(rig.leds[index].id), core::StateKind::kLight, {rig.leds[index].id}, exposures});
  if (rig.targets.board) {
    core::CaptureState board{"board", core::StateKind::kBoard, {}, {rig.BoardExposureUs()}};
    for (const auto& led : rig.leds) board.leds.push_back(led.id);
    states.push_back(board);
  }
  if (rig.sequence.dark_frames > 0) states.push_back({"dark-end", core::StateKind::kDark, {}, exposures});
  return states;
}

int KeptFrames(int frames_per_state, int dark_frames, core::StateKind kind) {
  return kind == core::StateKind::kDark && dark_frames > 0 ? dark_frames : frames_per_state;
}

}  // namespace photorig::rigconfig

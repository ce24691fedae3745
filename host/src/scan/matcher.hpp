// Attribution of camera frames to sequence steps, from the controller's event records (step,
// pattern, CAM_TRIG time, strobe confirmation) and the camera's frames (sequence number,
// timestamp). A frame is paired with a step only when exactly one frame lies within the
// tolerance of the step's expected exposure time, that frame is claimed by no other step, and
// the camera sequence numbers of the pairs increase with the step order. Everything else leaves
// the step unmatched with a reason (with require_strobe false, for cameras without a strobe
// output, a STROBE_MISSING record still expects a frame), so it is captured again or the scan
// fails: a frame is never paired with the wrong pattern on a guess.
#pragma once

#include "camera/camera.hpp"

#include "fringe/proto.h"

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace fringe::scan {

// Device ticks -> camera clock nanoseconds: t_ns = ticks * 1e9 / timer_hz + offset_ns.
struct ClockMap {
    std::uint32_t timer_hz = 1000000;
    std::int64_t offset_ns = 0;
    std::int64_t to_ns(std::uint64_t ticks) const;
};

struct StepOutcome {
    int step = -1;
    int frame = -1;     // index into the frames given, -1 when unmatched
    std::string reason; // why unmatched: "strobe not confirmed", "no frame", ...
};

struct MatchResult {
    std::vector<StepOutcome> steps; // one per requested step, in the order asked
    int unmatched_frames = 0;       // frames paired with no step (extra, duplicate, stray)
    int matched() const;
};

// `steps`: the step indices this run expected an exposure for. `records`: the run's EVENT
// records (any order; those of other steps are ignored). `tolerance_ns`: largest distance between
// a frame timestamp and the mapped CAM_TRIG time (keep it below half the shortest step period).
MatchResult match_frames(const std::vector<int> &steps, const std::vector<proto_event_t> &records,
                         const std::vector<camera::Frame> &frames, const ClockMap &clock,
                         std::int64_t tolerance_ns, bool require_strobe = true);

} // namespace fringe::scan

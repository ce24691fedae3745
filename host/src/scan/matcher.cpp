// Frame attribution: see matcher.hpp.
#include "scan/matcher.hpp"

#include <algorithm>
#include <cstdlib>

namespace fringe::scan {

std::int64_t ClockMap::to_ns(std::uint64_t ticks) const {
    const auto hz = static_cast<std::uint64_t>(timer_hz ? timer_hz : 1);
    const std::uint64_t whole = ticks / hz, rest = ticks % hz;
    return static_cast<std::int64_t>(whole * 1000000000ull + rest * 1000000000ull / hz) + offset_ns;
}

int MatchResult::matched() const {
    return static_cast<int>(std::count_if(steps.begin(), steps.end(),
                                          [](const StepOutcome &s) { return s.frame >= 0; }));
}

MatchResult match_frames(const std::vector<int> &steps, const std::vector<proto_event_t> &records,
                         const std::vector<camera::Frame> &frames, const ClockMap &clock,
                         std::int64_t tolerance_ns, bool require_strobe) {
    MatchResult out;
    std::map<int, const proto_event_t *> rec_of;
    std::map<int, int> rec_count;
    for (const auto &r : records) {
        rec_of[r.step] = &r;
        rec_count[r.step]++;
    }
    std::vector<int> claims(frames.size(), 0);
    for (int step : steps) {
        StepOutcome o;
        o.step = step;
        auto it = rec_of.find(step);
        if (it == rec_of.end()) {
            o.reason = "no event record (lost or the run stopped early)";
        } else if (rec_count[step] > 1) {
            o.reason = "more than one event record for the step";
        } else if (require_strobe && (it->second->flags & PROTO_EVT_STROBE_MISSING)) {
            o.reason = "strobe not confirmed (the camera did not expose)";
        } else if (!(it->second->flags & (PROTO_EVT_STROBE_OK | PROTO_EVT_STROBE_MISSING))) {
            o.reason = "the record confirms no exposure";
        } else {
            const std::int64_t t = clock.to_ns(it->second->timestamp);
            int found = -1, n = 0;
            for (size_t f = 0; f < frames.size(); f++)
                if (std::llabs(frames[f].timestamp_ns - t) <= tolerance_ns) {
                    found = static_cast<int>(f);
                    n++;
                }
            if (n == 0) {
                o.reason = "no frame at the exposure time (dropped or late)";
            } else if (n > 1) {
                o.reason = "several frames at the exposure time";
            } else {
                o.frame = found;
                claims[static_cast<size_t>(found)]++;
            }
        }
        out.steps.push_back(o);
    }
    // A frame claimed twice is ambiguous for both steps.
    for (auto &o : out.steps)
        if (o.frame >= 0 && claims[static_cast<size_t>(o.frame)] > 1) {
            o.frame = -1;
            o.reason = "frame claimed by more than one step";
        }
    // Camera sequence numbers must grow with the exposure time of the steps.
    std::vector<StepOutcome *> paired;
    for (auto &o : out.steps)
        if (o.frame >= 0)
            paired.push_back(&o);
    std::sort(paired.begin(), paired.end(), [&](const StepOutcome *a, const StepOutcome *b) {
        return rec_of[a->step]->timestamp < rec_of[b->step]->timestamp;
    });
    for (size_t i = 1; i < paired.size(); i++) {
        const auto &fa = frames[static_cast<size_t>(paired[i - 1]->frame)];
        const auto &fb = frames[static_cast<size_t>(paired[i]->frame)];
        if (fb.sequence <= fa.sequence) {
            for (StepOutcome *o : {paired[i - 1], paired[i]}) {
                o->frame = -1;
                o->reason = "camera sequence out of order with the exposures";
            }
        }
    }
    std::vector<bool> used(frames.size(), false);
    for (const auto &o : out.steps)
        if (o.frame >= 0)
            used[static_cast<size_t>(o.frame)] = true;
    out.unmatched_frames = static_cast<int>(std::count(used.begin(), used.end(), false));
    return out;
}

} // namespace fringe::scan

// Test helper: a Gray (or gray-psp) pattern set turned into the same set without inverse
// patterns (and optionally without the white and black frames), with the frames of the
// original set each new frame comes from. Lets a test decode one capture both ways.
#pragma once

#include "io/frames.hpp"
#include "patterns/pattern_set.hpp"

#include <algorithm>
#include <cstdio>
#include <utility>
#include <vector>

namespace fringe::testing {

struct DerivedSet {
    patterns::PatternSet set;
    std::vector<int> source; // new frame i = frame source[i] of the original set
};

inline DerivedSet without_inverse(const patterns::PatternSet &in, bool keep_white_black = true) {
    DerivedSet d;
    d.set = in;
    // Roles in projection order: (first frame, kind, index); kind 0 white, 1 black, 2 level, 3
    // gray.
    struct Role {
        int first, kind;
        size_t index;
    };
    std::vector<Role> roles;
    if (keep_white_black && in.white_frame >= 0) {
        roles.push_back({in.white_frame, 0, 0});
        roles.push_back({in.black_frame, 1, 0});
    }
    for (size_t i = 0; i < in.levels.size(); ++i)
        roles.push_back({in.levels[i].first_frame, 2, i});
    for (size_t i = 0; i < in.gray.size(); ++i)
        roles.push_back({in.gray[i].first_frame, 3, i});
    std::sort(roles.begin(), roles.end(),
              [](const Role &a, const Role &b) { return a.first < b.first; });
    d.set.white_frame = d.set.black_frame = -1;
    for (const Role &r : roles) {
        const int next = static_cast<int>(d.source.size());
        if (r.kind == 0) {
            d.set.white_frame = next;
            d.source.push_back(r.first);
        } else if (r.kind == 1) {
            d.set.black_frame = next;
            d.source.push_back(r.first);
        } else if (r.kind == 2) {
            d.set.levels[r.index].first_frame = next;
            for (int k = 0; k < in.levels[r.index].steps; ++k)
                d.source.push_back(r.first + k);
        } else {
            const auto &g = in.gray[r.index];
            d.set.gray[r.index].first_frame = next;
            d.set.gray[r.index].inverse = false;
            for (int j = 0; j < g.bits; ++j)
                d.source.push_back(g.inverse ? r.first + 2 * j : r.first + j);
        }
    }
    d.set.files.clear();
    char buf[48];
    for (size_t i = 0; i < d.source.size(); ++i) {
        std::snprintf(buf, sizeof buf, "pattern_%03zu.png", i);
        d.set.files.push_back(buf);
    }
    return d;
}

// The frames of the derived set, picked from a capture of the original one.
inline io::FrameStack pick_frames(const io::FrameStack &in, const std::vector<int> &source) {
    io::FrameStack out;
    out.bits = in.bits;
    for (int s : source)
        out.frames.push_back(in.frames[static_cast<size_t>(s)].clone());
    out.pack();
    return out;
}

} // namespace fringe::testing

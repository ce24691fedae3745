// Host side of the decode kernels: buffers over the packed frame stack and the output images
// (zero-copy where the device shares host memory), argument tables, launch, read back.
#include "decode/ocl_decode.hpp"

#include "core/aligned.hpp"
#include "core/error.hpp"
#include "decode/decode_shared.h"
#include "decode/phase.hpp"

#include <cmath>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <sys/mman.h>

extern const char fringe_cl_decode[];

namespace fringe::ocl {

using patterns::Axis;
using patterns::PatternSet;
using patterns::PhaseLevel;

namespace {

void make_input(Runtime &rt, Buffer &b, const void *data, size_t bytes) {
    wrap_input(rt, b, data, bytes, "clCreateBuffer(input)");
}
// Fresh output images are first touched by the kernel: one page fault per 4 KiB page costs
// more than the decoding (a 1920x1200 float image is 2250 pages). Transparent huge pages, where
// the system offers them on request, make that 2 MiB per fault.
void advise_huge_pages(cv::Mat &m) {
#ifdef MADV_HUGEPAGE
    const size_t bytes = m.total() * m.elemSize();
    if (bytes >= (size_t(2) << 20))
        madvise(m.data, bytes, MADV_HUGEPAGE); // advice only: failure changes nothing
#else
    (void)m;
#endif
}
void make_output(Runtime &rt, Buffer &b, cv::Mat &m) {
    CV_Assert(m.isContinuous());
    advise_huge_pages(m);
    wrap_host(rt, b, m.data, m.total() * m.elemSize(), Access::WriteOnly, "clCreateBuffer(output)");
}
// Makes the device's writes visible in the host memory behind the buffer.
void sync_output(Runtime &rt, Buffer &b, cv::Mat &m) {
    if (!b.mem)
        return;
    cl_int err = CL_SUCCESS;
    const size_t bytes = m.total() * m.elemSize();
    void *p = clEnqueueMapBuffer(rt.queue(), b.mem, CL_TRUE, CL_MAP_READ, 0, bytes, 0, nullptr,
                                 nullptr, &err);
    check(err, "clEnqueueMapBuffer");
    check(clEnqueueUnmapMemObject(rt.queue(), b.mem, p, 0, nullptr, nullptr), "clEnqueueUnmap");
}

struct FrameBuffer {
    io::FrameStack packed_copy;
    Buffer buf;
    int is16 = 0;
    int npix = 0;
};
void upload_frames(Runtime &rt, const io::FrameStack &frames, FrameBuffer &fb) {
    const io::FrameStack *src = &frames;
    if (!frames.packed()) {
        fb.packed_copy = frames;
        fb.packed_copy.storage.reset();
        for (auto &f : fb.packed_copy.frames)
            f = f.clone();
        fb.packed_copy.pack();
        src = &fb.packed_copy;
    }
    fb.is16 = src->bits == 16 ? 1 : 0;
    fb.npix = static_cast<int>(src->frames[0].total());
    make_input(rt, fb.buf, src->data(), src->frame_bytes() * src->frames.size());
}

// The kernels know the algorithms by the ids of decode_shared.h.
static_assert(int(patterns::PhaseAlgorithm::ThreeStep90) == DC_ALG_3STEP_90 &&
                  int(patterns::PhaseAlgorithm::ThreeStep120) == DC_ALG_3STEP_120 &&
                  int(patterns::PhaseAlgorithm::FourStep) == DC_ALG_4STEP &&
                  int(patterns::PhaseAlgorithm::Carre) == DC_ALG_CARRE &&
                  int(patterns::PhaseAlgorithm::Hariharan5) == DC_ALG_HARIHARAN5 &&
                  int(patterns::PhaseAlgorithm::SevenStep) == DC_ALG_7STEP &&
                  int(patterns::PhaseAlgorithm::EightStep) == DC_ALG_8STEP &&
                  int(patterns::PhaseAlgorithm::TwelveStep) == DC_ALG_12STEP &&
                  int(patterns::PhaseAlgorithm::NStep) == DC_ALG_NSTEP,
              "patterns::PhaseAlgorithm and the DC_ALG_* ids of decode_shared.h differ");
static_assert(sizeof(dc_level) == DC_LEVEL_SIZE && sizeof(dc_params) == DC_PARAMS_SIZE,
              "decode_shared.h layouts");

struct LevelTables {
    std::vector<dc_level> levels;
    std::vector<float> coef;
};
// The level table of the kernels; throws fringe::Error for a level whose algorithm no kernel
// evaluates (dc_level_eval), before anything runs.
LevelTables level_tables(const std::vector<const PhaseLevel *> &lv) {
    LevelTables t;
    int offset = 0;
    for (const auto *l : lv) {
        const int alg = static_cast<int>(l->algorithm);
        const int how = dc_level_eval(alg);
        if (how == DC_EVAL_UNSUPPORTED)
            throw Error("OpenCL decode: phase algorithm id " + std::to_string(alg) + " (" +
                        decode::algorithm_name(l->algorithm) + ") has no kernel");
        const bool linear = how == DC_EVAL_LINEAR;
        dc_level v{};
        v.first_frame = l->first_frame;
        v.steps = l->steps;
        v.algorithm = alg;
        v.coef_offset = offset;
        v.period = static_cast<float>(l->period);
        t.levels.push_back(v);
        if (linear) {
            const auto e = decode::linear_estimator(l->algorithm, l->steps);
            for (int k = 0; k < l->steps; ++k) {
                t.coef.push_back(e.s[static_cast<size_t>(k)]);
                t.coef.push_back(e.c[static_cast<size_t>(k)]);
                t.coef.push_back(e.a[static_cast<size_t>(k)]);
            }
        } else {
            for (int k = 0; k < 3 * l->steps; ++k)
                t.coef.push_back(0.0f);
        }
        offset += l->steps;
    }
    return t;
}
std::vector<const PhaseLevel *> axis_levels(const PatternSet &set, Axis axis) {
    std::vector<const PhaseLevel *> out;
    for (const auto &l : set.levels)
        if (l.axis == axis)
            out.push_back(&l);
    return out;
}

template <typename T> void arg(cl_kernel k, cl_uint i, const T &v) {
    set_arg(k, i, v);
}
void arg_mem(cl_kernel k, cl_uint i, const Buffer &b) {
    set_arg_mem(k, i, b);
}

// The decode program: every kernel of decode.cl, and the specialisations of psp_fixed16 (the
// same source with the layout's -D definitions).
const char *kBuildOptions = "-cl-fast-relaxed-math -cl-mad-enable";
cl_kernel decode_kernel(Runtime &rt, const char *name, const std::string &defines = "") {
    return rt.kernel("decode", fringe_cl_decode,
                     std::string(kBuildOptions) + (defines.empty() ? "" : " ") + defines, name);
}
void launch(Runtime &rt, cl_kernel k, int npix) {
    const size_t local = 64;
    const size_t global = (static_cast<size_t>(npix) + local - 1) / local * local;
    check(clEnqueueNDRangeKernel(rt.queue(), k, 1, nullptr, &global, &local, 0, nullptr, nullptr),
          "clEnqueueNDRangeKernel");
}

int extent_of(const PatternSet &s, Axis a) {
    return a == Axis::X ? s.width : s.height;
}

struct PhaseOutputs {
    Buffer coord, mod, phase, mean, reason;
};
void alloc_outputs(Runtime &rt, cv::Size sz, cv::Mat &coord, cv::Mat &mod, cv::Mat &phase,
                   cv::Mat &mean, cv::Mat &reason, bool aux, PhaseOutputs &o) {
    // Page-aligned, so devices sharing host memory write into them without a copy.
    core::create_aligned(coord, sz, CV_32F);
    core::create_aligned(mod, sz, CV_32F);
    core::create_aligned(reason, sz, CV_8U);
    make_output(rt, o.coord, coord);
    make_output(rt, o.mod, mod);
    make_output(rt, o.reason, reason);
    if (aux) {
        core::create_aligned(phase, sz, CV_32F);
        core::create_aligned(mean, sz, CV_32F);
        make_output(rt, o.phase, phase);
        make_output(rt, o.mean, mean);
    } else {
        phase.release();
        mean.release();
    }
}
void sync_outputs(Runtime &rt, PhaseOutputs &o, cv::Mat &coord, cv::Mat &mod, cv::Mat &phase,
                  cv::Mat &mean, cv::Mat &reason) {
    sync_output(rt, o.coord, coord);
    sync_output(rt, o.mod, mod);
    sync_output(rt, o.reason, reason);
    sync_output(rt, o.phase, phase);
    sync_output(rt, o.mean, mean);
}

// Hexadecimal float literal of v: exact, and valid OpenCL C for every finite value.
std::string hex_float(float v) {
    std::ostringstream h;
    h << std::hexfloat << v << "f";
    return h.str();
}

// The sums of one linear level as OpenCL C expressions of its samples (psp_fixed16's PSP_LEVEL
// arguments): s and c in units of `scale`, a as it is. A cosine sum whose non-zero weights share
// one magnitude w (4-step: +-1/2; the 3-step-90 cosine) is w times an integer sum of samples:
// written as integer additions and one conversion, exact; s then shares the scale w, as an
// integer sum too where its weights have that magnitude (4-step), else as a float sum. Where the
// cosine weights differ (Schwider-Hariharan: -1/4, 1/2, -1/4), both are float sums of weighted
// samples, zero weights left out, its +-1/2 sine included (atan2 needs only the ratio of s and
// c; the modulation is scaled once at the end). The background a is an integer sum times its
// common weight where it has one.
struct LevelSums {
    std::string s, c, a;
    float scale = 1.0f;
};
// The common magnitude of the non-zero weights, or 0 where they differ (or all are zero).
float common_weight(const std::vector<float> &w) {
    float m = 0.0f;
    for (float v : w)
        if (v != 0.0f) {
            if (m != 0.0f && std::fabs(v) != m)
                return 0.0f;
            m = std::fabs(v);
        }
    return m;
}
std::string integer_sum(const std::vector<float> &w, int first) {
    std::string e;
    for (size_t k = 0; k < w.size(); ++k)
        if (w[k] != 0.0f)
            e += (w[k] > 0 ? (e.empty() ? "" : "+") : "-") + std::string("PSP_I(") +
                 std::to_string(first + static_cast<int>(k)) + ")";
    return "convert_float16(" + e + ")";
}
std::string float_sum(const std::vector<float> &w, int first, float unit) {
    std::string e;
    for (size_t k = 0; k < w.size(); ++k)
        if (w[k] != 0.0f)
            e += (e.empty() ? "" : "+") + hex_float(w[k] / unit) + "*PSP_F(" +
                 std::to_string(first + static_cast<int>(k)) + ")";
    return e.empty() ? "(float16)(0.0f)" : "(" + e + ")";
}
LevelSums level_sums(const LevelTables &t, int level, int steps) {
    const int first = t.levels[static_cast<size_t>(level)].coef_offset;
    std::vector<float> ws, wc, wa;
    for (int k = 0; k < steps; ++k) {
        const size_t o = 3 * static_cast<size_t>(first + k);
        ws.push_back(t.coef[o]);
        wc.push_back(t.coef[o + 1]);
        wa.push_back(t.coef[o + 2]);
    }
    LevelSums r;
    const float ms = common_weight(ws), mc = common_weight(wc), ma = common_weight(wa);
    if (mc != 0.0f) {
        r.scale = mc;
        r.c = integer_sum(wc, first);
        r.s = ms == mc ? integer_sum(ws, first) : float_sum(ws, first, mc);
    } else {
        r.c = float_sum(wc, first, 1.0f);
        r.s = float_sum(ws, first, 1.0f);
    }
    r.a = ma != 0.0f ? "(" + integer_sum(wa, first) + "*" + hex_float(ma) + ")"
                     : float_sum(wa, first, 1.0f);
    return r;
}
} // namespace

// Groups of 16 pixels per work-item of psp_fixed16.
constexpr int kPspGroups = 2;

struct PspJob::Impl {
    Runtime &rt;
    FrameBuffer fb;
    Buffer blev, bcoef, bprm, bratio, bratio2;
    PhaseOutputs o;
    cv::Mat &coord, &modulation, &phase, &mean, &reason;
    std::vector<float> ratio, ratio2;
    dc_params prm{};
    LevelTables t;
    cl_kernel k = nullptr;
    bool fixed = false;
    int nlev = 0;
    Impl(Runtime &r, cv::Mat &c, cv::Mat &m, cv::Mat &ph, cv::Mat &mn, cv::Mat &re)
        : rt(r), coord(c), modulation(m), phase(ph), mean(mn), reason(re) {}
};

PspJob::PspJob(Runtime &rt, const PatternSet &set, Axis axis, const io::FrameStack &frames,
               const decode::DecodeParams &p, const std::vector<float> &ratio_min, cv::Mat &coord,
               cv::Mat &modulation, cv::Mat &phase, cv::Mat &mean, cv::Mat &reason, bool aux,
               bool specialise)
    : d_(std::make_unique<Impl>(rt, coord, modulation, phase, mean, reason)) {
    Impl &j = *d_;
    const auto lv = axis_levels(set, axis);
    if (lv.empty())
        throw Error("psp: no levels for this axis");
    if (ratio_min.size() != lv.size())
        throw Error("psp: one modulation ratio per level expected");
    j.nlev = static_cast<int>(lv.size());
    upload_frames(rt, frames, j.fb);
    j.t = level_tables(lv);
    const LevelTables &t = j.t;
    const float extent = static_cast<float>(extent_of(set, axis));
    const float p0 = t.levels[0].period;
    j.prm.full = static_cast<float>(frames.full_scale());
    j.prm.extent = extent;
    j.prm.top_wrap = extent + 0.5f * (p0 - extent);
    j.prm.tol = static_cast<float>(p.unwrap_tolerance);
    j.prm.shadow = static_cast<float>(p.shadow_level);
    j.prm.minmod = static_cast<float>(p.min_modulation);
    j.ratio = ratio_min;
    make_input(rt, j.bratio, j.ratio.data(), j.ratio.size() * sizeof(float));
    make_input(rt, j.blev, t.levels.data(), t.levels.size() * sizeof(dc_level));
    make_input(rt, j.bcoef, t.coef.data(), t.coef.size() * sizeof(float));
    make_input(rt, j.bprm, &j.prm, sizeof j.prm);
    alloc_outputs(rt, frames.size(), coord, modulation, phase, mean, reason, aux, j.o);
    bool all_linear = true;
    for (const auto *l : lv)
        all_linear &= decode::algorithm_is_linear(l->algorithm);
    j.fixed = all_linear && specialise;
    if (!j.fixed) {
        j.k = decode_kernel(rt, "psp_decode");
        return;
    }
    // The layout as build-time constants: one program per layout, cached.
    std::ostringstream d;
    d.precision(9);
    auto list = [&](const char *name, auto get, size_t count) {
        d << " -D" << name << "=";
        for (size_t i = 0; i < count; ++i)
            d << (i ? "," : "") << get(i);
    };
    int nframes = 0;
    for (const auto *l : lv)
        nframes += l->steps;
    d << "-DPSP_T=" << (j.fb.is16 ? "ushort" : "uchar") << " -DPSP_NLEV=" << lv.size()
      << " -DPSP_NFRAMES=" << nframes << " -DPSP_GROUPS=" << kPspGroups
      << " -DPSP_AUX=" << (aux ? 1 : 0)
      << " -DPSP_WRAP_ONCE=" << (j.prm.top_wrap >= 0.75f * p0 && j.prm.top_wrap < p0 ? 1 : 0);
    std::vector<LevelSums> sums;
    for (size_t i = 0; i < lv.size(); ++i)
        sums.push_back(level_sums(t, static_cast<int>(i), lv[i]->steps));
    // Hexadecimal float literals: exact, and valid for every value including 0.
    auto period = [&](size_t i) { return hex_float(t.levels[i].period); };
    auto scale = [&](size_t i) { return hex_float(sums[i].scale); };
    list("PSP_PERIODS", period, lv.size());
    list("PSP_SCALES", scale, lv.size());
    d << " -DPSP_READS=";
    for (size_t i = 0; i < lv.size(); ++i)
        for (int k = 0; k < lv[i]->steps; ++k)
            d << "PSP_READ(" << t.levels[i].coef_offset + k << "," << lv[i]->first_frame + k << ")";
    d << " -DPSP_LEVELS=";
    for (size_t i = 0; i < lv.size(); ++i)
        d << "PSP_LEVEL(" << i << "," << sums[i].s << "," << sums[i].c << "," << sums[i].a << ")";
    // The frame stride as a constant: every frame's address is one displacement from the pixel's.
    d << " -DPSP_NPIX=" << j.fb.npix << "u";
    // mod < ratio * prev_mod as mod^2 < ratio^2 prev_mod^2 (a ratio <= 0 accepts every pixel),
    // the squares in the units of each level's scale.
    j.ratio2.assign(lv.size(), -1.0f);
    for (size_t i = 1; i < lv.size(); ++i) {
        const double k = static_cast<double>(sums[i - 1].scale) / sums[i].scale;
        if (ratio_min[i] > 0.0f)
            j.ratio2[i] = static_cast<float>(double(ratio_min[i]) * ratio_min[i] * k * k);
    }
    make_input(rt, j.bratio2, j.ratio2.data(), j.ratio2.size() * sizeof(float));
    j.k = decode_kernel(rt, "psp_fixed16", d.str());
}

PspJob::~PspJob() = default;

void PspJob::run() {
    Impl &j = *d_;
    cl_kernel k = j.k;
    // Arguments set on every run: the kernel object is shared by every job of its layout.
    if (j.fixed) {
        arg_mem(k, 0, j.fb.buf);
        arg(k, 1, static_cast<cl_int>(j.fb.npix));
        arg_mem(k, 2, j.bprm);
        arg_mem(k, 3, j.bratio2);
        arg_mem(k, 4, j.o.coord);
        arg_mem(k, 5, j.o.mod);
        arg_mem(k, 6, j.o.reason);
        arg_mem(k, 7, j.o.phase);
        arg_mem(k, 8, j.o.mean);
        const int per_item = 16 * kPspGroups;
        launch(j.rt, k, (j.fb.npix + per_item - 1) / per_item);
    } else {
        arg_mem(k, 0, j.fb.buf);
        arg(k, 1, static_cast<cl_int>(j.fb.is16));
        arg(k, 2, static_cast<cl_int>(j.fb.npix));
        arg(k, 3, static_cast<cl_int>(j.nlev));
        arg_mem(k, 4, j.blev);
        arg_mem(k, 5, j.bcoef);
        arg_mem(k, 6, j.bprm);
        arg_mem(k, 7, j.o.coord);
        arg_mem(k, 8, j.o.mod);
        arg_mem(k, 9, j.o.phase);
        arg_mem(k, 10, j.o.mean);
        arg_mem(k, 11, j.o.reason);
        arg_mem(k, 12, j.bratio);
        launch(j.rt, k, j.fb.npix);
    }
    check(clFinish(j.rt.queue()), "clFinish");
}

void PspJob::sync() {
    Impl &j = *d_;
    sync_outputs(j.rt, j.o, j.coord, j.modulation, j.phase, j.mean, j.reason);
    check(clFinish(j.rt.queue()), "clFinish");
}

void psp(Runtime &rt, const PatternSet &set, Axis axis, const io::FrameStack &frames,
         const decode::DecodeParams &p, const std::vector<float> &ratio_min, cv::Mat &coord,
         cv::Mat &modulation, cv::Mat &phase, cv::Mat &mean, cv::Mat &reason, bool aux,
         bool specialise) {
    PspJob job(rt, set, axis, frames, p, ratio_min, coord, modulation, phase, mean, reason, aux,
               specialise);
    job.run();
    job.sync();
}

void heterodyne(Runtime &rt, const PatternSet &set, Axis axis, const io::FrameStack &frames,
                const decode::DecodeParams &p, cv::Mat &coord, cv::Mat &modulation, cv::Mat &phase,
                cv::Mat &mean, cv::Mat &reason) {
    const auto lv = axis_levels(set, axis);
    if (lv.size() != 3)
        throw Error("heterodyne: three levels per axis expected");
    FrameBuffer fb;
    upload_frames(rt, frames, fb);
    const LevelTables t = level_tables(lv);
    dc_params prm{};
    prm.full = static_cast<float>(frames.full_scale());
    prm.extent = static_cast<float>(extent_of(set, axis));
    prm.tol = static_cast<float>(p.unwrap_tolerance);
    prm.shadow = static_cast<float>(p.shadow_level);
    prm.minmod = static_cast<float>(p.min_modulation);
    Buffer blev, bcoef, bprm;
    make_input(rt, blev, t.levels.data(), t.levels.size() * sizeof(dc_level));
    make_input(rt, bcoef, t.coef.data(), t.coef.size() * sizeof(float));
    make_input(rt, bprm, &prm, sizeof prm);
    PhaseOutputs o;
    alloc_outputs(rt, frames.size(), coord, modulation, phase, mean, reason, true, o);
    cl_kernel k = decode_kernel(rt, "heterodyne_decode");
    arg_mem(k, 0, fb.buf);
    arg(k, 1, static_cast<cl_int>(fb.is16));
    arg(k, 2, static_cast<cl_int>(fb.npix));
    arg_mem(k, 3, blev);
    arg_mem(k, 4, bcoef);
    arg_mem(k, 5, bprm);
    arg_mem(k, 6, o.coord);
    arg_mem(k, 7, o.mod);
    arg_mem(k, 8, o.phase);
    arg_mem(k, 9, o.mean);
    arg_mem(k, 10, o.reason);
    launch(rt, k, fb.npix);
    sync_outputs(rt, o, coord, modulation, phase, mean, reason);
    check(clFinish(rt.queue()), "clFinish");
}

static void gray_on(Runtime &rt, const PatternSet &set, const patterns::GrayBlock &g,
                    FrameBuffer &fb, double full, const decode::DecodeParams &p, cv::Mat &code,
                    cv::Mat &reason, Buffer &bcode, Buffer &breason) {
    // gray-psp: the axis's phase level gives the threshold without inverse patterns (and the
    // contrast without white and black frames), as in decode::gray_reference.
    std::vector<const PhaseLevel *> lv;
    if (set.method == patterns::Method::GrayPsp)
        lv = axis_levels(set, g.axis);
    if (lv.size() > 1)
        lv.resize(1);
    if (lv.empty() && (set.white_frame < 0 || set.black_frame < 0))
        throw Error("gray: no white and black frames and no phase level to threshold against");
    const LevelTables t = level_tables(lv);
    // The noise model as decode::gray_reference computes it (in float, the same way).
    const float fullf = static_cast<float>(full);
    const float read = static_cast<float>(p.gray_read_noise) * fullf;
    dc_params prm{};
    prm.full = fullf;
    prm.extent = static_cast<float>(extent_of(set, g.axis));
    prm.shadow = static_cast<float>(p.shadow_level);
    prm.minmod = static_cast<float>(p.min_modulation);
    prm.read2 = read * read;
    prm.shot = p.gray_full_well > 0 ? fullf / static_cast<float>(p.gray_full_well) : 0.0f;
    prm.z2 = static_cast<float>(p.gray_significance * p.gray_significance);
    prm.white_frame = set.white_frame;
    prm.black_frame = set.black_frame;
    prm.gray_first = g.first_frame;
    prm.gray_bits = g.bits;
    prm.gray_unit = g.unit;
    prm.gray_inverse = g.inverse ? 1 : 0;
    prm.use_level = lv.empty() ? 0 : 1;
    prm.max_undecidable = set.method == patterns::Method::GrayPsp ? 1 : 2;
    Buffer bprm, blev, bcoef;
    make_input(rt, bprm, &prm, sizeof prm);
    if (!lv.empty()) {
        make_input(rt, blev, t.levels.data(), sizeof(dc_level));
        make_input(rt, bcoef, t.coef.data(), t.coef.size() * sizeof(float));
    }
    make_output(rt, bcode, code);
    make_output(rt, breason, reason);
    cl_kernel k = decode_kernel(rt, "gray_decode");
    arg_mem(k, 0, fb.buf);
    arg(k, 1, static_cast<cl_int>(fb.is16));
    arg(k, 2, static_cast<cl_int>(fb.npix));
    arg_mem(k, 3, bprm);
    arg_mem(k, 4, blev);
    arg_mem(k, 5, bcoef);
    arg_mem(k, 6, bcode);
    arg_mem(k, 7, breason);
    launch(rt, k, fb.npix);
    check(clFinish(rt.queue()), "clFinish");
}

void gray(Runtime &rt, const PatternSet &set, const patterns::GrayBlock &block,
          const io::FrameStack &frames, const decode::DecodeParams &p, cv::Mat &code,
          cv::Mat &reason) {
    FrameBuffer fb;
    upload_frames(rt, frames, fb);
    core::create_aligned(code, frames.size(), CV_32S);
    core::create_aligned(reason, frames.size(), CV_8U);
    Buffer bcode, breason;
    gray_on(rt, set, block, fb, frames.full_scale(), p, code, reason, bcode, breason);
    sync_output(rt, bcode, code);
    sync_output(rt, breason, reason);
    check(clFinish(rt.queue()), "clFinish");
}

void gray_psp(Runtime &rt, const PatternSet &set, Axis axis, const io::FrameStack &frames,
              const decode::DecodeParams &p, cv::Mat &coord, cv::Mat &modulation, cv::Mat &phase,
              cv::Mat &mean, cv::Mat &reason) {
    const patterns::GrayBlock *g = nullptr;
    for (const auto &b : set.gray)
        if (b.axis == axis)
            g = &b;
    const auto lv = axis_levels(set, axis);
    if (!g || lv.size() != 1)
        throw Error("gray-psp: one gray block and one level per axis expected");
    FrameBuffer fb;
    upload_frames(rt, frames, fb);
    cv::Mat code, greason;
    core::create_aligned(code, frames.size(), CV_32S);
    core::create_aligned(greason, frames.size(), CV_8U);
    Buffer bcode, bgreason;
    gray_on(rt, set, *g, fb, frames.full_scale(), p, code, greason, bcode, bgreason);
    const LevelTables t = level_tables(lv);
    dc_params prm{};
    prm.full = static_cast<float>(frames.full_scale());
    prm.extent = static_cast<float>(extent_of(set, axis));
    prm.shadow = static_cast<float>(p.shadow_level);
    prm.minmod = static_cast<float>(p.min_modulation);
    Buffer blev, bcoef, bprm;
    make_input(rt, blev, t.levels.data(), sizeof(dc_level));
    make_input(rt, bcoef, t.coef.data(), t.coef.size() * sizeof(float));
    make_input(rt, bprm, &prm, sizeof prm);
    PhaseOutputs o;
    alloc_outputs(rt, frames.size(), coord, modulation, phase, mean, reason, true, o);
    cl_kernel k = decode_kernel(rt, "gray_psp_decode");
    arg_mem(k, 0, fb.buf);
    arg(k, 1, static_cast<cl_int>(fb.is16));
    arg(k, 2, static_cast<cl_int>(fb.npix));
    arg_mem(k, 3, blev);
    arg_mem(k, 4, bcoef);
    arg_mem(k, 5, bprm);
    arg_mem(k, 6, bcode);
    arg_mem(k, 7, bgreason);
    arg_mem(k, 8, o.coord);
    arg_mem(k, 9, o.mod);
    arg_mem(k, 10, o.phase);
    arg_mem(k, 11, o.mean);
    arg_mem(k, 12, o.reason);
    launch(rt, k, fb.npix);
    sync_outputs(rt, o, coord, modulation, phase, mean, reason);
    check(clFinish(rt.queue()), "clFinish");
}

void mixed_pixels(Runtime &rt, const cv::Mat &modulation, const cv::Mat &mean, float ratio,
                  float a_floor, cv::Mat &reason, cv::Mat &proj_x, cv::Mat &proj_y) {
    const cv::Size sz = reason.size();
    CV_Assert(modulation.type() == CV_32F && reason.type() == CV_8U && modulation.size() == sz &&
              modulation.isContinuous() && reason.isContinuous());
    CV_Assert(mean.type() == CV_32F && mean.size() == sz && mean.isContinuous());
    for (const cv::Mat *c : {&proj_x, &proj_y})
        CV_Assert(c->empty() || (c->type() == CV_32F && c->size() == sz && c->isContinuous()));
    Buffer bmod, bmean, breason, bx, by;
    make_input(rt, bmod, modulation.data, modulation.total() * sizeof(float));
    make_input(rt, bmean, mean.data, mean.total() * sizeof(float));
    auto in_out = [&](Buffer &b, cv::Mat &m) {
        wrap_host(rt, b, m.data, m.total() * m.elemSize(), Access::ReadWrite,
                  "clCreateBuffer(in/out)");
    };
    in_out(breason, reason);
    if (!proj_x.empty())
        in_out(bx, proj_x);
    if (!proj_y.empty())
        in_out(by, proj_y);
    cl_kernel k = decode_kernel(rt, "mixed_pixels");
    arg_mem(k, 0, bmod);
    arg_mem(k, 1, bmean);
    arg_mem(k, 2, breason);
    arg_mem(k, 3, bx);
    arg_mem(k, 4, by);
    arg(k, 5, static_cast<cl_int>(sz.width));
    arg(k, 6, static_cast<cl_int>(sz.height));
    arg(k, 7, static_cast<cl_float>(ratio));
    arg(k, 8, static_cast<cl_float>(a_floor));
    // 16 pixels of a row per work-item.
    const size_t local[2] = {16, 1};
    const size_t global[2] = {(static_cast<size_t>(sz.width) + 255) / 256 * 16,
                              static_cast<size_t>(sz.height)};
    check(clEnqueueNDRangeKernel(rt.queue(), k, 2, nullptr, global, local, 0, nullptr, nullptr),
          "clEnqueueNDRangeKernel(mixed_pixels)");
    sync_output(rt, breason, reason);
    sync_output(rt, bx, proj_x);
    sync_output(rt, by, proj_y);
    check(clFinish(rt.queue()), "clFinish");
}

Runtime *decode_runtime(std::string *why) {
    std::string reason;
    Runtime *rt = Runtime::get(&reason);
    if (rt) {
        try {
            program_origin(*rt);
        } catch (const std::exception &e) {
            reason = e.what();
            rt = nullptr;
        }
    }
    if (!rt && why)
        *why = reason;
    return rt;
}

std::string program_origin(Runtime &rt) {
    std::string origin;
    rt.program("decode", fringe_cl_decode, kBuildOptions, &origin);
    return origin;
}

} // namespace fringe::ocl

// The words of --device (`fringe decode`, the FSI decode, `fringe scan`) and of a scan request's
// "device" field: one parser for all of them.
//   auto     OpenCL when a device is there, else the CPU reference (the report says which)
//   opencl   OpenCL only; an error when there is none
//   cpu-ref  the C++ reference decoders ("cpu" is the same word)
#pragma once

#include "decode/decoder.hpp"

#include <string>

namespace fringe::decode {

// Throws fringe::Error "WHERE: device 'WORD' is not one of auto, opencl, cpu-ref (or cpu)".
Device parse_device(const std::string &word, const std::string &where);
// "auto, opencl, cpu-ref (or cpu)", for help texts.
const char *device_words();

} // namespace fringe::decode

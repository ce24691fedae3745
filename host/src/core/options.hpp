// Command-line values: the one parser of numbers, sizes and lists that every `fringe` subcommand
// and the FSI front end use. Each throws fringe::Error as one line naming the option and the
// value ("--period: 'abc' is not a number").
#pragma once

#include <string>
#include <vector>

namespace fringe::options {

// A finite number (strtod syntax, the whole text).
double number(const std::string &opt, const std::string &text);
// ... in [lo, hi].
double number(const std::string &opt, const std::string &text, double lo, double hi);
// A decimal integer (the whole text).
long long integer(const std::string &opt, const std::string &text);
// ... in lo..hi.
long long integer(const std::string &opt, const std::string &text, long long lo, long long hi);

struct Size {
    int width = 0, height = 0;
};
// WIDTHxHEIGHT, both positive.
Size size(const std::string &opt, const std::string &text);

// "a,b,c" -> {"a", "b", "c"}; an empty text gives an empty list.
std::vector<std::string> split(const std::string &text, char sep = ',');

} // namespace fringe::options

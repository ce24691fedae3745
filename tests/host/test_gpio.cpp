// GPIO: line configuration parsing, the fake, the reset and bootloader sequences, and clear
// errors from the libgpiod backend for chips that do not exist.
#include "gpio/gpio.hpp"

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

using namespace fringe;
using namespace fringe::gpio;

namespace {

template <typename F> std::string error_of(F f) {
    try {
        f();
    } catch (const std::exception &e) {
        return e.what();
    }
    return "";
}

void test_parse(void **) {
    LineConfig c =
        parse_line_config("trigger_in=gpiochip0:5,boot0=gpiochip1:16,nrst=!gpiochip0:17");
    assert_int_equal(c.lines.size(), 3);
    assert_string_equal(c.lines[Line::Nrst].c_str(), "!gpiochip0:17");
    assert_true(parse_line_config("").lines.empty());
    for (const char *bad : {"nrst", "foo=gpiochip0:1", "nrst=gpiochip0", "nrst=:4",
                            "nrst=gpiochip0:x", "nrst=gpiochip0:1,nrst=gpiochip0:2"}) {
        std::string e = error_of([&] { parse_line_config(bad); });
        assert_true(e.rfind("gpio", 0) == 0);
    }
}

void test_sequences(void **) {
    FakeLines f({Line::Boot0, Line::Nrst, Line::ExposureActive});
    reset_controller(f, 1);
    using W = std::pair<Line, bool>;
    std::vector<W> want = {{Line::Boot0, false}, {Line::Nrst, true}, {Line::Nrst, false}};
    assert_true(f.writes == want);
    f.writes.clear();
    enter_bootloader(f, 1);
    want = {{Line::Boot0, true}, {Line::Nrst, true}, {Line::Nrst, false}, {Line::Boot0, false}};
    assert_true(f.writes == want);
    FakeLines only_nrst({Line::Nrst});
    std::string e = error_of([&] { enter_bootloader(only_nrst, 1); });
    assert_true(e.find("boot0 and nrst") != std::string::npos);
    FakeLines none({});
    e = error_of([&] { reset_controller(none, 1); });
    assert_true(e.find("nrst") != std::string::npos);
}

void test_fake_inputs(void **) {
    FakeLines f({Line::ExposureActive, Line::Nrst});
    Edge e{};
    assert_false(f.wait_edge(Line::ExposureActive, 1, e));
    f.set_input(Line::ExposureActive, true, 100);
    f.set_input(Line::ExposureActive, true, 150); // no change, no edge
    f.set_input(Line::ExposureActive, false, 200);
    assert_true(f.read(Line::ExposureActive) == false);
    assert_true(f.wait_edge(Line::ExposureActive, 1, e));
    assert_true(e.rising);
    assert_int_equal(e.timestamp_ns, 100);
    assert_true(f.wait_edge(Line::ExposureActive, 1, e));
    assert_false(e.rising);
    assert_false(f.wait_edge(Line::ExposureActive, 1, e));
    std::string err = error_of([&] { f.write(Line::ExposureActive, true); });
    assert_true(err.find("is an input") != std::string::npos);
    err = error_of([&] { f.read(Line::TriggerIn); });
    assert_true(err.find("not configured") != std::string::npos);
}

void test_gpiod_missing_chip(void **) {
    std::string e = error_of([] { open_gpiod(parse_line_config("nrst=!nochip-fringe:3")); });
    assert_true(e.find("cannot open chip 'nochip-fringe'") != std::string::npos);
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_parse),
        cmocka_unit_test(test_sequences),
        cmocka_unit_test(test_fake_inputs),
        cmocka_unit_test(test_gpiod_missing_chip),
    };
    return cmocka_run_group_tests_name("gpio", tests, nullptr, nullptr);
}

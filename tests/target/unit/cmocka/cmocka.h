/*
 * A small cmocka-compatible subset for bare-metal targets (arm-none-eabi
 * with newlib semihosting), so the host unit tests in tests/unit/ compile
 * unchanged for Cortex-M4F and run under QEMU.
 *
 * Covered: test tables (cmocka_unit_test*, cmocka_run_group_tests*), the
 * assert_* checks, fail()/fail_msg()/skip(), print_message()/print_error().
 * Not covered: mocking (will_return/mock/expect_*), test_malloc leak
 * checking, expect_assert_failure. A test that uses those fails to compile
 * here and must be listed in TARGET_UNIT_EXCLUDE (tests/target/unit/unit.mk).
 *
 * Output lines follow cmocka's ("[ RUN      ]", "[       OK ]",
 * "[  PASSED  ] N test(s).", "[  FAILED  ] N test(s), listed below:") so the
 * same log parsers work for host and target runs.
 *
 * Like real cmocka, callers include <stdarg.h>, <stddef.h>, <setjmp.h> and
 * <stdint.h> first; this header includes them too, for convenience.
 */
#ifndef TARGET_CMOCKA_SUBSET_H
#define TARGET_CMOCKA_SUBSET_H

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

typedef uintmax_t LargestIntegralType;

#define cast_to_largest_integral_type(value) ((LargestIntegralType)(value))
#define cast_ptr_to_largest_integral_type(value) \
    ((LargestIntegralType)(uintptr_t)(value))

typedef void (*CMUnitTestFunction)(void **state);
typedef int (*CMFixtureFunction)(void **state);

struct CMUnitTest {
    const char *name;
    CMUnitTestFunction test_func;
    CMFixtureFunction setup_func;
    CMFixtureFunction teardown_func;
    void *initial_state;
};

/* ---- test tables ----------------------------------------------------- */
#define cmocka_unit_test(f) {#f, f, NULL, NULL, NULL}
#define cmocka_unit_test_setup(f, setup) {#f, f, setup, NULL, NULL}
#define cmocka_unit_test_teardown(f, teardown) {#f, f, NULL, teardown, NULL}
#define cmocka_unit_test_setup_teardown(f, setup, teardown) {#f, f, setup, teardown, NULL}
#define cmocka_unit_test_prestate(f, state) {#f, f, NULL, NULL, state}
#define cmocka_unit_test_prestate_setup_teardown(f, setup, teardown, state) \
    {#f, f, setup, teardown, state}

int _cmocka_run_group_tests(const char *group_name, const struct CMUnitTest *tests,
                            size_t count, CMFixtureFunction group_setup,
                            CMFixtureFunction group_teardown);

#define cmocka_run_group_tests(group_tests, group_setup, group_teardown)               \
    _cmocka_run_group_tests(#group_tests, group_tests,                                 \
                            sizeof(group_tests) / sizeof((group_tests)[0]), group_setup, \
                            group_teardown)
#define cmocka_run_group_tests_name(group_name, group_tests, group_setup, group_teardown) \
    _cmocka_run_group_tests(group_name, group_tests,                                      \
                            sizeof(group_tests) / sizeof((group_tests)[0]), group_setup,  \
                            group_teardown)

/* ---- messages ----------------------------------------------------------- */
void print_message(const char *format, ...) __attribute__((format(printf, 1, 2)));
void print_error(const char *format, ...) __attribute__((format(printf, 1, 2)));
void vprint_message(const char *format, va_list args) __attribute__((format(printf, 1, 0)));
void vprint_error(const char *format, va_list args) __attribute__((format(printf, 1, 0)));

/* ---- failing and skipping --------------------------------------------- */
void _fail(const char *file, int line) __attribute__((noreturn));
void _skip(const char *file, int line) __attribute__((noreturn));

#define fail() _fail(__FILE__, __LINE__)
#define skip() _skip(__FILE__, __LINE__)
#define fail_msg(...)                  \
    do {                               \
        print_error("ERROR: ");        \
        print_error(__VA_ARGS__);      \
        print_error("\n");             \
        fail();                        \
    } while (0)

/* ---- checks ------------------------------------------------------------- */
void _assert_true(LargestIntegralType result, const char *expression, const char *file,
                  int line);
void _assert_return_code(LargestIntegralType result, size_t rlen, LargestIntegralType error,
                         const char *expression, const char *file, int line);
void _assert_int_equal(LargestIntegralType a, LargestIntegralType b, const char *file,
                       int line);
void _assert_int_not_equal(LargestIntegralType a, LargestIntegralType b, const char *file,
                           int line);
void _assert_float_equal(float a, float b, float epsilon, const char *file, int line);
void _assert_float_not_equal(float a, float b, float epsilon, const char *file, int line);
void _assert_double_equal(double a, double b, double epsilon, const char *file, int line);
void _assert_double_not_equal(double a, double b, double epsilon, const char *file,
                              int line);
void _assert_string_equal(const char *a, const char *b, const char *file, int line);
void _assert_string_not_equal(const char *a, const char *b, const char *file, int line);
void _assert_memory_equal(const void *a, const void *b, size_t size, const char *file,
                          int line);
void _assert_memory_not_equal(const void *a, const void *b, size_t size, const char *file,
                              int line);
void _assert_in_range(LargestIntegralType value, LargestIntegralType minimum,
                      LargestIntegralType maximum, const char *file, int line);
void _assert_not_in_range(LargestIntegralType value, LargestIntegralType minimum,
                          LargestIntegralType maximum, const char *file, int line);
void _assert_in_set(LargestIntegralType value, const LargestIntegralType values[],
                    size_t count, const char *file, int line);
void _assert_not_in_set(LargestIntegralType value, const LargestIntegralType values[],
                        size_t count, const char *file, int line);

#define assert_true(c) \
    _assert_true(cast_to_largest_integral_type(c), #c, __FILE__, __LINE__)
#define assert_false(c) \
    _assert_true(!(cast_to_largest_integral_type(c)), #c, __FILE__, __LINE__)
#define assert_non_null(c) \
    _assert_true(cast_ptr_to_largest_integral_type(c), #c, __FILE__, __LINE__)
#define assert_null(c) \
    _assert_true(!(cast_ptr_to_largest_integral_type(c)), #c, __FILE__, __LINE__)
#define assert_return_code(rc, error)                                                   \
    _assert_return_code(cast_to_largest_integral_type(rc), sizeof(rc),                  \
                        cast_to_largest_integral_type(error), #rc, __FILE__, __LINE__)
#define assert_ptr_equal(a, b)                                                    \
    _assert_int_equal(cast_ptr_to_largest_integral_type(a),                       \
                      cast_ptr_to_largest_integral_type(b), __FILE__, __LINE__)
#define assert_ptr_not_equal(a, b)                                                \
    _assert_int_not_equal(cast_ptr_to_largest_integral_type(a),                   \
                          cast_ptr_to_largest_integral_type(b), __FILE__, __LINE__)
#define assert_int_equal(a, b)                                                         \
    _assert_int_equal(cast_to_largest_integral_type(a), cast_to_largest_integral_type(b), \
                      __FILE__, __LINE__)
#define assert_int_not_equal(a, b)                                                   \
    _assert_int_not_equal(cast_to_largest_integral_type(a),                          \
                          cast_to_largest_integral_type(b), __FILE__, __LINE__)
#define assert_float_equal(a, b, epsilon) \
    _assert_float_equal((float)(a), (float)(b), (float)(epsilon), __FILE__, __LINE__)
#define assert_float_not_equal(a, b, epsilon) \
    _assert_float_not_equal((float)(a), (float)(b), (float)(epsilon), __FILE__, __LINE__)
#define assert_double_equal(a, b, epsilon) \
    _assert_double_equal((double)(a), (double)(b), (double)(epsilon), __FILE__, __LINE__)
#define assert_double_not_equal(a, b, epsilon)                                      \
    _assert_double_not_equal((double)(a), (double)(b), (double)(epsilon), __FILE__, \
                             __LINE__)
#define assert_string_equal(a, b) \
    _assert_string_equal((const char *)(a), (const char *)(b), __FILE__, __LINE__)
#define assert_string_not_equal(a, b) \
    _assert_string_not_equal((const char *)(a), (const char *)(b), __FILE__, __LINE__)
#define assert_memory_equal(a, b, size)                                             \
    _assert_memory_equal((const void *)(a), (const void *)(b), (size_t)(size), __FILE__, \
                         __LINE__)
#define assert_memory_not_equal(a, b, size)                                          \
    _assert_memory_not_equal((const void *)(a), (const void *)(b), (size_t)(size),    \
                             __FILE__, __LINE__)
#define assert_in_range(value, minimum, maximum)                                       \
    _assert_in_range(cast_to_largest_integral_type(value),                             \
                     cast_to_largest_integral_type(minimum),                           \
                     cast_to_largest_integral_type(maximum), __FILE__, __LINE__)
#define assert_not_in_range(value, minimum, maximum)                                   \
    _assert_not_in_range(cast_to_largest_integral_type(value),                         \
                         cast_to_largest_integral_type(minimum),                       \
                         cast_to_largest_integral_type(maximum), __FILE__, __LINE__)
#define assert_in_set(value, values, number_of_values)                               \
    _assert_in_set(cast_to_largest_integral_type(value), values, number_of_values,   \
                   __FILE__, __LINE__)
#define assert_not_in_set(value, values, number_of_values)                           \
    _assert_not_in_set(cast_to_largest_integral_type(value), values, number_of_values, \
                       __FILE__, __LINE__)

/* Plain allocation: no leak or overrun checking on target. */
#define test_malloc(size) malloc(size)
#define test_calloc(num, size) calloc(num, size)
#define test_realloc(ptr, size) realloc(ptr, size)
#define test_free(ptr) free(ptr)

#endif /* TARGET_CMOCKA_SUBSET_H */

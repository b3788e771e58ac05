/*
 * Runner and checks of the cmocka-compatible subset (see cmocka.h).
 *
 * A failing check prints why and longjmps back to the runner, which marks
 * the test failed and goes on with the next one; skip() does the same with
 * "skipped". Checks called outside a running test (e.g. from a group
 * fixture) print and make the whole group fail.
 */
#include "cmocka.h"

#include <inttypes.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>

typedef enum { RUN_NONE = 0, RUN_FAILED = 1, RUN_SKIPPED = 2 } run_result_t;

static jmp_buf g_test_jump;
static bool g_in_test;

void vprint_message(const char *format, va_list args)
{
    vprintf(format, args);
}

void vprint_error(const char *format, va_list args)
{
    /* stdout first, so the two streams stay in order when merged. */
    fflush(stdout);
    vfprintf(stderr, format, args);
    fflush(stderr);
}

void print_message(const char *format, ...)
{
    va_list args;
    va_start(args, format);
    vprint_message(format, args);
    va_end(args);
}

void print_error(const char *format, ...)
{
    va_list args;
    va_start(args, format);
    vprint_error(format, args);
    va_end(args);
}

static void leave_test(run_result_t why) __attribute__((noreturn));
static void leave_test(run_result_t why)
{
    if (g_in_test) {
        longjmp(g_test_jump, (int)why);
    }
    /* No test to abandon: remember it and stop the image, which is the only
     * safe continuation from an arbitrary call depth. */
    print_error("[  ERROR   ] --- check failed outside a test\n");
    fflush(stdout);
    exit(255);
}

void _fail(const char *file, int line)
{
    print_error("[   LINE   ] --- %s:%d: error: Failure!\n", file, line);
    leave_test(RUN_FAILED);
}

void _skip(const char *file, int line)
{
    print_message("[   LINE   ] --- %s:%d: skipped\n", file, line);
    leave_test(RUN_SKIPPED);
}

void _assert_true(LargestIntegralType result, const char *expression, const char *file,
                  int line)
{
    if (!result) {
        print_error("[  ERROR   ] --- %s\n", expression);
        _fail(file, line);
    }
}

void _assert_return_code(LargestIntegralType result, size_t rlen, LargestIntegralType error,
                         const char *expression, const char *file, int line)
{
    /* Negative in the width of the original expression means failure. */
    const LargestIntegralType sign_bit = (LargestIntegralType)1 << (rlen * 8u - 1u);
    if ((result & sign_bit) != 0u) {
        print_error("[  ERROR   ] --- %s < 0, errno(%lld)\n", expression,
                    (long long)error);
        _fail(file, line);
    }
}

static void print_int_pair(LargestIntegralType a, LargestIntegralType b, const char *op)
{
    print_error("[  ERROR   ] --- %lld (%#llx) %s %lld (%#llx)\n", (long long)a,
                (unsigned long long)a, op, (long long)b, (unsigned long long)b);
}

void _assert_int_equal(LargestIntegralType a, LargestIntegralType b, const char *file,
                       int line)
{
    if (a != b) {
        print_int_pair(a, b, "!=");
        _fail(file, line);
    }
}

void _assert_int_not_equal(LargestIntegralType a, LargestIntegralType b, const char *file,
                           int line)
{
    if (a == b) {
        print_int_pair(a, b, "==");
        _fail(file, line);
    }
}

static bool near_double(double a, double b, double epsilon)
{
    /* Equal values (incl. equal infinities) pass; otherwise |a - b| <= eps,
     * which a NaN never satisfies. */
    return a == b || (a - b <= epsilon && b - a <= epsilon);
}

void _assert_float_equal(float a, float b, float epsilon, const char *file, int line)
{
    if (!near_double((double)a, (double)b, (double)epsilon)) {
        print_error("[  ERROR   ] --- %.9g != %.9g (epsilon %.3g)\n", (double)a, (double)b,
                    (double)epsilon);
        _fail(file, line);
    }
}

void _assert_float_not_equal(float a, float b, float epsilon, const char *file, int line)
{
    if (near_double((double)a, (double)b, (double)epsilon)) {
        print_error("[  ERROR   ] --- %.9g == %.9g (epsilon %.3g)\n", (double)a, (double)b,
                    (double)epsilon);
        _fail(file, line);
    }
}

void _assert_double_equal(double a, double b, double epsilon, const char *file, int line)
{
    if (!near_double(a, b, epsilon)) {
        print_error("[  ERROR   ] --- %.17g != %.17g (epsilon %.3g)\n", a, b, epsilon);
        _fail(file, line);
    }
}

void _assert_double_not_equal(double a, double b, double epsilon, const char *file,
                              int line)
{
    if (near_double(a, b, epsilon)) {
        print_error("[  ERROR   ] --- %.17g == %.17g (epsilon %.3g)\n", a, b, epsilon);
        _fail(file, line);
    }
}

void _assert_string_equal(const char *a, const char *b, const char *file, int line)
{
    const bool same = (a == NULL || b == NULL) ? a == b : strcmp(a, b) == 0;
    if (!same) {
        print_error("[  ERROR   ] --- \"%s\" != \"%s\"\n", a ? a : "(null)",
                    b ? b : "(null)");
        _fail(file, line);
    }
}

void _assert_string_not_equal(const char *a, const char *b, const char *file, int line)
{
    const bool same = (a == NULL || b == NULL) ? a == b : strcmp(a, b) == 0;
    if (same) {
        print_error("[  ERROR   ] --- \"%s\" == \"%s\"\n", a ? a : "(null)",
                    b ? b : "(null)");
        _fail(file, line);
    }
}

void _assert_memory_equal(const void *a, const void *b, size_t size, const char *file,
                          int line)
{
    const unsigned char *pa = a;
    const unsigned char *pb = b;
    size_t differences = 0;
    for (size_t i = 0; i < size; i++) {
        if (pa[i] != pb[i]) {
            if (differences < 16u) {
                print_error("[  ERROR   ] --- difference at offset %u 0x%02x 0x%02x\n",
                            (unsigned)i, pa[i], pb[i]);
            }
            differences++;
        }
    }
    if (differences != 0u) {
        print_error("[  ERROR   ] --- %u bytes of %p and %p differ\n", (unsigned)differences,
                    a, b);
        _fail(file, line);
    }
}

void _assert_memory_not_equal(const void *a, const void *b, size_t size, const char *file,
                              int line)
{
    if (memcmp(a, b, size) == 0) {
        print_error("[  ERROR   ] --- %u bytes of %p and %p are the same\n", (unsigned)size,
                    a, b);
        _fail(file, line);
    }
}

/* Range and set checks compare as unsigned, like cmocka does. */
void _assert_in_range(LargestIntegralType value, LargestIntegralType minimum,
                      LargestIntegralType maximum, const char *file, int line)
{
    if (value < minimum || value > maximum) {
        print_error("[  ERROR   ] --- %llu is not within the range %llu-%llu\n",
                    (unsigned long long)value, (unsigned long long)minimum,
                    (unsigned long long)maximum);
        _fail(file, line);
    }
}

void _assert_not_in_range(LargestIntegralType value, LargestIntegralType minimum,
                          LargestIntegralType maximum, const char *file, int line)
{
    if (value >= minimum && value <= maximum) {
        print_error("[  ERROR   ] --- %llu is within the range %llu-%llu\n",
                    (unsigned long long)value, (unsigned long long)minimum,
                    (unsigned long long)maximum);
        _fail(file, line);
    }
}

static bool in_set(LargestIntegralType value, const LargestIntegralType values[], size_t count)
{
    for (size_t i = 0; i < count; i++) {
        if (values[i] == value) {
            return true;
        }
    }
    return false;
}

void _assert_in_set(LargestIntegralType value, const LargestIntegralType values[],
                    size_t count, const char *file, int line)
{
    if (!in_set(value, values, count)) {
        print_error("[  ERROR   ] --- %llu is not within the set\n", (unsigned long long)value);
        _fail(file, line);
    }
}

void _assert_not_in_set(LargestIntegralType value, const LargestIntegralType values[],
                        size_t count, const char *file, int line)
{
    if (in_set(value, values, count)) {
        print_error("[  ERROR   ] --- %llu is within the set\n", (unsigned long long)value);
        _fail(file, line);
    }
}

/* Runs fn under the jump buffer; RUN_NONE when it returned normally. */
static run_result_t guarded_test(CMUnitTestFunction fn, void **state)
{
    const int why = setjmp(g_test_jump);
    if (why != 0) {
        g_in_test = false;
        return (run_result_t)why;
    }
    g_in_test = true;
    fn(state);
    g_in_test = false;
    return RUN_NONE;
}

/* Fixtures return non-zero on failure; checks inside them may also jump,
 * so they run through guarded_test via this adapter. */
static CMFixtureFunction g_fixture;
static int fixture_result;

static void run_fixture_body(void **state)
{
    fixture_result = g_fixture(state);
}

static bool guarded_fixture(CMFixtureFunction fn, void **state)
{
    if (fn == NULL) {
        return true;
    }
    g_fixture = fn;
    fixture_result = 0;
    const run_result_t r = guarded_test(run_fixture_body, state);
    return r == RUN_NONE && fixture_result == 0;
}

int _cmocka_run_group_tests(const char *group_name, const struct CMUnitTest *tests,
                            size_t count, CMFixtureFunction group_setup,
                            CMFixtureFunction group_teardown)
{
    /* Outcome per test: 0 passed, 1 failed, 2 skipped (bounded by count). */
    enum { MAX_TESTS = 512 };
    static unsigned char outcome[MAX_TESTS];
    size_t passed = 0;
    size_t failed = 0;
    size_t skipped = 0;
    void *group_state = NULL;

    print_message("[==========] %s: Running %u test(s).\n", group_name, (unsigned)count);
    if (count > MAX_TESTS) {
        print_error("[  ERROR   ] --- more than %d tests in one group\n", MAX_TESTS);
        return (int)count;
    }
    if (!guarded_fixture(group_setup, &group_state)) {
        print_error("[  ERROR   ] --- %s: group setup failed\n", group_name);
        print_message("[  FAILED  ] %u test(s), listed below:\n", (unsigned)count);
        return (int)count;
    }

    for (size_t i = 0; i < count; i++) {
        const struct CMUnitTest *t = &tests[i];
        void *state = t->initial_state != NULL ? t->initial_state : group_state;
        run_result_t r = RUN_NONE;
        print_message("[ RUN      ] %s\n", t->name);
        if (!guarded_fixture(t->setup_func, &state)) {
            print_error("[  ERROR   ] --- setup of %s failed\n", t->name);
            r = RUN_FAILED;
        } else {
            r = guarded_test(t->test_func, &state);
            if (!guarded_fixture(t->teardown_func, &state) && r == RUN_NONE) {
                print_error("[  ERROR   ] --- teardown of %s failed\n", t->name);
                r = RUN_FAILED;
            }
        }
        outcome[i] = (unsigned char)r;
        if (r == RUN_NONE) {
            passed++;
            print_message("[       OK ] %s\n", t->name);
        } else if (r == RUN_SKIPPED) {
            skipped++;
            print_message("[  SKIPPED ] %s\n", t->name);
        } else {
            failed++;
            print_message("[  FAILED  ] %s\n", t->name);
        }
    }

    if (!guarded_fixture(group_teardown, &group_state)) {
        print_error("[  ERROR   ] --- %s: group teardown failed\n", group_name);
        failed++;
    }

    print_message("[==========] %s: %u test(s) run.\n", group_name, (unsigned)count);
    print_message("[  PASSED  ] %u test(s).\n", (unsigned)passed);
    if (skipped != 0u) {
        print_message("[  SKIPPED ] %u test(s), listed below:\n", (unsigned)skipped);
        for (size_t i = 0; i < count; i++) {
            if (outcome[i] == RUN_SKIPPED) {
                print_message("[  SKIPPED ] %s\n", tests[i].name);
            }
        }
    }
    if (failed != 0u) {
        print_message("[  FAILED  ] %u test(s), listed below:\n", (unsigned)failed);
        for (size_t i = 0; i < count; i++) {
            if (outcome[i] == RUN_FAILED) {
                print_message("[  FAILED  ] %s\n", tests[i].name);
            }
        }
        print_message("\n %u FAILED TEST(S)\n", (unsigned)failed);
    }
    fflush(stdout);
    return (int)failed;
}

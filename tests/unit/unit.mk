# Unit tests of the core (cmocka): every tests/unit/test_*.c is one program,
# linked with the support code in tests/unit/support/ and the core library.
#   make test-unit   plain build
#   make test-asan   the same tests under AddressSanitizer + UBSan
# The same sources also run on the Cortex-M4F (tests/target/unit/unit.mk).

UNIT_SRC    := $(wildcard tests/unit/test_*.c)
SUPPORT_SRC := $(wildcard tests/unit/support/*.c)
UNIT_NAMES  := $(UNIT_SRC:tests/unit/%.c=tests/%)

$(foreach t,$(UNIT_NAMES),$(eval $(call host_program,host,$(t),\
    tests/unit/$(notdir $(t)).c $(SUPPORT_SRC),$(CORE_LIB),-lcmocka -lm)))
$(foreach t,$(UNIT_NAMES),$(eval $(call host_program,asan,$(t),\
    tests/unit/$(notdir $(t)).c $(SUPPORT_SRC),$(CORE_LIB_ASAN),-lcmocka -lm)))
UNIT_BIN  := $(UNIT_NAMES:%=$(HOST)/%)
UNIT_ASAN := $(UNIT_NAMES:%=$(ASAN)/%)
all: $(UNIT_BIN)

# Sanitizer findings abort the binary; run_unit.py counts that as a failure.
ASAN_ENV := ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1

.PHONY: test-unit test-asan
## test-unit: the core's unit tests (cmocka)
test-unit: $(UNIT_BIN)
	@$(PY) tests/run_unit.py $(UNIT_BIN)
## test-asan: the core's unit tests under ASan + UBSan
test-asan: $(UNIT_ASAN)
	@$(ASAN_ENV) $(PY) tests/run_unit.py $(UNIT_ASAN)
TEST_SUITES += test-unit test-asan

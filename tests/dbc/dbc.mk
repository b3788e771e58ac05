# DBC agreement: docs/agv_can.dbc (the source of truth) against the C codec.
# Included by the top Makefile.

.PHONY: test-dbc

$(HOST)/codec_cli: tests/dbc/codec_cli.c $(HOST)/libagvcore.a $(CORE_HDR) | $(HOST)/tests
	$(CC) $(CFLAGS_HOST) $< $(HOST)/libagvcore.a -lm -o $@

test-dbc: $(HOST)/codec_cli
	@$(PY) tests/dbc/test_dbc_agree.py --cli $(HOST)/codec_cli --dbc docs/agv_can.dbc

all: $(HOST)/codec_cli
TEST_SUITES += test-dbc

# docs/agv_can.dbc (the protocol's single source of truth) against the C
# codec, through codec_cli (encode/decode/list from the command line).

$(eval $(call host_program,host,codec_cli,tests/dbc/codec_cli.c,$(CORE_LIB),-lm))
CODEC_CLI := $(HOST)/codec_cli
all: $(CODEC_CLI)

.PHONY: test-dbc
## test-dbc: the DBC against the C codec, both directions
test-dbc: $(CODEC_CLI)
	@$(PY) tests/dbc/test_dbc_agree.py --cli $(CODEC_CLI) --dbc docs/agv_can.dbc
TEST_SUITES += test-dbc

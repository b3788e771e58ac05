# The paper's turning-motion analysis reproduced from the firmware
# (docs/paper-reproduction.md). Included by the top Makefile.
#
#   make paper       runs agv_sim for every case into out/paper/, draws
#                    docs/figures/*.png, regenerates the speed-loop report
#                    (docs/speed-loop.md) and renders the doc from
#                    docs/templates/paper-reproduction.md
#   make test-paper  checks the logs against physics and the doc against the
#                    logs (tests/paper/test_paper.py)

PAPER_OUT   := out/paper
PAPER_STAMP := $(PAPER_OUT)/runs.stamp
PAPER_TOOL  := sim_host/tools/paper.py
PAPER_DOC   := docs/paper-reproduction.md

.PHONY: paper test-paper

# The runs are deterministic (lock-step); they are redone when agv_sim or
# the run list changes.
$(PAPER_STAMP): $(HOST)/agv_sim $(PAPER_TOOL)
	@$(PY) $(PAPER_TOOL) runs --sim $(HOST)/agv_sim --out $(PAPER_OUT)
	@touch $@

# The speed-loop study is part of the reproduction: its report (make
# speedloop-report, docs/speed-loop.md) also writes the values of its
# comparison section to $(BUILD)/speedloop/values.json, and the reproduction
# page renders the same section from them (docs/templates/, docgen.py).
paper: $(PAPER_STAMP)
	@$(PY) $(PAPER_TOOL) figures --sim $(HOST)/agv_sim --data $(PAPER_OUT) --figdir docs/figures
	@$(MAKE) --no-print-directory speedloop-report
	@$(PY) $(PAPER_TOOL) doc --sim $(HOST)/agv_sim --data $(PAPER_OUT) --doc $(PAPER_DOC) \
	  --speedloop $(BUILD)/speedloop/values.json

test-paper: $(PAPER_STAMP)
	@$(PY) tests/paper/test_paper.py --data $(PAPER_OUT) --doc $(PAPER_DOC)

TEST_SUITES += test-paper

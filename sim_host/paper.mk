# The paper's turning-motion analysis reproduced from the firmware
# (docs/paper-reproduction.md). Included by the top Makefile.
#
#   make paper       runs agv_sim for every case into out/paper/, draws
#                    docs/figures/*.png, rewrites the doc's generated tables,
#                    and regenerates the speed-loop report (docs/speed-loop.md)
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

# The speed-loop study is part of the reproduction: its report also writes
# the comparison table into the reproduction page.
paper: $(PAPER_STAMP)
	@$(PY) $(PAPER_TOOL) figures --data $(PAPER_OUT) --figdir docs/figures
	@$(PY) $(PAPER_TOOL) doc --data $(PAPER_OUT) --doc $(PAPER_DOC)
	@$(MAKE) --no-print-directory speedloop-report

test-paper: $(PAPER_STAMP)
	@$(PY) tests/paper/test_paper.py --data $(PAPER_OUT) --doc $(PAPER_DOC)

TEST_SUITES += test-paper

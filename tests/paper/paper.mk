# The paper reproduction: the logs of `make paper`'s runs against physics,
# and docs/paper-reproduction.md against the logs (runs: sim_host/tools/docs.mk).

.PHONY: test-paper
## test-paper: the paper reproduction against physics, the doc against the runs
test-paper: $(PAPER_STAMP)
	@$(PY) tests/paper/test_paper.py --data $(PAPER_OUT) --doc $(PAPER_DOC)
TEST_SUITES += test-paper

# The docs against the tree: links and anchors resolve, named paths exist,
# named functions are defined (where the page says they are).

.PHONY: test-docs
## test-docs: every link, path and function the docs name exists
test-docs:
	@$(PY) tests/docs/test_docs.py
TEST_SUITES += test-docs

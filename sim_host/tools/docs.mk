# Generated docs and figures. The runs behind them are deterministic
# (lock-step), so regenerating without a code change changes nothing.
#   make paper              the paper reproduction: runs agv_sim for every case into
#                           out/paper/, draws docs/figures/*.png, the speed-loop report,
#                           then renders docs/paper-reproduction.md
#   make speedloop-report   docs/speed-loop.md and its figures (tests/speedloop harness)
#   make docs               docs/can-protocol.md and the architecture pictures
# Every generated page renders from its Markdown template in docs/templates/
# (sim_host/tools/docgen.py).
# Their checks are test suites: tests/paper/, tests/speedloop/.

PAPER_OUT   := out/paper
PAPER_STAMP := $(PAPER_OUT)/runs.stamp
PAPER_TOOL  := sim_host/tools/paper.py
PAPER_DOC   := docs/paper-reproduction.md

# Redone when agv_sim or the run list changes.
$(PAPER_STAMP): $(AGV_SIM) $(PAPER_TOOL)
	@$(PY) $(PAPER_TOOL) runs --sim $(AGV_SIM) --out $(PAPER_OUT)
	@touch $@

.PHONY: paper speedloop-report
# The speed-loop study is part of the reproduction: its report writes the
# values of its comparison section to $(BUILD)/speedloop/values.json, and the
# reproduction page renders the same section from them (docs/templates/).
## paper: regenerate the paper reproduction and the speed-loop report (docs/, docs/figures/)
paper: $(PAPER_STAMP)
	@$(PY) $(PAPER_TOOL) figures --sim $(AGV_SIM) --data $(PAPER_OUT) --figdir docs/figures
	@$(MAKE) --no-print-directory speedloop-report
	@$(PY) $(PAPER_TOOL) doc --sim $(AGV_SIM) --data $(PAPER_OUT) --doc $(PAPER_DOC) \
	  --speedloop $(BUILD)/speedloop/values.json

SPEEDLOOP_OUT := $(BUILD)/speedloop
## speedloop-report: regenerate docs/speed-loop.md and its figures
speedloop-report: $(HOST)/speedloop $(AGV_SIM)
	@mkdir -p $(SPEEDLOOP_OUT) docs/figures
	$(PY) sim_host/tools/speedloop_report.py --harness $(HOST)/speedloop --sim $(AGV_SIM) \
	  --work $(SPEEDLOOP_OUT) --doc docs/speed-loop.md --figures docs/figures

# The figures of docs/identification.md: one identification run of the
# tests/ident harness (seed 1: motors within +-25 %, W3's leads swapped),
# logged at 1 kHz and plotted.
IDENT_OUT := $(BUILD)/ident
.PHONY: identification-figures
## identification-figures: regenerate the figures of docs/identification.md
identification-figures: $(HOST)/identify
	@mkdir -p $(IDENT_OUT) docs/figures
	$(HOST)/identify run --seed 1 --trace $(IDENT_OUT)/trace.csv > $(IDENT_OUT)/run.txt
	$(PY) sim_host/tools/ident_plot.py $(IDENT_OUT)/trace.csv docs/figures

# The architecture pictures (docs/architecture.md) from their Graphviz
# sources in docs/figures/src/.
ARCH_FIGURES := $(foreach f,layers tick,docs/figures/$(f).svg docs/figures/$(f).png)
docs/figures/%.svg: docs/figures/src/%.dot
	@command -v dot >/dev/null || { echo "docs: needs Graphviz: apt-get install graphviz" >&2; exit 1; }
	dot -Tsvg $< -o $@
docs/figures/%.png: docs/figures/src/%.dot
	@command -v dot >/dev/null || { echo "docs: needs Graphviz: apt-get install graphviz" >&2; exit 1; }
	dot -Tpng -Gdpi=100 $< -o $@

.PHONY: docs
## docs: regenerate what needs no simulation run: the protocol page, the architecture pictures
docs: $(ARCH_FIGURES) $(HOST)/codec_cli
	@$(PY) sim_host/tools/protocol_doc.py --cli $(HOST)/codec_cli --dbc docs/agv_can.dbc \
	  --doc docs/can-protocol.md

# make demo: the main job (see README). Sets up, brings up vcan0, runs the
# firmware in real time on it, drives the turning scenario over CAN, plots.
.PHONY: demo
demo: setup $(HOST)/agv_sim $(HOST)/agvctl
	@sim_host/vcan/with-vcan sim_host/tools/demo.sh
	@$(PY) sim_host/tools/plot_run.py out/demo/sim.csv out/demo --title "demo over vcan0" >/dev/null
	@$(PY) sim_host/tools/summary.py out/demo/sim.csv
	@$(PY) sim_host/tools/busload.py out/demo/candump.log
	@echo "demo: results in out/demo/: candump.log (bus, candump -L), telemetry.csv (decoded"
	@echo "      by agvctl monitor), sim.csv (telemetry + plant truth), path.png,"
	@echo "      wheel_speeds.png, torques.png, forces.png, agv_sim.log, drive.log"
